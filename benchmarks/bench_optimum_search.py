r"""The passenger's optimum search against the previous one, on a few distinct passengers.

For each passenger (a person of a style, :func:`~planner.drivers.demonstrations.individual_style`,
on the built-in or the polar course; 5^5 grid, 5 m steps, the scorecard's search
budget), both searches run in one process, one after the other, each with a fresh
decision maker (no utility cached between them): the library's
(:func:`pkpbo.simulation.optimum_search.search_optimum`) and the previous one (``nm-restart-v2``,
kept here as the reference: Nelder-Mead from the 8 best grid points, 300 solves each,
SciPy's default first simplex, then one restart of 300 solves with a small simplex).
Reported per passenger: the best utility each found, the gap (previous minus library's,
relative: positive where the library's search is better), planner solves and wall time,
and over passengers the median ratio of wall times (the library's over the previous, in
the same process). Laps either search solves are stored in the bank, so a lap the other
search asks again, or an earlier run solved, is read, not solved: the cost is the count
of distinct thetas each search evaluates (``solves``), the wall times are only comparable
on a bank that held neither search's laps. The 1-minute load average is recorded.

Writes ``benchmarks/results/bench_optimum_search.json``.

Run: ``python benchmarks/bench_optimum_search.py --workers 2`` (about 15 minutes; the banks
of both courses are built first if missing)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import torch
from scipy.optimize import minimize
from tqdm.auto import tqdm

from pkpbo.pipeline import grid_bank
from pkpbo.simulation.optimum_search import OPTIMUM_SEARCH, search_optimum
from pkpbo.simulation.setup import StudyConfig, passenger_on_grid
from planner.drivers.decision_makers import VirtualDecisionMaker
from planner.drivers.demonstrations import synthetic_laps

ROOT = Path(__file__).resolve().parent
RESULTS = ROOT / "results" / "bench_optimum_search.json"
POLAR = "benchmarks/tracks/polar_course.csv"
#: (track, style, person): both courses, a comfortable and a quick style.
PASSENGERS = ((None, "brisk", 0), (None, "racing", 0), (POLAR, "relaxed", 0), (POLAR, "sporty", 1))


def previous_search(passenger, space, points, utilities, starts: int = 8, evaluations: int = 300):
    r"""The search the library used before (``nm-restart-v2``), the reference."""
    lower, upper = space.bounds
    box = list(zip(lower, upper))

    def negative(theta):
        return -float(passenger.utility(np.clip(theta, lower, upper)))

    order = np.argsort(-utilities)
    best_theta, best = points[order[0]].copy(), float(utilities[order[0]])
    for start in points[order[:starts]]:
        result = minimize(
            negative,
            start,
            method="Nelder-Mead",
            bounds=box,
            options={"maxfev": evaluations, "xatol": 1e-4, "fatol": 1e-6},
        )
        if -result.fun > best:
            best_theta, best = np.clip(result.x, lower, upper), -float(result.fun)
    step = 0.05 * (upper - lower)
    simplex = np.vstack([best_theta] + [np.clip(best_theta + step * e, lower, upper) for e in np.eye(len(lower))])
    result = minimize(
        negative,
        best_theta,
        method="Nelder-Mead",
        bounds=box,
        options={"maxfev": evaluations, "xatol": 1e-5, "fatol": 1e-7, "initial_simplex": simplex},
    )
    if -result.fun > best:
        best_theta, best = np.clip(result.x, lower, upper), -float(result.fun)
    return best_theta, best


def _counting(model, trajectory_fn) -> tuple[VirtualDecisionMaker, set[bytes]]:
    r"""A fresh decision maker and the set of thetas it was asked (its solves)."""
    decision_maker = VirtualDecisionMaker(model, trajectory_fn)
    asked: set[bytes] = set()
    utility = decision_maker.utility

    def counted(theta):
        asked.add(np.round(np.asarray(theta, dtype=np.float64), 12).tobytes())
        return utility(theta)

    decision_maker.utility = counted  # type: ignore[method-assign]
    return decision_maker, asked


def compare(track: str | None, style: str, person: int, cache: Path) -> dict:
    r"""Both searches on one passenger: found utilities, solves and wall times."""
    torch.set_num_threads(1)
    config = StudyConfig(passenger_style=style, passenger_individual=person, track=track)
    bank, points = grid_bank(config.planner_spec, config.space, config.points_per_dim, cache, workers=1)
    model, probe, utilities = passenger_on_grid(
        config, synthetic_laps(bank.track, seed=config.seed), bank, points, cache
    )
    utilities = np.where(np.isfinite(utilities), utilities, np.nanmin(utilities[np.isfinite(utilities)]))
    out: dict[str, object] = {"track": track or "handling_course", "passenger": config.passenger_name}
    searches = {
        "library": lambda p: search_optimum(
            p, config.space, points, utilities, config.refine_starts, config.refine_evaluations
        ),
        "previous": lambda p: previous_search(p, config.space, points, utilities),
    }
    for name, search in searches.items():
        decision_maker, asked = _counting(model, probe.trajectory_fn)
        start = time.perf_counter()
        _, best = search(decision_maker)
        out[name] = {"best_utility": best, "solves": len(asked), "wall_time_s": time.perf_counter() - start}
    out["grid_best"] = float(utilities.max())
    out["gap_relative"] = (out["library"]["best_utility"] - out["previous"]["best_utility"]) / abs(
        out["previous"]["best_utility"]
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cache", type=Path, default=Path("pkpbo-cache"))
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument(
        "--passengers",
        default=",".join(f"{t or 'handling'}:{s}~{p}" for t, s, p in PASSENGERS),
        help="comma-separated track:style~person (track 'handling' or a centreline CSV)",
    )
    args = parser.parse_args()
    chosen = []
    for item in (i for i in args.passengers.split(",") if i):
        track, person = item.split(":")
        style, index = person.split("~")
        chosen.append((None if track == "handling" else track, style, int(index)))
    load_before = os.getloadavg()[0]
    for track in sorted({t for t, _, _ in chosen}, key=str):  # the banks first, on every worker
        config = StudyConfig(track=track)
        grid_bank(config.planner_spec, config.space, config.points_per_dim, args.cache, workers=args.workers)
    with ProcessPoolExecutor(args.workers) as pool:
        futures = [pool.submit(compare, t, s, p, args.cache) for t, s, p in chosen]
        rows = [f.result() for f in tqdm(futures, desc="searches")]
    ratios = [r["library"]["wall_time_s"] / r["previous"]["wall_time_s"] for r in rows]
    solve_ratios = [r["library"]["solves"] / r["previous"]["solves"] for r in rows]
    result = {
        "search": OPTIMUM_SEARCH,
        "workers": args.workers,
        "load_1min_before_after": [load_before, os.getloadavg()[0]],
        "passengers": rows,
        "median_wall_time_ratio": statistics.median(ratios),
        "median_solves_ratio": statistics.median(solve_ratios),
        "library_at_least_as_good": all(r["gap_relative"] >= -1e-6 for r in rows),
    }
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "passengers"}, indent=2))


if __name__ == "__main__":
    main()
