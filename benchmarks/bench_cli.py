r"""How fast the command line answers: every ``--help`` and ``pkpbo session answer``.

Each command runs as a fresh process (``python -m pkpbo``) ``--repeats`` times; the
median wall time is reported with the ratio to a bare ``python -c pass`` measured in
the same run, and the 1-minute load average at the start (2-core machine: compare only
numbers of one run). ``session answer`` answers a copy of a session file whose pair is
pending, so every repeat records a real answer; ``session status``, which replays
the session into its model (torch), is the reference. Writes ``benchmarks/results/bench_cli.json``.

With ``--prior FILE`` (the README's ``pkpbo prior build`` output) it also times what a
person waits on in a session of that prior with ``--answers`` answers of a synthetic
passenger (the default method): ``session status`` (the recommendation read from the
session's cache), ``session answer`` of a pending pair, and ``session ask`` (a fresh
process: imports, replay, fit and acquisition; the prior's interpolation read from the
cache).

Run: ``python benchmarks/bench_cli.py [--prior sessions/prior.npz]``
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

from botorch_pkpbo.session import PreferenceSession
from pkpbo.cli import command_paths

RESULTS = Path(__file__).resolve().parent / "results" / "bench_cli.json"
HELPS = [[*path, "--help"] for path in command_paths()]  # every command of the parser


def seconds(args: list[str]) -> float:
    r"""Wall time of one run of ``args`` (which must succeed)."""
    start = time.perf_counter()
    subprocess.run(args, check=True, capture_output=True)
    return time.perf_counter() - start


def median_seconds(args: list[str], repeats: int) -> float:
    return statistics.median(seconds(args) for _ in range(repeats))


def answer_seconds(pending: Path, folder: Path, repeats: int, expected: int = 1) -> float:
    r"""Median time of ``pkpbo session answer COPY b``, each on a fresh copy of ``pending``
    (which then holds ``expected`` answers)."""
    times = []
    for k in range(repeats):
        copy = folder / f"answer{k}.pkpbo"
        shutil.copyfile(pending, copy)
        times.append(seconds([sys.executable, "-m", "pkpbo", "session", "answer", str(copy), "b"]))
        with PreferenceSession.open(copy) as session:
            assert session.n_answers == expected, "the answer was not recorded"
    return statistics.median(times)


def prior_session(folder: Path, prior: Path, answers: int) -> Path:
    r"""A session of ``prior`` (the default method) with ``answers`` answers of a passenger
    whose utility is ``-|theta - target|^2``, its next pair not yet asked."""
    import numpy as np

    from botorch_pkpbo.methods import DEFAULT_METHOD
    from botorch_pkpbo.settings import PBOSettings
    from pkpbo.pipeline import PlannerSpec
    from planner import DEFAULT_THETA_BOUNDS

    target = np.array([-1.2, -1.0, -1.8, -2.5, -0.5])
    path = folder / "prior.pkpbo"
    settings = PBOSettings.for_method(DEFAULT_METHOD, DEFAULT_THETA_BOUNDS, seed=0)
    metadata = {"planner": PlannerSpec.from_user(None, 5.0).asdict(), "method": DEFAULT_METHOD}
    with PreferenceSession.create(path, prior=prior, settings=settings, metadata=metadata) as s:
        for _ in range(answers):
            a, b = s.ask()
            s.tell("a" if np.sum((a - target) ** 2) <= np.sum((b - target) ** 2) else "b")
    return path


def prior_session_seconds(prior: Path, answers: int, repeats: int, folder: Path) -> dict[str, float]:
    r"""Medians of ``session status``, ``answer`` and ``ask`` on copies of a session of ``prior``."""
    made = prior_session(folder, prior, answers)
    pkpbo = [sys.executable, "-m", "pkpbo", "session"]
    status = median_seconds([*pkpbo, "status", str(made)], repeats)
    asks = []
    for k in range(repeats):
        copy = folder / f"ask{k}.pkpbo"
        shutil.copyfile(made, copy)
        asks.append(seconds([*pkpbo, "ask", str(copy), "--out", str(folder / f"rides{k}")]))
    pending = folder / "pending-prior.pkpbo"
    shutil.copyfile(folder / "ask0.pkpbo", pending)
    return {
        "answers": answers,
        "session_status_median_s": status,
        "session_ask_median_s": statistics.median(asks),
        "session_answer_median_s": answer_seconds(pending, folder, repeats, answers + 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--output", type=Path, default=RESULTS)
    parser.add_argument("--prior", type=Path, help="a prior file: also time a session of it (see above)")
    parser.add_argument("--answers", type=int, default=20, help="answers of that session (default 20)")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    baseline = median_seconds([sys.executable, "-c", "pass"], args.repeats)
    pkpbo = [sys.executable, "-m", "pkpbo"]
    helps = {" ".join(h): median_seconds([*pkpbo, *h], args.repeats) for h in HELPS}
    with tempfile.TemporaryDirectory() as tmp:
        pending = Path(tmp) / "pending.pkpbo"
        with PreferenceSession.create(pending, [[-3.0] * 5, [1.0] * 5], seed=0) as session:
            session.ask()
        answer = answer_seconds(pending, Path(tmp), args.repeats)
        status = median_seconds([*pkpbo, "session", "status", str(pending)], args.repeats)
        with_prior = (
            None if args.prior is None else prior_session_seconds(args.prior, args.answers, args.repeats, Path(tmp))
        )
    result = {
        "load_average_1min_at_start": load,
        "cpu_count": os.cpu_count(),
        "repeats": args.repeats,
        "python_startup_median_s": baseline,
        "help_median_s": helps,
        "help_max_median_s": max(helps.values()),
        "session_answer_median_s": answer,
        "session_status_median_s": status,  # reference: a command that opens the model (torch)
        "session_with_prior": with_prior,
        "ratio_to_python_startup": {
            **{k: v / baseline for k, v in helps.items()},
            "session answer": answer / baseline,
            "session status": status / baseline,
        },
    }
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
