r"""The probit link's slope and curvature, stable for any ``z``."""

from __future__ import annotations

import torch
from botorch.utils.probability.utils import standard_normal_log_hazard
from torch import Tensor

# Below this z the direct evaluation of ``lambda(z) + z`` cancels catastrophically;
# the asymptotic series of the inverse Mills ratio is exact to double precision there.
_ASYMPTOTIC_Z = -100.0


def inverse_mills_ratio(z: Tensor) -> Tensor:
    r"""``lambda(z) = phi(z) / Phi(z)``, stable for any ``z``.

    Args:
        z: A tensor of any shape.

    Returns:
        A tensor of the same shape, ``phi(z) / Phi(z)``.
    """
    return standard_normal_log_hazard(-z).exp()


def probit_curvature(z: Tensor) -> Tensor:
    r"""Second derivative of ``-log Phi(z)``: ``lambda(z) * (lambda(z) + z)``.

    It lies in ``(0, 1)``; for very negative ``z`` the difference ``lambda + z`` is
    taken from the asymptotic expansion ``1/x - 2/x^3 + 10/x^5 - 74/x^7`` with
    ``x = -z`` instead of a cancelling subtraction.

    Args:
        z: A tensor of any shape.

    Returns:
        A tensor of the same shape.
    """
    lam = inverse_mills_ratio(z)
    x = (-z).clamp(min=-_ASYMPTOTIC_Z)  # only used where z < _ASYMPTOTIC_Z
    inv_x2 = x.reciprocal().square()
    tail = (1.0 - inv_x2 * (2.0 - inv_x2 * (10.0 - 74.0 * inv_x2))) / x
    lam_plus_z = torch.where(z < _ASYMPTOTIC_Z, tail, lam + z)
    return lam * lam_plus_z
