import subprocess
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[2]


def test_prior_informed_loop_runs_fast(tmp_path):
    output = tmp_path / "loop.csv"
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "prior_informed_loop.py"), "--iterations", "3", "--output", str(output)],
        capture_output=True, text=True, timeout=600,
    )
    assert result.returncode == 0, result.stderr
    assert "simple regret per iteration" in result.stdout
    rows = pd.read_csv(output)
    assert set(rows.method) == {"prior_informed", "standard"}
    assert (rows.simple_regret >= 0).all()
    assert rows.groupby("method").simple_regret.apply(lambda r: r.is_monotonic_decreasing).all()


def run_example(name, *args):
    result = subprocess.run([sys.executable, str(ROOT / "examples" / name), *args],
                            capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_full_pipeline_fast():
    out = run_example("full_pipeline.py", "--fast")
    assert "prior:" in out and "iteration  3" in out and "learned theta" in out


def test_passenger_session_fast():
    out = run_example("passenger_session.py", "--fast")
    assert "reopened with 2 answers; the pending pair is unchanged" in out
