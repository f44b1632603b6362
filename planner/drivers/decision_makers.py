r"""Decision makers that compare planner parameterizations by a driver model.

The virtual decision maker of [Theiner2025prior]_ (step 2) scores ``theta`` by the log
likelihood of the trajectory it produces under a :class:`~planner.drivers.driver_model.DriverModel`
and always prefers the higher score. A :class:`SimulatedPassenger` follows the same
principle with another driver model, optionally answering with probit noise (real
passengers are inconsistent), and counts its queries.

Trajectories come from any callable ``theta -> trajectory`` (a planner's ``solve``, or
a trajectory bank's ``load``), so this module never imports a planner. A trajectory is
anything with a ``df`` table (or a table itself) with columns ``s`` and ``v``.

**Failed solves.** If the callable raises one of ``failure_exceptions`` (by default
``RuntimeError``, of which the planner's ``PlannerError`` is one), returns ``None`` or
returns a result whose ``success`` is False, the utility is ``failed_utility``
(``-inf`` by default: the worst, so a failed ride always loses) and a
:class:`FailedTrajectoryWarning` names the ``theta``. The loop goes on.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from scipy.special import ndtr, ndtri

from planner.drivers.driver_model import DriverModel

Array = npt.NDArray[np.float64]


class FailedTrajectoryWarning(UserWarning):
    r"""A theta whose trajectory could not be computed was given the worst utility."""


def speed_table(result: Any) -> pd.DataFrame | None:
    r"""The ``s, v`` table of a trajectory-like result, ``None`` if it failed."""
    if result is None or getattr(result, "success", True) is False:
        return None
    table = result if isinstance(result, pd.DataFrame) else result.df
    return table


class VirtualDecisionMaker:
    r"""Scores ``theta`` by the driver model's log likelihood of its trajectory.

    Args:
        driver_model: The fitted driver model.
        trajectory_fn: ``theta -> trajectory`` (``theta`` is a 1-D NumPy array).
        failed_utility: Utility of a theta whose trajectory failed.
        failure_exceptions: Exceptions of ``trajectory_fn`` that mean a failed solve.
    """

    def __init__(
        self,
        driver_model: DriverModel,
        trajectory_fn: Callable[[Array], Any],
        failed_utility: float = -math.inf,
        failure_exceptions: tuple[type[BaseException], ...] = (RuntimeError,),
    ) -> None:
        self.driver_model = driver_model
        self.trajectory_fn = trajectory_fn
        self.failed_utility = failed_utility
        self.failure_exceptions = failure_exceptions
        self._cache: dict[bytes, float] = {}

    def _single_utility(self, theta: Array) -> float:
        key = np.round(theta, 12).tobytes()
        if key not in self._cache:
            try:
                table = speed_table(self.trajectory_fn(theta))
            except self.failure_exceptions as exc:
                table, reason = None, str(exc)
            else:
                reason = "no successful trajectory"
            if table is None:
                warnings.warn(
                    f"theta {np.round(theta, 4).tolist()}: {reason}; utility set to {self.failed_utility}.",
                    FailedTrajectoryWarning,
                    stacklevel=3,
                )
                self._cache[key] = self.failed_utility
            else:
                self._cache[key] = self.driver_model.log_likelihood(table.s.to_numpy(), table.v.to_numpy())
        return self._cache[key]

    def utility(self, theta: npt.ArrayLike) -> float | Array:
        r"""Utility of one ``theta`` (``d``) or of each row of ``n x d`` thetas.

        Utilities are cached per ``theta``.
        """
        theta = np.asarray(theta, dtype=np.float64)
        if theta.ndim == 1:
            return self._single_utility(theta)
        if theta.ndim != 2:
            raise ValueError(f"theta must be d or n x d, got shape {theta.shape}.")
        return np.array([self._single_utility(row) for row in theta])

    def prefer(self, theta_a: npt.ArrayLike, theta_b: npt.ArrayLike) -> bool | npt.NDArray[np.bool_]:
        r"""True where ``theta_a`` is preferred: the higher utility (ties go to ``a``)."""
        answer = np.asarray(self.utility(theta_a)) >= np.asarray(self.utility(theta_b))
        return bool(answer) if answer.ndim == 0 else answer


class SimulatedPassenger(VirtualDecisionMaker):
    r"""A primary decision maker simulated from its own driver model.

    With ``noise_std = 0`` it always prefers the higher utility; otherwise it prefers
    ``a`` with probability ``Phi((u_a - u_b) / (sqrt(2) noise_std))``, the probit model
    the preference GP assumes. ``n_queries`` counts the pairs it has been asked.

    Args:
        driver_model: The passenger's driver model.
        trajectory_fn: ``theta -> trajectory``.
        noise_std: Probit noise of the answers (utility units).
        seed: Seed of the answer noise.
        **kwargs: ``failed_utility`` and ``failure_exceptions`` as for
            :class:`VirtualDecisionMaker`.
    """

    def __init__(
        self,
        driver_model: DriverModel,
        trajectory_fn: Callable[[Array], Any],
        noise_std: float = 0.0,
        seed: int = 0,
        **kwargs: Any,
    ) -> None:
        super().__init__(driver_model, trajectory_fn, **kwargs)
        if not (math.isfinite(noise_std) and noise_std >= 0):
            raise ValueError(f"noise_std must be finite and >= 0, got {noise_std}.")
        self.noise_std = noise_std
        self.rng = np.random.default_rng(seed)
        self.n_queries = 0

    def prefer(self, theta_a: npt.ArrayLike, theta_b: npt.ArrayLike) -> bool | npt.NDArray[np.bool_]:
        r"""The passenger's answer(s); counts one query per pair."""
        u_a, u_b = np.asarray(self.utility(theta_a)), np.asarray(self.utility(theta_b))
        self.n_queries += int(u_a.size)
        if self.noise_std == 0:
            answer = u_a >= u_b
        else:
            with np.errstate(invalid="ignore"):
                z = (u_a - u_b) / (math.sqrt(2) * self.noise_std)
            z = np.where(np.isnan(z), 0.0, z)  # both failed: a coin flip
            answer = self.rng.random(u_a.shape) < ndtr(z)
        return bool(answer) if answer.ndim == 0 else answer


def calibrated_noise_std(
    grid_utilities: npt.ArrayLike,
    points_per_dim: int,
    wrong_answer_rate: float = 0.2,
) -> float:
    r"""Probit noise of a passenger who gets a typical small difference wrong at a given rate.

    The rule: a pair whose utility difference ``delta`` is the median difference between
    neighbouring grid points (one grid step apart in one coordinate) is answered wrongly
    with probability ``wrong_answer_rate``. With :class:`SimulatedPassenger`'s model,
    ``P(wrong) = Phi(-delta / (sqrt(2) sigma))``, so
    ``sigma = delta / (sqrt(2) Phi^{-1}(1 - wrong_answer_rate))``.

    Args:
        grid_utilities: Utilities of a full factorial grid (last dimension fastest,
            as :func:`botorch_pkpbo.prior_data.grid`); non-finite values are skipped.
        points_per_dim: Grid points per dimension.
        wrong_answer_rate: Error rate at the median neighbour difference, in ``(0, 0.5)``.

    Returns:
        The noise standard deviation ``sigma`` (utility units).
    """
    u = np.asarray(grid_utilities, dtype=np.float64)
    d = round(math.log(u.size, points_per_dim)) if u.size > 1 else 0
    if d < 1 or points_per_dim**d != u.size:
        raise ValueError(f"{u.size} utilities are not a full grid of {points_per_dim} points per dimension.")
    if not 0 < wrong_answer_rate < 0.5:
        raise ValueError(f"wrong_answer_rate must lie in (0, 0.5), got {wrong_answer_rate}.")
    cube = u.reshape((points_per_dim,) * d)
    with np.errstate(invalid="ignore"):
        differences = np.concatenate([np.abs(np.diff(cube, axis=axis)).ravel() for axis in range(d)])
    differences = differences[np.isfinite(differences)]
    if differences.size == 0:
        raise ValueError("no finite neighbour differences in the grid utilities.")
    return float(np.median(differences) / (math.sqrt(2.0) * ndtri(1.0 - wrong_answer_rate)))
