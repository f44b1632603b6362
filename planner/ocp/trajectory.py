r"""Planned trajectories: a typed table with accelerations, jerks and time."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

Array = npt.NDArray[np.float64]
COLUMNS = ("s", "t", "v", "d", "chi", "a_x", "a_y", "j_x", "j_y", "kappa")


class PlannerError(RuntimeError):
    r"""A planner solve that did not converge (or an infeasible problem).

    Attributes:
        status: The solver's return status.
        theta: The weight exponents of the failed solve.
        trajectory: The failed (not trustworthy) result, for inspection.
    """

    def __init__(self, message: str, status: str, theta: Array, trajectory: Trajectory | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.theta = np.asarray(theta, dtype=np.float64)
        self.trajectory = trajectory


@dataclass(frozen=True)
class SolverSolution:
    r"""The solver's primal and dual solution behind a planned lap, for warm starts.

    Attributes:
        x: Decision vector.
        lam_x: Multipliers of the variable bounds.
        lam_g: Multipliers of the constraints.
        problem: Fingerprint of the NLP it solves (track, step, limits): a warm start
            is accepted only by the same problem.
    """

    x: Array = field(repr=False)
    lam_x: Array = field(repr=False)
    lam_g: Array = field(repr=False)
    problem: str


@dataclass
class Trajectory:
    r"""A lap planned for one ``theta``.

    Attributes:
        df: Columns ``s, t, v, d, chi, a_x, a_y, j_x, j_y, kappa`` (SI units), one row
            per node; ``t`` is the time at which the node is reached.
        lap_time_s: Sum of the Euler time steps over the lap.
        theta: Weight exponents.
        status: Solver status (for closed loop: of the first failed step, if any).
        success: Whether every solve converged.
        iterations: Solver iterations (summed over steps for closed loop).
        solve_time_s: Wall time of the solve(s).
        kappa_ref: Reference curvature at the nodes (for the trapezoidal recount).
        step_m: Spatial step ``h``.
        fallback_windows: Closed loop: windows re-solved by a fallback solver (FATROP's
            by Ipopt; Ipopt's with the LDL^T by Ipopt with MUMPS).
        solution: The solver's solution (full-lap solves only; not kept in files),
            which :meth:`planner.LapPlanner.solve` takes as a warm start.
        warm_started: Whether the solve started from another lap's solution (and
            converged from it; a failed warm solve is redone cold).
    """

    df: pd.DataFrame
    lap_time_s: float
    theta: Array
    status: str
    success: bool
    iterations: int
    solve_time_s: float
    kappa_ref: Array = field(repr=False, default_factory=lambda: np.zeros(0))
    step_m: float = 0.0
    fallback_windows: int = 0
    solution: SolverSolution | None = field(default=None, repr=False)
    warm_started: bool = False

    @classmethod
    def from_nodes(
        cls,
        s: Array,
        v: Array,
        d: Array,
        chi: Array,
        a_x: Array,
        kappa: Array,
        kappa_ref: Array,
        h: float,
        **meta: Any,
    ) -> Trajectory:
        r"""Derive time, lateral acceleration and jerks from node values of a closed lap.

        The node after the last one is the first (a lap), so the last jerk wraps.

        Args:
            s, v, d, chi, a_x, kappa, kappa_ref: ``N`` node values.
            h: Spatial step (m).
            **meta: ``theta, status, success, iterations, solve_time_s``.

        Returns:
            The trajectory.
        """
        dt = h * (1 - kappa_ref * d) / (v * np.cos(chi))
        a_y = v**2 * kappa
        df = pd.DataFrame(
            {
                "s": s,
                "t": np.concatenate([[0.0], np.cumsum(dt)[:-1]]),
                "v": v,
                "d": d,
                "chi": chi,
                "a_x": a_x,
                "a_y": a_y,
                "j_x": (np.roll(a_x, -1) - a_x) / dt,
                "j_y": (np.roll(a_y, -1) - a_y) / dt,
                "kappa": kappa,
            }
        )
        return cls(df=df, lap_time_s=float(dt.sum()), kappa_ref=np.asarray(kappa_ref), step_m=h, **meta)

    def trapezoidal_lap_time(self) -> float:
        r"""The lap time recounted from the mean speed of every step.

        Each step takes ``h (1 - kappa_ref d_k) / (cos(chi_k) (v_k + v_{k+1}) / 2)``:
        the trapezoidal rule on the speed, exact when the speed changes at a
        constant rate in time. The Euler sum ``h (1 - kappa_ref d_k) / (v_k cos chi_k)``
        charges the whole step at ``v_k``; the two disagree when a solution exploits
        the discretization (slow at one node, fast at the next). The node after the
        last is the first (a closed lap).
        """
        df = self.df
        v, d, chi = df.v.to_numpy(), df.d.to_numpy(), df.chi.to_numpy()
        mean_speed = 0.5 * (v + np.roll(v, -1))
        return float(np.sum(self.step_m * (1 - self.kappa_ref * d) / (mean_speed * np.cos(chi))))

    def summary(self) -> dict[str, float]:
        r"""Lap time, peak and RMS accelerations and jerks (time-weighted RMS)."""
        df = self.df
        dt = np.diff(np.append(df.t.to_numpy(), self.lap_time_s))
        out = {"lap_time_s": self.lap_time_s}
        for col in ("a_x", "a_y", "j_x", "j_y"):
            values = df[col].to_numpy()
            out[f"peak_abs_{col}"] = float(np.abs(values).max())
            out[f"rms_{col}"] = float(np.sqrt(np.sum(values**2 * dt) / dt.sum()))
        return out

    def to_csv(self, path: str | Path) -> None:
        r"""Write the table (for the vehicle stack)."""
        self.df.to_csv(path, index=False)
