r"""The search for a passenger's best ride over the box, the yardstick of every regret.

A study measures each ride's regret against the best utility found here, so the search
must find the grid's best or better, and must not cost more than the runs it serves.
It starts bounded Nelder-Mead from the grid's local maxima (one start per basin the
grid resolves, best first; a grid point is a local maximum if no neighbour one grid
step away along an axis is better), with a first simplex of half a grid step, then
polishes the best point found with a small simplex (a restart, so a simplex that
collapsed early does not end the search).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize

from pkpbo.pipeline import ThetaSpace
from planner.drivers.decision_makers import VirtualDecisionMaker

Array = npt.NDArray[np.float64]

#: Name of the search (part of its cache key: a new search never reads an old result).
OPTIMUM_SEARCH = "grid-maxima-nm-v3"
#: The first simplex of a start, in grid steps; the polishing simplex's.
START_SIMPLEX_STEPS, POLISH_SIMPLEX_STEPS = 0.5, 0.05
#: At most this many polishes (each a restart with a fresh small simplex), until one
#: gains less than :data:`POLISH_GAIN` (relative): a collapsed simplex stalls Nelder-Mead.
POLISHES, POLISH_GAIN = 4, 1e-8


def grid_local_maxima(utilities: npt.ArrayLike, points_per_dim: int) -> npt.NDArray[np.int64]:
    r"""Indices of a full grid's local maxima, best first.

    Args:
        utilities: ``points_per_dim**d`` utilities of :func:`botorch_pkpbo.prior_data.grid`'s
            points (last dimension fastest); non-finite ones are never maxima.
        points_per_dim: Grid points per dimension.

    Returns:
        The indices of the points no axis neighbour beats (ties kept), by utility, best first.
    """
    u = np.asarray(utilities, dtype=np.float64)
    d = round(np.log(u.size) / np.log(points_per_dim)) if u.size > 1 else 1
    if points_per_dim**d != u.size:
        raise ValueError(f"{u.size} utilities are not a full grid of {points_per_dim} points per dimension.")
    cube = np.where(np.isfinite(u), u, -np.inf).reshape((points_per_dim,) * d)
    is_max = np.isfinite(cube)
    for axis in range(d):
        padded = np.pad(cube, [(1, 1) if a == axis else (0, 0) for a in range(d)], constant_values=-np.inf)
        below = np.take(padded, range(0, points_per_dim), axis=axis)
        above = np.take(padded, range(2, points_per_dim + 2), axis=axis)
        is_max &= (cube >= below) & (cube >= above)
    indices = np.flatnonzero(is_max.ravel())
    return indices[np.argsort(-u[indices], kind="stable")]


def search_optimum(
    passenger: VirtualDecisionMaker,
    space: ThetaSpace,
    points: Array,
    utilities: Array,
    starts: int,
    evaluations: int,
) -> tuple[Array, float]:
    r"""``(theta, utility)`` of the best ride found (see the module docstring).

    Args:
        passenger: Its ``utility(theta)`` is maximized (each call a planner solve).
        space: The PBO space (its bounds bound the search).
        points: The ``N x d`` grid points (a full factorial grid).
        utilities: Their ``N`` utilities.
        starts: At most this many local maxima are started from.
        evaluations: Utility evaluations of each Nelder-Mead run (starts and polish).

    Returns:
        The best ``theta`` (``d``) and its utility, never below the grid's best.
    """
    lower, upper = space.bounds
    box = list(zip(lower, upper))
    points_per_dim = int(round(len(points) ** (1.0 / points.shape[1])))
    step = (upper - lower) / (points_per_dim - 1)

    def negative(theta: Array) -> float:
        return -float(passenger.utility(np.clip(theta, lower, upper)))

    def nelder_mead(start: Array, steps: float, budget: int) -> tuple[Array, float]:
        # each vertex a step into the box, so that no vertex is clipped onto another
        direction = np.where(start + steps * step <= upper, 1.0, -1.0)
        simplex = np.vstack([start] + [start + steps * step * direction * e for e in np.eye(len(start))])
        result = minimize(
            negative,
            start,
            method="Nelder-Mead",
            bounds=box,
            options={"maxfev": budget, "xatol": 1e-6, "fatol": 1e-9, "initial_simplex": simplex, "adaptive": True},
        )
        return np.clip(result.x, lower, upper), -float(result.fun)

    finite = np.where(np.isfinite(utilities), utilities, -np.inf)
    best_index = int(np.argmax(finite))
    best_theta, best = points[best_index].copy(), float(finite[best_index])
    for index in grid_local_maxima(finite, points_per_dim)[:starts]:
        theta, value = nelder_mead(points[index], START_SIMPLEX_STEPS, evaluations)
        if value > best:
            best_theta, best = theta, value
    for _ in range(POLISHES):
        theta, value = nelder_mead(best_theta, POLISH_SIMPLEX_STEPS, evaluations // 2)
        gain = value - best
        if gain > 0:
            best_theta, best = theta, value
        if gain <= POLISH_GAIN * max(1.0, abs(best)):
            break
    return best_theta, best
