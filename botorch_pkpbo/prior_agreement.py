r"""Whether the passenger's answers agree with the virtual decision maker.

Under "the passenger answers as the virtual DM ranks", an answer preferring ``x_w`` to
``x_l`` has probability ``Phi((g(x_w) - g(x_l)) / s)``, ``g`` the DM's standardized,
interpolated utility (:meth:`~botorch_pkpbo.utility_prior.UtilityPrior.standardized`,
a standard deviation of about 1 over the grid) and ``s`` a probit scale; under "the
DM says nothing about this passenger" it has probability 1/2. The sum of the log
ratios over the answers is the evidence for the first against the second: it grows
with answers the DM would have given, and falls fast where the passenger contradicts a
ranking the DM is sure of. With a lapse ``epsilon`` (a share of answers given whatever
the DM says, as a noisy passenger's wrong ones), the first hypothesis's probability is
``epsilon / 2 + (1 - epsilon) Phi(...)``, so one contradiction costs at most
``-log(1 / epsilon)``. Unlike the prior-informed GP's evidence, which can bend its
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
    utility: Callable[[Tensor], Tensor],
    rides: Tensor,
    comparisons: Tensor,
    scale: float = AGREEMENT_SCALE,
    lapse: float = 0.0,
) -> Tensor:
    r"""Each answer's log ratio ``log(2 (epsilon / 2 + (1 - epsilon) Phi((g(x_w) - g(x_l)) / s)))``.

    Args:
        utility: ``g``: maps ``n x d`` rides to ``n`` standardized DM utilities.
        rides: ``n x d`` judged rides.
        comparisons: ``m x 2`` long indices into ``rides``, winner first.
        scale: The probit scale ``s > 0``.
        lapse: The lapse ``0 <= epsilon < 1``; 0: every answer follows the DM's probit.

    Returns:
        ``m`` log ratios: positive where the DM ranks the winner first, 0 where it is
        indifferent, at most ``log 2`` and, with a lapse, at least ``log epsilon``.
    """
    if not scale > 0:
        raise ValueError(f"scale must be positive, got {scale}.")
    if comparisons.ndim != 2 or comparisons.shape[-1] != 2:
        raise ValueError(f"comparisons must be m x 2, got shape {tuple(comparisons.shape)}.")
    with torch.no_grad():
        g = utility(rides).reshape(-1)
    if g.shape[0] != rides.shape[0]:
        raise ValueError(f"utility gave {g.shape[0]} values for {rides.shape[0]} rides.")
    if not 0.0 <= lapse < 1.0:
        raise ValueError(f"lapse must be in [0, 1), got {lapse}.")
    difference = g[comparisons[:, 0]] - g[comparisons[:, 1]]
    follows = math.log(2.0 * (1.0 - lapse)) + torch.special.log_ndtr(difference / scale)
    return follows if lapse == 0.0 else torch.logaddexp(follows, torch.full_like(follows, math.log(lapse)))


def prior_agrees(
    utility: Callable[[Tensor], Tensor],
    rides: Tensor,
    comparisons: Tensor,
    threshold: float = AGREEMENT_THRESHOLD,
    scale: float = AGREEMENT_SCALE,
    lapse: float = 0.0,
) -> bool:
    r"""Whether the answers' summed :func:`agreement_log_ratios` is at least ``threshold``.

    No answers give a sum of 0: the prior is trusted until the answers speak against it.

    Args:
        utility: ``g``: maps ``n x d`` rides to ``n`` standardized DM utilities.
        rides: ``n x d`` judged rides.
        comparisons: ``m x 2`` long indices into ``rides``, winner first.
        threshold: The smallest summed log ratio at which the prior holds.
        scale: The probit scale ``s > 0``.
        lapse: The lapse ``0 <= epsilon < 1``.

    Returns:
        ``True`` if the prior holds.
    """
    return float(agreement_log_ratios(utility, rides, comparisons, scale, lapse).sum()) >= threshold
