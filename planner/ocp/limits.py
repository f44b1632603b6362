r"""Physical limits of the planner and the default box of cost-weight exponents."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

#: ``2 x 5`` box of ``theta`` (lower row, upper row); weights are ``w = 10**theta`` for
#: ``[a_x,pos^2, a_x,neg^2, a_y^2, j_x^2, j_y^2]``. It spans near time-optimal
#: (``theta = -3``) to very cautious (``theta = 1``) driving.
FEATURE_NAMES = ("a_x_pos", "a_x_neg", "a_y", "j_x", "j_y")
#: Number of cost weights (one per feature).
N_WEIGHTS = len(FEATURE_NAMES)
DEFAULT_THETA_BOUNDS = np.array([[-3.0] * N_WEIGHTS, [1.0] * N_WEIGHTS])


@dataclass(frozen=True)
class Limits:
    r"""Vehicle and model-validity limits (SI units).

    Attributes:
        a_x_max: Longitudinal acceleration limit of the friction ellipse (m/s^2).
        a_y_max: Lateral acceleration limit of the friction ellipse (m/s^2).
        v_max: Speed limit (m/s).
        v_min: Lowest admissible speed (m/s); the strict ``0 < v`` of the paper.
            18 km/h by default: with heavy lateral weights the optimum crawls through
            the hairpins, and below about 5 m/s a 5 m step cannot resolve the speed
            change (Euler lap time vs the mean-speed recount over the 32 box corners:
            2.1% at 3 m/s, 0.9% at 4 m/s, 0.57% at 5 m/s).
        kappa_max: Largest path curvature the vehicle can steer (1/m).
        chi_max: Largest heading deviation from the reference path (rad); keeps
            ``|chi| < pi/2`` with a margin.
        singularity_margin: ``kappa_ref * d <= 1 - singularity_margin``.
    """

    a_x_max: float = 4.0
    a_y_max: float = 5.0
    v_max: float = 36.0
    v_min: float = 5.0
    kappa_max: float = 0.2
    chi_max: float = math.pi / 3
    singularity_margin: float = 0.1

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"Limits.{name} must be positive and finite, got {value}.")
        if self.v_min >= self.v_max:
            raise ValueError("Limits.v_min must be below v_max.")
        if self.chi_max >= math.pi / 2 or self.singularity_margin >= 1:
            raise ValueError("chi_max must be < pi/2 and singularity_margin < 1.")


def check_theta(theta: npt.ArrayLike, bounds: np.ndarray = DEFAULT_THETA_BOUNDS) -> np.ndarray:
    r"""Return ``theta`` as a float array of shape ``(5,)`` or raise a clear error.

    Args:
        theta: Candidate weight exponents.
        bounds: ``2 x 5`` box.

    Returns:
        The validated ``theta``.
    """
    theta = np.asarray(theta, dtype=np.float64)
    if theta.shape != (bounds.shape[1],):
        raise ValueError(f"theta must have shape ({bounds.shape[1]},), got {theta.shape}.")
    if not np.all(np.isfinite(theta)):
        raise ValueError(f"theta contains NaN or inf: {theta.tolist()}.")
    outside = (theta < bounds[0] - 1e-12) | (theta > bounds[1] + 1e-12)
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        raise ValueError(
            f"theta[{i}] = {theta[i]:g} ({FEATURE_NAMES[i]}) lies outside the box [{bounds[0, i]:g}, {bounds[1, i]:g}]."
        )
    return theta
