r"""A method's recommendation against the best baseline's, over cases and passengers.

Per case and budget the ratio is the method's median recommendation regret over the
lowest median of the baselines (``standard_pbo``, ``glisp``, ``pibo_pbo``); over cases,
the geometric mean of those ratios. Its 90% interval is a bootstrap over passengers:
each replicate draws, in every case, the case's trials with replacement (one draw for
all methods, as every method of a trial meets the same passenger, and for all cases of
one style, as trial ``k`` of each meets person ``k`` of the style) and recomputes the
medians, the ratios and their geometric mean. The best baseline of a case is the one of
lowest median over all its passengers, in every replicate too: the lowest of several
resampled medians is biased low, which put the ratio's replicates above the ratio itself
(0.654 outside its interval [0.676, 1.26] on the built-in course, 5 passengers).

A regret below :data:`REGRET_FLOOR_SHARE` of the case's
``uncomfortable_regret_threshold`` (the regret of the median grid ride) counts as that
floor, so two methods at the optimum have ratio 1 rather than ``0 / 0``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pkpbo.simulation.ride_goals import BASELINES, is_interior

#: Regrets below this share of a case's uncomfortable threshold count as that share.
REGRET_FLOOR_SHARE = 1e-3
#: Bootstrap replicates of the intervals.
BOOTSTRAP_REPLICATES = 2000
RECOMMENDATION = "recommendation_regret_per_trial"


def per_trial(case: dict, method: str, answers: int, key: str = RECOMMENDATION) -> dict[str, float]:
    r"""``{trial: regret}`` of ``method`` after ``answers`` answers in one case (empty if not run)."""
    entry = case["methods"].get(method) or {}
    return dict((entry.get(key) or {}).get(str(answers)) or {})


def _floor(case: dict) -> float:
    return REGRET_FLOOR_SHARE * max(float(case["uncomfortable_regret_threshold"]), 1e-12)


def _case_ratios(
    case: dict, method: str, answers: int, baselines: Sequence[str], draws: np.ndarray | None
) -> np.ndarray | None:
    r"""The case's ratio, or with ``draws`` (``replicates x trials`` positions into the
    shared trials) one ratio per replicate; ``None`` where the method or every baseline
    lacks the trials."""
    values = {m: per_trial(case, m, answers) for m in (method, *baselines)}
    others = [b for b in baselines if values[b]]
    if not values[method] or not others:
        return None
    shared = sorted(set(values[method]).intersection(*(values[b] for b in others)), key=int)
    if not shared:
        return None
    floor = _floor(case)
    table = np.maximum(np.array([[values[m][t] for t in shared] for m in (method, *others)]), floor)
    best = 1 + int(np.argmin(np.median(table[1:], axis=1)))  # the case's best baseline, on all its passengers
    if draws is None:
        return np.array([np.median(table[0]) / np.median(table[best])])
    positions = draws[:, : len(shared)] % len(shared)
    medians = np.median(table[:, positions], axis=2)
    return medians[0] / medians[best]


def geometric_mean_ratio(
    cases: Sequence[dict],
    method: str,
    answers: int,
    baselines: Sequence[str] = BASELINES,
    replicates: int = BOOTSTRAP_REPLICATES,
    level: float = 0.9,
    seed: int = 0,
) -> dict[str, object] | None:
    r"""Geometric mean over ``cases`` of ``method``'s ratio to the best baseline.

    Args:
        cases: ``scorecard.json`` case entries with per-trial regrets.
        method: The method judged.
        answers: The budget (answers given).
        baselines: The methods whose best median is the reference.
        replicates: Bootstrap replicates over passengers (0: no interval).
        level: Coverage of the interval.
        seed: Seed of the bootstrap.

    Returns:
        ``{"ratio", "ci": [low, high] or None, "cases"}``; ``None`` if no case has the
        method and a baseline at ``answers``.
    """
    if method in baselines:
        baselines = [b for b in baselines if b != method] or list(baselines)
    ratios = [r for r in (_case_ratios(c, method, answers, baselines, None) for c in cases) if r is not None]
    if not ratios:
        return None
    ratio = float(np.exp(np.mean(np.log(np.concatenate(ratios)))))
    interval = None
    if replicates > 0:
        rng = np.random.default_rng(seed)
        widest = max(len(per_trial(c, method, answers)) for c in cases)
        # cases of one style share their passengers (trial k is person k in every case of
        # the style): one draw per style, independent draws between styles
        draws = {
            style: rng.integers(0, np.iinfo(np.int32).max, size=(replicates, widest))
            for style in sorted({c["passenger"] for c in cases})
        }
        replicated = [
            r
            for r in (_case_ratios(c, method, answers, baselines, draws[c["passenger"]]) for c in cases)
            if r is not None
        ]
        means = np.exp(np.mean(np.log(np.vstack(replicated)), axis=0))
        tail = (1 - level) / 2
        interval = [float(np.quantile(means, tail)), float(np.quantile(means, 1 - tail))]
    return {"ratio": ratio, "ci": interval, "cases": len(ratios)}


#: The groups of cases the summary reports a geometric mean for.
GROUPS = {
    "all cases": lambda case: True,
    "interior passengers": is_interior,
    "extreme passengers and the misleading prior": lambda case: not is_interior(case),
}


def ratio_table(
    cases: Sequence[dict], methods: Sequence[str], budgets: Sequence[int], baselines: Sequence[str] = BASELINES
) -> list[dict[str, object]]:
    r"""One row per group of :data:`GROUPS`, method and budget: the geometric mean ratio
    with its interval (rows the runs cannot decide are left out)."""
    rows = []
    for group, member in GROUPS.items():
        chosen = [c for c in cases if member(c)]
        for method in methods:
            for answers in budgets:
                result = geometric_mean_ratio(chosen, method, answers, baselines)
                if result is not None:
                    rows.append({"group": group, "method": method, "answers": answers, **result})
    return rows
