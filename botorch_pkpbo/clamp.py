r"""BoTorch's clamp of a pairwise likelihood as a smooth MAP objective.

BoTorch's probit likelihood evaluates ``log Phi``, its slope and its curvature at
``z`` clamped to ``|z| <= 3``; its logit likelihood clamps ``|logit| <= 8`` in ``p`` and
``log_p`` only. ``PairwiseGP`` finds the MAP utilities as the root of that clamped
slope. The clamped ``log_p`` is not the integral of the clamped slope (it is flat
beyond the clamp, the slope is not), so a line search on it stalls; the function whose
derivative the clamped slope is, ``log F(z_c) + F'(z_c) / F(z_c) (z - z_c)`` with
``z_c`` the clamped ``z``, is concave, and its maximizer is ``PairwiseGP``'s root.
:class:`ClampedMapObjective` gives the MAP search that function, with its exact
curvature (zero beyond the clamp), so the search converges to ``PairwiseGP``'s MAP;
the posterior and the evidence keep the likelihood's own (BoTorch's) terms.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from torch import Tensor

from botorch_pkpbo.comparison_matrix import pairwise_outer_sum

if TYPE_CHECKING:
    from botorch_pkpbo.likelihoods import SplitPairwiseLikelihood


class ClampedMapObjective:
    r"""The MAP search's view of a split likelihood that applies BoTorch's clamp.

    Args:
        likelihood: A split likelihood whose :meth:`clamps` is True.
    """

    def __init__(self, likelihood: SplitPairwiseLikelihood) -> None:
        self.likelihood = likelihood
        self.limit, self.in_derivatives = likelihood.botorch_clamp

    def log_p(self, utility: Tensor, D: Tensor) -> Tensor:
        r"""The concave log-likelihood whose slope is the clamped slope, ``(batch_shape x) m``."""
        z, _ = self.likelihood._z_and_scale(utility, D)
        if not self.in_derivatives:  # the slope is the unclamped one: so is its integral
            return self.likelihood.link_log_cdf(z)
        zc = z.clamp(-self.limit, self.limit)
        return self.likelihood.link_log_cdf(zc) + self.likelihood.link_hazard(zc) * (z - zc)

    def negative_log_gradient_sum(self, utility: Tensor, D: Tensor) -> Tensor:
        r"""The likelihood's own (clamped) slope, ``(batch_shape x) n``."""
        return self.likelihood.negative_log_gradient_sum(utility, D)

    def comparison_curvature(self, utility: Tensor, D: Tensor) -> Tensor:
        r"""The exact curvature of :meth:`log_p` (with a minus sign), ``(batch_shape x) m``."""
        z, scale = self.likelihood._z_and_scale(utility, D)
        curvature = self.likelihood.link_curvature(z) / (self.likelihood.link_scale * scale).square()
        return curvature * (z.abs() < self.limit) if self.in_derivatives else curvature

    def negative_log_hessian_sum(self, utility: Tensor, D: Tensor) -> Tensor:
        r"""``D^T diag(c) D`` of :meth:`comparison_curvature`, ``(batch_shape x) n x n``."""
        return pairwise_outer_sum(self.comparison_curvature(utility, D), D)


def map_objective(likelihood: Any) -> Any:
    r"""What the MAP search minimizes against: ``likelihood`` itself, or its
    :class:`ClampedMapObjective` where it applies BoTorch's clamp."""
    clamps = getattr(likelihood, "clamps", None)
    return ClampedMapObjective(likelihood) if clamps is not None and clamps() else likelihood
