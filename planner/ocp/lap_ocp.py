r"""The parameterized optimal control problems, built once with ``theta`` as a parameter.

Stage cost ``dt_k + w^T phi_k dt_k`` with ``w = 10**theta`` and
``phi = [a_x,pos^2, a_x,neg^2, a_y^2, j_x^2, j_y^2]`` [Theiner2025prior]_; in the cost
``a_y`` is the step's mean lateral acceleration
(:meth:`planner.ocp.model.SpatialKinematicModel.step_lateral_acceleration`), in the
friction ellipse the node value ``v_k^2 kappa_k``. The
longitudinal acceleration is split as ``a_x = a_pos - a_neg`` with both ``>= 0``, so
the cost is smooth (a ``fmax`` kink made Ipopt take 600-1000 iterations at some
corners). Jerks are forward differences ``j_k = (a_{k+1} - a_k) / dt_k``, so
``j^2 dt = (a_{k+1} - a_k)^2 / dt``.

Constraints: dynamics (:mod:`planner.ocp.model`), friction ellipse
``(a_x / a_x,max)^2 + (a_y / a_y,max)^2 <= 1``, ``v_min <= v <= v_max``, road bounds
intersected with ``kappa_ref d <= 1 - margin``, ``|chi| <= chi_max``,
``|kappa| <= kappa_max``, ``0 <= a_pos, a_neg <= a_x,max``.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from typing import TypeVar

import casadi as ca
import numpy as np
import numpy.typing as npt

from planner.ocp.constraints import NODE_VARIABLES, friction_ellipse, node_bounds
from planner.ocp.limits import N_WEIGHTS, Limits
from planner.ocp.model import SpatialKinematicModel
from planner.track import Track, TrackError

Array = npt.NDArray[np.float64]
N_VARS = len(NODE_VARIABLES)


@dataclass(frozen=True)
class Grid:
    r"""The spatial grid of an OCP and the track data on it."""

    s: Array
    h: float
    kappa_ref: Array
    d_min: Array
    d_max: Array


def make_grid(track: Track, step_m: float, limits: Limits, n_extra: int = 0) -> Grid:
    r"""Equal steps of about ``step_m`` around the track, with tightened lateral bounds.

    Args:
        track: The track.
        step_m: Desired step (m); the actual step divides the lap length evenly.
        limits: For the singularity margin.
        n_extra: Extra nodes past the lap end (for receding horizons that wrap).

    Returns:
        The grid of ``N + n_extra`` nodes (``N`` per lap).
    """
    if not (math.isfinite(step_m) and 0 < step_m <= track.length_m / 10):
        raise ValueError(f"step_m must lie in (0, {track.length_m / 10:.1f}] m, got {step_m}.")
    n = int(round(track.length_m / step_m))
    h = track.length_m / n
    s = np.asarray(np.arange(n + n_extra) * h, dtype=np.float64)
    kappa_ref = track.kappa_ref(s)
    d_min, d_max = track.d_bounds(s)
    limit = (1 - limits.singularity_margin) / np.where(kappa_ref == 0, np.inf, kappa_ref)
    d_max = np.where(kappa_ref > 0, np.minimum(d_max, limit), d_max)
    d_min = np.where(kappa_ref < 0, np.maximum(d_min, limit), d_min)
    if np.any(d_min >= d_max):
        k = int(np.argmax(d_min >= d_max))
        raise TrackError(
            f"no admissible lateral position at s = {s[k]:.1f} m (road bounds and the "
            "curvature singularity margin leave no room)."
        )
    return Grid(s=s, h=h, kappa_ref=kappa_ref, d_min=d_min, d_max=d_max)


def safe_speed(grid: Grid, limits: Limits, brake_share: float = 1.0) -> Array:
    r"""Highest speed per node from which every later bend can still be taken.

    The bend limit ``sqrt(a_y,max / |kappa_ref|)`` (capped at ``v_max``) is propagated
    backwards with ``brake_share * a_x,max`` of braking, twice around the loop so
    the lap end sees the start's bends.

    Args:
        grid: The grid (one lap).
        limits: Acceleration and speed limits.
        brake_share: Share of the braking limit used.

    Returns:
        ``N`` speeds (m/s).
    """
    bend = np.sqrt(limits.a_y_max / np.maximum(np.abs(grid.kappa_ref), 1e-9))
    v = np.minimum(bend, limits.v_max)
    n = v.size
    for k in range(2 * n - 1, -1, -1):
        nxt = v[(k + 1) % n]
        v[k % n] = min(v[k % n], math.sqrt(nxt**2 + 2 * brake_share * limits.a_x_max * grid.h))
    return v


def speed_profile_guess(grid: Grid, limits: Limits) -> Array:
    r"""A feasible periodic initial guess: quasi-steady speeds at 60% lateral and 50%
    longitudinal use of the limits, driven on the reference path.

    Args:
        grid: The lap grid.
        limits: The limits.

    Returns:
        A ``6 x N`` array ``[q = v^2, d, chi, a_pos, a_neg, kappa]``.
    """
    reduced = Limits(**{**limits.__dict__, "a_y_max": 0.6 * limits.a_y_max})
    v = 0.98 * safe_speed(grid, reduced, brake_share=0.5)
    n = v.size
    for k in range(2 * n):  # forward pass: acceleration limit
        prev = v[(k - 1) % n]
        v[k % n] = min(v[k % n], math.sqrt(prev**2 + 2 * 0.5 * limits.a_x_max * grid.h))
    a_x = (np.roll(v, -1) ** 2 - v**2) / (2 * grid.h)
    guess = dict.fromkeys(NODE_VARIABLES, np.zeros(n))
    guess.update(
        q=np.maximum(v, limits.v_min) ** 2, a_pos=np.maximum(a_x, 0), a_neg=np.maximum(-a_x, 0), kappa=grid.kappa_ref
    )
    return np.stack([guess[name] for name in NODE_VARIABLES])


def stage_cost(w: ca.SX, dt: ca.SX, a_pos: ca.SX, a_neg: ca.SX, a_y: ca.SX) -> ca.SX:
    r"""Time plus the acceleration features: ``dt (1 + w0 a_pos^2 + w1 a_neg^2 + w2 a_y^2)``."""
    return dt * (1 + w[0] * a_pos**2 + w[1] * a_neg**2 + w[2] * a_y**2)


def jerk_cost(w: ca.SX, dt: ca.SX, delta_a_x: ca.SX, delta_a_y: ca.SX) -> ca.SX:
    r"""``w3 j_x^2 dt + w4 j_y^2 dt`` with ``j = delta_a / dt``."""
    return (w[3] * delta_a_x**2 + w[4] * delta_a_y**2) / dt


def weights(theta: ca.SX) -> ca.SX:
    r"""``w = 10**theta``."""
    return ca.exp(math.log(10.0) * theta)


def lap_node_function(model: SpatialKinematicModel, limits: Limits) -> ca.Function:
    r"""One node's share of the lap NLP: its stage cost and its constraints.

    The lap NLP is the sum of these terms over the nodes, node ``k`` coupled only to
    node ``k + 1`` (``N`` is node ``0``). Jerks are forward differences, and ``a_y`` in
    the cost is the step mean, whose ``q_{k+1}`` is the Euler step's (so the next
    node's ``a_y`` needs that node's variables and curvature only).

    Returns:
        ``lap_node(z, kappa_ref, h, theta) -> (cost, g)``: ``z`` the ``2 x 6`` variables
        of nodes ``k`` and ``k + 1`` stacked (rows :data:`NODE_VARIABLES`), ``kappa_ref``
        their two reference curvatures, ``h`` the step; ``g`` holds the dynamics residuals
        of ``q, d, chi`` (``= 0``) and the friction ellipse (``<= 1``).
    """
    z = ca.SX.sym("z", 2 * N_VARS)
    kappa_ref, h, theta = ca.SX.sym("kappa_ref", 2), ca.SX.sym("h"), ca.SX.sym("theta", N_WEIGHTS)
    w = weights(theta)
    here, after = z[:N_VARS], z[N_VARS:]

    def step(node: ca.SX, kr: ca.SX) -> tuple[ca.SX, ca.SX, tuple[ca.SX, ca.SX, ca.SX]]:
        q, d, chi, a_pos, a_neg, kappa = (node[i] for i in range(N_VARS))
        a_x = a_pos - a_neg
        predicted = model.step(q, d, chi, a_x, kappa, kr, h)
        return a_x, model.step_lateral_acceleration(q, predicted[0], kappa), predicted

    a_x, a_y_step, predicted = step(here, kappa_ref[0])
    a_x_next, a_y_step_next, _ = step(after, kappa_ref[1])
    q, d, chi, a_pos, a_neg, kappa = (here[i] for i in range(N_VARS))
    dt = h * model.time_per_length(q, d, chi, kappa_ref[0])
    cost = stage_cost(w, dt, a_pos, a_neg, a_y_step) + jerk_cost(w, dt, a_x_next - a_x, a_y_step_next - a_y_step)
    dynamics = [after[i] - predicted[i] for i in range(3)]
    friction = friction_ellipse(a_x, model.lateral_acceleration(q, kappa), limits)
    return ca.Function(
        "lap_node",
        [z, kappa_ref, h, theta],
        [cost, ca.vertcat(*dynamics, friction)],
        ["z", "kappa_ref", "h", "theta"],
        ["cost", "g"],
    )


Symbolic = TypeVar("Symbolic", ca.SX, ca.MX)


def with_successor(X: Symbolic) -> Symbolic:
    r"""``2 * 6 x N``: each node's variables stacked on its successor's (node ``N`` is ``0``),
    the ``z`` of :func:`lap_node_function` for every node."""
    return ca.vertcat(X, ca.horzcat(X[:, 1:], X[:, :1]))


def _fingerprint(*arrays: Array) -> str:
    digest = hashlib.sha256()
    for array in arrays:
        digest.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
    return digest.hexdigest()[:16]


class LapOCP:
    r"""A full lap as one periodic NLP over ``N`` nodes (node ``N`` is node ``0``).

    The problem only: variables (a ``6 x N`` matrix, rows :data:`NODE_VARIABLES`),
    cost, constraints, bounds and the initial guess; :class:`planner.ocp.solver.NLPSolver`
    solves it.

    Args:
        track: The track.
        step_m: Spatial step (m).
        limits: The limits.
        model: The vehicle model.
    """

    def __init__(
        self,
        track: Track,
        step_m: float = 5.0,
        limits: Limits = Limits(),
        model: SpatialKinematicModel = SpatialKinematicModel(),
    ) -> None:
        self.track, self.limits, self.model = track, limits, model
        self.grid = make_grid(track, step_m, limits)
        self.n = self.grid.s.size
        self.node_function = lap_node_function(model, limits)
        #: ``2 x N`` reference curvature of each node and of its successor (the node function's input).
        self.node_kappa_ref = np.vstack([self.grid.kappa_ref, np.roll(self.grid.kappa_ref, -1)])
        self.nlp = self._nlp()
        self.lbx, self.ubx = self._variable_bounds()
        self.lbg = np.concatenate([np.zeros(3 * self.n), np.full(self.n, -np.inf)])
        self.ubg = np.concatenate([np.zeros(3 * self.n), np.ones(self.n)])
        self.initial_guess = speed_profile_guess(self.grid, limits)
        #: Identifies the NLP (grid, track bounds, limits): laps of one problem warm-start each other.
        self.fingerprint = _fingerprint(self.grid.s, self.grid.kappa_ref, self.lbx, self.ubx, self.lbg, self.ubg)

    def _nlp(self) -> dict:
        X = ca.SX.sym("X", N_VARS, self.n)
        theta = ca.SX.sym("theta", N_WEIGHTS)
        cost, constraints = self.node_function.map(self.n)(with_successor(X), self.node_kappa_ref, self.grid.h, theta)
        return {"x": ca.vec(X), "p": theta, "f": ca.sum2(cost), "g": ca.vec(constraints.T)}

    def _variable_bounds(self) -> tuple[Array, Array]:
        bounds = {
            name: (np.full(self.n, lo), np.full(self.n, hi)) for name, (lo, hi) in node_bounds(self.limits).items()
        }
        bounds["d"] = (self.grid.d_min, self.grid.d_max)
        lower = np.stack([bounds[name][0] for name in NODE_VARIABLES])
        upper = np.stack([bounds[name][1] for name in NODE_VARIABLES])
        return lower.ravel(order="F"), upper.ravel(order="F")

    def nodes(self, x: Array) -> dict[str, Array]:
        r"""The flat decision vector as ``name -> N`` values (rows :data:`NODE_VARIABLES`)."""
        X = np.asarray(x).reshape(N_VARS, self.n, order="F")
        return dict(zip(NODE_VARIABLES, X))
