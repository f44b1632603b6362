import gzip

import pytest

from pkpbo.simulation import run_cost


def test_hours_add_each_run_in_proportion_to_its_answers_and_share_the_workers():
    seconds = {"a": 60.0, "b": 30.0}
    runs = [("a", 30), ("a", 15), ("b", 30)]
    assert run_cost.estimated_hours(runs, 1, seconds) == pytest.approx((60 + 30 + 30) / 3600)
    assert run_cost.estimated_hours(runs, 2, seconds) == pytest.approx((60 + 30 + 30) / 7200)
    unmeasured = run_cost.estimated_hours([("new", 30)], 1, seconds)
    assert unmeasured == pytest.approx(run_cost.UNMEASURED_RUN_SECONDS / 3600)


def test_a_folders_own_runs_replace_the_measured_seconds(tmp_path):
    case = tmp_path / "runs" / "loo-brisk-none"
    case.mkdir(parents=True)
    for trial, (answers, wall) in enumerate([(30, 100.0), (15, 60.0), (30, 80.0)]):
        text = "method,iteration,wall_time_s\n" + f"glisp,{answers},{wall}\n"
        (case / f"glisp-trial{trial}.csv.gz").write_bytes(gzip.compress(text.encode()))
    seconds = run_cost.run_seconds(tmp_path)
    assert seconds["glisp"] == pytest.approx(100.0)  # median of 100, 120 (60 s for 15 answers) and 80
    assert seconds["standard_pbo"] == run_cost.MEASURED_RUN_SECONDS["standard_pbo"]
    assert run_cost.run_seconds(tmp_path / "missing") == run_cost.MEASURED_RUN_SECONDS


def test_the_help_sentence_counts_the_runs_of_the_defaults():
    line = run_cost.default_estimate_line(["glisp", "standard_pbo"], 12, 8, 30, 2)
    hours = 96 * (13.0 + 30.0) / 2 / 3600
    assert line.startswith("2 methods x 12 cases x 8 trials x 30 answers = 192 runs: about ")
    assert f"about {hours:.0f} h on 2 workers" in line
