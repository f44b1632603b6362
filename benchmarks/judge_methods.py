r"""Judge methods on the scorecards of both courses by the ride-a-passenger-keeps goals.

For every scorecard folder, case and method given, each goal of the issue "the ride a
passenger keeps" that the runs decide (:mod:`pkpbo.study.ride_goals`).

Writes one row per course, case, method and goal (CSV) and prints the misses per method::

    python benchmarks/judge_methods.py benchmarks/results/screening/handling benchmarks/results/screening/polar \
        --methods pk_pbo,pk_pbo_fade,pk_pbo_bma,pk_pbo_paper --out benchmarks/results/screening/methods.csv
"""

from __future__ import annotations

import json
from pathlib import Path

from judge_rules import judged_goals

from pkpbo.study.ride_goals import ride_goals


def goal_rows(folder: Path, methods: list[str]) -> list[dict]:
    r"""One row per case, method and goal of the scorecard in ``folder``."""
    scorecard = json.loads((folder / "scorecard.json").read_text())
    rows = []
    for case in scorecard["cases"]:
        for method in methods:
            for goal in ride_goals(case, method):
                rows.append(
                    {
                        "course": folder.name,
                        "case": f"{case['study']}-{case['passenger']}-{case['noise']}",
                        "method": method,
                        "goal": goal.name,
                        "value": goal.value,
                        "reference": goal.reference,
                        "against": goal.against,
                        "met": goal.met,
                    }
                )
    return rows


def main() -> None:
    rows = judged_goals(__doc__.split("\n\n")[0], goal_rows)
    misses = rows.groupby(["method", "course"]).missed.agg(["sum", "count"]).unstack()
    print(misses.to_string())


if __name__ == "__main__":
    main()
