r"""Runs per minute of a small scorecard on the local pool (1 and 2 workers) and on a
``distributed.LocalCluster`` of 2 workers, and the overhead of going through the scheduler.

The same runs each time (case ``loo-brisk-none``, ``pk_pbo`` and ``glisp``, ``--trials``
trials of ``--iterations`` answers on a 3^2 grid of two free weights, 10 m steps), into
a fresh folder, with the bank and setups already in the shared cache (built first, not
timed). Every configuration is timed ``--repeats`` times, interleaved, and reported as
the median; ratios are against the local pool of 2 workers measured in the same run.
The scheduler's overhead per job is the median round trip of a job that does nothing
(submitted through :class:`~pkpbo.simulation.executor.StudyExecutor`), as a share of the
median run's own time (its ``wall_time_s``). ``torch.set_num_threads(1)`` in every
worker (more threads made PairwiseGP fits far slower on 2 cores). The 1-minute load
average before and after is recorded: timings of this 2-core machine are only
comparable within one run.

Writes ``benchmarks/results/bench_study.json``.

Run: ``python benchmarks/bench_study.py`` (about 10 minutes)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import pandas as pd
from tqdm.auto import tqdm

from pkpbo.simulation import scorecard
from pkpbo.simulation.executor import StudyExecutor
from pkpbo.simulation.setup import StudyConfig

RESULTS = Path(__file__).resolve().parent / "results" / "bench_study.json"
METHODS = ["pk_pbo", "glisp"]


def nothing() -> None:
    r"""A job that does nothing: its round trip is the executor's own overhead."""


def small_scorecard(trials: int, iterations: int) -> StudyConfig:
    return StudyConfig(
        free_dims=[2, 3],
        points_per_dim=3,
        iterations=iterations,
        trials=trials,
        step_m=10.0,
        refine_starts=3,
        refine_evaluations=40,
    )


def timed_study(base: StudyConfig, cache: Path, make: Callable[[], StudyExecutor]) -> tuple[float, list[float]]:
    r"""``(seconds, run times)`` of the small scorecard into a fresh folder."""
    cases = [c for c in scorecard.cases() if c.name == "loo-brisk-none"]
    with tempfile.TemporaryDirectory() as folder, make() as study:
        study.call(lambda executor: None)  # start the pool (or connect) before the clock
        start = time.perf_counter()
        scorecard._run_all(base, METHODS, cases, Path(folder), cache, study)
        seconds = time.perf_counter() - start
        runs = [pd.read_csv(p).wall_time_s.max() for p in Path(folder).rglob("*-trial*.csv*")]
    return seconds, runs


def round_trip(make: Callable[[], StudyExecutor], jobs: int) -> float:
    r"""Median seconds per do-nothing job, submitted one at a time."""
    times = []
    with make() as study:
        list(study.map_jobs(nothing, [()], desc="warm-up", progress=False))
        for _ in range(jobs):
            start = time.perf_counter()
            list(study.map_jobs(nothing, [()], desc="round trip", progress=False))
            times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=4)
    parser.add_argument("--iterations", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    from distributed import LocalCluster

    base = small_scorecard(args.trials, args.iterations)
    load_before = os.getloadavg()[0]
    with (
        tempfile.TemporaryDirectory() as cache_dir,
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
    ):
        cache = Path(cache_dir)
        configurations: dict[str, Callable[[], StudyExecutor]] = {
            "local_1": lambda: StudyExecutor(workers=1),
            "local_2": lambda: StudyExecutor(workers=2),
            "cluster_2": lambda: StudyExecutor(scheduler=cluster.scheduler_address),
        }
        timed_study(base, cache, configurations["local_2"])  # bank, setups and imports, not timed
        seconds: dict[str, list[float]] = {name: [] for name in configurations}
        run_times: list[float] = []
        for _ in tqdm(range(args.repeats), desc="bench_study: repeats"):
            for name, make in configurations.items():
                elapsed, runs = timed_study(base, cache, make)
                seconds[name].append(elapsed)
                run_times += runs
        trips = {name: round_trip(make, 20) for name, make in configurations.items() if name != "local_1"}
    n_runs = args.trials * len(METHODS)
    median = {name: statistics.median(values) for name, values in seconds.items()}
    run_s = statistics.median(run_times)
    result = {
        "command": "python benchmarks/bench_study.py " + " ".join(argv or []),
        "config": asdict(base),
        "methods": METHODS,
        "runs_per_study": n_runs,
        "repeats": args.repeats,
        "torch_threads": 1,
        "load_average_1min": {"before": load_before, "after": os.getloadavg()[0]},
        "seconds": seconds,
        "median_seconds": median,
        "runs_per_minute": {name: 60.0 * n_runs / value for name, value in median.items()},
        "throughput_ratio_vs_local_2": {name: median["local_2"] / value for name, value in median.items()},
        "median_run_s": run_s,
        "round_trip_per_job_s": trips,
        "scheduler_overhead_share_of_a_run": trips["cluster_2"] / run_s,
        "goal_overhead_share": 0.05,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(
        json.dumps(
            {
                k: result[k]
                for k in (
                    "runs_per_minute",
                    "throughput_ratio_vs_local_2",
                    "round_trip_per_job_s",
                    "scheduler_overhead_share_of_a_run",
                    "load_average_1min",
                )
            },
            indent=2,
        )
    )
    return result


if __name__ == "__main__":
    main()
