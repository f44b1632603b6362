import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from pandas import isna as pd_isna

from botorch_pkpbo.prior_data import PriorData, grid, select_pairs
from botorch_pkpbo.session import (
    AnswerError,
    ConcurrentAnswerError,
    PreferenceSession,
    PriorMismatchError,
    SessionError,
    SessionFileError,
)
from botorch_pkpbo.session.store import SessionStore
from tests.botorch_pkpbo.session.helpers import BOUNDS, utility


def answer_for(pair):
    return "a" if utility(pair[0]) >= utility(pair[1]) else "b"


def new_session(tmp_path, prior_file, name="s.pkpbo", **kwargs):
    return PreferenceSession.create(
        tmp_path / name, BOUNDS, prior=prior_file, seed=2, num_restarts=2, raw_samples=32, **kwargs
    )


def set_meta(path, key, value):
    r"""Overwrite one entry of a session file's ``meta`` table, as a crafted file would."""
    db = sqlite3.connect(path)
    db.execute("UPDATE meta SET value = ? WHERE key = ?", (value, key))
    db.commit()
    db.close()


def test_reopen_equals_continue(tmp_path, prior_file):
    session = new_session(tmp_path, prior_file)
    for _ in range(3):
        session.tell(answer_for(session.ask()))
    continued = session.ask()
    session.close()
    reopened = PreferenceSession.open(tmp_path / "s.pkpbo")
    assert reopened.n_answers == 3
    np.testing.assert_array_equal(reopened.ask()[0], continued[0])
    # and a session replayed from scratch asks the same next pair as one that never closed
    other = new_session(tmp_path, prior_file, name="t.pkpbo")
    for _ in range(3):
        other.tell(answer_for(other.ask()))
    other.tell(answer_for(other.ask()))
    reopened.tell(answer_for(reopened.ask()))
    np.testing.assert_allclose(other.ask()[0], reopened.ask()[0])


def test_speculate_writes_nothing_and_the_ask_after_that_answer_uses_it(tmp_path, prior_file, monkeypatch):
    session = new_session(tmp_path, prior_file)
    session.tell(answer_for(session.ask()))
    session.ask()
    before = session.history()
    speculated = session.speculate("b")
    assert session.history().equals(before) and session.n_answers == 1
    monkeypatch.setattr(session._loop, "_acquire", lambda: pytest.fail("the precomputed pair was recomputed"))
    session.tell("b")
    np.testing.assert_array_equal(np.stack(session.ask()), np.stack(speculated))
    with pytest.raises(AnswerError, match="unknown winner"):
        session.speculate("c")
    session.close()


def test_none_answer_is_recorded_but_adds_no_comparison(tmp_path, prior_file):
    session = new_session(tmp_path, prior_file)
    session.ask()
    session.tell("none")
    assert session.n_answers == 1 and len(session._loop.C) == 0
    assert session.history().answer.tolist() == ["none"]


def test_undo_withdraws_last_answer_and_pending_pair(tmp_path, prior_file):
    session = new_session(tmp_path, prior_file)
    first = session.ask()
    session.tell("b")
    session.ask()
    session.undo()
    assert session.n_answers == 0 and session.pending is None
    np.testing.assert_allclose(session.ask()[0], first[0])  # the same pair is asked again
    history = session.history()
    assert history.undone.tolist() == [True, True, False]
    session.close()
    with pytest.raises(AnswerError, match="nothing to undo"):
        fresh = new_session(tmp_path, prior_file, name="u.pkpbo")
        fresh.undo()


def test_bad_input_changes_nothing(tmp_path, prior_file):
    session = new_session(tmp_path, prior_file)
    with pytest.raises(AnswerError, match="no pending pair"):
        session.tell("a")
    session.ask()
    with pytest.raises(AnswerError, match="unknown winner"):
        session.tell("left")
    with pytest.raises(SessionError, match="outside the bounds"):
        PreferenceSession.create(tmp_path / "x.pkpbo", BOUNDS, prior=None).record([0.5, 1.5], [0.2, 0.2], "a")
    with pytest.raises(AnswerError, match="pending"):
        session.record([0.5, 0.5], [0.2, 0.2], "a")
    assert session.n_answers == 0 and len(session.history()) == 1
    with pytest.raises(SessionFileError, match="already exists"):
        new_session(tmp_path, prior_file)


def test_file_errors(tmp_path, prior_file):
    with pytest.raises(SessionFileError, match="not found"):
        PreferenceSession.open(tmp_path / "missing.pkpbo")
    (tmp_path / "text.pkpbo").write_text("hello")
    with pytest.raises(SessionFileError, match="not SQLite"):
        PreferenceSession.open(tmp_path / "text.pkpbo")
    other = sqlite3.connect(tmp_path / "other.db")
    other.execute("CREATE TABLE t (x)")
    other.commit()
    other.close()
    with pytest.raises(SessionFileError, match="corrupted or not a session"):
        PreferenceSession.open(tmp_path / "other.db")
    new_session(tmp_path, prior_file).close()
    path = tmp_path / "s.pkpbo"
    set_meta(path, "schema_version", "99")
    with pytest.raises(SessionFileError, match="schema version 99"):
        PreferenceSession.open(path)


def test_corrupted_file(tmp_path, prior_file):
    new_session(tmp_path, prior_file).close()
    path = tmp_path / "s.pkpbo"
    data = bytearray(path.read_bytes())
    data[100:4000] = os.urandom(3900)
    path.write_bytes(bytes(data))
    with pytest.raises(SessionFileError):
        PreferenceSession.open(path)


def test_prior_hash_mismatch(tmp_path, prior_file):
    new_session(tmp_path, prior_file).close()
    points = grid(BOUNDS, 3)
    u = -points.sum(1)
    PriorData.from_pairs(points, u, select_pairs(u, 3)).save(prior_file)
    with pytest.raises(PriorMismatchError, match="changed since"):
        PreferenceSession.open(tmp_path / "s.pkpbo")
    prior_file.unlink()
    with pytest.raises(PriorMismatchError, match="missing"):
        PreferenceSession.open(tmp_path / "s.pkpbo")


def test_two_writers_one_wins(tmp_path, prior_file):
    first = new_session(tmp_path, prior_file)
    first.ask()
    second = PreferenceSession.open(tmp_path / "s.pkpbo")
    assert second.pending is not None
    first.tell("a")
    with pytest.raises(ConcurrentAnswerError, match="already answered"):
        second.tell("b")
    answers = PreferenceSession.open(tmp_path / "s.pkpbo").history().answer.tolist()
    assert answers == ["a"]


CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from botorch_pkpbo.session import PreferenceSession, SessionError
    session = PreferenceSession.open(sys.argv[1])
    mode = sys.argv[2]
    if mode == "ask":
        session.ask()
        print("asked", flush=True)
        time.sleep(60)
    elif mode == "record":
        for i in range(100000):
            session.record(np.random.rand(2), np.random.rand(2), "ab"[i % 2])
            # one write per line: print's pieces are separate writes when stdout is
            # unbuffered (PYTHONUNBUFFERED), and a kill between them left "committed" alone
            sys.stdout.write(f"committed {i + 1}\\n")
            sys.stdout.flush()
    elif mode == "race":
        print("ready", flush=True)
        while not __import__("os").path.exists(sys.argv[3]):
            time.sleep(0.001)
        try:
            session.tell(sys.argv[4])
            print("won", flush=True)
        except SessionError as exc:
            print("lost", type(exc).__name__, flush=True)
    """
)


def child(tmp_path, *args):
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    return subprocess.Popen([sys.executable, str(script), *map(str, args)], stdout=subprocess.PIPE, text=True)


def test_sigkill_between_ask_and_tell_keeps_the_pending_pair(tmp_path, prior_file):
    session = new_session(tmp_path, prior_file)
    session.tell(answer_for(session.ask()))
    session.close()
    proc = child(tmp_path, tmp_path / "s.pkpbo", "ask")
    assert proc.stdout.readline().strip() == "asked"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    reopened = PreferenceSession.open(tmp_path / "s.pkpbo")
    assert reopened.n_answers == 1 and reopened.pending is not None
    reopened.tell("a")
    assert reopened.n_answers == 2


def test_sigkill_during_writes_loses_no_committed_answer(tmp_path):
    PreferenceSession.create(tmp_path / "s.pkpbo", BOUNDS).close()
    for delay in (0.05, 0.3, 0.7):
        with PreferenceSession.open(tmp_path / "s.pkpbo") as before:
            n_before = before.n_answers
        proc = child(tmp_path, tmp_path / "s.pkpbo", "record")
        first = proc.stdout.readline()  # writing has started
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        out, _ = proc.communicate()
        committed = [int(line.split()[1]) for line in (first + out).splitlines() if line.startswith("committed")]
        db = sqlite3.connect(tmp_path / "s.pkpbo")
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        half = db.execute("SELECT COUNT(*) FROM queries WHERE (answer IS NULL) != (answered_at IS NULL)").fetchone()[0]
        db.close()
        assert half == 0
        session = PreferenceSession.open(tmp_path / "s.pkpbo")
        # every answer whose record() returned is there; at most the one in flight besides
        assert committed and n_before + committed[-1] <= session.n_answers <= n_before + committed[-1] + 1
        session.close()


def test_two_processes_race_one_wins(tmp_path, prior_file):
    session = new_session(tmp_path, prior_file)
    session.ask()
    session.close()
    go = tmp_path / "go"
    procs = [child(tmp_path, tmp_path / "s.pkpbo", "race", go, w) for w in ("a", "b")]
    assert [p.stdout.readline().strip() for p in procs] == ["ready", "ready"]  # both see the pending pair
    go.write_text("")
    results = sorted(p.communicate(timeout=60)[0].strip() for p in procs)
    assert results == ["lost ConcurrentAnswerError", "won"]
    answers = PreferenceSession.open(tmp_path / "s.pkpbo").history().answer.dropna().tolist()
    assert len(answers) == 1


def test_schema_1_file_is_upgraded_on_open(tmp_path):
    path = tmp_path / "old.pkpbo"
    db = sqlite3.connect(path)
    db.executescript(
        """CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
        CREATE TABLE queries (id INTEGER PRIMARY KEY, asked_at TEXT NOT NULL, theta_a TEXT NOT NULL,
            theta_b TEXT NOT NULL, answer TEXT CHECK (answer IN ('a', 'b', 'none')), answered_at TEXT,
            undone INTEGER NOT NULL DEFAULT 0);"""
    )
    config = {
        "bounds": BOUNDS.tolist(),
        "beta": 3.0,
        "learn_beta": False,
        "seed": 7,
        "prior_ref": None,
        "prior_sha256": None,
        "library_version": "0.1.0",
        "num_restarts": 2,
        "raw_samples": 32,
        "created_at": "2026-01-01T00:00:00.000+00:00",
        "metadata": {},
    }
    db.executemany("INSERT INTO meta VALUES (?, ?)", [("schema_version", "1"), ("config", json.dumps(config))])
    db.execute(
        "INSERT INTO queries (asked_at, theta_a, theta_b, answer, answered_at) VALUES ('t', '[0.1, 0.2]', "
        "'[0.5, 0.5]', 'a', 't')"
    )
    db.commit()
    db.close()
    with PreferenceSession.open(path) as session:
        assert session.n_answers == 1
        assert session.settings.beta == 3.0 and session.settings.seed == 7
    db = sqlite3.connect(path)
    version, stored = (
        db.execute(f"SELECT value FROM meta WHERE key = '{k}'").fetchone()[0] for k in ("schema_version", "config")
    )
    db.close()
    assert version == "2" and json.loads(stored)["settings"]["raw_samples"] == 32


def test_no_preference_moves_the_search_on(tmp_path, prior_file):
    session = new_session(tmp_path, prior_file)
    first = session.ask()
    session.tell("none")
    second = session.ask()
    assert not (np.allclose(first[0], second[0]) and np.allclose(first[1], second[1]))
    assert not (np.allclose(first[0], second[1]) and np.allclose(first[1], second[0]))
    session.close()
    with PreferenceSession.open(tmp_path / "s.pkpbo") as reopened:  # the tie survives a replay
        np.testing.assert_allclose(reopened.ask()[1], second[1])


def test_the_session_file_alone_holds_every_answer(tmp_path, prior_file):
    session = new_session(tmp_path, prior_file)
    session.tell(answer_for(session.ask()))
    copy = tmp_path / "copy.pkpbo"
    copy.write_bytes((tmp_path / "s.pkpbo").read_bytes())  # without the -wal file, session still open
    with PreferenceSession.open(copy) as copied:
        assert copied.n_answers == 1
    session.close()


def test_crafted_config_and_missing_folder_are_clear_errors(tmp_path, prior_file):
    new_session(tmp_path, prior_file).close()
    set_meta(tmp_path / "s.pkpbo", "config", "{}")
    with pytest.raises(SessionFileError, match="incomplete session configuration"):
        PreferenceSession.open(tmp_path / "s.pkpbo")
    with pytest.raises(SessionFileError, match="does not exist"):
        PreferenceSession.create(tmp_path / "no" / "x.pkpbo", BOUNDS)
    assert not (tmp_path / "no").exists()


@pytest.mark.parametrize(
    "pairs, grid_nan, match",
    [
        ([[0, -1]], False, "outside"),
        ([[2, 2]], False, "with itself"),
        (np.zeros((0, 2), dtype=int), False, "non-empty"),
        ([[0.0, 1.0]], False, "integer"),
        ([[0, 1]], True, "NaN"),
    ],
)
def test_bad_priors_are_refused(tmp_path, pairs, grid_nan, match):
    points = grid(BOUNDS, 3)
    if grid_nan:
        points[4, 1] = np.nan
    with pytest.raises(ValueError, match=match):
        PriorData.from_pairs(points, -points.sum(1), np.asarray(pairs))
    path = tmp_path / "bad.npz"
    np.savez(path, grid=points, utilities=-points.sum(1), pairs=np.asarray(pairs))
    with pytest.raises(PriorMismatchError, match="not a prior data file"):
        PreferenceSession.create(tmp_path / "x.pkpbo", BOUNDS, prior=path)
    assert not (tmp_path / "x.pkpbo").exists()


@pytest.mark.parametrize("content", [b"", os.urandom(200)])
def test_unreadable_prior_files_are_refused(tmp_path, content):
    path = tmp_path / "prior.npz"
    path.write_bytes(content)
    with pytest.raises(PriorMismatchError, match="not a prior data file"):
        PreferenceSession.create(tmp_path / "x.pkpbo", BOUNDS, prior=path)


def test_ask_racing_undo_never_commits_a_pair_of_a_withdrawn_answer(tmp_path, prior_file):
    session = new_session(tmp_path, prior_file)
    first = session.ask()
    session.tell("a")
    other = PreferenceSession.open(tmp_path / "s.pkpbo")
    real_ask = session._loop.ask
    calls = []

    def ask_while_another_process_undoes():
        pair = real_ask()
        if not calls:  # the other laptop withdraws the answer this pair was computed from
            other.undo()
        calls.append(pair)
        return pair

    session._loop.ask = ask_while_another_process_undoes
    pair = session.ask()
    # the committed pair is the one for the answers that remain (none): the first pair again
    np.testing.assert_allclose(pair[0], first[0])
    assert len(calls) == 2 and session.n_answers == 0
    history = session.history()
    assert history.undone.tolist() == [True, False]
    assert history.answer.iloc[0] == "a" and pd_isna(history.answer.iloc[1])
    other.close()
    session.close()


def reopened_with(monkeypatch, path, pragma=None, read_only=False):
    r"""The session at ``path`` reopened through a connection that is read-only, or that
    runs ``pragma`` first (permissions do not stop root, so the file itself stays writable)."""
    connect = SessionStore._connect

    def patched(file):
        if read_only:
            return sqlite3.connect(f"file:{file}?mode=ro", uri=True, isolation_level=None)
        db = connect(file)
        db.execute(pragma)
        return db

    monkeypatch.setattr(SessionStore, "_connect", staticmethod(patched))
    session = PreferenceSession.open(path)
    monkeypatch.setattr(SessionStore, "_connect", staticmethod(connect))
    return session


def test_read_only_file_is_named_and_loses_nothing(tmp_path, prior_file, monkeypatch):
    session = new_session(tmp_path, prior_file)
    session.tell(answer_for(session.ask()))
    session.ask()
    session.close()
    session = reopened_with(monkeypatch, tmp_path / "s.pkpbo", read_only=True)
    for action in (lambda: session.tell("a"), session.undo):
        with pytest.raises(SessionFileError, match="read-only"):
            action()
    reopened = PreferenceSession.open(tmp_path / "s.pkpbo")
    assert reopened.n_answers == 1 and reopened.pending is not None
    reopened.tell("a")  # and the session goes on once the file is writable
    reopened.close()
    reopened = reopened_with(monkeypatch, tmp_path / "s.pkpbo", read_only=True)
    with pytest.raises(SessionFileError, match="read-only"):
        reopened.ask()


def test_full_disk_is_named_and_loses_nothing(tmp_path, prior_file, monkeypatch):
    session = new_session(tmp_path, prior_file)
    session.tell(answer_for(session.ask()))
    session.close()
    pages = sqlite3.connect(tmp_path / "s.pkpbo").execute("PRAGMA page_count").fetchone()[0]
    # what a full disk does to SQLite
    session = reopened_with(monkeypatch, tmp_path / "s.pkpbo", pragma=f"PRAGMA max_page_count = {pages}")
    with pytest.raises(SessionFileError, match="disk is full"):
        for _ in range(50):
            session.tell(answer_for(session.ask()))
    answered = session.n_answers
    session.close()
    assert PreferenceSession.open(tmp_path / "s.pkpbo").n_answers == answered >= 1


def test_a_folder_is_not_a_session_file(tmp_path):
    with pytest.raises(SessionFileError, match="is a folder"):
        PreferenceSession.open(tmp_path)
