r"""The scorecard's numbers from its runs: medians with intervals, win shares, goals.

Everything here is a function of run tables (one row per query or recommendation,
see :mod:`pkpbo.simulation.runs`) and of the passenger's searched optimum; nothing runs a
planner. Intervals are percentile bootstraps of the median over trials (seeded, so a
summary is reproducible); a method *wins* a trial at ``n`` answers if its simple regret
there is the lowest of the methods compared (ties share the win).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from botorch_pkpbo.methods import DEFAULT_METHOD

#: Bootstrap resamples of the median's interval, and its seed.
BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED = 2000, 0
#: Regret ratios may exceed a goal by this much (rounding of medians).
_SLACK = 1e-9


def median_interval(values: np.ndarray, level: float = 0.9) -> tuple[float, float] | None:
    r"""Percentile-bootstrap ``level`` interval of the median of ``values`` (``None`` if empty).

    Args:
        values: One value per trial (NaN dropped).
        level: Coverage of the interval.

    Returns:
        ``(low, high)``.
    """
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return None
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    medians = np.median(rng.choice(values, size=(BOOTSTRAP_RESAMPLES, values.size)), axis=1)
    tail = 100 * (1 - level) / 2
    return float(np.percentile(medians, tail)), float(np.percentile(medians, 100 - tail))


def win_shares(curves: pd.DataFrame, iteration: int) -> dict[str, float]:
    r"""Each method's share of trials won at ``iteration`` (ties split; trials all methods ran).

    Args:
        curves: ``method, trial, iteration, simple_regret`` rows
            (:func:`pkpbo.simulation.report.simple_regret`).
        iteration: Answers after which the trials are compared.

    Returns:
        ``{method: share}``, shares summing to 1 over the methods (empty if no trial
        was run by every method).
    """
    at = curves[curves.iteration == iteration].pivot_table(index="trial", columns="method", values="simple_regret")
    at = at.dropna()
    if at.empty:
        return {}
    best = at.min(axis=1)
    winners = at.le(best + 1e-9 * best.abs().clip(lower=1.0), axis=0)
    return {m: float((winners[m] / winners.sum(axis=1)).mean()) for m in at.columns}


def challengers(queries: pd.DataFrame) -> pd.DataFrame:
    r"""The challenger of every pair: of its two rides, the one farther from the rides asked before.

    The kept ride of a pair repeats (or lies near) an earlier ride; the challenger is the
    new one. Which side a method puts it on does not matter.

    Args:
        queries: Query rows with ``trial, iteration, nearest_distance, won``; pairs of
            the first answer (no earlier ride) are left out.

    Returns:
        One row per pair: ``trial, iteration, nearest_distance, won``.
    """
    asked = queries.dropna(subset=["nearest_distance"]).reset_index(drop=True)  # rows of many trials repeat labels
    farther = asked.groupby(["trial", "iteration"]).nearest_distance.idxmax()
    return asked.loc[farther.to_numpy(), ["trial", "iteration", "nearest_distance", "won"]]


def diagnostics_summary(queries: pd.DataFrame) -> dict[str, float | None]:
    r"""Face share, repeats, distances and the fitted kernel of one method's queries.

    Args:
        queries: The method's query rows (all trials); diagnostics columns may be
            missing (runs from before they were recorded), giving ``None``.

    Returns:
        ``face_share_after_5`` (mean share of coordinates on a face, rides after answer
        5), ``repeat_share``, ``nearest_distance_median_after_5``,
        ``outputscale_last_median``, ``outputscale_at_bound_share`` (fits within
        1% of the moderate prior's bound 50, or of 200 for the wide one), and the
        challengers' (:func:`challengers`) ``challenger_distance_median_after_5`` and
        ``challenger_win_share_after_5`` (``None`` for runs whose rides have no
        side, whose winner is not recorded).
    """

    def mean_of(column: str, rows: pd.DataFrame, how: str = "mean") -> float | None:
        if column not in rows or rows[column].isna().all():
            return None
        return float(getattr(rows[column].astype(float), how)())

    later = queries[queries.iteration > 5]
    last = queries[queries.iteration == queries.iteration.max()]
    out = {
        "face_share_after_5": mean_of("face_share", later),
        "repeat_share": mean_of("repeat", queries),
        "nearest_distance_median_after_5": mean_of("nearest_distance", later, "median"),
        "outputscale_last_median": mean_of("outputscale", last, "median"),
        "outputscale_at_bound_share": None,
        "challenger_distance_median_after_5": None,
        "challenger_win_share_after_5": None,
    }
    if {"nearest_distance", "won"} <= set(later.columns) and later.nearest_distance.notna().any():
        challenged = challengers(later)
        out["challenger_distance_median_after_5"] = float(challenged.nearest_distance.median())
        # a pair's winner is recorded where its rides have sides (GLISp's runs name none)
        if "side" not in later or later.side.isin(["a", "b"]).any():
            out["challenger_win_share_after_5"] = float(challenged.won.astype(bool).mean())
    if "outputscale" in queries and queries.outputscale.notna().any():
        scale = queries.outputscale.dropna()
        out["outputscale_at_bound_share"] = float(((scale > 0.99 * 50) & (scale < 50.01) | (scale > 0.99 * 200)).mean())
    return out


def best_baseline(methods: dict, key: str, i: int, baselines: tuple[str, ...]) -> tuple[str, float] | None:
    r"""``(name, value)`` of the lowest median ``key`` at ``i`` answers among ``baselines``."""
    values = [
        (b, methods[b][key][i])
        for b in baselines
        if b in methods and i < len(methods[b][key]) and methods[b][key][i] is not None
    ]
    return min(values, key=lambda bv: bv[1]) if values else None


def goals(
    case: dict, baselines: tuple[str, ...], interior: bool, method: str = DEFAULT_METHOD
) -> list[tuple[str, bool, str]]:
    r"""The keep-learning issue's goals for one case: ``(goal, met, numbers)``.

    Args:
        case: A ``scorecard.json`` case entry.
        baselines: Methods whose best (per budget) is the reference.
        interior: Whether the passenger is interior (tighter goals, headline).
        method: The method judged.

    Returns:
        One entry per goal that the case's runs can decide.
    """
    m = case["methods"]
    if method not in m:
        return []
    out: list[tuple[str, bool, str]] = []

    def against(key: str, label: str, i: int, factor: float) -> None:
        mine = m[method][key]
        reference = best_baseline(m, key, i, baselines)
        if i >= len(mine) or mine[i] is None or reference is None:
            return
        name, best = reference
        ratio = mine[i] / best if best > 0 else (1.0 if mine[i] <= 0 else float("inf"))
        out.append(
            (
                f"{label} @{i} <= {factor:g}x best baseline",
                mine[i] <= factor * best + _SLACK,
                f"{mine[i]:.4g} vs {best:.4g} ({name}, {ratio:.2f}x)",
            )
        )

    simple = (
        [(1, 1.0), (5, 1.0), (10, 1.0), (20, 1.0), (30, 1.1), (50, 1.1)]
        if interior
        else [(10, 1.25), (20, 1.25), (30, 1.25), (50, 1.25)]
    )
    for i, factor in simple:
        against("simple_regret_median", "simple regret", i, factor)
    for i in (10, 20):
        against("recommendation_regret_median", "recommendation regret", i, 1.0 if interior else 1.25)
    curve = m[method]["simple_regret_median"]
    reference = best_baseline(m, "simple_regret_median", 20, baselines)
    if len(curve) > 20 and curve[20] is not None and curve[5] is not None and reference is not None:
        behind = curve[20] > reference[1] + _SLACK
        out.append(
            (
                "no stall: behind the best baseline @20 => regret @20 < @5",
                (not behind) or curve[20] < curve[5],
                f"@5 {curve[5]:.4g}, @20 {curve[20]:.4g}, best baseline @20 {reference[1]:.4g}",
            )
        )
    if interior and "standard_pbo" in m and len(curve) > 10 and curve[10] is not None:
        std = [v for v in m["standard_pbo"]["simple_regret_median"] if v is not None]
        if std:
            out.append(
                (
                    "headline: @10 <= standard PBO @last",
                    curve[10] <= std[-1] + _SLACK,
                    f"{curve[10]:.4g} vs {std[-1]:.4g}",
                )
            )
    consistency = one_passenger_goal(case)
    return out + ([consistency] if consistency is not None else [])


def one_passenger_goal(case: dict) -> tuple[str, bool, str] | None:
    r"""The goal "one passenger" of a ``scorecard.json`` case, ``(goal, met, numbers)``:
    every ride's utility one number in all runs (``None`` where the case did not record it)."""
    consistency = case.get("passenger_consistency")
    if consistency is None:
        return None
    return (
        "one passenger: every ride's utility is one number in all runs",
        consistency["rides_with_two_utilities"] == 0,
        f"{consistency['rides_with_two_utilities']} of {consistency['rides']} rides with two utilities "
        f"(largest spread {consistency['largest_spread']:.4g})",
    )


def one_passenger(queries: pd.DataFrame, theta_columns: list[str], rtol: float = 1e-6) -> dict[str, float]:
    r"""Whether every run of a case met the same passenger: a ride (theta) asked in several
    runs must have one utility. Runs made on two caches whose driver models differ do not,
    and their regrets are then not comparable.

    Args:
        queries: The case's query rows (``utility`` and the theta columns).
        theta_columns: The theta columns.
        rtol: Relative tolerance of "the same utility": the planner's solve tolerance,
            as two rides whose thetas agree to 9 decimals are grouped as one but may
            be solved apart (8.7e-7 on a utility of about -300 was seen).

    Returns:
        ``rides`` (distinct thetas), ``rides_with_two_utilities`` and ``largest_spread``.
    """
    keyed = queries.assign(**{c: queries[c].round(9) for c in theta_columns})
    per_ride = keyed.groupby(theta_columns).utility.agg(["min", "max"])
    spread = per_ride["max"] - per_ride["min"]
    inconsistent = spread > rtol * (1.0 + per_ride.abs().max(axis=1))
    return {
        "rides": int(len(spread)),
        "rides_with_two_utilities": int(inconsistent.sum()),
        "largest_spread": float(spread.max()) if len(spread) else 0.0,
    }


def one_optimum_per_passenger(cases: list[dict]) -> list[tuple[str, bool, str]]:
    r"""The goal "one optimum per passenger and track": every case that meets a passenger
    measures regret against the same ``best_utility`` (with distinct passengers, each
    person of a style against their own, from the case's ``passengers``)."""
    by_style: dict[tuple[str, str], dict[str, set[float]]] = {}
    for case in cases:
        people = by_style.setdefault((case["track"], case["passenger"]), {})
        fingerprints = (case.get("passengers") or {}).values() if case.get("distinct_passengers") else ()
        for fingerprint in fingerprints:
            people.setdefault(str(fingerprint["passenger"]), set()).add(float(fingerprint["best_utility"]))
        if not fingerprints:
            people.setdefault(case["passenger"], set()).add(case["best_utility"])
    goals = []
    for (track, style), people in by_style.items():
        if len(people) == 1:
            values = next(iter(people.values()))
            numbers = ", ".join(f"{v:.6g}" for v in sorted(values))
            goals.append((f"one optimum for {style} on {track}", len(values) == 1, numbers))
        else:
            several = sorted(person for person, values in people.items() if len(values) > 1)
            numbers = f"{len(people)} passengers" + (f"; several optima: {', '.join(several)}" if several else "")
            goals.append((f"one optimum for each {style} passenger on {track}", not several, numbers))
    return goals
