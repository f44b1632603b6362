r"""Geometric means of a population benchmark with their 90% intervals over orders.

A population benchmark (``bench_population.py --output FOLDER``) reports, from the 5th
passenger of each random order on, the geometric mean of the ratio of the recommendation's
regret to the DM-only default's. Within an order the passengers are not independent (each
one's sources are the earlier ones' answers), so the interval is a bootstrap over the
orders: each replicate draws the orders with replacement, keeps every counted run of a
drawn order, and recomputes the geometric mean.

* ``--folder F``: F's ratio to the DM-only default (its summary's ``geometric_mean``).
* ``--folder F --against G``: the paired ratio of F's regret to G's in each counted run
  (the same order, position and passenger in both; e.g. a candidate's runs against the
  method it would replace), so that the two methods' common orders cancel.

Regrets below ``REGRET_FLOOR_SHARE`` of the passenger's uncomfortable threshold count as
that floor, as in the benchmark. Run: ``python benchmarks/population_intervals.py --folder
benchmarks/results/bench_population_pk_pbo_population_handover/polar --course polar``;
prints the result as JSON, and with ``--write`` keeps it in F as ``intervals.json``, or
``intervals_against_<G's parent folder>.json`` with ``--against``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from bench_population import COURSES, REGRET_FLOOR_SHARE, REPORTED, _measured, _ratio, _relative  # a sibling script
from population_ceiling import counted

#: Bootstrap replicates over orders.
REPLICATES = 4000
#: Coverage of the intervals.
LEVEL = 0.9


def geometric_mean_over_orders(
    log_ratios: Mapping[str, Sequence[float]], replicates: int = REPLICATES, level: float = LEVEL, seed: int = 0
) -> dict[str, Any]:
    r"""The geometric mean of every run's ratio and its bootstrap interval over orders.

    Args:
        log_ratios: ``{order: [log ratio of each counted run of that order]}``.
        replicates: Bootstrap replicates (each draws the orders with replacement).
        level: Coverage of the interval.
        seed: Seed of the bootstrap.

    Returns:
        ``{"geometric_mean", "interval": [low, high], "runs", "orders"}``.
    """
    orders = [np.asarray(v, dtype=np.float64) for _, v in sorted(log_ratios.items()) if len(v)]
    if not orders:
        raise ValueError("no counted run: nothing to average.")
    pooled = np.concatenate(orders)
    rng = np.random.default_rng(seed)
    means = np.empty(replicates)
    for k in range(replicates):
        drawn = rng.integers(0, len(orders), size=len(orders))
        means[k] = np.concatenate([orders[i] for i in drawn]).mean()
    tail = (1 - level) / 2
    low, high = np.exp(np.quantile(means, [tail, 1 - tail]))
    return {
        "geometric_mean": float(np.exp(pooled.mean())),
        "interval": [float(low), float(high)],
        "runs": len(pooled),
        "orders": len(orders),
    }


def _runs(folder: Path, arm: str, course: str, sticks: dict[str, float]) -> dict[str, dict[str, Any]]:
    return {
        p.name: _measured(json.loads(p.read_text()), course, sticks)
        for p in sorted((folder / "runs" / arm).glob("*.json"))
    }


def log_ratios(
    runs: Mapping[str, dict[str, Any]], reference: Mapping[str, dict[str, Any]], answers: int, paired: bool
) -> dict[str, list[float]]:
    r"""``{order: [log ratio]}`` of the counted runs of the random orders after ``answers``
    answers: against the same file's run in ``reference`` if ``paired``, else against the
    passenger's run in ``reference`` (the DM-only default's, one per passenger)."""
    by_passenger = {r["passenger"]: r for r in reference.values()}
    out: dict[str, list[float]] = {}
    for name, run in runs.items():
        if not (counted(run) and run["order"].startswith("order")):
            continue
        other = reference[name] if paired else by_passenger[run["passenger"]]
        floor = REGRET_FLOOR_SHARE * max(run["uncomfortable_threshold"], 1e-12)
        out.setdefault(run["order"], []).append(
            float(np.log(_ratio(run["regret"][answers], other["regret"][answers], floor)))
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--folder", type=Path, required=True, help="a bench_population.py output of one course")
    parser.add_argument("--course", required=True, choices=sorted(COURSES))
    parser.add_argument("--against", type=Path, help="another output of the same course, orders and seed")
    parser.add_argument("--write", action="store_true", help="keep the result in --folder (intervals*.json)")
    args = parser.parse_args()
    sticks = json.loads((args.folder / "yardsticks.json").read_text())
    runs = _runs(args.folder, "population_rank", args.course, sticks)
    if args.against is None:
        reference, against = _runs(args.folder, "dm_only_default", args.course, sticks), "dm_only_default"
    else:
        their_sticks = json.loads((args.against / "yardsticks.json").read_text())  # each folder's own optima
        reference, against = _runs(args.against, "population_rank", args.course, their_sticks), _relative(args.against)
        missing = sorted(set(runs) - set(reference))
        if missing:
            parser.error(f"{args.against} lacks runs of {args.folder}: {', '.join(missing[:3])} ...")
    out = {
        "course": args.course,
        "ratio_of": _relative(args.folder),
        "against": against,
        "from_fifth_passenger": {
            str(a): geometric_mean_over_orders(log_ratios(runs, reference, a, args.against is not None))
            for a in REPORTED
        },
        "level": LEVEL,
        "command": f"python benchmarks/population_intervals.py --folder {_relative(args.folder)} --course {args.course}"
        + ("" if args.against is None else f" --against {_relative(args.against)}")
        + (" --write" if args.write else ""),
    }
    if args.write:
        name = "intervals.json" if args.against is None else f"intervals_against_{args.against.parent.name}.json"
        (args.folder / name).write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
