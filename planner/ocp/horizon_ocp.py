r"""The receding-horizon problem: ``H`` stages from the vehicle's current state.

Same stage cost, model and constraints as :class:`planner.ocp.lap_ocp.LapOCP`, over a window of
``H`` steps ahead of the vehicle, in *staged* form so that a structure-exploiting
solver (FATROP) can use it as well as Ipopt: the state ``x = [q, d, chi, a_x^-, a_y^-,
dt^-]`` carries ``q = v^2`` and the previous step's accelerations (``a_y`` as the
step mean used in the cost) and time step, so the
jerk term ``(a_k - a_k^-)^2 / dt^-`` is a function of stage ``k`` alone and every
constraint is ``x_{k+1} = F(x_k, u_k)`` or a path constraint of one stage. The carried
time step has a positive lower bound: without it FATROP's objective ran to ``-4e9`` at
infeasible iterates. The first jerk is taken against the acceleration applied in the
previous step, so over a closed-loop lap every forward-difference jerk is penalized
once. A terminal bound ``v_H <= v_safe(s_H)`` (:func:`planner.ocp.lap_ocp.safe_speed`) keeps
every window recursively feasible: from ``v_safe`` every later bend can be taken.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import numpy.typing as npt

from planner.ocp.constraints import friction_ellipse, node_bounds
from planner.ocp.lap_ocp import jerk_cost, stage_cost, weights
from planner.ocp.limits import N_WEIGHTS, Limits
from planner.ocp.model import SpatialKinematicModel

Array = npt.NDArray[np.float64]
#: Stage states: ``q = v^2``, ``d``, ``chi`` and the previous step's accelerations and time step.
STATES = ("q", "d", "chi", "a_x_prev", "a_y_prev", "dt_prev")
#: Stage inputs.
INPUTS = ("a_pos", "a_neg", "kappa")
N_X, N_U = len(STATES), len(INPUTS)


class HorizonOCP:
    r"""An ``H``-stage window, built once; the track enters as parameters.

    The problem only (variables, cost, constraints, bounds, shifts);
    :class:`planner.ocp.solver.NLPSolver` solves it. Decision vector
    ``[x_0, u_0, x_1, u_1, ..., u_{H-1}, x_H]`` with states :data:`STATES` and
    inputs :data:`INPUTS`; parameters ``theta`` and ``kappa_ref`` at the ``H``
    stages. Road bounds, the initial state and the terminal speed bound are
    variable bounds set per window.

    Args:
        horizon: Number of stages ``H``.
        h: Step length (m).
        limits: The limits.
        model: The vehicle model.
    """

    def __init__(
        self,
        horizon: int,
        h: float,
        limits: Limits = Limits(),
        model: SpatialKinematicModel = SpatialKinematicModel(),
    ) -> None:
        self.horizon, self.h, self.limits, self.model = horizon, h, limits, model
        self.n_w = horizon * (N_X + N_U) + N_X
        self.nlp, self.is_equality = self._nlp()
        self.lbg = np.where(self.is_equality, 0.0, -np.inf)
        self.ubg = np.where(self.is_equality, 0.0, 1.0)
        self._fixed_lower, self._fixed_upper = self._fixed_bounds()
        self._d_index = np.array([self._stage(k) + STATES.index("d") for k in range(horizon + 1)])

    def _nlp(self) -> tuple[dict, Array]:
        H, m = self.horizon, self.model
        w_all = ca.SX.sym("w", self.n_w)
        theta, kr = ca.SX.sym("theta", N_WEIGHTS), ca.SX.sym("kappa_ref", H)
        w = weights(theta)
        cost, g, is_equality = ca.SX(0), [], []
        for k in range(H):
            x, u = self.stage(w_all, k)
            x_next = w_all[self._stage(k + 1) : self._stage(k + 1) + N_X]
            a_x, a_y = u["a_pos"] - u["a_neg"], m.lateral_acceleration(x["q"], u["kappa"])
            q_next, d_next, chi_next = m.step(x["q"], x["d"], x["chi"], a_x, u["kappa"], kr[k], self.h)
            a_y_step = m.step_lateral_acceleration(x["q"], q_next, u["kappa"])
            dt = self.h * m.time_per_length(x["q"], x["d"], x["chi"], kr[k])
            cost += stage_cost(w, dt, u["a_pos"], u["a_neg"], a_y_step)
            cost += jerk_cost(w, x["dt_prev"], a_x - x["a_x_prev"], a_y_step - x["a_y_prev"])
            F = ca.vertcat(q_next, d_next, chi_next, a_x, a_y_step, dt)
            g.append(x_next - F)
            is_equality += [True] * N_X
            g.append(friction_ellipse(a_x, a_y, self.limits))
            is_equality.append(False)
        nlp = {"x": w_all, "p": ca.vertcat(theta, kr), "f": cost, "g": ca.vertcat(*g)}
        return nlp, np.array(is_equality)

    @staticmethod
    def _stage(k: int) -> int:
        return k * (N_X + N_U)

    def stage(self, w: Array | ca.SX, k: int) -> tuple[dict, dict]:
        r"""Stage ``k``'s states and inputs of a decision vector, by name.

        Args:
            w: The decision vector (numbers or CasADi symbols).
            k: Stage index, ``0 <= k < H``.

        Returns:
            ``(states, inputs)``: ``name -> value`` for :data:`STATES` and :data:`INPUTS`.
        """
        i = self._stage(k)
        states = {name: w[i + j] for j, name in enumerate(STATES)}
        inputs = {name: w[i + N_X + j] for j, name in enumerate(INPUTS)}
        return states, inputs

    def state_vector(self, w: Array, k: int) -> Array:
        r"""The state of stage ``k`` as an array ordered as :data:`STATES`."""
        return np.asarray(w[self._stage(k) : self._stage(k) + N_X])

    def bounds(self, x0: Array, d_min: Array, d_max: Array, v_terminal_max: float) -> tuple[Array, Array]:
        r"""Variable bounds for one window.

        Args:
            x0: Current state ordered as :data:`STATES` (fixed).
            d_min: ``H + 1`` lower lateral bounds.
            d_max: ``H + 1`` upper lateral bounds.
            v_terminal_max: Terminal speed bound (m/s).

        Returns:
            ``(lbx, ubx)``.
        """
        lower, upper = self._fixed_lower.copy(), self._fixed_upper.copy()
        lower[self._d_index], upper[self._d_index] = d_min, d_max
        upper[self._stage(self.horizon)] = np.clip(v_terminal_max, self.limits.v_min, self.limits.v_max) ** 2
        lower[:N_X] = upper[:N_X] = x0
        return lower, upper

    def _fixed_bounds(self) -> tuple[Array, Array]:
        r"""The bounds that are the same in every window (all but ``d``, ``x_0`` and ``v_H``)."""
        lim, H, h = self.limits, self.horizon, self.h
        shared = node_bounds(lim)
        carried = {  # the carried previous-step values are only loosely bounded
            "a_x_prev": (-2 * lim.a_x_max, 2 * lim.a_x_max),
            "a_y_prev": (-2 * lim.a_y_max, 2 * lim.a_y_max),
            "dt_prev": (0.5 * h / lim.v_max, 10 * h / lim.v_min),
        }
        state_bounds = np.array([{**shared, **carried, "d": (-np.inf, np.inf)}[name] for name in STATES]).T
        input_bounds = np.array([shared[name] for name in INPUTS]).T
        stage = np.hstack([state_bounds, input_bounds])
        lower = np.concatenate([np.tile(stage[0], H), state_bounds[0]])
        upper = np.concatenate([np.tile(stage[1], H), state_bounds[1]])
        return lower, upper

    def shift(self, w: Array) -> Array:
        r"""Shift a window's primal solution one stage ahead (the last stage repeats)."""
        return np.concatenate([w[N_X + N_U :], w[-N_U - N_X :]])

    def shift_constraints(self, lam_g: Array) -> Array:
        r"""Shift constraint multipliers one stage ahead."""
        per_stage = N_X + 1
        return np.concatenate([lam_g[per_stage:], lam_g[-per_stage:]])
