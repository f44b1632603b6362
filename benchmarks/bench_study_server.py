r"""Many passengers answering at once on one study server, and a SIGKILL mid-run.

Builds a study of ``--passengers`` standard-PBO passengers on the built-in course
(``--step`` m steps, so planning is real but short), starts ``pkpbo serve STUDY`` and runs
one simulated client per passenger on loopback, each with its own token: it waits for
its pending pair, answers it (``a`` or ``b`` by a seeded coin) and repeats until it has
``--answers`` acknowledged answers. The reply time of every ``POST /api/answer`` and of
every ``GET /api/state`` is recorded while the other passengers' pairs are being planned.
After ``--kill-after`` acknowledged answers in all the server is killed with SIGKILL and
started again; the clients retry until it answers. At the end every acknowledged answer
is looked up in its passenger's session file (pair id and winner). The same is run with
each of ``--slots`` (the server's ``--compute-slots``: fits and ride plans of all
passengers at once, at most; ``0`` no limit), one after the other.

Writes ``benchmarks/results/bench_study_server.json``: per run the 50th and 95th
percentiles of both reply times and of a passenger's wait from an acknowledged answer
to the next pair shown, the answers acknowledged and found, and the 1-minute load
average at the start and the end; the ratios of the first run's to the last's (2-core
machine: compare only numbers of one run).

Run: ``python benchmarks/bench_study_server.py`` (about 5-10 minutes)
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import random
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
from tqdm import tqdm

from botorch_pkpbo.prior_data import PriorData, grid, select_pairs
from pkpbo import participant_study
from pkpbo.pipeline import PlannerSpec
from planner import DEFAULT_THETA_BOUNDS, PlannerSettings

RESULTS = Path(__file__).resolve().parent / "results" / "bench_study_server.json"


def make_study(folder: Path, passengers: int, step_m: float) -> dict[str, str]:
    r"""A standard-PBO study of ``passengers`` passengers; returns the tokens."""
    points = grid(DEFAULT_THETA_BOUNDS, 2)
    utilities = -np.abs(points + 1.5).sum(1)
    prior = folder.parent / "prior.npz"
    PriorData.from_pairs(points, utilities, select_pairs(utilities, 12)).save(prior)
    participant_study.create_study(
        folder, prior, "standard_pbo", 0, PlannerSpec(None, PlannerSettings(step_m=step_m)).asdict()
    )
    for _ in range(passengers):
        participant_study.add_passenger(folder)
    return participant_study.study_tokens(folder)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def start_server(folder: Path, port: int, slots: int) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "pkpbo.cli", "serve", str(folder), "--port", str(port), "--compute-slots", str(slots)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


class Client:
    r"""One passenger's device: polls its state, answers its pending pair."""

    def __init__(self, port: int, passenger: str, token: str, answers: int, seed: int) -> None:
        self.base = f"http://127.0.0.1:{port}/p/{passenger}"
        self.headers = {"Authorization": f"Bearer {token}", "Content-Type": "application/json"}
        self.wanted = answers
        self.rng = random.Random(seed)
        self.acknowledged: list[tuple[int, str]] = []  # (pair id, winner) the server confirmed
        self.answer_seconds: list[float] = []
        self.state_seconds: list[float] = []
        self.wait_seconds: list[float] = []  # from an acknowledged answer to the next pair shown
        self._acknowledged_at: float | None = None

    def request(self, path: str, body: dict | None = None) -> tuple[int, dict, float]:
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(self.base + path, data=data, headers=self.headers)
        start = time.perf_counter()
        try:
            with urllib.request.urlopen(request, timeout=30) as reply:
                return reply.status, json.loads(reply.read()), time.perf_counter() - start
        except urllib.error.HTTPError as error:
            return error.code, {}, time.perf_counter() - start

    def run(self, stop: threading.Event, acknowledged: list[int]) -> None:
        while len(self.acknowledged) < self.wanted and not stop.is_set():
            try:
                status, state, took = self.request("/api/state")
                if status != 200 or not state.get("pending"):
                    time.sleep(0.2)
                    continue
                self.state_seconds.append(took)
                if self._acknowledged_at is not None:
                    self.wait_seconds.append(time.perf_counter() - self._acknowledged_at)
                    self._acknowledged_at = None
                winner = self.rng.choice("ab")
                pair = state["pending"]["pair_id"]
                status, _, took = self.request("/api/answer", {"pair_id": pair, "winner": winner})
                if status == 200:
                    self._acknowledged_at = time.perf_counter()
                    self.answer_seconds.append(took)
                    self.acknowledged.append((pair, winner))
                    acknowledged.append(pair)
            except (OSError, ValueError, http.client.HTTPException):  # the server is down (killed): try again
                time.sleep(0.5)


def answers_in_file(path: Path) -> dict[int, str]:
    db = sqlite3.connect(path)
    try:
        rows = db.execute("SELECT id, answer FROM queries WHERE answer IS NOT NULL AND undone = 0").fetchall()
    finally:
        db.close()
    return {int(pair): answer for pair, answer in rows}


def percentile(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def run_once(args: argparse.Namespace, slots: int) -> dict:
    r"""One study served with ``slots`` compute slots (``0``: no limit), every client to the end."""
    load_start = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "study"
        tokens = make_study(folder, args.passengers, args.step)
        port = free_port()
        server = start_server(folder, port, slots)
        names = sorted(t for t in tokens if t != participant_study.ENGINEER)
        clients = [Client(port, n, tokens[n], args.answers, seed) for seed, n in enumerate(names)]
        stop, acknowledged = threading.Event(), []
        threads = [threading.Thread(target=c.run, args=(stop, acknowledged), daemon=True) for c in clients]
        start = time.monotonic()
        for thread in threads:
            thread.start()
        killed_at, total = None, args.passengers * args.answers
        with tqdm(total=total, desc=f"acknowledged answers, {slots or 'unlimited'} slots", mininterval=5) as bar:
            while any(t.is_alive() for t in threads) and time.monotonic() - start < args.timeout:
                bar.update(len(acknowledged) - bar.n)
                if killed_at is None and len(acknowledged) >= args.kill_after:
                    killed_at = len(acknowledged)
                    server.send_signal(signal.SIGKILL)
                    server.wait()
                    server = start_server(folder, port, slots)
                time.sleep(0.2)
            bar.update(len(acknowledged) - bar.n)
        stop.set()
        for thread in threads:
            thread.join(timeout=60)
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=60)
        except subprocess.TimeoutExpired:
            server.kill()
        lost = []
        for client, name in zip(clients, names):
            stored = answers_in_file(folder / participant_study.PASSENGERS / f"{name}.pkpbo")
            lost += [(name, pair) for pair, winner in client.acknowledged if stored.get(pair) != winner]
        answer_times = [t for c in clients for t in c.answer_seconds]
        state_times = [t for c in clients for t in c.state_seconds]
        waits = [t for c in clients for t in c.wait_seconds]
        return {
            "compute_slots": slots or "unlimited",
            "acknowledged": len(acknowledged),
            "killed_after_acknowledged": killed_at,
            "acknowledged_and_not_in_the_file": len(lost),
            "passengers_done": sum(len(c.acknowledged) >= args.answers for c in clients),
            "answer_reply_s": {"p50": percentile(answer_times, 50), "p95": percentile(answer_times, 95)},
            "state_reply_s": {"p50": percentile(state_times, 50), "p95": percentile(state_times, 95)},
            "next_pair_wait_s": {"p50": percentile(waits, 50), "p95": percentile(waits, 95)},
            "wall_s": round(time.monotonic() - start, 1),
            "load_average_1min": {"start": load_start, "end": os.getloadavg()[0]},
        }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0] if __doc__ else None)
    parser.add_argument("--passengers", type=int, default=20)
    parser.add_argument("--answers", type=int, default=3, help="acknowledged answers per passenger")
    parser.add_argument("--step", type=float, default=10.0, help="planner step (m)")
    parser.add_argument("--kill-after", type=int, default=20, help="acknowledged answers in all before SIGKILL")
    parser.add_argument("--slots", default="2,0", help="compute slots of the server per run (0: no limit)")
    parser.add_argument("--timeout", type=float, default=1200.0, help="give up a run after this many seconds")
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args()
    runs = [run_once(args, int(slots)) for slots in args.slots.split(",")]
    result = {
        "passengers": args.passengers,
        "answers_per_passenger": args.answers,
        "step_m": args.step,
        "runs": runs,
    }
    if len(runs) > 1 and runs[-1]["answer_reply_s"]["p95"]:
        first, last = runs[0], runs[-1]
        result["p95_answer_reply_ratio_first_to_last"] = first["answer_reply_s"]["p95"] / last["answer_reply_s"]["p95"]
        result["p50_next_pair_wait_ratio_first_to_last"] = (
            first["next_pair_wait_s"]["p50"] / last["next_pair_wait_s"]["p50"]
        )
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
