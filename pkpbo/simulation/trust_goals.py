r"""The goals of "trust the prior exactly as far as this passenger's answers do", per course.

Decided from one course's ``scorecard.json`` cases (medians over distinct passengers;
the best baseline is the best of standard PBO, GLISp and piBO-PBO):

* overall: the geometric mean over all cases of the recommendation regret over the best
  baseline's (:mod:`pkpbo.simulation.baseline_ratio`) at most 0.7 after 5 and 10 answers and
  0.9 after 20 and 30;
* interior passengers (``smooth``, ``brisk``, ``sporty``): that ratio at most 0.5 after
  5 and 10 answers;
* extreme passengers and the misleading prior: the recommendation at most 1.5x
  standard PBO's after 10 answers and 1.25x after 20 and 30, in every case;
* headline: an interior passenger's recommendation after 10 answers at most standard
  PBO's after 30;
* never far from what was asked: the recommendation at most 1.2x the method's own
  simple regret after 10, 20, 30 answers noise-free, 1.5x noisy;
* comfort: the share of uncomfortable rides asked (median over cases) at most the
  paper's method's and at most 0.5x standard PBO's;
* distinct passengers: no two trials of a case share a passenger;
* cost: the median wall time of a trial at most 1.5x ``pibo_pbo``'s.

A goal is decided only where the runs give both of its numbers.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from pkpbo.simulation.baseline_ratio import geometric_mean_ratio
from pkpbo.simulation.ride_goals import RECOMMENDED, SIMPLE, RideGoal, is_interior, median

#: ``(budgets, limit)`` of the overall and the interior geometric-mean goals.
OVERALL = (((5, 10), 0.7), ((20, 30), 0.9))
INTERIOR_LIMIT = 0.5
#: ``(answers, limit)`` of the extreme passengers' goals against standard PBO.
EXTREME = ((10, 1.5), (20, 1.25), (30, 1.25))


def _name(case: dict) -> str:
    return f"{case['study']} {case['passenger']} {case['noise']}"


def _ratio_goals(cases: list[dict], method: str, label: str, limits: tuple) -> list[RideGoal]:
    goals = []
    for budgets, limit in limits:
        for i in budgets:
            result = geometric_mean_ratio(cases, method, i)
            if result is None:
                continue
            ratio, ci = float(cast(float, result["ratio"])), cast("list[float] | None", result["ci"])
            detail = f"{ratio:.3g}" + (f" [{ci[0]:.3g}, {ci[1]:.3g}]" if ci else "") + f" over {result['cases']} cases"
            goals.append(RideGoal(f"{label} <= {limit}x best baseline @{i}", ratio, 1.0, limit, "", detail))
    return goals


def _case_goals(case: dict, method: str) -> list[RideGoal]:
    goals = []
    noisy = case["noise"] != "none"
    for i in (10, 20, 30):
        rec, simple = median(case, method, RECOMMENDED, i), median(case, method, SIMPLE, i)
        if rec is not None and simple is not None:
            limit = 1.5 if noisy else 1.2
            goals.append(RideGoal(f"{_name(case)}: rec <= {limit}x own simple @{i}", rec, simple, limit, "own simple"))
    if not is_interior(case):
        for i, limit in EXTREME:
            rec, standard = median(case, method, RECOMMENDED, i), median(case, "standard_pbo", RECOMMENDED, i)
            if rec is not None and standard is not None:
                goals.append(
                    RideGoal(f"{_name(case)}: rec <= {limit}x standard PBO @{i}", rec, standard, limit, "standard_pbo")
                )
    else:
        rec, standard = median(case, method, RECOMMENDED, 10), median(case, "standard_pbo", RECOMMENDED, 30)
        if rec is not None and standard is not None:
            goals.append(
                RideGoal(f"{_name(case)}: headline rec @10 <= standard PBO @30", rec, standard, 1.0, "standard_pbo @30")
            )
    people = [str(f.get("grid_utilities_sha256")) for f in (case.get("passengers") or {}).values()]
    if people:
        shared = len(people) - len(set(people))
        detail = f"{len(people)} trials, {len(set(people))} passengers"
        goals.append(RideGoal(f"{_name(case)}: distinct passengers", float(shared), 0.0, 1.0, "", detail))
    return goals


def _median_over(cases: list[dict], method: str, key: str) -> float | None:
    values = [c["methods"][method][key] for c in cases if method in c["methods"]]
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def _course_goals(cases: list[dict], method: str) -> list[RideGoal]:
    goals = []
    comfort = _median_over(cases, method, "uncomfortable_share")
    for other, limit in (("pk_pbo_paper", 1.0), ("standard_pbo", 0.5)):
        reference = _median_over(cases, other, "uncomfortable_share")
        if comfort is not None and reference is not None:
            goals.append(RideGoal(f"uncomfortable share <= {limit}x {other}", comfort, reference, limit, other))
    own, pibo = (_median_over(cases, m, "wall_time_per_trial_median_s") for m in (method, "pibo_pbo"))
    if own is not None and pibo is not None:
        goals.append(RideGoal("wall time of a trial <= 1.5x pibo_pbo", own, pibo, 1.5, "pibo_pbo"))
    return goals


def trust_goals(cases: list[dict], method: str) -> list[RideGoal]:
    r"""Every goal (see the module docstring) one course's cases decide for ``method``.

    Args:
        cases: The ``scorecard.json`` cases of one course (with per-trial regrets).
        method: The judged method.

    Returns:
        The decided goals, the course's first, then case by case.
    """
    interior = [c for c in cases if is_interior(c)]
    goals = _ratio_goals(cases, method, "all cases", OVERALL)
    goals += _ratio_goals(interior, method, "interior", (((5, 10), INTERIOR_LIMIT),))
    goals += _course_goals(cases, method)
    for case in cases:
        goals += _case_goals(case, method)
    return goals
