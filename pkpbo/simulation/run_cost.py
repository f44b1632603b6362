r"""How long a scorecard takes, before it starts.

One run's wall time per method comes from the runs a folder already holds (the
``wall_time_s`` of their last row) when there are any, else from
:data:`MEASURED_RUN_SECONDS`; a run's cost is taken as proportional to its answers.
Standard library only: ``pkpbo scorecard --help`` states the defaults' time from here.
"""

from __future__ import annotations

import csv
import gzip
import statistics
from collections.abc import Iterable, Mapping
from pathlib import Path

#: Median wall time (s) of one 30-answer run, each of 2 workers on a 2-core machine with
#: both busy: the polar scorecard of distinct passengers
#: (``benchmarks/results/scorecard_distinct/polar``, 33-36 runs per method).
MEASURED_RUN_SECONDS = {
    "pk_pbo_checked": 51.0,
    "pk_pbo_paper": 71.0,
    "pibo_pbo": 52.0,
    "standard_pbo": 30.0,
    "glisp": 13.0,
    "pk_pbo_rank": 88.0,
    "pk_pbo_trust": 83.0,
}
#: The answers those runs had.
MEASURED_ANSWERS = 30
#: A method without a measurement costs as much as the slowest measured one.
UNMEASURED_RUN_SECONDS = max(MEASURED_RUN_SECONDS.values())


def run_seconds(folder: Path | None = None) -> dict[str, float]:
    r"""Per method, the median wall time of one run of :data:`MEASURED_ANSWERS` answers:
    :data:`MEASURED_RUN_SECONDS`, replaced by the medians of ``folder``'s own runs."""
    seconds = dict(MEASURED_RUN_SECONDS)
    if folder is None or not (folder / "runs").is_dir():
        return seconds
    found: dict[str, list[float]] = {}
    for path in (folder / "runs").glob("*/*.csv*"):
        opener = gzip.open if path.suffix == ".gz" else open
        with opener(path, "rt", newline="") as handle:
            rows = list(csv.DictReader(handle))
        if rows and rows[-1].get("wall_time_s") and rows[-1].get("iteration"):
            answers = max(int(float(rows[-1]["iteration"])), 1)
            found.setdefault(rows[-1]["method"], []).append(float(rows[-1]["wall_time_s"]) * MEASURED_ANSWERS / answers)
    seconds.update({method: statistics.median(times) for method, times in found.items()})
    return seconds


def estimated_hours(runs: Iterable[tuple[str, int]], workers: int, seconds: Mapping[str, float] | None = None) -> float:
    r"""Wall hours of ``runs`` on ``workers`` workers.

    Args:
        runs: ``(method, answers)`` of every run to be made.
        workers: Worker processes sharing the runs.
        seconds: :func:`run_seconds` (default: the measured ones).

    Returns:
        The estimate in hours.
    """
    table = MEASURED_RUN_SECONDS if seconds is None else seconds
    total = sum(table.get(m, UNMEASURED_RUN_SECONDS) * answers / MEASURED_ANSWERS for m, answers in runs)
    return total / max(workers, 1) / 3600.0


def default_estimate_line(methods: Iterable[str], cases: int, trials: int, answers: int, workers: int) -> str:
    r"""The sentence ``--help`` gives for a full scorecard of ``methods``."""
    methods = list(methods)
    runs = [(m, answers) for m in methods for _ in range(cases * trials)]
    hours = estimated_hours(runs, workers)
    return (
        f"{len(methods)} methods x {cases} cases x {trials} trials x {answers} answers = {len(runs)} runs: about "
        f"{hours:.0f} h on {workers} workers of a 2-core machine (a run of 30 answers takes "
        f"{min(MEASURED_RUN_SECONDS.values()):.0f}-{max(MEASURED_RUN_SECONDS.values()):.0f} s there); "
        "before it starts, a call prints its own estimate for the runs still to be made"
    )
