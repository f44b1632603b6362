r"""Whether the passenger's answers agree with the virtual decision maker.

Under "the passenger answers as the virtual DM ranks", an answer preferring ``x_w`` to
``x_l`` has probability ``Phi((g(x_w) - g(x_l)) / s)``, ``g`` the DM's standardized,
interpolated utility (:meth:`~botorch_pkpbo.utility_prior.UtilityPrior.standardized`,
a standard deviation of about 1 over the grid) and ``s`` a probit scale; under "the
DM says nothing about this passenger" it has probability 1/2. The sum of the log
ratios over the answers is the evidence for the first against the second: it grows
with answers the DM would have given, and falls fast where the passenger contradicts a
ranking the DM is sure of. Unlike the prior-informed GP's evidence, which can bend its
posterior to fit the answers, it asks only whether the DM itself would have answered so.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import Tensor

#: The probit scale ``s`` of the DM's standardized utility differences.
AGREEMENT_SCALE = 1.0
#: The summed log ratio below which the prior is taken to fail this passenger (odds of
#: about 1 : 7 against "the passenger answers as the DM ranks").
AGREEMENT_THRESHOLD = -2.0


def agreement_log_ratios(
    utility: Callable[[Tensor], Tensor], rides: Tensor, comparisons: Tensor, scale: float = AGREEMENT_SCALE
) -> Tensor:
    r"""Each answer's log ratio ``log(2 Phi((g(x_w) - g(x_l)) / s))``.

    Args:
        utility: ``g``: maps ``n x d`` rides to ``n`` standardized DM utilities.
        rides: ``n x d`` judged rides.
        comparisons: ``m x 2`` long indices into ``rides``, winner first.
        scale: The probit scale ``s > 0``.

    Returns:
        ``m`` log ratios: positive where the DM ranks the winner first, 0 where it is
        indifferent, at most ``log 2``.
    """
    if not scale > 0:
        raise ValueError(f"scale must be positive, got {scale}.")
    if comparisons.ndim != 2 or comparisons.shape[-1] != 2:
        raise ValueError(f"comparisons must be m x 2, got shape {tuple(comparisons.shape)}.")
    with torch.no_grad():
        g = utility(rides).reshape(-1)
    if g.shape[0] != rides.shape[0]:
        raise ValueError(f"utility gave {g.shape[0]} values for {rides.shape[0]} rides.")
    difference = g[comparisons[:, 0]] - g[comparisons[:, 1]]
    return math.log(2.0) + torch.special.log_ndtr(difference / scale)


def prior_agrees(
    utility: Callable[[Tensor], Tensor],
    rides: Tensor,
    comparisons: Tensor,
    threshold: float = AGREEMENT_THRESHOLD,
    scale: float = AGREEMENT_SCALE,
) -> bool:
    r"""Whether the answers' summed :func:`agreement_log_ratios` is at least ``threshold``.

    No answers give a sum of 0: the prior is trusted until the answers speak against it.

    Args:
        utility: ``g``: maps ``n x d`` rides to ``n`` standardized DM utilities.
        rides: ``n x d`` judged rides.
        comparisons: ``m x 2`` long indices into ``rides``, winner first.
        threshold: The smallest summed log ratio at which the prior holds.
        scale: The probit scale ``s > 0``.

    Returns:
        ``True`` if the prior holds.
    """
    return float(agreement_log_ratios(utility, rides, comparisons, scale).sum()) >= threshold
