r"""How near a study's passenger could come by re-riding what the earlier passengers rode.

For every run of a population benchmark (``bench_population.py --output FOLDER``) from
the 5th passenger on (the random orders), and for every extreme passenger after the
interior ones, the ratio to the DM-only default's regret after 3, 5 and 10 answers of:

* ``recommendation``: the method's recommendation (the ratio its ``summary.json`` holds);
* ``best_of_best_rides``: the best, for this passenger, of the virtual DM's best ride and
  the earlier passengers' best rides
  (:meth:`~botorch_pkpbo.fitting.ModelBuilder.source_best_rides`, as the run's builder
  gives them): no method that asks and recommends only those rides beats it, in
  whatever order it asks them;
* ``best_of_all_rides``: the best of the DM's best ride and every ride an earlier
  passenger rode.

The ceilings ask nothing of the passenger (their regret is a utility of a known ride),
so they are the same after 3, 5 and 10 answers; the ratios differ through the DM-only
default's regret. A ceiling is not a bound on every method: pairs beyond the earlier
rides (EUBO's) can find better ones. Regrets are against the passenger's optimum in the
folder's ``yardsticks.json``, with this machine's utilities of the rides.

Run: ``python benchmarks/population_ceiling.py --folder
benchmarks/results/bench_population_pk_pbo_population_handover/polar --course polar``;
writes ``ceiling.json`` beside the runs.
"""

from __future__ import annotations

import argparse
import json
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from bench_population import (  # a sibling script
    COURSES,
    INTERIOR,
    REGRET_FLOOR_SHARE,
    REPORTED,
    Passenger,
    _measured,
    _median_and_orders,
    _ratio,
    _relative,
    _source,
    setup_of,
)
from tqdm import tqdm

from botorch_pkpbo.fitting import ModelBuilder

KINDS = ("recommendation", "best_of_best_rides", "best_of_all_rides")
#: The method whose builder gives the earlier passengers' best rides (any rank-weighted one).
SOURCE_METHOD = "pk_pbo_population"


def earlier_runs(record: dict[str, Any], runs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    r"""The runs whose answers ``record``'s passenger had as sources, in the order they came:
    those before it in its random order, or the interior passengers' for an extreme
    passenger after them (``bench_population.sequences``)."""
    same = [r for r in runs if r["order"] == record["order"] and r["position"] < record["position"]]
    if record["order"] == "after-interior":
        same = [r for r in same if r["passenger"].split("~")[0] in INTERIOR]
    return sorted(same, key=lambda r: r["position"])


def counted(record: dict[str, Any]) -> bool:
    r"""Whether the summary's goals count ``record``: from the 5th passenger of a random
    order, or an extreme passenger after the interior ones."""
    if record["order"].startswith("order"):
        return record["position"] >= 4
    return record["order"] == "after-interior" and record["passenger"].split("~")[0] not in INTERIOR


def ceilings(
    record: dict[str, Any],
    earlier: Sequence[dict[str, Any]],
    best_rides: np.ndarray,
    regret_of: Callable[[np.ndarray], float],
) -> dict[str, float]:
    r"""The regrets of ``best_of_best_rides`` and ``best_of_all_rides`` for ``record``'s passenger.

    Args:
        record: The run (its ``regret[0]`` is the DM's best ride's).
        earlier: The runs whose answers were its sources.
        best_rides: ``k x d`` the earlier passengers' best rides.
        regret_of: The passenger's regret of a ride (``d``).

    Returns:
        Both ceilings' regrets.
    """
    dm_best = float(record["regret"][0])
    rides = {tuple(ride) for run in earlier for ride in run["winners"] + run["losers"]}
    return {
        "best_of_best_rides": min([dm_best, *(regret_of(ride) for ride in best_rides)]),
        "best_of_all_rides": min([dm_best, *(regret_of(np.asarray(ride)) for ride in sorted(rides))]),
    }


def regret_of(setup: Any, optimum: float) -> Callable[[np.ndarray], float]:
    r"""The passenger's regret of a ride (``d``) against ``optimum``, by this machine's utility."""
    return lambda ride: float(optimum - setup.passenger.utility(np.asarray(ride)))


def summarize(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    r"""Median and geometric mean of each kind's ratio from the 5th passenger on, and every
    extreme passenger's ratios."""
    random = [r for r in rows if r["order"].startswith("order")]
    return {
        "from_fifth_passenger": {
            kind: {str(a): _median_and_orders([r["ratio"][kind][str(a)] for r in random]) for a in REPORTED}
            for kind in KINDS
        },
        "extreme_after_interior": {r["passenger"]: r["ratio"] for r in rows if r["order"] == "after-interior"},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--folder", type=Path, required=True, help="a bench_population.py output of one course")
    parser.add_argument("--course", required=True, choices=sorted(COURSES))
    parser.add_argument("--cache", default="pkpbo-cache")
    args = parser.parse_args()
    torch.set_num_threads(1)
    warnings.filterwarnings("ignore")
    sticks = json.loads((args.folder / "yardsticks.json").read_text())
    read = [json.loads(p.read_text()) for p in sorted((args.folder / "runs" / "population_rank").glob("*.json"))]
    runs = [_measured(r, args.course, sticks) for r in read]
    default = {
        r["passenger"]: _measured(r, args.course, sticks)
        for r in (json.loads(p.read_text()) for p in sorted((args.folder / "runs" / "dm_only_default").glob("*.json")))
    }
    setups: dict[str, Any] = {}
    rows = []
    for record in tqdm([r for r in runs if counted(r)], desc=f"ceiling {args.course}"):
        name = record["passenger"]
        style, trial = name.split("~")
        if name not in setups:
            setups[name] = setup_of(args.course, Passenger(style, int(trial)), Path(args.cache))
        setup = setups[name]
        earlier = earlier_runs(record, runs)
        sources = {run["passenger"]: _source(run) for run in earlier}
        builder = ModelBuilder(setup.config.pbo_settings(int(trial), SOURCE_METHOD), setup.prior, sources)
        found = ceilings(
            record,
            earlier,
            builder.source_best_rides().numpy(),
            regret_of(setup, sticks[name]),
        )
        regrets = {"recommendation": None, **found}
        floor = REGRET_FLOOR_SHARE * max(record["uncomfortable_threshold"], 1e-12)
        ratio = {
            kind: {
                str(a): _ratio(record["regret"][a] if value is None else value, default[name]["regret"][a], floor)
                for a in REPORTED
            }
            for kind, value in regrets.items()
        }
        rows.append({"order": record["order"], "position": record["position"], "passenger": name, "ratio": ratio})
    out = {
        "course": args.course,
        "runs": len(rows),
        **summarize(rows),
        "command": f"python benchmarks/population_ceiling.py --folder {_relative(args.folder)} --course {args.course}",
    }
    (args.folder / "ceiling.json").write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out["from_fifth_passenger"], indent=2))


if __name__ == "__main__":
    main()
