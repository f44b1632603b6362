import json
from dataclasses import asdict, replace
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from botorch_pkpbo.methods import DEFAULT_METHOD
from pkpbo.simulation import scorecard, scorecard_folder, scorecard_report
from pkpbo.simulation.scorecard import MISLEADING_DM, STYLES, cases, final_recommendation_metrics, markdown
from pkpbo.simulation.setup import StudyConfig, passenger_fingerprint


def test_cases_cover_every_passenger_and_the_misleading_prior_at_both_noise_levels():
    all_cases = cases()
    assert len(all_cases) == 12 and len({c.name for c in all_cases}) == 12
    for case in all_cases:
        if case.study == "loo":
            assert case.passenger not in case.dm_styles and len(case.dm_styles) == 4
        else:
            assert case.passenger == "racing" and case.dm_styles == MISLEADING_DM
    assert {(c.passenger, c.noise) for c in all_cases if c.study == "loo"} == {
        (s, n) for s in STYLES for n in ("none", "noisy")
    }


def test_final_recommendation_metrics_closed_form():
    s = np.linspace(0.0, 99.0, 100)
    v = np.full(100, 20.0)
    v[:25] += 3.0  # a quarter of the lap 3 m/s too fast, outside a 2-sigma band of 2 m/s
    lap = SimpleNamespace(df=pd.DataFrame({"s": s, "v": v}))
    model = SimpleNamespace(predict=lambda s: (np.full(len(s), 20.0), np.full(len(s), 1.0)))
    setup = SimpleNamespace(bank=SimpleNamespace(trajectory=lambda theta: lap), passenger_model=model)
    rms, inside = final_recommendation_metrics(setup, np.zeros(5))
    assert rms == pytest.approx(np.sqrt(0.25 * 9.0) * 3.6)
    assert inside == pytest.approx(0.75)


def test_markdown_lists_every_method_of_every_case():
    method = {
        "trials": 2,
        "simple_regret_median": [None, 5.0, 4.0],
        "recommendation_regret_median": [None, 6.0, 3.0],
        "rms_speed_error_kmh": 1.5,
        "within_2sigma_share": 0.9,
        "uncomfortable_share": 0.1,
    }
    case = {
        "study": "loo",
        "passenger": "brisk",
        "noise": "none",
        "dm_best_grid_regret": 12.0,
        "track": "handling_course",
        "best_utility": 1.0,
        "methods": {"pk_pbo": method, "glisp": method},
    }
    text = markdown(
        {"command": "c", "git_commit": "x", "wall_time_s": 1.0, "workers": 2, "iterations": 2, "cases": [case]}
    )
    assert "| loo brisk none | pk_pbo | 2 | 5 |" in text and "| loo brisk none | glisp |" in text
    assert "one optimum for brisk on handling_course | yes" in text
    assert "## Challengers" not in text  # no method recorded its challengers
    method["diagnostics"] = {"challenger_distance_median_after_5": 0.25, "challenger_win_share_after_5": 0.5}
    assert "| pk_pbo | 0.25 | 0.5 | - | 1 |" in markdown(
        {"command": "c", "git_commit": "x", "wall_time_s": 1.0, "workers": 2, "iterations": 2, "cases": [case]}
    )


def test_the_figure_draws_the_recommendation_unless_told_the_simple_regret():
    pytest.importorskip("matplotlib")
    from pkpbo.simulation.scorecard_report import figure

    method = {"simple_regret_median": [None, 5.0, 4.0], "recommendation_regret_median": [None, 60.0, 30.0]}
    card = {"cases": [{"study": "loo", "passenger": "brisk", "noise": "none", "methods": {"pk_pbo": method}}]}
    drawn = {
        s: figure(card, statistic=s).axes[0].lines[0].get_ydata()[1:].tolist() for s in ("recommendation", "simple")
    }
    assert drawn == {"recommendation": [60.0, 30.0], "simple": [5.0, 4.0]}
    with pytest.raises(ValueError, match="statistic must be one of"):
        figure(card, statistic="best")


def test_rerun_deletes_only_that_methods_runs_and_commit(tmp_path, monkeypatch):
    monkeypatch.setattr(scorecard_folder, "git_commit", lambda: "new")
    (tmp_path / "runs_commit.txt").write_text("old\n")  # a folder from before per-method commits
    for method in ("pk_pbo", "pk_pbo_paper", "glisp"):
        (tmp_path / "runs" / "loo-brisk-none").mkdir(parents=True, exist_ok=True)
        (tmp_path / "runs" / "loo-brisk-none" / f"{method}-trial0.csv").write_text("x\n")
    assert scorecard.runs_commits(tmp_path) == {m: "old" for m in scorecard.METHODS}
    scorecard.delete_runs(tmp_path, ["pk_pbo"])
    assert sorted(p.name for p in (tmp_path / "runs" / "loo-brisk-none").iterdir()) == [
        "glisp-trial0.csv",
        "pk_pbo_paper-trial0.csv",
    ]
    scorecard.record_runs_commit(tmp_path, list(scorecard.METHODS))
    commits = scorecard.runs_commits(tmp_path)
    assert commits["pk_pbo"] == "new" and commits["glisp"] == "old" and commits["pk_pbo_paper"] == "old"
    assert not (tmp_path / "runs_commit.txt").exists()
    text = markdown(
        {
            "command": "c",
            "git_commit": "new",
            "runs_git_commits": commits,
            "wall_time_s": 1.0,
            "workers": 2,
            "iterations": 2,
            "cases": [],
        }
    )
    by_commit = ", ".join(f"{m} {'new' if m == 'pk_pbo' else 'old'}" for m in scorecard.METHODS)
    assert f"runs by commit: {by_commit}" in text


@pytest.mark.parametrize(
    "argv, match", [(["--cases", "loo-brisk-nope"], "unknown case"), (["--rerun", "pk_pbo_new"], "unknown method")]
)
def test_scorecard_refuses_unknown_cases_and_methods(tmp_path, capsys, argv, match):
    with pytest.raises(SystemExit):
        scorecard.main(argv + ["--output", str(tmp_path)])
    assert match in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_every_case_shares_one_bank_which_is_built_once_before_the_setups():
    base = StudyConfig()
    configs = [case.config(base) for case in scorecard.cases()]
    assert len({c.passenger_style for c in configs}) > 1
    assert scorecard._one_config_per_bank(configs) == [configs[0]]
    coarser = [replace(c, step_m=10.0) for c in configs[:2]]
    assert len(scorecard._one_config_per_bank(configs + coarser)) == 2


def _setup_with(grid_utilities, best_utility=-1.0, style="brisk"):
    return SimpleNamespace(
        config=StudyConfig(passenger_style=style),
        grid_utilities=np.asarray(grid_utilities, dtype=np.float64),
        best_utility=best_utility,
    )


def test_passenger_fingerprint_is_the_same_for_the_same_passenger_and_tells_another_apart():
    grid = [-3.0, -2.0, float("nan"), -1.5]
    same = passenger_fingerprint(_setup_with(grid))
    assert same == passenger_fingerprint(_setup_with(list(grid)))
    assert same["passenger"] == "brisk" and same["best_utility"] == -1.0
    assert (
        passenger_fingerprint(_setup_with([-3.0, -2.0, float("nan"), -1.6]))["grid_utilities_sha256"]
        != (same["grid_utilities_sha256"])
    )
    assert passenger_fingerprint(_setup_with(grid, best_utility=-0.5)) != same


def test_check_passenger_writes_the_first_fingerprint_then_refuses_another(tmp_path):
    folder = tmp_path / "runs" / "loo-brisk-none"
    first = passenger_fingerprint(_setup_with([-3.0, -2.0]))
    scorecard.check_passenger(folder, first)
    assert json.loads((folder / scorecard.PASSENGER_FILE).read_text()) == first
    scorecard.check_passenger(folder, dict(first))  # the same passenger again: accepted
    scorecard.run_file(folder, "glisp", 0).write_text("")  # a run made with it
    other = passenger_fingerprint(_setup_with([-3.0, -2.5]))
    with pytest.raises(SystemExit, match="another passenger.*grid_utilities_sha256"):
        scorecard.check_passenger(folder, other)
    assert json.loads((folder / scorecard.PASSENGER_FILE).read_text()) == first  # nothing overwritten


def test_check_passenger_replaces_a_fingerprint_no_run_was_made_with(tmp_path):
    folder = tmp_path / "runs" / "loo-racing-noisy"
    first = passenger_fingerprint(_setup_with([-3.0, -2.0]))
    other = passenger_fingerprint(_setup_with([-3.0, -2.5]))  # the same person solved on another machine
    scorecard.check_passenger(folder, first, trial=5)  # a scorecard stopped before trial 5's runs
    scorecard.check_passenger(folder, other, trial=5)
    assert json.loads((folder / scorecard.PASSENGER_FILE).read_text()) == {"trial 5": other}
    scorecard.run_file(folder, "glisp", 15).write_text("")  # a run of trial 15 is no run of trial 5
    scorecard.check_passenger(folder, first, trial=5)
    scorecard.run_file(folder, "glisp", 5).write_text("")
    with pytest.raises(SystemExit, match=r"\(trial 5\) met another passenger"):
        scorecard.check_passenger(folder, other, trial=5)


def test_check_passenger_accepts_a_search_that_ends_in_the_last_bits_only(tmp_path):
    folder = tmp_path / "runs" / "misleading-racing-noisy"

    def passenger(best_utility):
        return passenger_fingerprint(_setup_with([-3.0, -2.0], best_utility=best_utility))

    scorecard.check_passenger(folder, passenger(-298.6227943781714))
    scorecard.run_file(folder, "glisp", 0).write_text("")
    scorecard.check_passenger(folder, passenger(-298.62279437817097))  # the same search, other last bits
    with pytest.raises(SystemExit, match="best_utility"):
        scorecard.check_passenger(folder, passenger(-298.6225))


def test_every_method_the_scorecard_reads_has_a_colour_and_a_summary_line():
    from botorch_pkpbo.methods import METHOD_SUMMARIES
    from pkpbo.simulation.options import KNOWN_METHODS, SCORECARD_METHODS
    from pkpbo.simulation.report import COLORS

    assert set(KNOWN_METHODS) <= set(COLORS)
    assert set(SCORECARD_METHODS) <= set(METHOD_SUMMARIES)
    assert len({COLORS[m] for m in SCORECARD_METHODS}) == len(SCORECARD_METHODS)  # one colour each


def test_a_rewritten_summary_judges_the_method_its_scorecard_judged(tmp_path):
    assert scorecard.judged_method(tmp_path, None) == DEFAULT_METHOD  # a new folder
    (tmp_path / "scorecard.json").write_text(json.dumps({"judged_method": "pk_pbo_paper"}))
    assert scorecard.judged_method(tmp_path, None) == "pk_pbo_paper"
    assert scorecard.judged_method(tmp_path, "glisp") == "glisp"  # --judge wins
    (tmp_path / "scorecard.json").write_text(json.dumps({"cases": []}))  # written before the key
    assert scorecard.judged_method(tmp_path, None) == "pk_pbo"


def test_a_scorecard_folder_grows_by_trials_but_refuses_another_configuration(tmp_path):
    two = StudyConfig(iterations=30, trials=2)
    scorecard.check_base_config(tmp_path, two)
    scorecard.check_base_config(tmp_path, replace(two, trials=4))  # trial k is the same run
    assert json.loads((tmp_path / "base_config.json").read_text())["trials"] == 4
    scorecard.check_base_config(tmp_path, two)  # fewer trials: runs fewer, the folder still holds 4
    assert json.loads((tmp_path / "base_config.json").read_text())["trials"] == 4
    with pytest.raises(SystemExit, match=r"another configuration \(iterations: folder 30, requested 20\)"):
        scorecard.check_base_config(tmp_path, replace(two, iterations=20))
    assert json.loads((tmp_path / "base_config.json").read_text())["iterations"] == 30


def test_a_folder_of_distinct_passengers_checks_each_trial_against_its_own(tmp_path):
    folder = tmp_path / "runs" / "loo-brisk-none"
    first, second = (passenger_fingerprint(_setup_with([-3.0, u])) for u in (-2.0, -2.5))
    scorecard.check_passenger(folder, first, trial=0)
    scorecard.check_passenger(folder, second, trial=1)  # another person, another trial: accepted
    scorecard.check_passenger(folder, dict(first), trial=0)
    assert json.loads((folder / scorecard.PASSENGER_FILE).read_text()) == {"trial 0": first, "trial 1": second}
    scorecard.run_file(folder, "glisp", 1).write_text("")
    with pytest.raises(SystemExit, match=r"\(trial 1\) met another passenger"):
        scorecard.check_passenger(folder, first, trial=1)
    with pytest.raises(SystemExit, match="met one passenger per trial, these runs would not"):
        scorecard.check_passenger(folder, first)  # a one-passenger run into a folder of distinct ones
    one = tmp_path / "runs" / "loo-brisk-noisy"
    scorecard.check_passenger(one, first)
    with pytest.raises(SystemExit, match="met one passenger in every trial"):
        scorecard.check_passenger(one, first, trial=0)


def test_trial_k_meets_person_k_only_with_individual_passengers():
    one = StudyConfig(passenger_style="racing")
    assert one.for_trial(3) == one and one.passenger_name == "racing"
    distinct = replace(one, individual_passengers=True)
    assert distinct.for_trial(3).passenger_individual == 3 and distinct.for_trial(3).passenger_name == "racing~3"
    assert distinct.for_trial(3).key() != distinct.for_trial(4).key()


def test_a_folder_written_before_a_field_existed_reads_it_at_the_value_its_runs_had(tmp_path):
    stored = {k: v for k, v in asdict(StudyConfig(iterations=30)).items() if k != "individual_passengers"}
    (tmp_path / "base_config.json").write_text(json.dumps(stored))
    scorecard.check_base_config(tmp_path, StudyConfig(iterations=30))
    with pytest.raises(SystemExit, match="individual_passengers: folder False, requested True"):
        scorecard.check_base_config(tmp_path, StudyConfig(iterations=30, individual_passengers=True))


def test_runs_are_written_compressed_and_plain_runs_of_before_read_alike(tmp_path):
    case_folder = tmp_path / "runs" / "loo-brisk-none"
    table = pd.DataFrame({"method": ["pk_pbo"], "trial": [0], "utility": [-1.5]})
    scorecard_folder.write_atomically(table, scorecard_folder.run_file(case_folder, "pk_pbo", 0))
    case_folder.joinpath("glisp-trial0.csv").write_text(table.assign(method="glisp").to_csv(index=False))
    assert scorecard_folder.existing_run(case_folder, "pk_pbo", 0).name == "pk_pbo-trial0.csv.gz"
    assert scorecard_folder.existing_run(case_folder, "glisp", 0).name == "glisp-trial0.csv"
    assert scorecard_folder.existing_run(case_folder, "glisp", 1) is None
    assert scorecard_folder.compact_runs(tmp_path) == 1
    assert [p.name for p in scorecard_folder.run_files(case_folder)] == ["glisp-trial0.csv.gz", "pk_pbo-trial0.csv.gz"]
    pd.testing.assert_frame_equal(pd.read_csv(case_folder / "glisp-trial0.csv.gz"), table.assign(method="glisp"))
    first = (case_folder / "pk_pbo-trial0.csv.gz").read_bytes()
    scorecard_folder.write_atomically(table, scorecard_folder.run_file(case_folder, "pk_pbo", 0))
    assert (case_folder / "pk_pbo-trial0.csv.gz").read_bytes() == first  # the same table, the same bytes
    scorecard_folder.delete_runs(tmp_path, ["glisp"])
    assert [p.name for p in scorecard_folder.run_files(case_folder)] == ["pk_pbo-trial0.csv.gz"]


def test_a_renamed_methods_runs_are_rewritten_under_its_new_name(tmp_path):
    table = pd.DataFrame({"method": ["pk_pbo_agree_drop_lapse"] * 2, "trial": [1, 1], "utility": [-1.5, -1.0]})
    for case in ("loo-brisk-none", "loo-racing-noisy"):
        for trial in (0, 1):
            path = scorecard_folder.run_file(tmp_path / "runs" / case, "pk_pbo_agree_drop_lapse", trial)
            scorecard_folder.write_atomically(table, path)
        scorecard_folder.write_atomically(
            table.assign(method="glisp"), tmp_path / "runs" / case / "glisp-trial0.csv.gz"
        )
    (tmp_path / "runs_commits.json").write_text(json.dumps({"pk_pbo_agree_drop_lapse": "abc", "glisp": "def"}))
    assert scorecard_folder.rename_method_runs(tmp_path, "pk_pbo_agree_drop_lapse", "pk_pbo_checked") == 4
    case_folder = tmp_path / "runs" / "loo-racing-noisy"
    assert [p.name for p in scorecard_folder.run_files(case_folder)] == [
        "glisp-trial0.csv.gz",
        "pk_pbo_checked-trial0.csv.gz",
        "pk_pbo_checked-trial1.csv.gz",
    ]
    renamed = pd.read_csv(case_folder / "pk_pbo_checked-trial1.csv.gz")
    pd.testing.assert_frame_equal(renamed, table.assign(method="pk_pbo_checked"))
    assert scorecard_folder.runs_commits(tmp_path) == {"pk_pbo_checked": "abc", "glisp": "def"}
    with pytest.raises(ValueError, match="holds runs of glisp already"):
        scorecard_folder.rename_method_runs(tmp_path, "pk_pbo_checked", "glisp")


def test_a_folder_keeps_its_passengers_yardstick_and_restores_it_into_an_empty_cache(tmp_path):
    cache, folder, lap = tmp_path / "cache", tmp_path / "card", "abc123"
    cache.mkdir()
    (cache / f"grid_u-brisk~0-k1-{lap}.npy").write_bytes(b"grid")
    (cache / f"best_utility-s-k2-{lap}.json").write_text('{"best_utility": -1.0}')
    (cache / "grid_u-brisk~0-k1-otherlap.npy").write_bytes(b"another bank's")
    assert scorecard_folder.keep_passengers(folder, cache, lap) == 2
    assert scorecard_folder.keep_passengers(folder, cache, lap) == 0  # kept once
    kept = sorted(p.name for p in (folder / scorecard_folder.PASSENGERS_FOLDER).iterdir())
    assert kept == [f"best_utility-s-k2-{lap}.json", f"grid_u-brisk~0-k1-{lap}.npy"]
    fresh = tmp_path / "another machine's cache"
    assert scorecard_folder.restore_passengers(folder, fresh, lap) == 2
    assert (fresh / f"best_utility-s-k2-{lap}.json").read_text() == '{"best_utility": -1.0}'
    (fresh / f"grid_u-brisk~0-k1-{lap}.npy").write_bytes(b"this machine's own")
    scorecard_folder.restore_passengers(folder, fresh, lap)  # never overwrites what a cache has
    assert (fresh / f"grid_u-brisk~0-k1-{lap}.npy").read_bytes() == b"this machine's own"


def test_a_ride_that_beats_the_searched_optimum_becomes_that_passengers_yardstick(tmp_path):
    from dataclasses import dataclass

    for case, passenger, utilities in (
        ("loo-racing-none", "racing~1", [-910.0, -896.4]),
        ("misleading-racing-none", "racing~1", [-899.5, -902.0]),
        ("loo-brisk-none", "brisk~1", [-130.0, -125.0]),
    ):
        table = pd.DataFrame({"method": "glisp", "passenger": passenger, "utility": utilities})
        scorecard_folder.write_atomically(table, scorecard_folder.run_file(tmp_path / "runs" / case, "glisp", 1))
    best = scorecard_folder.best_rides_asked(tmp_path)
    assert best == {"racing~1": -896.4, "brisk~1": -125.0}

    @dataclass
    class Setup:  # the fields with_yardstick reads and moves
        config: StudyConfig
        best_utility: float
        uncomfortable_threshold: float

    racing = Setup(StudyConfig(passenger_style="racing", individual_passengers=True).for_trial(1), -899.14, 500.0)
    raised = scorecard.with_yardstick(racing, best)
    assert raised.best_utility == -896.4 and raised.uncomfortable_threshold == pytest.approx(500.0 + 2.74)
    brisk = Setup(StudyConfig(passenger_style="brisk", individual_passengers=True).for_trial(1), -121.4, 40.0)
    assert scorecard.with_yardstick(brisk, best) is brisk  # the search was better: unchanged
    lines = scorecard_report.beaten_lines(
        [{"optimum_beaten": {"racing~1": {"searched": -899.14, "best_ride_asked": -896.4}}}, {}]
    )
    assert lines == [
        "Searched optima beaten by a ride a run asked (those passengers are measured against it): "
        "racing~1 (-899.14 searched, -896.4 asked).\n"
    ]


def test_the_recorded_passenger_is_the_one_a_finished_run_met(tmp_path):
    folder = tmp_path / "runs" / "loo-brisk-none"
    first, second = (passenger_fingerprint(_setup_with([-3.0, u])) for u in (-2.0, -2.5))
    scorecard.check_passenger(folder, first, trial=0)
    scorecard.check_passenger(folder, second, trial=1)
    assert scorecard_folder.recorded_passenger(folder, 0) is None  # no run met it yet
    scorecard.run_file(folder, "glisp", 0).write_text("")
    assert scorecard_folder.recorded_passenger(folder, 0) == first
    assert scorecard_folder.recorded_passenger(folder, 1) is None
    assert scorecard_folder.recorded_passenger(folder) is None  # a folder of distinct passengers
    assert scorecard_folder.recorded_optimum(first) == first["best_utility"] == -1.0
    assert scorecard_folder.recorded_optimum(None) is None
    one = tmp_path / "runs" / "loo-brisk-noisy"
    scorecard.check_passenger(one, second)
    scorecard.run_file(one, "glisp", 3).write_text("")
    assert scorecard_folder.recorded_passenger(one) == second
    assert scorecard_folder.recorded_passenger(one, 3) is None


def test_a_summary_measures_each_trial_against_the_optimum_its_runs_recorded(tmp_path, monkeypatch):
    config = StudyConfig(passenger_style="brisk", individual_passengers=True, trials=2)
    case = next(c for c in cases() if c.name == "loo-brisk-none")
    folder = tmp_path / "runs" / case.name
    recorded = passenger_fingerprint(_setup_with([-3.0, -2.0], best_utility=-1.25))
    scorecard.check_passenger(folder, recorded, trial=0)
    kept = tmp_path / scorecard_folder.PASSENGERS_FOLDER
    kept.mkdir()
    np.save(kept / "grid_u-brisk~0-k-otherlap.npy", np.array([-3.0, -2.0]))  # the runs' machine's grid
    for trial in (0, 1):  # trial 1's runs predate the fingerprints: its optimum is searched
        table = pd.DataFrame({"method": "glisp", "trial": [trial], "utility": [-2.0]})
        scorecard_folder.write_atomically(table, scorecard.run_file(folder, "glisp", trial))
    built = []

    class Stop(Exception):
        pass

    def setup_of(config, cache, best_utility=None, grid_utilities=None):
        built.append(
            (config.passenger_individual, best_utility, None if grid_utilities is None else list(grid_utilities))
        )
        return None

    def stop(setup):
        raise Stop

    monkeypatch.setattr(scorecard, "cached_setup", setup_of)
    monkeypatch.setattr(scorecard, "passenger_fingerprint", stop)
    with pytest.raises(Stop):
        scorecard.summarize_case(case, config, tmp_path, tmp_path / "cache", best_asked={})
    assert built == [(0, -1.25, [-3.0, -2.0]), (1, None, None)]


def test_the_recorded_grid_is_the_kept_one_whose_hash_the_runs_recorded(tmp_path):
    kept = tmp_path / scorecard_folder.PASSENGERS_FOLDER
    kept.mkdir()
    np.save(kept / "grid_u-brisk~1-k-machine_a.npy", np.array([-3.0, -2.0]))
    np.save(kept / "grid_u-brisk~1-k-machine_b.npy", np.array([-3.0, -2.5]))
    np.save(kept / "grid_u-brisk~12-k-machine_a.npy", np.array([-3.0, -2.5]))
    runs_met = passenger_fingerprint(_setup_with([-3.0, -2.5]))
    np.testing.assert_array_equal(scorecard_folder.recorded_grid(tmp_path, "brisk~1", runs_met), [-3.0, -2.5])
    other = passenger_fingerprint(_setup_with([-3.0, -2.25]))
    assert scorecard_folder.recorded_grid(tmp_path, "brisk~1", other) is None
    assert scorecard_folder.recorded_grid(tmp_path, "brisk~1", None) is None
