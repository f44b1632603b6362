import subprocess
import sys
from pathlib import Path

import pandas as pd

from botorch_pkpbo import PriorInformedPairwiseGP

ROOT = Path(__file__).resolve().parents[2]


def test_prior_informed_loop_runs_fast(tmp_path):
    output = tmp_path / "loop.csv"
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "prior_informed_loop.py"),
            "--iterations",
            "3",
            "--output",
            str(output),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    assert "simple regret per iteration" in result.stdout
    rows = pd.read_csv(output)
    assert set(rows.method) == {"prior_informed", "standard"}
    assert (rows.simple_regret >= 0).all()
    assert rows.groupby("method").simple_regret.apply(lambda r: r.is_monotonic_decreasing).all()


def run_example(name, *args):
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples" / name), *args], capture_output=True, text=True, timeout=900
    )
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_full_pipeline_fast():
    out = run_example("full_pipeline.py", "--fast")
    assert "prior:" in out and "iteration  3" in out and "learned theta" in out


def test_passenger_session_fast():
    out = run_example("passenger_session.py", "--fast")
    assert "reopened with 2 answers; the pending pair is unchanged" in out


def load_example(name):
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_ax_builds_our_model_with_the_simulated_comparisons_and_generates_a_pair():
    import numpy as np

    ex = load_example("ax_preference")
    prior = ex.virtual_dm_prior(points_per_dim=3)
    experiment = ex.preference_experiment()
    thetas = np.array([[0.5, 0.5, -2.5], [-2.0, -1.0, 0.0]])
    ex.ask_passenger(experiment, thetas)
    model_adapter = ex.adapter(experiment, prior)
    (model,) = model_adapter.generator.surrogate.model.models
    assert isinstance(model, PriorInformedPairwiseGP)
    assert int(model.simulated.sum()) == len(prior.comparisons) and int((~model.simulated).sum()) == 1
    winner, loser = model.comparisons[~model.simulated][0]
    preferred = thetas[int(ex.utility(thetas[1]) > ex.utility(thetas[0]))]
    # the model sees Ax's UnitX coordinates: (theta - LOWER) / (UPPER - LOWER)
    in_unit_cube = (preferred - ex.LOWER) / (ex.UPPER - ex.LOWER)
    np.testing.assert_allclose(model.datapoints[winner].numpy(), in_unit_cube)
    assert not np.allclose(model.datapoints[loser].numpy(), in_unit_cube)
    simulated = model.datapoints[model.comparisons[model.simulated].flatten()]
    assert bool(((simulated >= 0) & (simulated <= 1)).all())  # the DM's points mapped alike
    pair = ex.next_thetas(model_adapter)
    assert pair.shape == (2, 3) and ((pair >= ex.LOWER) & (pair <= ex.UPPER)).all()


def test_ax_example_runs_and_the_prior_helps(tmp_path):
    output = tmp_path / "ax.csv"
    out = run_example("ax_preference.py", "--answers", "4", "--output", str(output))
    assert "simple regret and the recommended arm's regret per answer (Ax + qEUBO)" in out
    rows = pd.read_csv(output)
    assert set(rows.method) == {"pk_pbo", "standard_pbo"} and len(rows) == 8
    at_last = rows[rows.answer == 4].set_index("method")
    assert at_last.simple_regret["pk_pbo"] < at_last.simple_regret["standard_pbo"]  # the DM's optimum is near
    # the recommendation is an asked arm, read from the model: never better than the best asked
    assert (rows.recommendation_regret >= rows.simple_regret - 1e-12).all()
    assert at_last.recommendation_regret["pk_pbo"] < at_last.recommendation_regret["standard_pbo"]


def test_front_page_example_runs():
    import re

    import torch

    text = (ROOT / "docs" / "index.rst").read_text()
    block = re.search(r"\.\. code-block:: python\n\n((?:   .*\n|\n)+)", text).group(1)
    code = "\n".join(line[3:] for line in block.splitlines())
    namespace: dict = {}
    exec(compile(code, "docs/index.rst", "exec"), namespace)
    pair = torch.stack([namespace["theta_a"], namespace["theta_b"]])
    assert pair.shape == (2, 2) and bool(((pair >= 0) & (pair <= 1)).all())
    assert namespace["model"].simulated.tolist() == [False, True, True, True, False]
