r"""Why the prior's first ride can be worse than a random one: the opening, case by case.

For each scorecard case on each course, the passenger's regret at the virtual DM's best
grid point (the first ride of ``pk_pbo`` and ``pibo_pbo``) beside the regret of the
grid's rides (what a uniformly drawn grid ride gives: its quantiles), the DM best's
percentile among them, and the regret at the DM's ten best grid points (where the
prior-informed model looks next). Reads only cached setups (grid utilities, searched
optimum)::

    python benchmarks/opening.py --cache pkpbo-cache --out benchmarks/results/opening.json
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from pkpbo.study.scorecard import cases
from pkpbo.study.setup import StudyConfig, build_setup

#: Course name -> the scorecard folder whose ``base_config.json`` is used.
COURSES = {"handling": "benchmarks/results/screening/handling", "polar": "benchmarks/results/screening/polar"}


def opening(setup) -> dict[str, float]:
    r"""The regret of the DM's best grid ride and of the grid's rides for one setup."""
    regret = setup.best_utility - np.asarray(setup.grid_utilities, dtype=np.float64)
    dm = np.asarray(setup.prior.utilities, dtype=np.float64)
    order = np.argsort(-dm)
    first = float(regret[order[0]])
    return {
        "dm_best_regret": first,
        "dm_best_percentile": float(100.0 * np.mean(regret < first)),
        "grid_regret_q10": float(np.quantile(regret, 0.1)),
        "grid_regret_median": float(np.median(regret)),
        "grid_regret_q90": float(np.quantile(regret, 0.9)),
        "dm_top10_regret_median": float(np.median(regret[order[:10]])),
        "dm_top10_regret_min": float(np.min(regret[order[:10]])),
        "passenger_best_dm_rank": int(np.argsort(order)[int(np.argmin(regret))]) + 1,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cache", type=Path, default=Path("pkpbo-cache"))
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/opening.json"))
    parser.add_argument("--cases", default="", help="comma-separated noise-free case names (default: all)")
    args = parser.parse_args()
    wanted = set(filter(None, args.cases.split(",")))
    rows = []
    for course, folder in COURSES.items():
        base = StudyConfig(**json.loads((Path(folder) / "base_config.json").read_text()))
        for case in cases():
            if case.noise != "none" or (wanted and case.name not in wanted):
                continue
            config = replace(base, passenger_style=case.passenger, dm_styles=list(case.dm_styles))
            setup = build_setup(config, workers=1, cache=args.cache)
            rows.append({"course": course, "case": case.name, **opening(setup)})
            print(json.dumps(rows[-1]))
    args.out.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
