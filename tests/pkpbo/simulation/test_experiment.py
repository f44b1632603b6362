import subprocess

import numpy as np
import pandas as pd
import pytest

from pkpbo.simulation import experiment, report
from pkpbo.simulation.experiment import method_runner, run_study
from pkpbo.simulation.setup import StudyConfig

TINY = StudyConfig(
    free_dims=[2, 3],
    points_per_dim=3,
    iterations=3,
    trials=1,
    step_m=10.0,
    refine_starts=3,
    refine_evaluations=40,
    num_restarts=2,
    raw_samples=32,
)


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("study")
    cache = tmp_path_factory.mktemp("cache")
    methods = {name: method_runner(name) for name in ("pk_pbo_checked", "standard_pbo", "glisp")}
    summary = run_study(TINY, methods, folder, "test", workers=1, cache=cache)
    return folder, cache, summary


def test_tiny_end_to_end_writes_data_and_figures(tiny_study):
    folder, _, summary = tiny_study
    for name in (
        "queries.csv",
        "summary.json",
        "summary.md",
        "simple_regret.csv",
        "fig3_regret_one_run.png",
        "fig4_simple_regret.png",
        "fig5_queried_styles.png",
        "fig6_final_laps.png",
    ):
        assert (folder / name).stat().st_size > 0, name
    queries = pd.read_csv(folder / "queries.csv")
    assert (queries.regret >= 0).all()
    assert set(queries.method) == {"pk_pbo_checked", "standard_pbo", "glisp"}
    pbo = queries[(queries.method == "pk_pbo_checked") & (queries.kind == "query")]
    assert len(pbo) == 2 * TINY.iterations and pbo.groupby("iteration").won.sum().eq(1).all()
    assert len(queries[(queries.method == "glisp") & (queries.kind == "query")]) == 2 * TINY.iterations
    for method in ("pk_pbo_checked", "standard_pbo", "glisp"):
        curve = summary[method]["simple_regret_median"]
        assert len(curve) == TINY.iterations + 1 and curve[0] is None
        assert all(a >= b for a, b in zip(curve[1:], curve[2:]))  # simple regret never rises
    assert np.allclose(queries[queries.kind == "query"][["theta_0", "theta_1", "theta_4"]], TINY.fixed_theta)


def test_run_csvs_carry_the_diagnostics(tiny_study):
    folder, _, _ = tiny_study
    pk = pd.read_csv(folder / "runs" / "pk_pbo_checked-trial0.csv")
    queries = pk[pk.kind == "query"]
    for column in (
        "face_share",
        "nearest_distance",
        "repeat",
        "outputscale",
        "lengthscale_0",
        "lengthscale_1",
        "beta",
        "selected_model",
        "acquisition_value",
    ):
        assert column in pk, column
    assert queries.face_share.between(0, 1).all() and queries.outputscale.gt(0).all()
    assert queries[queries.iteration > 1].nearest_distance.ge(0).all()
    glisp = pd.read_csv(folder / "runs" / "glisp-trial0.csv")
    assert glisp[glisp.kind == "query"].face_share.notna().all() and "outputscale" not in glisp


def test_a_process_pool_gives_the_same_runs(tiny_study, tmp_path):
    folder, cache, _ = tiny_study
    names = ("pk_pbo_checked", "glisp")
    run_study(TINY, {n: method_runner(n) for n in names}, tmp_path, "test", workers=2, cache=cache, figures=False)
    for name in names:
        pooled = pd.read_csv(tmp_path / "runs" / f"{name}-trial0.csv").drop(columns="wall_time_s")
        local = pd.read_csv(folder / "runs" / f"{name}-trial0.csv").drop(columns="wall_time_s")
        pd.testing.assert_frame_equal(pooled, local)


def test_resume_recomputes_only_missing_runs(tiny_study):
    folder, cache, _ = tiny_study
    (folder / "runs" / "glisp-trial0.csv").unlink()
    calls = []

    def counting(name):
        inner = method_runner(name)
        return lambda setup, trial: calls.append(name) or inner(setup, trial)

    run_study(
        TINY,
        {n: counting(n) for n in ("pk_pbo_checked", "standard_pbo", "glisp")},
        folder,
        "test",
        workers=1,
        cache=cache,
        figures=False,
    )
    assert calls == ["glisp"]


def test_other_configuration_is_refused(tiny_study):
    folder, cache, _ = tiny_study
    other = StudyConfig(**{**TINY.__dict__, "iterations": 4})
    with pytest.raises(SystemExit, match="another configuration"):
        run_study(other, {}, folder, "test", workers=1, cache=cache)


def test_regret_bookkeeping_on_known_utilities():
    # two methods, best achievable 12 from the search
    rows = []
    for method, utilities in (("pk_pbo", [9, 11, 12, 5]), ("standard_pbo", [1, 2, 3, 4])):
        for k, u in enumerate(utilities, start=1):
            rows.append(
                {
                    "method": method,
                    "trial": 0,
                    "iteration": (k + 1) // 2,
                    "evaluation": k,
                    "kind": "query",
                    "side": "ab"[(k + 1) % 2],
                    "won": k % 2 == 1,
                    "utility": u,
                    "wall_time_s": 1.0,
                }
            )
    runs = pd.DataFrame(rows)
    summary = report.summarize(runs, best_utility=12.0, threshold=6.0, iterations=2, command="x")
    assert summary["best_utility"] == 12.0
    assert summary["pk_pbo"]["simple_regret_median"] == [None, 1.0, 0.0]
    assert summary["standard_pbo"]["simple_regret_median"] == [None, 10.0, 8.0]
    assert summary["standard_pbo"]["uncomfortable_share"] == 1.0
    assert summary["pk_pbo"]["uncomfortable_share"] == 0.25
    assert summary["std_iterations_to_reach_pk_iteration1"] is None


def test_a_run_that_beats_the_searched_optimum_fails_loudly():
    runs = pd.DataFrame({"method": ["glisp", "pk_pbo"], "trial": [3, 0], "iteration": [7, 1], "utility": [12.5, 9.0]})
    with pytest.raises(report.OptimumBeatenError, match=r"beat the searched optimum 12.*glisp.*trial=3"):
        report.add_regret(runs, 12.0)
    # within the planner's tolerance it is the optimum, not a better ride
    same = report.add_regret(runs.assign(utility=[12.0 + 1e-9, 9.0]), 12.0)[0]
    assert same.regret.tolist() == pytest.approx([0.0, 3.0])


def test_noisy_study_passenger_is_calibrated(tiny_study):
    from dataclasses import replace

    from pkpbo.simulation.setup import build_setup
    from planner.drivers.decision_makers import calibrated_noise_std

    _, cache, _ = tiny_study
    quiet = build_setup(TINY, workers=1, cache=cache)
    noisy = build_setup(replace(TINY, noise="noisy"), workers=1, cache=cache)
    assert quiet.passenger.noise_std == 0.0
    assert noisy.passenger.noise_std == pytest.approx(calibrated_noise_std(noisy.grid_utilities, TINY.points_per_dim))
    assert noisy.passenger.noise_std > 0


def test_the_summary_reads_alone(tiny_study):
    folder, _, _ = tiny_study
    text = (folder / "summary.md").read_text()
    # 3^d grid, 1 trial: quick; every method it ran in the title, the default first
    assert text.startswith("# Quick demo: pk_pbo_checked (the default) against standard_pbo and glisp\n")
    assert f"**{TINY.passenger_style}** driving style answers without noise" in text
    assert ", ".join(TINY.dm_styles) in text
    assert "1 trials of 3 answers per method" in text
    assert "**Regret** is the passenger's utility" in text and "quick mode" in text
    for method in ("pk_pbo_checked", "standard_pbo", "glisp"):
        assert f"- **{method}** (" in text  # one sentence each, with its median
    assert "Reproduce: `test`" in text
    recommendation, asked = text.index("| recommendation @ 1 |"), text.index("| best ride asked @ 1 |")
    assert recommendation < asked and "time per trial (s, median)" in text
    assert "- pk_pbo_checked against standard_pbo: @1 " in text  # the standing reads the reference
    assert "iteration" not in text


def test_the_summary_says_a_noisy_passenger_answers_with_noise(tiny_study):
    import json

    folder, _, _ = tiny_study
    summary = json.loads((folder / "summary.json").read_text())
    summary["config"]["noise"] = "noisy"
    text = report.markdown_table(summary, ["pk_pbo_checked", "standard_pbo", "glisp"])
    assert "driving style answers with noise (about 20% of close calls wrong)" in text


def test_every_method_is_in_every_figure(tiny_study, monkeypatch):
    folder, _, _ = tiny_study
    queries = pd.read_csv(folder / "queries.csv")
    fig = report.fig3_regret_one_run(queries)
    labels = {text.get_text().split(":")[0] for text in fig.axes[0].get_legend().get_texts()}
    assert labels == {"pk_pbo_checked", "standard_pbo", "glisp"}
    curves = report.simple_regret(queries, TINY.iterations)
    fig4 = report.fig4_simple_regret(curves, queries)
    for ax, statistic in zip(fig4.axes, ("best ride asked", "recommendation"), strict=True):
        assert {t.get_text() for t in ax.get_legend().get_texts()} == {"pk_pbo_checked", "standard_pbo", "glisp"}
        assert ax.get_xlabel().startswith("answers") and f"regret of the {statistic} (median" in ax.get_ylabel()


def test_the_demo_command_the_summary_names_runs():
    import shlex

    from pkpbo.cli import parser

    for command in ("pkpbo demo", "pkpbo demo --output results/demo"):
        args = parser().parse_args(shlex.split(command)[1:])
        assert args.func.__name__ == "cmd_demo"


@pytest.mark.parametrize(
    "status, commit",
    [
        ("", "abc123"),
        (" M botorch_pkpbo/policies.py", "abc123-dirty"),
        (" M benchmarks/results/screening/polar/scorecard.json", "abc123"),
        (" M benchmarks/results/a/scorecard.md\n M docs/methods.rst", "abc123-dirty"),
        (None, None),
    ],
)
def test_git_commit_says_when_the_code_that_ran_is_not_the_commit(monkeypatch, status, commit):
    def git(args, **kwargs):
        if status is None:
            raise OSError("no git")
        out = "abc123\n" if args[1] == "rev-parse" else status
        return subprocess.CompletedProcess(args, 0, stdout=out, stderr="")

    monkeypatch.setattr(experiment.subprocess, "run", git)
    assert experiment.git_commit() == commit


def test_a_known_optimum_is_taken_instead_of_searched(tiny_study, monkeypatch):
    import numpy as np

    from pkpbo.simulation import setup as setup_module

    def no_search(*args, **kwargs):
        raise AssertionError("searched an optimum that was given")

    _, cache, _ = tiny_study
    monkeypatch.setattr(setup_module, "best_achievable_utility", no_search)
    known = setup_module.build_setup(TINY, workers=1, cache=cache, best_utility=12.5)
    assert known.best_utility == 12.5
    assert known.uncomfortable_threshold == pytest.approx(12.5 - float(np.median(known.grid_utilities)))
    grid = known.grid_utilities - 1.0  # another machine's grid of the passenger
    theirs = setup_module.build_setup(TINY, workers=1, cache=cache, best_utility=12.5, grid_utilities=grid)
    np.testing.assert_array_equal(theirs.grid_utilities, grid)
    assert theirs.uncomfortable_threshold == pytest.approx(known.uncomfortable_threshold + 1.0)
