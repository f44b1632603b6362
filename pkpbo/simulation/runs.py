r"""One trial of one method: PK-PBO, standard PBO or GLISp, logged as tidy rows.

Every row is one planner evaluation (a queried ride) or one recommendation:
``method, passenger, trial, iteration, evaluation, kind (query | recommendation |
recommendation:<rule>), side (a | b), won, utility, theta_0..theta_4``; ``passenger`` is
the setup's :attr:`~pkpbo.simulation.setup.StudyConfig.passenger_name`. The
``recommendation`` rows are the method's own rule; a PBO run logs every rule of
:data:`~botorch_pkpbo.recommendation.RECOMMENDATION_RULES` beside it at the same
answers (the rides asked do not depend on the rule). Regret is derived later from the utilities
(:mod:`pkpbo.simulation.report`) against the passenger's searched optimum.

Diagnostics on every query row (NaN where a method has no such thing, e.g. GLISp's
kernel): ``face_share`` (share of the ride's free coordinates on a face of the box),
``nearest_distance`` (unit-cube distance to the nearest ride asked before this pair),
``repeat`` (that distance below :data:`REPEAT_DISTANCE`), and of the model that chose
the pair (:meth:`~botorch_pkpbo.loop.PBOLoop.diagnostics`): ``outputscale``,
``lengthscale_<i>``, ``beta``, ``selected_model``, ``acquisition_value``.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from botorch_pkpbo.loop import PBOLoop
from botorch_pkpbo.methods import METHOD_ALIASES, METHODS
from botorch_pkpbo.recommendation import RECOMMENDATION_RULES
from pkpbo.pipeline import require_extra

#: Study methods that run through :class:`~botorch_pkpbo.loop.PBOLoop`: name -> settings preset
#: (``None``: standard PBO, no prior).
PBO_METHODS: dict[str, str | None] = {**{name: name for name in (*METHODS, *METHOD_ALIASES)}, "standard_pbo": None}
#: The ``kind`` of a row that logs a recommendation rule, before the rule's name.
RULE_KIND = "recommendation:"
#: A ride closer than this (unit cube, Euclidean) to an earlier one repeats it.
REPEAT_DISTANCE = 1e-3
#: A coordinate within this share of the box width from a bound lies on a face.
FACE_TOLERANCE = 1e-6


def add_ride_diagnostics(table: pd.DataFrame, lower: np.ndarray, upper: np.ndarray) -> pd.DataFrame:
    r"""``face_share``, ``nearest_distance`` and ``repeat`` of every query row.

    Args:
        table: Rows of one trial; queries carry ``theta_<free dim>`` columns.
        lower: Lower bounds of the free dimensions.
        upper: Upper bounds of the free dimensions.

    Returns:
        ``table`` with the three columns (NaN / False on recommendation rows).
    """
    free = [c for c in table.columns if c.startswith("free_")]
    unit = (table[free].to_numpy() - lower) / (upper - lower)
    on_face = (unit <= FACE_TOLERANCE) | (unit >= 1 - FACE_TOLERANCE)
    queries = (table.kind == "query").to_numpy()
    iterations = table.iteration.to_numpy()
    face, nearest = np.full(len(table), np.nan), np.full(len(table), np.nan)
    for i in np.flatnonzero(queries):
        face[i] = on_face[i].mean()
        earlier = queries & (iterations < iterations[i])
        if earlier.any():
            nearest[i] = float(np.min(np.linalg.norm(unit[earlier] - unit[i], axis=1)))
    return table.assign(
        face_share=face, nearest_distance=nearest, repeat=np.nan_to_num(nearest, nan=np.inf) < REPEAT_DISTANCE
    ).drop(columns=free)


def _row(setup, method, trial, iteration, evaluation, kind, side, won, theta):
    full = setup.space.full(theta)
    row = {
        "method": method,
        "passenger": setup.config.passenger_name,
        "trial": trial,
        "iteration": iteration,
        "evaluation": evaluation,
        "kind": kind,
        "side": side,
        "won": won,
        "utility": float(setup.passenger.utility(theta)),
    }
    row.update({f"theta_{i}": value for i, value in enumerate(full)})
    row.update({f"free_{i}": value for i, value in enumerate(np.asarray(theta, dtype=np.float64).reshape(-1))})
    return row


def _rule_rows(setup, method, trial, iteration, evaluation, loop: PBOLoop) -> list[dict[str, Any]]:
    r"""One row per recommendation rule, ``kind = "recommendation:<rule>"`` (the rides
    asked do not depend on them)."""
    return [
        _row(setup, method, trial, iteration, evaluation, f"{RULE_KIND}{rule}", "", False, loop.recommend(rule)[0])
        for rule in RECOMMENDATION_RULES
    ]


def reset_passenger(setup, trial: int) -> None:
    r"""Every method's trial ``k`` meets the same passenger: the answer noise restarts from one seed."""
    setup.passenger.rng = np.random.default_rng([setup.config.seed, trial])


def run_pbo(
    setup, method: str, trial: int, preset: str | None, progress: bool = True, **overrides: object
) -> pd.DataFrame:
    r"""``iterations`` queries of the passenger by a :class:`PBOLoop`.

    Args:
        setup: The study setup.
        method: Name written into the rows.
        trial: Trial index (seeds the loop and the passenger's noise).
        preset: A :data:`botorch_pkpbo.methods.METHODS` name, or ``None`` for standard
            PBO (no prior; the paper preset's EUBO pair).
        progress: Show a progress bar.
        **overrides: Further :class:`~botorch_pkpbo.settings.PBOSettings` fields.

    Returns:
        Tidy rows: two queries and one recommendation per iteration, plus the
        recommendation before the first answer for prior-informed methods.
    """
    settings = setup.config.pbo_settings(trial, preset or "pk_pbo_paper", **overrides)
    loop = PBOLoop(settings, prior=setup.prior if preset is not None else None)
    reset_passenger(setup, trial)
    rows: list[dict[str, Any]] = []
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", module="botorch")  # PairwiseGP's fit retries, NumericalWarning
        warnings.filterwarnings("ignore", module="linear_operator")
        if preset is not None:  # what a session would hand over before any answer
            rows.append(_row(setup, method, trial, 0, 0, "recommendation", "", False, loop.best()[0]))
            rows += _rule_rows(setup, method, trial, 0, 0, loop)
        for it in tqdm(
            range(1, setup.config.iterations + 1), desc=f"{method} trial {trial}", leave=False, disable=not progress
        ):
            a, b = loop.ask()
            chosen_with = loop.diagnostics()
            a_wins = bool(setup.passenger.prefer(a, b))
            loop.tell("a" if a_wins else "b")
            rows.append({**_row(setup, method, trial, it, 2 * it - 1, "query", "a", a_wins, a), **chosen_with})
            rows.append({**_row(setup, method, trial, it, 2 * it, "query", "b", not a_wins, b), **chosen_with})
            recommendation, _ = loop.best()
            rows.append(_row(setup, method, trial, it, 2 * it, "recommendation", "", False, recommendation))
            rows += _rule_rows(setup, method, trial, it, 2 * it, loop)
    table = add_ride_diagnostics(pd.DataFrame(rows), *setup.space.bounds)
    table["wall_time_s"] = time.perf_counter() - start
    return table


def run_glisp(setup, trial: int, progress: bool = True) -> pd.DataFrame:
    r"""GLISp (Bemporad and Piga, 2021): each new theta against the best so far, with the
    same budget of planner evaluations as ``iterations`` PBO pairs."""
    require_extra("glis", "bench", "the GLISp baseline")  # glis==2.0.2 with pyDOE==0.3.8, pyswarm==0.6
    from glis.solvers import GLISp

    cfg = setup.config
    reset_passenger(setup, trial)
    np.random.seed(1000 * cfg.seed + trial)  # GLISp's initial design uses NumPy's global generator
    lower, upper = setup.space.bounds
    evaluations = 2 * cfg.iterations
    seen: dict[bytes, int] = {}
    recommended: set[int] = set()
    rows: list[dict[str, Any]] = []
    start = time.perf_counter()
    bar = tqdm(total=evaluations, desc=f"glisp trial {trial}", leave=False, disable=not progress)

    def record(theta: np.ndarray) -> None:
        key = np.asarray(theta, dtype=np.float64).tobytes()
        if key not in seen and len(seen) < evaluations:
            seen[key] = len(rows)
            evaluation = len(seen)
            rows.append(_row(setup, "glisp", trial, (evaluation + 1) // 2, evaluation, "query", "", False, theta))
            bar.update()

    def preference(x: np.ndarray, y: np.ndarray) -> int:
        record(y)
        record(x)
        x_wins = bool(setup.passenger.prefer(x, y))
        for theta, won in ((x, x_wins), (y, not x_wins)):
            key = np.asarray(theta, dtype=np.float64).tobytes()
            if key in seen:
                rows[seen[key]]["won"] = won  # whether it won its latest comparison
        n_evaluations = len(seen)
        if n_evaluations % 2 == 0 and n_evaluations // 2 not in recommended:
            # GLISp hands over the winner of its latest comparison (its incumbent)
            recommended.add(n_evaluations // 2)
            rows.append(
                _row(
                    setup,
                    "glisp",
                    trial,
                    n_evaluations // 2,
                    n_evaluations,
                    "recommendation",
                    "",
                    False,
                    x if x_wins else y,
                )
            )
        return -1 if x_wins else 1

    solver = GLISp(bounds=(lower, upper), n_initial_random=2 * len(lower), display=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        solver.solve(preference, max_prefs=evaluations - 1)
    bar.close()
    table = add_ride_diagnostics(pd.DataFrame(rows), lower, upper)
    table["wall_time_s"] = time.perf_counter() - start
    return table
