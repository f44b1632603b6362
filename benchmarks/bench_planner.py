r"""Planner benchmark on the built-in handling course (5 m steps by default).

Measures, in one run:

* full-lap (periodic NLP, Ipopt) solve time over the 32 box corners and 100 random
  thetas: median, failures, and the largest Euler vs trapezoidal lap-time deviation;
* the cold full-lap solve of the default planner (compiled derivatives, our LDL^T
  factorization) against the previous releases' (CasADi's symbolic derivatives, MUMPS)
  and the last release's (compiled derivatives, MUMPS), the same Ipopt options, on the
  same thetas, interleaved theta by theta, and the time to build each planner's lap NLP;
* warm starts: for ``--warm-pairs`` random grid points of the 5^5 grid and a neighbour
  one grid step away in one coordinate, the neighbour's cold solve against its solve
  warm-started from the grid point's lap (same thetas, same run): medians, their
  ratio, iterations, failures and the largest relative lap-time difference, and the
  previous release's warm start on the same pairs; ``warm_by_distance`` repeats this
  for ``--warm-distance-pairs`` pairs at each of 0.02-1 grid steps;
* closed-loop lap wall time (200 m horizon) with Ipopt and with FATROP (Ipopt
  fallback), median over a few thetas, and their ratio; and FATROP with CasADi's
  virtual machine for the derivatives (the previous release's);
* trajectory-bank throughput with 1 and 2 worker processes, and optionally the full
  5^5 = 3125-theta bank with 2 workers (``--full-bank``);
* a bank of ``--bank-lines`` grid lines along the last weight, solved cold and as
  warm-start chains (2 workers, alternately, twice each): throughput and their ratio.

Timings on a shared 2-core machine are noisy: medians, and ratios measured in the
same run. Writes ``benchmarks/results/bench_planner.json``.

Run: ``python benchmarks/bench_planner.py [--full-bank]``
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from botorch_pkpbo.prior_data import grid
from planner import DEFAULT_THETA_BOUNDS, LapPlanner, PlannerSettings, Track
from planner.bank import TrajectoryBank
from planner.ocp.lap_ocp import LapOCP
from planner.ocp.solver import NLPSolver

RESULTS = Path(__file__).resolve().parent / "results" / "bench_planner.json"


def box_thetas(n_random: int, seed: int = 0) -> np.ndarray:
    corners = np.array(list(itertools.product(*DEFAULT_THETA_BOUNDS.T)))
    rng = np.random.default_rng(seed)
    random = rng.uniform(DEFAULT_THETA_BOUNDS[0], DEFAULT_THETA_BOUNDS[1], size=(n_random, 5))
    return np.vstack([corners, random])


def full_laps(planner: LapPlanner, thetas: np.ndarray) -> dict:
    times, failures, deviation, iterations = [], [], [], []
    for theta in tqdm(thetas, desc="full laps"):
        lap = planner.solve(theta, allow_failure=True)
        times.append(lap.solve_time_s)
        iterations.append(lap.iterations)
        if not lap.success:
            failures.append({"theta": theta.tolist(), "status": lap.status})
        else:
            deviation.append(abs(lap.lap_time_s / lap.trapezoidal_lap_time() - 1))
    return {
        "n_thetas": len(thetas),
        "median_solve_s": statistics.median(times),
        "p90_solve_s": float(np.percentile(times, 90)),
        "median_iterations": statistics.median(iterations),
        "failures": len(failures),
        "failed": failures,
        "max_euler_vs_trapezoid_deviation": max(deviation) if deviation else None,
    }


#: The lap solvers compared: ``name -> (derivatives, linear_solver)``; the first is the
#: previous releases', the last the default.
LAP_SOLVERS = {
    "symbolic": ("symbolic", "mumps"),
    "compiled": ("compiled", "mumps"),
    "compiled_ldl": ("compiled", "ldl"),
}


def _lap_solvers(track: Track, step_m: float) -> dict[str, tuple[LapOCP, NLPSolver, float]]:
    r"""The lap solvers of :data:`LAP_SOLVERS`, with the time to build each (median of 3;
    the compiled libraries are cached after the first)."""
    solvers = {}
    for name, (derivatives, linear_solver) in LAP_SOLVERS.items():
        builds = []
        for _ in range(3):
            start = time.perf_counter()
            planner = LapPlanner(
                track, PlannerSettings(step_m=step_m, derivatives=derivatives, linear_solver=linear_solver)
            )
            builds.append(time.perf_counter() - start)
        solvers[name] = (planner.lap_ocp, planner.lap_solver, statistics.median(builds))
    return solvers


def cold_against_previous(track: Track, step_m: float, thetas: np.ndarray) -> dict:
    solvers = _lap_solvers(track, step_m)
    times = {name: [] for name in solvers}
    iterations = {name: [] for name in solvers}
    objectives = {name: [] for name in solvers}
    failures = dict.fromkeys(solvers, 0)
    for i, theta in enumerate(tqdm(thetas, desc="cold: " + " vs ".join(solvers))):
        order = list(solvers) if i % 2 == 0 else list(solvers)[::-1]  # alternate, so drift hits all alike
        for name in order:
            ocp, solver, _ = solvers[name]
            start = time.perf_counter()
            result, stats = solver.solve(ocp.initial_guess.ravel(order="F"), theta, ocp.lbx, ocp.ubx, ocp.lbg, ocp.ubg)
            times[name].append(time.perf_counter() - start)
            iterations[name].append(stats["iter_count"])
            failures[name] += not stats["success"]
            objectives[name].append(float(result["f"][0]))
    out = {
        name: {
            "median_solve_s": statistics.median(times[name]),
            "median_iterations": statistics.median(iterations[name]),
            "failures": failures[name],
            "nlp_build_s": solvers[name][2],
        }
        for name in solvers
    }
    for name in list(solvers)[1:]:
        out[name]["over_symbolic"] = out[name]["median_solve_s"] / out["symbolic"]["median_solve_s"]
        out[name]["max_objective_difference"] = float(
            np.max(np.abs(np.array(objectives[name]) / np.array(objectives["symbolic"]) - 1))
        )
    out["compiled_ldl"]["over_compiled"] = out["compiled_ldl"]["median_solve_s"] / out["compiled"]["median_solve_s"]
    out["compiled_ldl"]["iterations_equal_to_compiled"] = iterations["compiled_ldl"] == iterations["compiled"]
    return out


#: The previous release's warm start (one barrier for every distance), measured beside
#: the distance-scaled one of :data:`planner.ocp.solver.WARM_BARRIERS`.
PREVIOUS_WARM_BARRIER = (1e-4, 1e-6)
#: Distances of ``warm_by_distance``, in grid steps along one coordinate.
WARM_FRACTIONS = (0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 1.0)


def warm_starts(planner: LapPlanner, pairs: int, fraction: float = 1.0, seed: int = 2) -> dict:
    r"""Cold against warm solves of a theta ``fraction`` grid steps (of the 5^5 grid) from a
    random grid point, in one random coordinate, warm-started from the grid point's lap;
    also the previous release's warm start (:data:`PREVIOUS_WARM_BARRIER`) on the same pairs."""
    rng = np.random.default_rng(seed)
    levels = np.linspace(DEFAULT_THETA_BOUNDS[0, 0], DEFAULT_THETA_BOUNDS[1, 0], 5)
    step = fraction * (levels[1] - levels[0])
    ocp, previous_solver = planner.lap_ocp, planner._warm_solver(PREVIOUS_WARM_BARRIER)
    times, iterations = {"cold": [], "warm": [], "previous": []}, {"cold": [], "warm": [], "previous": []}
    differences, failures, not_warm = [], 0, 0
    for _ in tqdm(range(pairs), desc=f"warm starts ({fraction:g} grid steps)"):
        theta = rng.choice(levels, size=5)
        neighbour = theta.copy()
        dim = rng.integers(5)
        neighbour[dim] += step if theta[dim] + step <= levels[-1] + 1e-9 else -step
        start = planner.solve(theta, allow_failure=True)
        cold = planner.solve(neighbour, allow_failure=True)
        warm = planner.solve(neighbour, allow_failure=True, warm_start=start)
        began = time.perf_counter()
        _, stats = previous_solver.solve(
            start.solution.x, neighbour, ocp.lbx, ocp.ubx, ocp.lbg, ocp.ubg, start.solution.lam_x, start.solution.lam_g
        )
        previous_s = time.perf_counter() - began
        if not (start.success and cold.success and warm.success and stats["success"]):
            failures += 1
            continue
        not_warm += int(not warm.warm_started)
        for name, seconds, count in (
            ("cold", cold.solve_time_s, cold.iterations),
            ("warm", warm.solve_time_s, warm.iterations),
            ("previous", previous_s, stats["iter_count"]),
        ):
            times[name].append(seconds)
            iterations[name].append(count)
        differences.append(abs(warm.lap_time_s - cold.lap_time_s) / cold.lap_time_s)
    medians = {name: statistics.median(values) for name, values in times.items()}
    return {
        "pairs": pairs,
        "grid_steps": fraction,
        "failures": failures,
        "warm_solves_redone_cold": not_warm,
        "cold_median_s": medians["cold"],
        "warm_median_s": medians["warm"],
        "warm_over_cold": medians["warm"] / medians["cold"],
        "previous_warm_over_cold": medians["previous"] / medians["cold"],
        "cold_iterations_median": statistics.median(iterations["cold"]),
        "warm_iterations_median": statistics.median(iterations["warm"]),
        "previous_warm_iterations_median": statistics.median(iterations["previous"]),
        "max_lap_time_difference": max(differences),
    }


#: Closed-loop configurations: ``name -> (window solver, derivatives)``. ``fatrop_symbolic``
#: is the previous release's (CasADi's virtual machine for the lap's and the windows'
#: derivatives), measured in the same run.
CLOSED_LOOPS = {"ipopt": ("ipopt", "auto"), "fatrop": ("fatrop", "auto"), "fatrop_symbolic": ("fatrop", "symbolic")}


def closed_loops(track: Track, step_m: float, thetas: np.ndarray) -> dict:
    out = {}
    for name, (solver, derivatives) in CLOSED_LOOPS.items():
        planner = LapPlanner(track, PlannerSettings(step_m=step_m, solver=solver, derivatives=derivatives))
        planner.closed_loop(thetas[0], allow_failure=True)  # builds the window solver
        times, failures, fallbacks = [], 0, 0
        for theta in tqdm(thetas, desc=f"closed loop ({name})"):
            start = time.perf_counter()
            lap = planner.closed_loop(theta, allow_failure=True)
            times.append(time.perf_counter() - start)
            failures += not lap.success
            fallbacks += lap.fallback_windows
        out[name] = {
            "median_lap_wall_s": statistics.median(times),
            "failures": failures,
            "fallback_windows": fallbacks,
            "thetas": len(thetas),
        }
    out["fatrop_over_ipopt_ratio"] = out["fatrop"]["median_lap_wall_s"] / out["ipopt"]["median_lap_wall_s"]
    out["fatrop_over_fatrop_symbolic"] = (
        out["fatrop"]["median_lap_wall_s"] / out["fatrop_symbolic"]["median_lap_wall_s"]
    )
    return out


def bank_throughput(track: Track, step_m: float, thetas: np.ndarray, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        bank = TrajectoryBank(track, PlannerSettings(step_m=step_m), folder)
        start = time.perf_counter()
        summary = bank.build(thetas, workers=workers)
        elapsed = time.perf_counter() - start
    return {
        "workers": workers,
        "thetas": len(thetas),
        "wall_s": elapsed,
        "thetas_per_s": len(thetas) / elapsed,
        "failures": int((~summary.success).sum()),
    }


def bank_warm_chains(track: Track, step_m: float, lines: int, repeats: int = 2, seed: int = 4) -> dict:
    r"""Cold against warm-chained banks (:attr:`PlannerSettings.warm_start`) on ``lines``
    random lines of the 5^5 grid along the last weight, 2 workers, built alternately
    ``repeats`` times each from empty folders: medians, their ratio, lap-time agreement."""
    levels = np.linspace(DEFAULT_THETA_BOUNDS[0, 0], DEFAULT_THETA_BOUNDS[1, 0], 5)
    heads = np.random.default_rng(seed).choice(levels, size=(lines, 4))
    thetas = np.array([[*head, level] for head in heads for level in levels])
    walls: dict[bool, list[float]] = {False: [], True: []}
    lap_times: dict[bool, np.ndarray] = {}
    for _ in range(repeats):
        for warm in (False, True):
            with tempfile.TemporaryDirectory() as folder:
                bank = TrajectoryBank(track, PlannerSettings(step_m=step_m, warm_start=warm), folder)
                start = time.perf_counter()
                summary = bank.build(thetas, workers=2)
                walls[warm].append(time.perf_counter() - start)
                lap_times[warm] = summary.lap_time_s.to_numpy()
    cold_s, warm_s = statistics.median(walls[False]), statistics.median(walls[True])
    return {
        "thetas": len(thetas),
        "lines": lines,
        "workers": 2,
        "repeats": repeats,
        "cold_thetas_per_s": len(thetas) / cold_s,
        "warm_thetas_per_s": len(thetas) / warm_s,
        "warm_over_cold_wall": warm_s / cold_s,
        "max_lap_time_difference": float(np.nanmax(np.abs(lap_times[True] / lap_times[False] - 1))),
        "failures": {"cold": int(np.isnan(lap_times[False]).sum()), "warm": int(np.isnan(lap_times[True]).sum())},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--step", type=float, default=5.0)
    parser.add_argument("--random", type=int, default=100)
    parser.add_argument("--warm-pairs", type=int, default=100)
    parser.add_argument("--warm-distance-pairs", type=int, default=20, help="pairs per distance of warm_by_distance")
    parser.add_argument("--closed-loop-thetas", type=int, default=3)
    parser.add_argument("--bank-thetas", type=int, default=48)
    parser.add_argument("--bank-lines", type=int, default=16, help="grid lines of the warm-chain bank comparison")
    parser.add_argument("--full-bank", action="store_true", help="also build the 3125-theta grid bank")
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args()
    track = Track.handling_course()
    planner = LapPlanner(track, PlannerSettings(step_m=args.step))
    thetas = box_thetas(args.random)
    result = {
        "settings": {
            "step_m": args.step,
            "track": track.name,
            "length_m": track.length_m,
            "random_thetas": args.random,
            "horizon_m": 200.0,
        }
    }
    result["full_lap"] = full_laps(planner, thetas)
    result["cold_vs_previous"] = cold_against_previous(track, args.step, thetas)
    result["warm_start"] = warm_starts(planner, args.warm_pairs)
    result["warm_by_distance"] = [
        warm_starts(planner, args.warm_distance_pairs, fraction, seed=3) for fraction in WARM_FRACTIONS
    ]
    result["closed_loop"] = closed_loops(track, args.step, thetas[32 : 32 + args.closed_loop_thetas])
    full_grid = grid(DEFAULT_THETA_BOUNDS, 5)
    # a random subset of the 5^5 grid itself: its extremes solve slower than random thetas
    bank_thetas = full_grid[np.random.default_rng(1).choice(len(full_grid), args.bank_thetas, replace=False)]
    result["bank"] = [bank_throughput(track, args.step, bank_thetas, w) for w in (1, 2)]
    result["bank_warm_chains"] = bank_warm_chains(track, args.step, args.bank_lines)
    result["bank_speedup_2_over_1"] = result["bank"][1]["thetas_per_s"] / result["bank"][0]["thetas_per_s"]
    result["bank_3125_extrapolated_from_grid_subset_s"] = 3125 / result["bank"][1]["thetas_per_s"]
    if args.full_bank:
        result["bank_3125"] = bank_throughput(track, args.step, full_grid, 2)
    # the flat keys of the planner-speed issue, beside the detailed ones above
    result.update(
        {
            key: result["warm_start"][key]
            for key in (
                "cold_median_s",
                "warm_median_s",
                "warm_over_cold",
                "cold_iterations_median",
                "warm_iterations_median",
                "max_lap_time_difference",
            )
        }
    )
    # the default window solver (FATROP, Ipopt fallback), and Ipopt's, the earlier default
    result["closed_loop_s_per_lap"] = result["closed_loop"]["fatrop"]["median_lap_wall_s"]
    result["closed_loop_ipopt_s_per_lap"] = result["closed_loop"]["ipopt"]["median_lap_wall_s"]
    result["cold_over_previous"] = result["cold_vs_previous"]["compiled_ldl"]["over_symbolic"]
    result["bank_thetas_per_s"] = {str(b["workers"]): b["thetas_per_s"] for b in result["bank"]}
    print(json.dumps(result, indent=2))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
