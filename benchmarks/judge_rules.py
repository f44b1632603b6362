r"""Judge the recommendation rules on the scorecards of both courses (the screening protocol's verdict).

For every scorecard folder given, every case and every rule a method logged, the
recommendation goals of the ride-a-passenger-keeps issue:

* against the best baseline's recommendation (the lowest median of ``standard_pbo``,
  ``glisp``, ``pibo_pbo``): interior passengers (``smooth``, ``brisk``, ``sporty``) at
  most 1.0x after 5, 10 and 20 answers; the others at most 1.25x after 10, 20 and 30;
* never far from what was asked: at most 1.2x the method's own simple regret after 10,
  20 and 30 answers noise-free, 1.5x noisy.

Writes one row per course, case, method, rule and goal (CSV) and prints the misses per
method and rule, both courses together::

    python benchmarks/judge_rules.py benchmarks/results/screening/handling benchmarks/results/screening/polar \
        --methods pk_pbo,pk_pbo_paper --out benchmarks/results/screening/rules.csv
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from pkpbo.study.ride_goals import is_interior
from pkpbo.study.scorecard_report import best_baseline_recommendation


def goal_rows(folder: Path, methods: list[str]) -> list[dict]:
    r"""One row per case, method, rule and goal of the scorecard in ``folder``."""
    scorecard = json.loads((folder / "scorecard.json").read_text())
    rows = []
    for case in scorecard["cases"]:
        interior = is_interior(case)
        budgets = (5, 10, 20) if interior else (10, 20, 30)
        limit = 1.0 if interior else 1.25
        near = 1.2 if case["noise"] == "none" else 1.5
        for method in methods:
            m = case["methods"].get(method)
            if m is None:
                continue
            for rule, r in (m.get("recommendation_rules") or {}).items():
                for i in budgets:
                    mine, best = r["regret_median"][i], best_baseline_recommendation(case, i)
                    rows.append(
                        goal(folder.name, case, method, rule, f"rec <= {limit}x best baseline @{i}", mine, best, limit)
                    )
                for i in (10, 20, 30):
                    simple = m["simple_regret_median"][i]
                    rows.append(
                        goal(
                            folder.name,
                            case,
                            method,
                            rule,
                            f"rec <= {near}x own simple @{i}",
                            r["regret_median"][i],
                            simple,
                            near,
                        )
                    )
    return rows


def goal(course: str, case: dict, method: str, rule: str, name: str, value, reference, limit: float) -> dict:
    met = value is not None and reference is not None and value <= limit * reference
    return {
        "course": course,
        "case": f"{case['study']}-{case['passenger']}-{case['noise']}",
        "method": method,
        "rule": rule,
        "goal": name,
        "value": value,
        "reference": reference,
        "met": bool(met),
    }


def judged_goals(description: str, rows_of: Callable[[Path, list[str]], list[dict]]) -> pd.DataFrame:
    r"""The command line of a judge: the goal rows of the scorecard folders and methods
    given (``rows_of(folder, methods)``), written to ``--out`` if asked, with a ``missed`` column."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("folders", nargs="+", type=Path)
    parser.add_argument("--methods", default="pk_pbo,pk_pbo_paper")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    rows = pd.DataFrame([row for folder in args.folders for row in rows_of(folder, args.methods.split(","))])
    if args.out:
        rows.to_csv(args.out, index=False)
    return rows.assign(missed=~rows.met)


def main() -> None:
    rows = judged_goals(__doc__.split("\n\n")[0], goal_rows)
    misses = rows.groupby(["method", "rule"]).missed.agg(["sum", "count"])
    print(misses.rename(columns={"sum": "missed", "count": "goals"}).sort_values("missed").to_string())


if __name__ == "__main__":
    main()
