r"""Solvers of the planner's problems, kept apart from the problem definitions.

A problem (:class:`planner.ocp.lap_ocp.LapOCP`, :class:`planner.ocp.horizon_ocp.HorizonOCP`) says what
is optimized: variables, cost, constraints, bounds. An :class:`NLPSolver` says how: a
CasADi ``nlpsol`` built from a problem's NLP with one solver's options, as
``AcadosOcp`` and ``AcadosOcpSolver`` are kept apart in acados.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from planner.settings import SOLVERS

Array = npt.NDArray[np.float64]

#: The full lap (and the base of the other Ipopt settings). ``barrier_tol_factor = 100``
#: (Ipopt: 10) would solve the cold lap in 29 instead of 31 median iterations, 0.88-0.95x
#: the time over the 132 benchmark thetas, but it moves laps by up to 1.4e-6, and that
#: was enough to change the committed scorecard's runs from their second answer on
#: (``loo-brisk-none``, all 5 trials of ``pk_pbo``), so it is not used. ``tol = 1e-6``
#: (0.87x) moves laps by 2e-5.
#: :class:`planner.ocp.lap_planner.LapPlanner` replaces MUMPS by :mod:`planner.ocp.linear_solver`'s
#: LDL^T where it compiles (the same iterates up to rounding).
IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.linear_solver": "mumps",
    "ipopt.tol": 1e-8,
    "ipopt.max_iter": 1000,
}
#: FATROP on receding-horizon windows. At ``tol = 1e-7`` FATROP reached the solution
#: of some windows (primal infeasibility 1e-13, dual 5e-8) and then, short of its
#: complementarity tolerance, its inertia correction regularized the Hessian by up to
#: 1e2-1e5 and it crawled for 80-1000 iterations before giving up (status 1): 7-18%
#: of the windows, 50 ms each with the Ipopt re-solve, which made FATROP 3.8x slower
#: than Ipopt on closed-loop laps. At ``tol = 1e-5`` (Ipopt's windows: 1e-7) 2 of 1912
#: recorded windows fail, and closed-loop laps agree with Ipopt's to 2e-5 in lap time
#: and 6 mm/s in speed. ``mu_init = 1e-4`` suits a window started from the shifted
#: previous one (FATROP takes no multipliers), and ``max_iter`` bounds what a failing
#: window costs before Ipopt re-solves it.
FATROP_OPTIONS = {
    "print_time": False,
    "fatrop": {"print_level": 0, "tol": 1e-5, "mu_init": 1e-4, "max_iter": 100},
}
#: Receding-horizon windows are warm-started from the shifted previous window, primal and dual.
IPOPT_WINDOW_OPTIONS = {
    **IPOPT_OPTIONS,
    "ipopt.tol": 1e-7,
    "ipopt.warm_start_init_point": "yes",
    "ipopt.mu_init": 1e-5,
    "ipopt.warm_start_bound_push": 1e-8,
    "ipopt.warm_start_mult_bound_push": 1e-8,
    "ipopt.warm_start_slack_bound_push": 1e-8,
}
#: A full lap warm-started from another theta's primal and dual solution: Ipopt's
#: starting barrier ``mu_init`` and its bound pushes, by the distance
#: ``||theta - theta_start||_2`` (decades of the weights) up to which they are used.
#: A near solution needs a small barrier (a large one throws it away), a far one a
#: larger barrier (a small one makes Ipopt crawl along the bounds its active set
#: leaves: 100 median iterations from a grid neighbour at ``mu_init = 1e-6``, 24 at
#: ``1e-2``, against 32 cold). Chosen from a sweep of ``mu_init`` 1e-6 to 1e-2 (bound
#: pushes 1e-9 to 1e-2) over 40 random grid points, each with a neighbour 0.02-1 grid
#: steps away in one weight: each level had the fewest mean iterations over its
#: distances. ``benchmarks/bench_planner.py`` measures the result (``warm_by_distance``).
WARM_BARRIERS: tuple[tuple[float, float, float], ...] = (
    (0.07, 1e-6, 1e-9),
    (0.14, 1e-5, 1e-6),
    (0.27, 1e-4, 1e-4),
    (0.7, 1e-3, 1e-3),
    (math.inf, 1e-2, 1e-2),
)


def warm_barrier(distance: float) -> tuple[float, float]:
    r"""``(mu_init, bound_push)`` of :data:`WARM_BARRIERS` for a warm start ``distance`` away.

    Args:
        distance: ``||theta - theta_start||_2``, non-negative.

    Returns:
        Ipopt's starting barrier and the push of the warm start off its bounds.
    """
    if not distance >= 0:
        raise ValueError(f"a warm start's distance must be non-negative, got {distance}.")
    return next((mu, push) for limit, mu, push in WARM_BARRIERS if distance <= limit)


def ipopt_warm_options(mu_init: float, bound_push: float) -> dict[str, Any]:
    r"""Ipopt's options for a full lap started from a solution's primal and dual values.

    Args:
        mu_init: The starting barrier.
        bound_push: How far the start is pushed off its bounds (primal, multipliers
            and slacks; absolute and relative).

    Returns:
        :data:`IPOPT_OPTIONS` with Ipopt's warm start on.
    """
    push = {
        f"ipopt.warm_start_{name}": bound_push
        for name in ("bound_push", "mult_bound_push", "slack_bound_push", "bound_frac", "slack_bound_frac")
    }
    return {**IPOPT_OPTIONS, "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": mu_init, **push}


class NLPSolver:
    r"""A CasADi ``nlpsol`` for one NLP, optionally with a fallback solver.

    Args:
        name: Name of the CasADi function.
        nlp: The problem's ``{"x", "p", "f", "g"}`` dict.
        solver: ``"ipopt"`` or ``"fatrop"``.
        options: The solver's options (complete: nothing is merged here).
        fallback: A solver that re-solves a problem this one does not converge on,
            from the same guess; its results carry ``stats["fallback"] = True``. A
            function that returns one builds it on the first failure instead (and
            keeps it).
    """

    def __init__(
        self,
        name: str,
        nlp: dict,
        solver: str,
        options: dict[str, Any],
        fallback: NLPSolver | Callable[[], NLPSolver] | None = None,
    ) -> None:
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; use one of {', '.join(SOLVERS)}.")
        self.name, self.solver_name, self.fallback = name, solver, fallback
        self.function = ca.nlpsol(name, solver, nlp, options)

    def solve(
        self,
        x0: Array,
        p: Array,
        lbx: Array,
        ubx: Array,
        lbg: Array,
        ubg: Array,
        lam_x0: Array | None = None,
        lam_g0: Array | None = None,
    ) -> tuple[dict[str, Array], dict[str, Any]]:
        r"""Solve once.

        Args:
            x0: Initial guess of the decision vector.
            p: Parameters.
            lbx: Lower variable bounds.
            ubx: Upper variable bounds.
            lbg: Lower constraint bounds.
            ubg: Upper constraint bounds.
            lam_x0: Optional initial multipliers of the variable bounds.
            lam_g0: Optional initial multipliers of the constraints (with ``lam_x0``).

        Returns:
            ``(result, stats)``: ``x``, ``f`` (the objective), ``lam_x``, ``lam_g`` as flat
            arrays and the solver's statistics.
        """
        args = {"x0": x0, "p": p, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        if lam_x0 is not None and lam_g0 is not None:
            args.update(lam_x0=lam_x0, lam_g0=lam_g0)
        raw = self.function(**args)
        stats = self.function.stats()
        if not stats["success"] and self.fallback is not None:
            if not isinstance(self.fallback, NLPSolver):
                self.fallback = self.fallback()
            result, stats = self.fallback.solve(**args)
            return result, {**stats, "fallback": True}
        return {key: np.asarray(raw[key]).ravel() for key in ("x", "f", "lam_x", "lam_g")}, stats
