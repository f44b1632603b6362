r"""The receding-horizon problem: ``H`` stages from the vehicle's current state.

Same stage cost, model and constraints as :class:`planner.ocp.LapOCP`, over a window of
``H`` steps ahead of the vehicle, in *staged* form so that a structure-exploiting
solver (FATROP) can use it as well as Ipopt: the state ``x = [q, d, chi, a_x^-, a_y^-,
dt^-]`` carries ``q = v^2`` and the previous step's accelerations (``a_y`` as the
step mean used in the cost) and time step, so the
jerk term ``(a_k - a_k^-)^2 / dt^-`` is a function of stage ``k`` alone and every
constraint is ``x_{k+1} = F(x_k, u_k)`` or a path constraint of one stage. The carried
time step has a positive lower bound: without it FATROP's objective ran to ``-4e9`` at
infeasible iterates. The first jerk is taken against the acceleration applied in the
previous step, so over a closed-loop lap every forward-difference jerk is penalized
once. A terminal bound ``v_H <= v_safe(s_H)`` (:func:`planner.ocp.safe_speed`) keeps
every window recursively feasible: from ``v_safe`` every later bend can be taken.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import numpy.typing as npt

from planner.limits import Limits
from planner.model import SpatialKinematicModel
from planner.ocp import IPOPT_OPTIONS, jerk_cost, stage_cost, weights

Array = npt.NDArray[np.float64]
N_X, N_U = 6, 3  # states q, d, chi, a_x_prev, a_y_prev, dt_prev; inputs a_pos, a_neg, kappa
FATROP_OPTIONS = {"print_time": False, "fatrop": {"print_level": 0, "tol": 1e-7, "mu_init": 1e-3}}
# Windows are warm-started from the shifted previous window, primal and dual.
IPOPT_WINDOW_OPTIONS = {
    **IPOPT_OPTIONS, "ipopt.tol": 1e-7, "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-5,
    "ipopt.warm_start_bound_push": 1e-8, "ipopt.warm_start_mult_bound_push": 1e-8,
    "ipopt.warm_start_slack_bound_push": 1e-8,
}


class HorizonOCP:
    r"""An ``H``-stage window, built once; the track enters as parameters.

    Decision vector ``[x_0, u_0, x_1, u_1, ..., u_{H-1}, x_H]``; parameters ``theta``
    (5) and ``kappa_ref`` at the ``H`` stages. Road bounds, the initial state and the
    terminal speed bound are variable bounds set per window.

    Args:
        horizon: Number of stages ``H``.
        h: Step length (m).
        limits: The limits.
        model: The vehicle model.
        solver: ``"ipopt"`` or ``"fatrop"``.
        solver_options: Options merged over the solver's defaults.
    """

    def __init__(
        self, horizon: int, h: float, limits: Limits = Limits(),
        model: SpatialKinematicModel = SpatialKinematicModel(), solver: str = "ipopt",
        solver_options: dict | None = None,
    ) -> None:
        self.horizon, self.h, self.limits, self.model = horizon, h, limits, model
        self.n_w = horizon * (N_X + N_U) + N_X
        nlp, is_equality = self._nlp()
        self._nlp_definition = nlp
        self.lbg = np.where(is_equality, 0.0, -np.inf)
        self.ubg = np.where(is_equality, 0.0, 1.0)
        if solver == "ipopt":
            options = {**IPOPT_WINDOW_OPTIONS, **(solver_options or {})}
        elif solver == "fatrop":
            options = {**FATROP_OPTIONS, "structure_detection": "auto",
                       "equality": [bool(e) for e in is_equality], **(solver_options or {})}
        else:
            raise ValueError(f"unknown solver {solver!r}; use 'ipopt' or 'fatrop'.")
        self.solver_name = solver
        self.solver = ca.nlpsol("window", solver, nlp, options)

    def _nlp(self) -> tuple[dict, Array]:
        H, m, lim = self.horizon, self.model, self.limits
        w_all = ca.SX.sym("w", self.n_w)
        theta, kr = ca.SX.sym("theta", 5), ca.SX.sym("kappa_ref", H)
        w = weights(theta)
        cost, g, is_equality = 0, [], []
        for k in range(H):
            q, d, chi, ax_prev, ay_prev, dt_prev, a_pos, a_neg, kappa = (
                w_all[self._stage(k) + i] for i in range(N_X + N_U)
            )
            x_next = w_all[self._stage(k + 1):self._stage(k + 1) + N_X]
            a_x, a_y = a_pos - a_neg, m.lateral_acceleration(q, kappa)
            q_next, d_next, chi_next = m.step(q, d, chi, a_x, kappa, kr[k], self.h)
            a_y_step = m.step_lateral_acceleration(q, q_next, kappa)
            dt = self.h * m.time_per_length(q, d, chi, kr[k])
            cost += stage_cost(w, dt, a_pos, a_neg, a_y_step)
            cost += jerk_cost(w, dt_prev, a_x - ax_prev, a_y_step - ay_prev)
            F = ca.vertcat(q_next, d_next, chi_next, a_x, a_y_step, dt)
            g.append(x_next - F)
            is_equality += [True] * N_X
            g.append((a_x / lim.a_x_max) ** 2 + (a_y / lim.a_y_max) ** 2)
            is_equality.append(False)
        nlp = {"x": w_all, "p": ca.vertcat(theta, kr), "f": cost, "g": ca.vertcat(*g)}
        return nlp, np.array(is_equality)

    @staticmethod
    def _stage(k: int) -> int:
        return k * (N_X + N_U)

    def bounds(self, x0: Array, d_min: Array, d_max: Array, v_terminal_max: float) -> tuple[Array, Array]:
        r"""Variable bounds for one window.

        Args:
            x0: Current state ``[q, d, chi, a_x^-, a_y^-, dt^-]`` (fixed).
            d_min: ``H + 1`` lower lateral bounds.
            d_max: ``H + 1`` upper lateral bounds.
            v_terminal_max: Terminal speed bound (m/s).

        Returns:
            ``(lbx, ubx)``.
        """
        lim, H, h = self.limits, self.horizon, self.h
        a_y_big = lim.a_y_max * 2
        dt_low, dt_high = 0.5 * h / lim.v_max, 10 * h / lim.v_min
        lower, upper = np.empty(self.n_w), np.empty(self.n_w)
        for k in range(H + 1):
            i = self._stage(k)
            lower[i:i + N_X] = [lim.v_min**2, d_min[k], -lim.chi_max, -2 * lim.a_x_max, -a_y_big, dt_low]
            upper[i:i + N_X] = [lim.v_max**2, d_max[k], lim.chi_max, 2 * lim.a_x_max, a_y_big, dt_high]
            if k < H:
                lower[i + N_X:i + N_X + N_U] = [0.0, 0.0, -lim.kappa_max]
                upper[i + N_X:i + N_X + N_U] = [lim.a_x_max, lim.a_x_max, lim.kappa_max]
        terminal = np.clip(v_terminal_max, lim.v_min, lim.v_max) ** 2
        upper[self._stage(H)] = terminal
        lower[:N_X] = upper[:N_X] = x0
        return lower, upper

    def solve(
        self, params: Array, lbx: Array, ubx: Array, guess: Array,
        lam_x: Array | None = None, lam_g: Array | None = None,
    ) -> tuple[Array, Array, Array, dict]:
        r"""Solve one window; returns ``(w, lam_x, lam_g, stats)``."""
        args = {"x0": guess, "p": params, "lbx": lbx, "ubx": ubx, "lbg": self.lbg, "ubg": self.ubg}
        if lam_x is not None:
            args.update(lam_x0=lam_x, lam_g0=lam_g)
        result = self.solver(**args)
        stats = self.solver.stats()
        if not stats["success"] and self.solver_name == "fatrop":
            # FATROP stops (status 1) on some windows of the quickest thetas that
            # Ipopt solves; such a window is re-solved by Ipopt from the same guess.
            result, stats = self._fallback()(**args), {**self._fallback().stats(), "fallback": True}
        return (np.asarray(result["x"]).ravel(), np.asarray(result["lam_x"]).ravel(),
                np.asarray(result["lam_g"]).ravel(), stats)

    def _fallback(self) -> ca.Function:
        if not hasattr(self, "_ipopt"):
            self._ipopt = ca.nlpsol("window_ipopt", "ipopt", self._nlp_definition, IPOPT_WINDOW_OPTIONS)
        return self._ipopt

    def shift(self, w: Array) -> Array:
        r"""Shift a window's primal solution one stage ahead (the last stage repeats)."""
        return np.concatenate([w[N_X + N_U:], w[-N_U - N_X:]])

    def shift_constraints(self, lam_g: Array) -> Array:
        r"""Shift constraint multipliers one stage ahead."""
        per_stage = N_X + 1
        return np.concatenate([lam_g[per_stage:], lam_g[-per_stage:]])
