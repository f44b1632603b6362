r"""How fast the command line answers: every ``--help`` and ``pkpbo session answer``.

Each command runs as a fresh process (``python -m pkpbo``) ``--repeats`` times; the
median wall time is reported with the ratio to a bare ``python -c pass`` measured in
the same run, and the 1-minute load average at the start (2-core machine: compare only
numbers of one run). ``session answer`` answers a copy of a session file whose pair is
pending, so every repeat records a real answer; ``session status``, which replays
the session into its model (torch), is the reference. Writes ``benchmarks/results/bench_cli.json``.

Run: ``python benchmarks/bench_cli.py``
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


def answer_seconds(pending: Path, folder: Path, repeats: int) -> float:
    r"""Median time of ``pkpbo session answer COPY b``, each on a fresh copy of ``pending``."""
    times = []
    for k in range(repeats):
        copy = folder / f"answer{k}.pkpbo"
        shutil.copyfile(pending, copy)
        times.append(seconds([sys.executable, "-m", "pkpbo", "session", "answer", str(copy), "b"]))
        with PreferenceSession.open(copy) as session:
            assert session.n_answers == 1, "the answer was not recorded"
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--output", type=Path, default=RESULTS)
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
    result = {
        "load_average_1min_at_start": load,
        "cpu_count": os.cpu_count(),
        "repeats": args.repeats,
        "python_startup_median_s": baseline,
        "help_median_s": helps,
        "help_max_median_s": max(helps.values()),
        "session_answer_median_s": answer,
        "session_status_median_s": status,  # reference: a command that opens the model (torch)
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
