import io
import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import urllib.request
import zipfile

import numpy as np
import pytest

pytest.importorskip("starlette", reason="pkpbo serve needs the 'web' extra")
from starlette.testclient import TestClient  # noqa: E402

from botorch_pkpbo.session import PreferenceSession  # noqa: E402
from pkpbo.rides import session_planner  # noqa: E402
from pkpbo.web.app import check_port_free, create_app, is_loopback  # noqa: E402
from pkpbo.web.owner import OwnedElsewhereError, SessionOwner  # noqa: E402
from tests.pkpbo.web.conftest import LOCAL, wait_for  # noqa: E402


def rows(path):
    r"""The session file's rows, read directly: ``(id, answer, undone)``."""
    db = sqlite3.connect(path)
    try:
        return db.execute("SELECT id, answer, undone FROM queries ORDER BY id").fetchall()
    finally:
        db.close()


def pending(client):
    return wait_for(lambda: client.get("/api/state").json()["pending"])


def test_state_answer_and_the_file(served, session_file):
    owner, client = served
    pair = pending(client)
    assert set(pair) == {"pair_id", "a", "b"}
    for ride in (pair["a"], pair["b"]):
        assert len(ride["theta"]) == 5 and ride["lap_time_s"] > 0
        assert ride["peak_braking_g"] >= 0 and ride["peak_cornering_g"] > 0 and ride["typical_g"] > 0
        assert ride["comfort"].split(":")[0] in ("gentle", "moderate", "sporty")
    assert rows(session_file) == [(pair["pair_id"], None, 0)]
    reply = client.post("/api/answer", json={"pair_id": pair["pair_id"], "winner": "b"})
    assert reply.status_code == 200 and reply.json()["answers"] == 1
    assert rows(session_file) == [(pair["pair_id"], "b", 0)]  # committed before the response
    state = client.get("/api/state").json()
    assert state["answers"] == 1 and (state["pending"] is None or state["pending"]["pair_id"] != pair["pair_id"])
    second = pending(client)
    assert second["pair_id"] != pair["pair_id"]


def test_second_tap_and_stale_pair_get_409_and_record_nothing(served, session_file):
    _, client = served
    pair = pending(client)
    assert client.post("/api/answer", json={"pair_id": pair["pair_id"], "winner": "a"}).status_code == 200
    again = client.post("/api/answer", json={"pair_id": pair["pair_id"], "winner": "b"})
    assert again.status_code == 409 and "not the pending pair" in again.json()["error"]
    assert rows(session_file)[0][1:] == ("a", 0)
    fresh = pending(client)
    stale = client.post("/api/answer", json={"pair_id": fresh["pair_id"] + 100, "winner": "a"})
    assert stale.status_code == 409
    assert [r[1] for r in rows(session_file)] == ["a", None]


@pytest.mark.parametrize(
    "body, status, match",
    [
        (b"{not json", 400, "not JSON"),
        (b"[1, 2]", 400, "JSON object"),
        (b'{"winner": "a"}', 400, "missing field 'pair_id'"),
        (b'{"pair_id": "1", "winner": "a"}', 400, "wrong type"),
        (b'{"pair_id": true, "winner": "a"}', 400, "wrong type"),
        (b'{"pair_id": PAIR, "winner": "c"}', 400, "unknown winner"),
    ],
)
def test_bad_answers_are_refused_and_change_nothing(served, session_file, body, status, match):
    _, client = served
    pair = pending(client)
    before = rows(session_file)
    reply = client.post(
        "/api/answer",
        content=body.replace(b"PAIR", str(pair["pair_id"]).encode()),
        headers={"Content-Type": "application/json"},
    )
    assert reply.status_code == status and match in reply.json()["error"]
    assert rows(session_file) == before


def test_undo_withdraws_and_replans(served, session_file):
    _, client = served
    nothing = client.post("/api/undo", json={"pair_id": 1})
    assert nothing.status_code == 409 and "no answer to withdraw" in nothing.json()["error"]
    pair = pending(client)
    client.post("/api/answer", json={"pair_id": pair["pair_id"], "winner": "a"})
    second = pending(client)
    assert client.get("/api/state").json()["last_answer_id"] == pair["pair_id"]
    for body in ({}, {"pair_id": second["pair_id"]}):  # no pair named, or not the last answer's
        refused = client.post("/api/undo", json=body)
        assert refused.status_code in (400, 409) and rows(session_file)[0] == (pair["pair_id"], "a", 0)
    assert client.post("/api/undo", json={"pair_id": pair["pair_id"]}).json() == {
        "withdrawn": pair["pair_id"],
        "answers": 0,
    }
    withdrawn = [r for r in rows(session_file) if r[0] <= second["pair_id"]]
    assert withdrawn == [(pair["pair_id"], "a", 1), (second["pair_id"], None, 1)]
    assert pending(client)["pair_id"] > second["pair_id"]  # planned again, from no answers


def test_driving_and_export(served):
    _, client = served
    pair = pending(client)
    assert client.post("/api/driving", json={"pair_id": pair["pair_id"], "ride": "b"}).json()["driving"] == "b"
    assert client.post("/api/driving", json={"pair_id": pair["pair_id"] + 1, "ride": "a"}).status_code == 409
    client.post("/api/answer", json={"pair_id": pair["pair_id"], "winner": "a"})
    pending(client)
    archive = zipfile.ZipFile(io.BytesIO(client.get("/api/export").content))
    assert set(archive.namelist()) == {"learned_theta.json", "history.csv"}
    assert json.loads(archive.read("learned_theta.json"))["answers"] == 1
    engineer = wait_for(lambda: (e := client.get("/api/engineer").json())["best"] and e)
    assert set(engineer["profiles"]) == {"a", "b"} and len(engineer["best"][-1]["theta"]) == 5
    assert client.get("/api/history").json()[0]["answer"] == "a"
    assert "Ride A" in client.get("/").text and "Export" in client.get("/engineer").text


def test_token_is_required_on_every_request(session_file):
    owner = SessionOwner(session_file)
    try:
        with TestClient(create_app(owner, token="s3cret"), base_url=LOCAL) as client:
            for url in ("/", "/engineer", "/api/state", "/api/export", "/api/state?token=s3cret"):
                assert client.get(url).status_code == 401
            assert "Open the full link" in client.get("/").text  # a page a person can act on
            api = client.get("/api/state")
            assert api.headers["www-authenticate"].startswith("Bearer") and "token" in api.json()["error"]
            assert client.post("/api/answer", json={"pair_id": 1, "winner": "a"}).status_code == 401
            assert client.get("/api/state", headers={"Authorization": "Bearer wrong"}).status_code == 401
            assert client.get("/api/state", headers={"Authorization": "Bearer s3cret"}).status_code == 200
            first_load = client.get("/?token=s3cret", follow_redirects=False)
            assert first_load.status_code == 303 and first_load.headers["location"] == "/"  # token off the address bar
            cookie = first_load.headers["set-cookie"]
            assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
            assert client.get("/").status_code == 200 and client.get("/api/state").status_code == 200  # by cookie
            assert client.get("/api/export").status_code == 200  # the export link needs no token
            assert rows(session_file) == [] or all(r[1] is None for r in rows(session_file))
    finally:
        owner.close()


def test_a_second_server_on_the_same_file_is_refused(served, session_file):
    with pytest.raises(OwnedElsewhereError, match="served by another process"):
        SessionOwner(session_file)


def test_a_port_in_use_is_a_clear_error():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        with pytest.raises(ValueError, match="choose another --port"):
            check_port_free("127.0.0.1", taken.getsockname()[1])


def test_loopback():
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.4")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(path, port, *flags):
    return subprocess.Popen(
        [sys.executable, "-m", "pkpbo.cli", "serve", str(path), "--port", str(port), *flags],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )


def http(port, path, body=None):
    request = urllib.request.Request(
        f"http://127.0.0.1:{port}{path}",
        data=None if body is None else json.dumps(body).encode(),
        headers={"Content-Type": "application/json"},
    )
    with urllib.request.urlopen(request, timeout=30) as reply:
        return json.loads(reply.read())


def test_sigkill_after_an_answer_loses_nothing_and_resumes(session_file):
    port = free_port()
    server = start_server(session_file, port)
    try:
        pair = wait_for(lambda: _try(lambda: http(port, "/api/state")["pending"]))
        reply = http(port, "/api/answer", {"pair_id": pair["pair_id"], "winner": "b"})
        os.kill(server.pid, signal.SIGKILL)  # between the answer's response and the next pair
        server.wait()
        assert reply["answers"] == 1
        assert rows(session_file)[0] == (pair["pair_id"], "b", 0)
        server = start_server(session_file, port)
        state = wait_for(lambda: _try(lambda: (s := http(port, "/api/state"))["pending"] and s))
        assert state["answers"] == 1 and state["pending"]["pair_id"] != pair["pair_id"]
    finally:
        server.kill()
        server.wait()


def _try(fn):
    try:
        return fn()
    except OSError:
        return None


def test_an_answer_given_elsewhere_gets_409_and_the_server_moves_on(served, session_file):
    from botorch_pkpbo.session import PreferenceSession

    _, client = served
    pair = pending(client)
    with PreferenceSession.open(session_file) as cli:  # e.g. `pkpbo session answer` meanwhile
        cli.tell("a")
    reply = client.post("/api/answer", json={"pair_id": pair["pair_id"], "winner": "b"})
    assert reply.status_code == 409 and "already answered" in reply.json()["error"]
    assert rows(session_file)[0] == (pair["pair_id"], "a", 0)
    assert pending(client)["pair_id"] != pair["pair_id"]


def test_the_next_pair_is_precomputed_while_the_passenger_rides(session_file):
    solved = []

    def counting_planner(session):
        track, planner = session_planner(session)
        solve = planner.solve
        planner.solve = lambda theta, **kw: (solved.append(np.asarray(theta).tobytes()), solve(theta, **kw))[1]
        return track, planner

    owner = SessionOwner(session_file, planner_factory=counting_planner)
    try:
        with TestClient(create_app(owner), base_url=LOCAL) as client:
            first = pending(client)
            for _ in range(3):  # requests the worker serves first (as the engineer page's history poll)
                assert client.get("/api/history").status_code == 200
            # the pair, then both rides of the next pairs after a, b and none (the loop's memo
            # answers these speculations without a new fit; a ride two pairs share is solved once)
            speculated = owner._run(lambda: [owner._session.speculate(w) for w in ("a", "b", "none")]).result()
            expected = {np.asarray(t, dtype=np.float64).tobytes() for pair in speculated for t in pair}
            wait_for(lambda: expected <= set(solved))
            before = list(solved)
            assert client.post("/api/answer", json={"pair_id": first["pair_id"], "winner": "a"}).status_code == 200
            second = pending(client)
            for ride in (second["a"], second["b"]):
                assert before.count(np.asarray(ride["theta"], dtype=np.float64).tobytes()) == 1
    finally:
        owner.close()
    reference = PreferenceSession.open(session_file)  # the same pair as an ask without precomputing
    try:
        reference.undo()  # withdraws the answer and the pending pair
        reference.ask()
        reference.tell("a")
        np.testing.assert_array_equal(np.stack(reference.ask()), [second["a"]["theta"], second["b"]["theta"]])
    finally:
        reference.close()


@pytest.fixture
def busy_worker(session_file):
    r"""An owner whose session worker is blocked (as while a fit runs), with its pending
    pair and the event that frees the worker (set by a watchdog only if a reply waited)."""
    import threading

    owner = SessionOwner(session_file)
    release = threading.Event()
    watchdog = threading.Timer(60, release.set)
    try:
        pair = wait_for(lambda: owner.state()["pending"])
        owner._run(release.wait)
        watchdog.start()
        yield owner, pair, release
    finally:
        watchdog.cancel()
        release.set()
        owner.close()


def test_a_stale_answer_and_a_stale_undo_get_409_without_waiting_for_the_worker(busy_worker, session_file):
    from pkpbo.web.owner import ConflictError

    owner, pair, release = busy_worker
    with pytest.raises(ConflictError, match="not the pending pair"):
        owner.answer(pair["pair_id"] + 1, "a")
    with pytest.raises(ConflictError, match="no answer to withdraw"):
        owner.undo(pair["pair_id"])
    assert not release.is_set()  # both were refused while the worker was still busy
    assert rows(session_file)[0][1] is None


def test_an_answer_and_an_undo_are_saved_while_the_worker_is_busy_planning(busy_worker, session_file):
    owner, pair, release = busy_worker
    reply = owner.answer(pair["pair_id"], "b")
    assert reply == {"recorded": "b", "pair_id": pair["pair_id"], "answers": 1}
    assert rows(session_file)[0] == (pair["pair_id"], "b", 0)  # committed before the reply
    state = owner.state()
    assert state["planning"] and state["pending"] is None and state["last_answer_id"] == pair["pair_id"]
    assert owner.undo(pair["pair_id"]) == {"withdrawn": pair["pair_id"], "answers": 0}
    assert rows(session_file)[0] == (pair["pair_id"], "b", 1)
    assert not release.is_set()  # all of it while the worker was still busy
    release.set()
    again = wait_for(lambda: owner.state()["pending"])  # the worker takes the changes in and plans
    assert again["pair_id"] > pair["pair_id"] and owner.state()["answers"] == 0
