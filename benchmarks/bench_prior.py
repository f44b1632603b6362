r"""Prior-knowledge benchmark: driver-model fit, log-likelihood evaluation, full prior.

* fit time of the heteroscedastic GP driver model on the 22 synthetic laps (478 grid
  points each at 5 m), median of ``--repeats``;
* time of one ``log_likelihood`` of a planned 5 m lap (median of 50);
* time to build the whole prior from scratch (trajectory bank over the grid +
  utilities + pair selection) on the built-in course at 5 m steps, with 1 and 2
  worker processes.

Timings on a shared 2-core machine are noisy; medians and the 2/1-worker ratio are
measured in one run. Writes ``benchmarks/results/bench_prior.json``.

Run: ``python benchmarks/bench_prior.py [--points-per-dim 5]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from botorch_pkpbo.prior_data import build_prior, grid
from planner import DEFAULT_THETA_BOUNDS, LapPlanner, PlannerSettings, Track
from planner.bank import TrajectoryBank
from planner.drivers.decision_makers import VirtualDecisionMaker
from planner.drivers.demonstrations import synthetic_laps
from planner.drivers.driver_model import DriverModel

RESULTS = Path(__file__).resolve().parent / "results" / "bench_prior.json"


def timed(fn, repeats: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def full_prior(track: Track, model: DriverModel, points_per_dim: int, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        bank = TrajectoryBank(track, PlannerSettings(step_m=5.0), folder)
        bank.build(grid(DEFAULT_THETA_BOUNDS, points_per_dim), workers=workers)
        bank_s = time.perf_counter() - start
        prior = build_prior(VirtualDecisionMaker(model, bank.trajectory), DEFAULT_THETA_BOUNDS, points_per_dim)
        total = time.perf_counter() - start
    return {
        "workers": workers,
        "grid_points": points_per_dim**5,
        "bank_s": bank_s,
        "utilities_and_selection_s": total - bank_s,
        "total_s": total,
        "pairs": len(prior.pairs),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--points-per-dim", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args()
    torch.set_num_threads(1)
    warnings.filterwarnings("ignore", module="linear_operator")
    track = Track.handling_course()
    laps = synthetic_laps(track)
    fit_s, model = timed(lambda: DriverModel.fit(laps), args.repeats)
    lap = LapPlanner(track, PlannerSettings(step_m=5.0)).solve(np.array([-1.0, -2.0, 0.0, -1.0, -2.0]))
    s, v = lap.df.s.to_numpy(), lap.df.v.to_numpy()
    ll_s, _ = timed(lambda: model.log_likelihood(s, v), 50)
    result = {
        "driver_model_fit_s": fit_s,
        "laps": int(laps.lap.nunique()),
        "points_per_lap": int(len(s)),
        "log_likelihood_s": ll_s,
        "correlation_length_m": model.correlation_length_m,
        "full_prior": [full_prior(track, model, args.points_per_dim, w) for w in (1, 2)],
    }
    result["full_prior_speedup_2_over_1"] = result["full_prior"][0]["total_s"] / result["full_prior"][1]["total_s"]
    print(json.dumps(result, indent=2))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
