r"""Judge methods on the scorecards of both courses by the ride-a-passenger-keeps goals.

For every scorecard folder, case and method given, each goal of the issue "the ride a
passenger keeps" that the runs decide (medians over trials; the best baseline is the
best of ``standard_pbo``, ``glisp`` and ``pibo_pbo`` at that budget; a method's
recommendation is its own rule's):

* recommendation: interior passengers (``smooth``, ``brisk``, ``sporty``) at most 1.0x
  the best baseline's after 5, 10, 20 answers; the others at most 1.25x after 10, 20, 30;
* never far from what was asked: at most 1.2x the method's own simple regret after 10,
  20, 30 answers noise-free, 1.5x noisy;
* simple regret: interior at most 1.0x the best baseline after 1, 5, 10, 20 answers and
  1.1x after 30; the others 1.25x after 10, 20, 30;
* a wrong prior costs little: the misleading prior, noisy, recommends at most 1.5x
  standard PBO's after 10 answers and 1.25x after 20 and 30;
* better than the paper: recommendation at most ``pk_pbo_paper``'s after 5, 10, 20, 30;
* headline: interior, the recommendation after 10 answers at most standard PBO's after 30;
* no stall: behind the best baseline after 20 answers => simple regret at 20 below that at 5.

Writes one row per course, case, method and goal (CSV) and prints the misses per method::

    python benchmarks/judge_methods.py benchmarks/results/screening/handling benchmarks/results/screening/polar \
        --methods pk_pbo,pk_pbo_fade,pk_pbo_bma,pk_pbo_paper --out benchmarks/results/screening/methods.csv
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from judge_rules import judged_goals

from pkpbo.study.scorecard_report import INTERIOR

BASELINES = ("standard_pbo", "glisp", "pibo_pbo")
SIMPLE, RECOMMENDED = "simple_regret_median", "recommendation_regret_median"


def value(case: dict, method: str, key: str, i: int) -> float | None:
    r"""The median ``key`` of ``method`` after ``i`` answers (``None`` if not run)."""
    curve = case["methods"].get(method, {}).get(key) or []
    return curve[i] if i < len(curve) else None


def best_baseline(case: dict, key: str, i: int) -> float | None:
    r"""The lowest median ``key`` of the baselines after ``i`` answers."""
    values = [v for m in BASELINES if (v := value(case, m, key, i)) is not None]
    return min(values) if values else None


def case_goals(case: dict, method: str) -> list[tuple[str, float | None, float | None, float]]:
    r"""``(goal, value, reference, limit)`` of ``method`` in ``case``: met if ``value <= limit * reference``."""
    interior = case["study"] == "loo" and case["passenger"] in INTERIOR
    noisy = case["noise"] != "none"

    def of(other: str) -> Callable[[str, int], float | None]:
        return lambda key, i: value(case, other, key, i)

    def best(key: str, i: int) -> float | None:
        return best_baseline(case, key, i)

    near = 1.5 if noisy else 1.2
    rec = [(5, 1.0), (10, 1.0), (20, 1.0)] if interior else [(10, 1.25), (20, 1.25), (30, 1.25)]
    simple = [(1, 1.0), (5, 1.0), (10, 1.0), (20, 1.0), (30, 1.1)] if interior else [(10, 1.25), (20, 1.25), (30, 1.25)]
    # (label, (budget, limit) pairs, the method's curve, the reference, the reference's curve)
    specs = [
        ("rec <= {}x best baseline", rec, RECOMMENDED, best, RECOMMENDED),
        ("rec <= {}x own simple", [(i, near) for i in (10, 20, 30)], RECOMMENDED, of(method), SIMPLE),
        ("simple <= {}x best baseline", simple, SIMPLE, best, SIMPLE),
    ]
    if case["study"] == "misleading" and noisy:
        wrong = [(10, 1.5), (20, 1.25), (30, 1.25)]
        specs.append(("rec <= {}x standard PBO", wrong, RECOMMENDED, of("standard_pbo"), RECOMMENDED))
    if method != "pk_pbo_paper":
        specs.append(
            ("rec <= {}x paper", [(i, 1.0) for i in (5, 10, 20, 30)], RECOMMENDED, of("pk_pbo_paper"), RECOMMENDED)
        )
    mine = of(method)
    out = [
        (f"{label.format(limit)} @{i}", mine(key, i), reference(reference_key, i), limit)
        for label, limits, key, reference, reference_key in specs
        for i, limit in limits
    ]
    if interior:
        headline = (
            "headline: rec @10 <= standard PBO rec @30",
            mine(RECOMMENDED, 10),
            of("standard_pbo")(RECOMMENDED, 30),
        )
        out.append((*headline, 1.0))
    s5, s20, b20 = mine(SIMPLE, 5), mine(SIMPLE, 20), best(SIMPLE, 20)
    if s5 is not None and s20 is not None and b20 is not None:
        stalled = s20 > b20 and not s20 < s5
        out.append(("no stall @20", 1.0 if stalled else 0.0, 0.0, 1.0))
    return [g for g in out if g[1] is not None and g[2] is not None]


def goal_rows(folder: Path, methods: list[str]) -> list[dict]:
    r"""One row per case, method and goal of the scorecard in ``folder``."""
    scorecard = json.loads((folder / "scorecard.json").read_text())
    rows = []
    for case in scorecard["cases"]:
        for method in methods:
            for name, mine, reference, limit in case_goals(case, method):
                rows.append(
                    {
                        "course": folder.name,
                        "case": f"{case['study']}-{case['passenger']}-{case['noise']}",
                        "method": method,
                        "goal": name,
                        "value": mine,
                        "reference": reference,
                        "met": mine is not None and reference is not None and mine <= limit * reference,
                    }
                )
    return rows


def main() -> None:
    rows = judged_goals(__doc__.split("\n\n")[0], goal_rows)
    misses = rows.groupby(["method", "course"]).missed.agg(["sum", "count"]).unstack()
    print(misses.to_string())


if __name__ == "__main__":
    main()
