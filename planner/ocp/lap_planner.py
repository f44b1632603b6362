r"""Driving a lap: one periodic NLP, or closed loop in receding horizon."""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from planner.ocp.compiling import CompileError
from planner.ocp.derivatives import compiled_oracle, lap_derivatives
from planner.ocp.horizon_ocp import HorizonOCP
from planner.ocp.lap_ocp import LapOCP, safe_speed
from planner.ocp.limits import DEFAULT_THETA_BOUNDS, check_theta
from planner.ocp.linear_solver import ldl_options
from planner.ocp.model import SpatialKinematicModel
from planner.ocp.solver import (
    FATROP_OPTIONS,
    IPOPT_OPTIONS,
    IPOPT_WINDOW_OPTIONS,
    NLPSolver,
    ipopt_warm_options,
    warm_barrier,
)
from planner.ocp.trajectory import PlannerError, SolverSolution, Trajectory
from planner.settings import PlannerSettings
from planner.track import Track

Array = npt.NDArray[np.float64]


def _compiled_or_fallback(build: Callable[[], dict], required: bool, fallback: str, stacklevel: int) -> dict:
    r"""``build()`` (solver options of compiled code), or, if it raises
    :class:`~planner.ocp.compiling.CompileError`, ``{}`` with a ``RuntimeWarning`` that says
    what is used instead (``fallback``); the error itself if the compiled code is ``required``."""
    try:
        return build()
    except CompileError as error:
        if required:
            raise
        warnings.warn(f"{fallback}: {error}", RuntimeWarning, stacklevel=stacklevel)
        return {}


class LapPlanner:
    r"""The black box ``theta -> Trajectory`` on one track.

    The lap NLP is built once at construction (``theta`` is a CasADi parameter); a
    receding-horizon problem is built on the first :meth:`closed_loop` call per
    horizon length.

    Args:
        track: The track.
        settings: The planner's settings (step, limits, solvers, derivatives;
            :class:`~planner.settings.PlannerSettings`).
        theta_bounds: ``2 x 5`` box that ``theta`` must lie in.

    Example:
        >>> planner = LapPlanner(Track.handling_course(), PlannerSettings(step_m=10.0))
        >>> lap = planner.solve(np.array([-1.0, -1.0, -1.0, -2.0, -2.0]))
        >>> round(lap.lap_time_s) > 0
        True
    """

    def __init__(
        self,
        track: Track,
        settings: PlannerSettings = PlannerSettings(),
        theta_bounds: Array = DEFAULT_THETA_BOUNDS,
    ) -> None:
        if not isinstance(settings, PlannerSettings):
            raise TypeError(f"settings must be a PlannerSettings, got {type(settings).__name__}.")
        self.track, self.settings = track, settings
        self.step_m, self.limits, self.solver = settings.step_m, settings.limits, settings.solver
        step_m, limits = self.step_m, self.limits
        derivatives, linear_solver = settings.derivatives, settings.linear_solver
        self.theta_bounds = np.asarray(theta_bounds, dtype=np.float64)
        self.model = SpatialKinematicModel()
        self.lap_ocp = LapOCP(track, step_m, limits, self.model)
        self._derivatives_asked = derivatives
        self._derivative_options = self._lap_derivatives(derivatives)
        #: ``"compiled"`` or ``"symbolic"``: how this planner's lap derivatives are evaluated.
        self.derivatives = "compiled" if self._derivative_options else "symbolic"
        self._ldl_options = self._ldl(linear_solver)
        #: ``"ldl"`` or ``"mumps"``: how this planner's Ipopt factorizes its KKT systems.
        self.linear_solver = "ldl" if self._ldl_options else "mumps"
        self.lap_solver = self._ipopt("lap", self.lap_ocp.nlp, {**IPOPT_OPTIONS, **self._derivative_options})
        self._lap_warm_solvers: dict[tuple[float, float], NLPSolver] = {}  # by barrier, built on first use
        self.grid = self.lap_ocp.grid
        self._horizons: dict[int, tuple[HorizonOCP, NLPSolver]] = {}

    def solve(
        self, theta: npt.ArrayLike, allow_failure: bool = False, warm_start: Trajectory | None = None
    ) -> Trajectory:
        r"""Plan a full lap as one periodic NLP.

        Args:
            theta: The 5 weight exponents (inside ``theta_bounds``).
            allow_failure: Return a failed result (``success=False``) instead of
                raising :class:`PlannerError`.
            warm_start: A lap this planner solved before, of any theta: its primal and
                dual solution start Ipopt, with a starting barrier that grows with the
                distance to its theta (:data:`~planner.ocp.solver.WARM_BARRIERS`). If the
                warm solve does not converge, the lap is solved cold. A lap of another
                track, step or limits is refused (``ValueError``). It gives the cold lap
                (lap times within about 1e-5) unless it ends in another local optimum
                (seen once in 2500 grid neighbours). Measured on the built-in course, a
                start 0.02 grid steps away takes about 0.3x the cold time, one a grid
                step (a factor 10 in one weight) away about 0.8x
                (``benchmarks/bench_planner.py``, ``warm_by_distance``).

        Returns:
            The lap (``warm_started`` tells whether the warm start was used).
        """
        theta = check_theta(theta, self.theta_bounds)
        start = time.perf_counter()
        ocp = self.lap_ocp
        result = stats = None
        if warm_start is not None:
            previous = self._check_warm_start(warm_start)
            barrier = warm_barrier(float(np.linalg.norm(theta - warm_start.theta)))
            result, stats = self._warm_solver(barrier).solve(
                previous.x, theta, ocp.lbx, ocp.ubx, ocp.lbg, ocp.ubg, previous.lam_x, previous.lam_g
            )
        warm = stats is not None and bool(stats["success"])
        if not warm:
            # From the same guess every time, so that a cold lap depends on theta only.
            result, stats = self.lap_solver.solve(
                ocp.initial_guess.ravel(order="F"), theta, ocp.lbx, ocp.ubx, ocp.lbg, ocp.ubg
            )
        elapsed = time.perf_counter() - start
        assert result is not None and stats is not None  # set by the warm or the cold solve
        x = ocp.nodes(result["x"])
        trajectory = Trajectory.from_nodes(
            self.grid.s,
            np.sqrt(x["q"]),
            x["d"],
            x["chi"],
            x["a_pos"] - x["a_neg"],
            x["kappa"],
            self.grid.kappa_ref,
            self.grid.h,
            theta=theta,
            status=stats["return_status"],
            success=bool(stats["success"]),
            iterations=int(stats["iter_count"]),
            solve_time_s=elapsed,
            solution=SolverSolution(result["x"], result["lam_x"], result["lam_g"], ocp.fingerprint),
            warm_started=warm,
        )
        return self._checked(trajectory, allow_failure)

    def _warm_solver(self, barrier: tuple[float, float]) -> NLPSolver:
        if barrier not in self._lap_warm_solvers:
            self._lap_warm_solvers[barrier] = self._ipopt(
                f"lap_warm_{len(self._lap_warm_solvers)}",
                self.lap_ocp.nlp,
                {**ipopt_warm_options(*barrier), **self._derivative_options},
            )
        return self._lap_warm_solvers[barrier]

    def _ipopt(self, name: str, nlp: dict, options: dict) -> NLPSolver:
        r"""Ipopt with this planner's factorization; with ``"ldl"``, MUMPS (built on the
        first need) re-solves what does not converge."""

        def mumps() -> NLPSolver:
            return NLPSolver(name, nlp, "ipopt", options)

        if not self._ldl_options:
            return mumps()
        return NLPSolver(name, nlp, "ipopt", {**options, **self._ldl_options}, fallback=mumps)

    def _ldl(self, linear_solver: str) -> dict:
        if linear_solver == "mumps":
            return {}
        return _compiled_or_fallback(
            ldl_options, linear_solver == "ldl", "Ipopt's KKT systems are factorized with MUMPS (slower)", stacklevel=4
        )

    def _window_derivatives(self, solver: NLPSolver) -> dict:
        r"""A window solver's derivatives compiled (:func:`planner.ocp.derivatives.compiled_oracle`),
        if this planner compiles its derivatives; ``{}`` for CasADi's virtual machine."""
        if self.derivatives == "symbolic":
            return {}
        return _compiled_or_fallback(
            lambda: compiled_oracle(solver.function),
            self._derivatives_asked == "compiled",
            "receding-horizon windows are differentiated symbolically (slower)",
            stacklevel=5,
        )

    def _lap_derivatives(self, derivatives: str) -> dict:
        if derivatives == "symbolic":
            return {}
        ocp = self.lap_ocp
        return _compiled_or_fallback(
            lambda: lap_derivatives(ocp.node_function, ocp.n, ocp.node_kappa_ref, ocp.grid.h),
            derivatives == "compiled",
            "lap derivatives are evaluated symbolically (slower)",
            stacklevel=4,
        )

    def _check_warm_start(self, warm_start: Trajectory) -> SolverSolution:
        solution = getattr(warm_start, "solution", None)
        if solution is None:
            raise ValueError(
                "the warm start carries no solver solution: pass a lap returned by "
                "LapPlanner.solve in this process (laps read from files or closed-loop laps have none)."
            )
        if solution.problem != self.lap_ocp.fingerprint:
            raise ValueError(
                "the warm start was planned on another problem (track, step or limits differ); "
                "warm-start only from laps of this planner's track and step."
            )
        return solution

    def closed_loop(self, theta: npt.ArrayLike, horizon_m: float = 200.0, allow_failure: bool = False) -> Trajectory:
        r"""Drive one lap in receding horizon.

        The vehicle starts from the periodic lap solution's state at ``s = 0`` (a
        flying lap). At every node the window of ``horizon_m`` ahead is solved from
        the current state, warm-started from the shifted previous window, and its
        first input is applied.

        Args:
            theta: The 5 weight exponents.
            horizon_m: Look-ahead (m); at least 200 m by default so the vehicle can
                brake from ``v_max`` within the window.
            allow_failure: Return a failed result instead of raising.

        Returns:
            The driven lap (``iterations`` summed over all windows).
        """
        theta = check_theta(theta, self.theta_bounds)
        start_time = time.perf_counter()
        reference = self.solve(theta, allow_failure=allow_failure)
        grid, n = self.grid, self.grid.s.size
        H = max(2, int(math.ceil(horizon_m / grid.h)))
        ocp, solver = self._horizon(H)
        v_safe = safe_speed(grid, self.limits)
        ref = reference.df
        dt_last = float(reference.lap_time_s - ref.t.iloc[-1])
        a_y_last_step = ref.kappa.iloc[-1] * 0.5 * (ref.v.iloc[-1] ** 2 + ref.v.iloc[0] ** 2)
        state = np.array([ref.v.iloc[0] ** 2, ref.d.iloc[0], ref.chi.iloc[0], ref.a_x.iloc[-1], a_y_last_step, dt_last])
        guess = self._reference_window(reference, H)
        lam_x = lam_g = None
        rows, iterations, status, success, fallbacks = [], 0, "Solve_Succeeded", True, 0
        for k in range(n):
            idx = (k + np.arange(H + 1)) % n
            lbx, ubx = ocp.bounds(state, grid.d_min[idx], grid.d_max[idx], v_safe[idx[-1]])
            params = np.concatenate([theta, grid.kappa_ref[idx[:-1]]])
            result, stats = solver.solve(guess, params, lbx, ubx, ocp.lbg, ocp.ubg, lam_x, lam_g)
            w, lam_x, lam_g = result["x"], result["lam_x"], result["lam_g"]
            iterations += int(stats.get("iter_count", 0))
            fallbacks += int(stats.get("fallback", False))
            if not stats["success"] and success:
                success, status = False, f"{stats['return_status']} at s = {grid.s[k]:.0f} m"
            x, u = ocp.stage(w, 0)
            rows.append((math.sqrt(x["q"]), x["d"], x["chi"], u["a_pos"] - u["a_neg"], u["kappa"]))
            state = ocp.state_vector(w, 1)  # the model is exact here: the next state is the predicted one
            guess, lam_x, lam_g = ocp.shift(w), ocp.shift(lam_x), ocp.shift_constraints(lam_g)
        v, d, chi, a_x, kappa = np.array(rows).T
        trajectory = Trajectory.from_nodes(
            grid.s,
            v,
            d,
            chi,
            a_x,
            kappa,
            grid.kappa_ref,
            grid.h,
            theta=theta,
            status=status,
            success=success,
            iterations=iterations,
            solve_time_s=time.perf_counter() - start_time,
        )
        trajectory.fallback_windows = fallbacks
        return self._checked(trajectory, allow_failure)

    def _horizon(self, H: int) -> tuple[HorizonOCP, NLPSolver]:
        if H not in self._horizons:
            ocp = HorizonOCP(H, self.grid.h, self.limits, self.model)
            ipopt = self._ipopt("window_ipopt", ocp.nlp, IPOPT_WINDOW_OPTIONS)
            if self.solver == "ipopt":
                compiled = self._window_derivatives(ipopt)
                solver = (
                    self._ipopt("window_ipopt", ocp.nlp, {**IPOPT_WINDOW_OPTIONS, "cache": compiled})
                    if compiled
                    else ipopt
                )
            else:
                # FATROP stops (status 1) on some windows of the quickest thetas that
                # Ipopt solves; such a window is re-solved by Ipopt from the same guess
                # (in CasADi's virtual machine: it is rarely needed).
                options = {
                    **FATROP_OPTIONS,
                    "structure_detection": "auto",
                    "equality": [bool(e) for e in ocp.is_equality],
                }
                solver = NLPSolver("window", ocp.nlp, "fatrop", options, fallback=ipopt)
                compiled = self._window_derivatives(solver)
                if compiled:
                    solver = NLPSolver("window", ocp.nlp, "fatrop", {**options, "cache": compiled}, fallback=ipopt)
            self._horizons[H] = (ocp, solver)
        return self._horizons[H]

    def _reference_window(self, reference: Trajectory, H: int) -> Array:
        r"""The first window's initial guess, taken from the periodic lap solution."""
        df, n = reference.df, len(reference.df)
        dt = np.diff(np.append(df.t.to_numpy(), reference.lap_time_s))
        w = []
        for k in range(H + 1):
            row, prev = df.iloc[k % n], df.iloc[(k - 1) % n]
            a_y_prev_step = prev.kappa * 0.5 * (prev.v**2 + row.v**2)
            w += [row.v**2, row.d, row.chi, prev.a_x, a_y_prev_step, dt[(k - 1) % n]]
            if k < H:
                w += [max(row.a_x, 0.0), max(-row.a_x, 0.0), row.kappa]
        return np.array(w)

    @staticmethod
    def _checked(trajectory: Trajectory, allow_failure: bool) -> Trajectory:
        if not trajectory.success and not allow_failure:
            raise PlannerError(
                f"planner did not converge for theta = {np.round(trajectory.theta, 4).tolist()}: {trajectory.status}",
                status=trajectory.status,
                theta=trajectory.theta,
                trajectory=trajectory,
            )
        return trajectory
