r"""The ask a passenger waits for: open + fit + acquisition + two rides planned, at 0, 10
and 20 answers, and the command line's own start-up.

A session (``--prior FILE`` for prior-informed PBO with the library's default method,
else standard PBO) is answered by a scripted passenger who prefers the shorter lap; at
each answer count in ``--at`` an ask on a copy of the file is timed, split into: reopening the file
(``PreferenceSession.open``: replay), the model fit (``PBOLoop.model``), the
acquisition (the rest of ``ask``) and the two lap solves; and, as ``pkpbo serve`` has it
after an answer whose next pair it precomputed while the passenger rode, the answer's
commit and the next ask (``precomputed_answer_to_next_pair_s``). ``pkpbo --help`` and
``pkpbo session status`` are timed as subprocesses. Medians over ``--repeats``
reopenings; ``torch.set_num_threads(1)`` (more threads made PairwiseGP fits far slower
on 2 cores). Writes ``benchmarks/results/bench_session.json``.

Run: ``python benchmarks/bench_session.py --prior prior.npz``
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from botorch_pkpbo.methods import DEFAULT_METHOD
from botorch_pkpbo.session import PreferenceSession
from botorch_pkpbo.settings import PBOSettings
from pkpbo.pipeline import PlannerSpec
from pkpbo.rides import session_planner
from planner import DEFAULT_THETA_BOUNDS, PlannerSettings

RESULTS = Path(__file__).resolve().parent / "results" / "bench_session.json"


def timed_ask(path: Path) -> dict[str, float]:
    r"""One ask from a closed file, as ``pkpbo session ask`` does it, split into its parts."""
    start = time.perf_counter()
    session = PreferenceSession.open(path)
    opened = time.perf_counter()
    if session.n_answers or session.prior is not None:
        session._loop.model()  # the fit, cached for the acquisition that follows
    fitted = time.perf_counter()
    theta_a, theta_b = session.ask()
    asked = time.perf_counter()
    _, planner = session_planner(session)
    planner_built = time.perf_counter()
    planner.solve(theta_a)
    planner.solve(theta_b)
    done = time.perf_counter()
    session.close()
    return {
        "open_s": opened - start,
        "fit_s": fitted - opened,
        "acquisition_s": asked - fitted,
        "planner_build_s": planner_built - asked,
        "two_rides_s": done - planner_built,
        "total_s": done - start,
    }


def timed_precomputed_answer(path: Path) -> float:
    r"""Seconds from an answer ``a`` to the next pair when that pair was precomputed
    (``PreferenceSession.speculate``, as ``pkpbo serve`` does while the passenger rides):
    the answer's commit, the replay and the memo look-up; the rides were planned then too."""
    with PreferenceSession.open(path) as session:
        session.ask()
        session.speculate("a")
        start = time.perf_counter()
        session.tell("a")
        session.ask()
        return time.perf_counter() - start


def answer_until(path: Path, n: int) -> None:
    with PreferenceSession.open(path) as session:
        _, planner = session_planner(session)
        while session.n_answers < n:
            a, b = session.ask()
            session.tell("a" if planner.solve(a).lap_time_s <= planner.solve(b).lap_time_s else "b")


def command_seconds(args: list[str], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(args, check=True, capture_output=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--prior", type=Path, help="prior file (default: standard PBO)")
    parser.add_argument("--at", type=int, nargs="+", default=[0, 10, 20])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--step", type=float, default=5.0)
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args()
    torch.set_num_threads(1)
    work = Path(tempfile.mkdtemp())
    path = work / "bench.pkpbo"
    settings = PBOSettings.for_method(DEFAULT_METHOD, DEFAULT_THETA_BOUNDS, seed=0)
    PreferenceSession.create(
        path,
        prior=args.prior,
        settings=settings,
        metadata={"planner": PlannerSpec(None, PlannerSettings(step_m=args.step)).asdict()},
    ).close()
    results = {}
    try:
        for n in sorted(args.at):
            answer_until(path, n)
            runs = []
            for repeat in range(args.repeats):  # each on a copy, so every timed ask computes its pair
                copy = work / f"ask-{n}-{repeat}.pkpbo"
                shutil.copy(path, copy)
                runs.append(timed_ask(copy))
            results[str(n)] = {key: statistics.median(r[key] for r in runs) for key in runs[0]}
            precomputed = []
            for repeat in range(args.repeats):
                copy = work / f"precomputed-{n}-{repeat}.pkpbo"
                shutil.copy(path, copy)
                precomputed.append(timed_precomputed_answer(copy))
            results[str(n)]["precomputed_answer_to_next_pair_s"] = statistics.median(precomputed)
        pkpbo = [sys.executable, "-m", "pkpbo.cli"]
        startup = {
            "pkpbo_help_s": command_seconds([*pkpbo, "--help"], 5),
            "pkpbo_session_status_s": command_seconds([*pkpbo, "session", "status", str(path)], 5),
        }
    finally:
        shutil.rmtree(work, ignore_errors=True)
    out = {
        "prior": None if args.prior is None else args.prior.name,
        "step_m": args.step,
        "method": DEFAULT_METHOD if args.prior else "standard PBO",
        "ask_median_by_answers": results,
        "cli": startup,
        "repeats": args.repeats,
        "torch_threads": 1,
        "load_average_1min_at_end": os.getloadavg()[0],
        "cpus": os.cpu_count(),
    }
    print(json.dumps(out, indent=2))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
