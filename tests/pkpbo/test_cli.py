import json
import subprocess
import sys

import pandas as pd
import pytest

from botorch_pkpbo.methods import DEFAULT_METHOD
from pkpbo.cli import command_paths, main
from pkpbo.simulation.options import SCORECARD_METHODS, scorecard_parser
from planner import PlannerSettings, Track


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("cli")


@pytest.fixture(scope="module")
def prior(workdir):
    out = workdir / "prior.npz"
    code = main(
        [
            "prior",
            "build",
            "--out",
            str(out),
            "--grid",
            "2",
            "--step",
            "10",
            "--workers",
            "1",
            "--styles",
            "relaxed,smooth,sporty,racing",
            "--pairs",
            "20",
            "--cache",
            str(workdir / "cache"),
        ]
    )
    assert code == 0 and out.exists()
    return out


def test_prior_build_shows_every_stage(workdir, prior, capsys):
    argv = ["prior", "build", "--out", str(workdir / "again.npz"), "--grid", "2", "--step", "10", "--workers", "1"]
    assert (
        main([*argv, "--styles", "relaxed,smooth,sporty,racing", "--pairs", "20", "--cache", str(workdir / "cache")])
        == 0
    )
    shown = capsys.readouterr().err
    for stage in ("driver model", "virtual DM utilities"):  # the bank is cached by the fixture: no bar
        assert stage in shown


def test_help_is_plain_text_with_defaults(capsys):
    for path in (["--help"], ["prior", "build", "--help"], ["scorecard", "--help"]):
        with pytest.raises(SystemExit):
            main(path)
        text = capsys.readouterr().out
        assert "``" not in text
    with pytest.raises(SystemExit):
        main(["session", "new", "--help"])
    new = capsys.readouterr().out
    assert "(default: 0)" in new and "(default: 5.0)" in new  # --seed and --step, said by the formatter
    card = scorecard_parser().format_help()
    assert "(default: 8)" in card and "(default: 30)" in card  # --trials, --iterations
    for method in SCORECARD_METHODS:  # one line per method
        assert sum(line.split()[:1] == [method] for line in card.splitlines()) == 1


def test_the_default_method_is_the_librarys(capsys):
    with pytest.raises(SystemExit):
        main(["session", "new", "--help"])
    assert f"(default {DEFAULT_METHOD};" in " ".join(capsys.readouterr().out.split())
    assert f"else {DEFAULT_METHOD})" in " ".join(scorecard_parser().format_help().split())


def test_session_walkthrough(workdir, prior, capsys):
    file = workdir / "alice.pkpbo"
    assert main(["session", "new", str(file), "--prior", str(prior), "--step", "10"]) == 0
    assert main(["session", "ask", str(file), "--out", str(workdir / "q1")]) == 0
    out = capsys.readouterr().out
    assert "ride a: theta" in out and "lap time" in out and "rms" in out
    assert (workdir / "q1" / "pair.png").stat().st_size > 0
    ride = pd.read_csv(workdir / "q1" / "ride_a.csv")
    assert {"s", "t", "v", "a_x", "a_y", "j_x", "j_y"} <= set(ride.columns)
    assert main(["session", "answer", str(file), "--simulate", "brisk"]) == 0
    assert "simulated passenger" in capsys.readouterr().out
    assert main(["session", "status", str(file)]) == 0
    status = capsys.readouterr().out
    assert "1 answer(s)" in status and f"method {DEFAULT_METHOD}" in status and "no pending pair" in status
    assert "answer 1: a = [" in status and "recommended theta: [" in status
    assert main(["session", "best", str(file)]) == 0
    best = json.loads(capsys.readouterr().out)
    assert f"recommended theta: {[round(v, 3) for v in best['theta']]}" in status
    main(["session", "ask", str(file)])
    capsys.readouterr()
    assert main(["session", "status", str(file)]) == 0
    assert "pending pair: a = [" in capsys.readouterr().out
    assert len(best["theta"]) == 5 and best["answers"] == 1
    assert main(["session", "undo", str(file)]) == 0
    assert main(["session", "export", str(file), "--out", str(workdir / "result")]) == 0
    exported = json.loads((workdir / "result" / "learned_theta.json").read_text())
    assert exported["answers"] == 0
    assert len(pd.read_csv(workdir / "result" / "history.csv")) == 2


@pytest.mark.parametrize(
    "argv, message",
    [
        (["session", "ask", "missing.pkpbo"], "session file not found"),
        (["session", "answer", "missing.pkpbo", "a"], "session file not found"),
        (["session", "answer", "x.pkpbo"], "give the winner"),
        (["session", "new", "x.pkpbo", "--track", "no_such_track.csv"], "track file not found"),
        (
            [
                "prior",
                "build",
                "--out",
                "p.npz",
                "--laps",
                "no_laps.csv",
                "--grid",
                "2",
                "--step",
                "10",
                "--workers",
                "1",
            ],
            "laps file not found",
        ),
        (["session", "new", "x.pkpbo", "--step", "0"], "planner step must be a positive"),
        (["session", "new", "x.pkpbo", "--step", "nan"], "planner step must be a positive"),
        (["session", "new", "x.pkpbo", "--beta", "nan"], "beta must be a positive finite"),
        (["session", "new", "no/such/folder/x.pkpbo"], "does not exist"),
    ],
)
def test_user_errors_are_one_line(argv, message, capsys, tmp_path, monkeypatch, workdir):
    monkeypatch.chdir(tmp_path)
    if argv[0] == "prior":
        argv = [*argv, "--cache", str(workdir / "cache")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and err.startswith("pkpbo: error:") and "\n" not in err
    assert not list(tmp_path.glob("*.pkpbo*"))  # a refused `session new` leaves no file behind


def test_answer_without_pending_pair(workdir, prior, capsys):
    file = workdir / "bob.pkpbo"
    main(["session", "new", str(file), "--prior", str(prior), "--step", "10"])
    assert main(["session", "answer", str(file), "a"]) == 2
    assert "no pending pair" in capsys.readouterr().err


def test_console_script_help_and_exit_codes(tmp_path):
    for argv in (["--help"], ["session", "ask", "--help"], ["bank", "build", "--help"]):
        result = subprocess.run([sys.executable, "-m", "pkpbo", *argv], capture_output=True, text=True)
        assert result.returncode == 0 and "example:" in result.stdout
    result = subprocess.run(
        [sys.executable, "-m", "pkpbo", "session", "status", str(tmp_path / "none.pkpbo")],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr


def test_bank_build_on_a_dask_scheduler(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        code = main(
            [
                "bank",
                "build",
                "--grid",
                "2",
                "--step",
                "10",
                "--scheduler",
                cluster.scheduler_address,
                "--cache",
                str(tmp_path),
            ]
        )
    assert code == 0
    assert "32 thetas, 0 failed" in capsys.readouterr().out


def test_bank_build_with_warm_starts_has_a_bank_of_its_own(tmp_path, capsys):
    argv = ["bank", "build", "--grid", "2", "--step", "10", "--workers", "1", "--cache", str(tmp_path)]
    assert main([*argv, "--warm-start"]) == 0
    warm = capsys.readouterr().out
    assert "32 thetas, 0 failed" in warm
    folders = list((tmp_path / "bank").iterdir())
    assert len(folders) == 1 and len(list(folders[0].glob("*.parquet"))) == 32
    assert folders[0].name in warm
    assert folders[0].name == PlannerSettings(step_m=10.0, warm_start=True).lap_key(Track.handling_course())


def test_missing_extra_names_it(monkeypatch):
    import builtins

    from pkpbo.pipeline import MissingExtraError, require_extra

    real_import = builtins.__import__

    def no_glis(name, *args, **kwargs):
        if name == "glis":
            raise ImportError("No module named 'glis'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_glis)
    with pytest.raises(MissingExtraError, match=r"pip install 'botorch-pkpbo\[bench\]'"):
        require_extra("glis", "bench", "the GLISp baseline")


def test_prior_build_checks_the_laps_before_solving_the_bank(tmp_path, monkeypatch, capsys):
    from planner.bank import TrajectoryBank

    def no_solving(*args, **kwargs):
        raise AssertionError("the bank was solved before the laps were checked")

    monkeypatch.setattr(TrajectoryBank, "build", no_solving)
    monkeypatch.chdir(tmp_path)
    argv = [
        "prior",
        "build",
        "--out",
        "p.npz",
        "--laps",
        "no_laps.csv",
        "--grid",
        "2",
        "--step",
        "10",
        "--workers",
        "1",
        "--cache",
        str(tmp_path / "cache"),
    ]
    assert main(argv) == 2
    assert "laps file not found" in capsys.readouterr().err


def test_export_writes_the_folder_it_names_and_never_over_a_file(workdir, prior, capsys, tmp_path):
    file = tmp_path / "e.pkpbo"
    assert main(["session", "new", str(file), "--prior", str(prior), "--step", "10"]) == 0
    assert main(["session", "export", str(file), "--out", str(tmp_path / "noext")]) == 0
    printed = capsys.readouterr().out
    assert str(tmp_path / "noext" / "learned_theta.json") in printed
    assert (tmp_path / "noext" / "learned_theta.json").exists() and (tmp_path / "noext" / "history.csv").exists()
    existing = tmp_path / "result.json"
    existing.write_text("keep me")
    assert main(["session", "export", str(file), "--out", str(existing)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pkpbo: error:") and "is a file" in err and "\n" not in err
    assert existing.read_text() == "keep me"


HEAVY_MODULES = ("torch", "botorch", "gpytorch", "casadi", "pandas")


def heavy_imports_of(argv: list[str]) -> subprocess.CompletedProcess:
    r"""Run ``pkpbo argv`` in a fresh interpreter; its stdout ends with the heavy modules it imported."""
    script = (
        "import sys\nfrom pkpbo.cli import main\n"
        f"try:\n    code = main({argv!r})\nexcept SystemExit as e:\n    code = e.code\n"
        f"print('HEAVY', sorted(m for m in {HEAVY_MODULES!r} if m in sys.modules), 'CODE', code)"
    )
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("argv", [[*path, "--help"] for path in command_paths()], ids=" ".join)
def test_help_imports_neither_torch_nor_botorch(argv):
    run = heavy_imports_of(argv)
    assert run.returncode == 0, run.stderr
    assert "HEAVY [] CODE 0" in run.stdout and "usage: pkpbo" in run.stdout


def test_answer_is_recorded_before_torch_is_imported(tmp_path):
    from botorch_pkpbo.session import PreferenceSession

    file = tmp_path / "quick.pkpbo"
    with PreferenceSession.create(file, [[0.0, 0.0], [1.0, 1.0]], seed=3) as session:
        session.ask()
    run = heavy_imports_of(["session", "answer", str(file), "b"])
    assert run.returncode == 0, run.stderr
    assert "recorded answer 'b' (1 answer(s) so far)" in run.stdout and "HEAVY [] CODE 0" in run.stdout
    with PreferenceSession.open(file) as session:
        assert session.n_answers == 1 and session.pending is None
        assert session.history().answer.tolist() == ["b"]
    again = heavy_imports_of(["session", "answer", str(file), "a"])
    assert "no pending pair" in again.stderr and "CODE 2" in again.stdout


@pytest.mark.parametrize("command, option", [("scorecard", "--scheduler"), ("experiment", "--study")])
def test_study_commands_show_their_own_options(command, option, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    shown = capsys.readouterr().out
    assert option in shown and "positional arguments" not in shown  # not the wrapper's "rest"
