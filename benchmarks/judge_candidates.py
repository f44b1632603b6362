r"""Shortfalls of the keep-learning goals for each candidate method of a scorecard, each
judged in turn against the same baselines (:func:`pkpbo.study.scorecard.goals`).

Reads ``scorecard.json`` (written by ``pkpbo scorecard``); prints one line per method:
the shortfalls over all cases, then per case. No planner run.

Run: ``python benchmarks/judge_candidates.py benchmarks/results/scorecard pk_pbo_r2 pk_pbo_refine pk_pbo_refine10``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pkpbo.study.scorecard import goals


def shortfalls(scorecard: dict, method: str) -> tuple[int, int, dict[str, int]]:
    r"""``(missed, judged, {case: missed})`` of ``method`` over the scorecard's cases."""
    missed = judged = 0
    per_case = {}
    for case in scorecard["cases"]:
        if method not in case["methods"]:
            continue
        results = [met for _, met, _ in goals(case, judged=method) if met is not None]
        per_case[f"{case['study']}-{case['passenger']}-{case['noise']}"] = results.count(False)
        missed += results.count(False)
        judged += len(results)
    return missed, judged, per_case


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path, help="a scorecard's results folder")
    parser.add_argument("methods", nargs="+")
    args = parser.parse_args(argv)
    scorecard = json.loads((args.folder / "scorecard.json").read_text())
    for method in args.methods:
        missed, judged, per_case = shortfalls(scorecard, method)
        cases = ", ".join(f"{case} {n}" for case, n in per_case.items())
        print(f"{method}: {missed} shortfalls of {judged} goals ({cases})")


if __name__ == "__main__":
    main()
