r"""One frozen settings object for the planner: the lap planner, the bank and the studies.

:class:`PlannerSettings` is what :class:`~planner.ocp.lap_planner.LapPlanner` is built
from (with a track), what :class:`~planner.bank.TrajectoryBank` keys its laps by and
what a study or a session stores, so that every choice that changes a lap is declared
once, as do-mpc declares one settings object per controller.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from planner.ocp.limits import Limits

if TYPE_CHECKING:
    from planner.track import Track

#: The receding-horizon windows' solvers (:attr:`PlannerSettings.solver`).
SOLVERS = ("fatrop", "ipopt")
#: How the lap NLP's derivatives are evaluated (:attr:`PlannerSettings.derivatives`).
DERIVATIVES = ("auto", "compiled", "symbolic")
#: How Ipopt factorizes its KKT systems (:attr:`PlannerSettings.linear_solver`).
LINEAR_SOLVERS = ("auto", "ldl", "mumps")


class PlannerSettingsError(ValueError):
    r"""A planner setting that is out of range or unknown."""


@dataclass(frozen=True)
class PlannerSettings:
    r"""Everything that determines a planned lap besides the track and ``theta``.

    Attributes:
        step_m: Spatial step of the lap's grid (m).
        limits: Vehicle and model-validity limits.
        solver: The receding-horizon windows' solver (staged problems): ``"fatrop"``
            or ``"ipopt"``. A window FATROP does not converge on is re-solved by Ipopt
            (counted in the closed-loop trajectory's ``fallback_windows``). The
            periodic lap NLP is not staged and always uses Ipopt, as in the paper, so
            this choice never changes a lap of the bank. Measured with
            ``benchmarks/bench_planner.py``: FATROP drives a closed-loop lap in about
            0.8x the wall time of Ipopt with the LDL^T factorization (0.4x of Ipopt
            with MUMPS), lap times within 2e-5.
        derivatives: How the lap NLP's derivatives are evaluated: ``"compiled"`` (one
            node's derivatives compiled to C, :mod:`planner.ocp.derivatives`; needs a C
            compiler), ``"symbolic"`` (CasADi's own oracle over the whole lap) or
            ``"auto"`` (compiled if that works, else symbolic with a warning). Both
            give the same lap up to rounding. With compiled derivatives the
            receding-horizon windows evaluate CasADi's own derivatives compiled to C
            as well (compiled on the first closed loop of a horizon, then cached).
        linear_solver: How Ipopt factorizes its KKT systems: ``"ldl"`` (our sparse
            LDL^T, :mod:`planner.ocp.linear_solver`; needs a C++ compiler),
            ``"mumps"`` or ``"auto"`` (``"ldl"`` if it compiles, else MUMPS with a
            warning). Both give the same lap up to rounding; with ``"ldl"`` a lap or
            window that does not converge is solved again with MUMPS before it counts
            as failed.
        warm_start: Solve a bank's grid lines as warm-start chains
            (:func:`~planner.bank.warm_chains`); such laps are kept apart from cold
            ones, as they differ by about 1e-5 in lap time (more where a warm start
            ends in another local optimum: ``docs/pipeline.rst``).

    Example:
        >>> settings = PlannerSettings(step_m=10.0)
        >>> settings.solver
        'fatrop'
    """

    step_m: float = 5.0
    limits: Limits = field(default_factory=Limits)
    solver: str = "fatrop"
    derivatives: str = "auto"
    linear_solver: str = "auto"
    warm_start: bool = False

    def __post_init__(self) -> None:
        step = self.step_m
        if isinstance(step, bool) or not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise PlannerSettingsError(f"the planner step must be a positive number of metres (step_m), got {step!r}.")
        object.__setattr__(self, "step_m", float(step))
        if not isinstance(self.limits, Limits):
            raise PlannerSettingsError(f"limits must be a planner Limits, got {type(self.limits).__name__}.")
        for name, known in (("solver", SOLVERS), ("derivatives", DERIVATIVES), ("linear_solver", LINEAR_SOLVERS)):
            if getattr(self, name) not in known:
                raise PlannerSettingsError(f"unknown {name} {getattr(self, name)!r}; use one of {', '.join(known)}.")
        if not isinstance(self.warm_start, bool):
            raise PlannerSettingsError(f"warm_start must be True or False, got {self.warm_start!r}.")

    def replace(self, **changes: Any) -> PlannerSettings:
        r"""A copy with ``changes`` (checked like the original)."""
        return dataclasses.replace(self, **changes)

    def resolved(self, track: Track) -> PlannerSettings:
        r"""These settings with ``"auto"`` replaced by what this machine uses for ``track``.

        Builds a :class:`~planner.ocp.lap_planner.LapPlanner` (a fraction of a second,
        its compiled code cached), so a choice that falls back (no C or C++ compiler)
        falls back here, with the planner's warning.

        Args:
            track: The track the laps are planned on.

        Returns:
            Settings whose ``derivatives`` and ``linear_solver`` are never ``"auto"``.
        """
        if "auto" not in (self.derivatives, self.linear_solver):
            return self
        from planner.ocp.lap_planner import LapPlanner  # CasADi: only when resolving

        planner = LapPlanner(track, self)
        return self.replace(derivatives=planner.derivatives, linear_solver=planner.linear_solver)

    def lap_key(self, track: Track) -> str:
        r"""A key of every choice that changes a lap on ``track`` (for on-disk caches).

        Track, step, limits, the derivatives and the factorization as resolved on this
        machine (:meth:`resolved`), and warm-start chains; not the receding-horizon
        solver, which no lap uses.

        Args:
            track: The track.

        Returns:
            A 16-character hex digest.
        """
        resolved = self.resolved(track)
        text = "|".join(
            [
                track.cache_key(),
                repr(resolved.step_m),
                repr(resolved.limits),
                f"derivatives={resolved.derivatives}",
                f"linear_solver={resolved.linear_solver}",
            ]
        )
        if resolved.warm_start:
            text += "|warm-chains"
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def asdict(self) -> dict[str, Any]:
        r"""A JSON-serializable dict (the limits as a nested dict)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> PlannerSettings:
        r"""The inverse of :meth:`asdict`; unknown keys raise :class:`PlannerSettingsError`."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise PlannerSettingsError(f"unknown planner setting(s) {unknown}; known: {sorted(known)}.")
        values = dict(values)
        if isinstance(values.get("limits"), dict):
            values["limits"] = Limits(**values["limits"])
        return cls(**values)
