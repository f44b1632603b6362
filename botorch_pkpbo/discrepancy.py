r"""The virtual DM as a low-fidelity source: the passenger's utility is ``rho g + delta``.

After Kennedy and O'Hagan [KennedyOHagan2001]_ (and, for preferences and numerical
data, Theiner et al. 2026, arXiv 2603.24138): the DM's utility ``g`` and the
passenger's ``u = rho g + delta`` are two outputs of one Gaussian process on the
inputs ``(theta, task)``, ``task`` 0 for the DM and 1 for the passenger, with ``g`` and
``delta`` independent GPs. The DM's simulated comparisons observe ``g`` alone, the
passenger's answers observe ``u``; ``rho`` (free to shrink to zero or turn negative) and
the scale of ``delta`` are hyperparameters the evidence sets, so the answers decide how
much of ``g`` carries over, region by region through ``delta``, instead of outvoting one
shared latent function.

:class:`DiscrepancyKernel` is that covariance; a
:class:`~botorch_pkpbo.models.PriorInformedPairwiseGP` over ``d + 1`` inputs with it is
the joint model (:func:`discrepancy_model`), and :class:`PassengerUtility` shows BoTorch
the passenger's utility over ``theta`` alone (acquisition functions, recommendations).

.. [KennedyOHagan2001] M. C. Kennedy, A. O'Hagan. Bayesian calibration of computer
   models. Journal of the Royal Statistical Society B 63(3), 425-464, 2001.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from botorch.models.model import Model
from botorch.models.transforms.input import Normalize
from botorch.posteriors import Posterior
from gpytorch.kernels import Kernel, ScaleKernel
from gpytorch.priors import LogNormalPrior, NormalPrior, Prior
from torch import Tensor

from botorch_pkpbo.comparisons import ComparisonSet
from botorch_pkpbo.kernels import botorch_rbf_kernel, default_covar_module
from botorch_pkpbo.models import PriorInformedPairwiseGP

#: The task column's values: the virtual DM's utility ``g``, the passenger's ``u``.
DM_TASK, PASSENGER_TASK = 0.0, 1.0


class DiscrepancyKernel(Kernel):
    r"""``k((x, t), (x', t')) = c(t) c(t') k_g(x, x') + t t' k_delta(x, x')``, ``c(0) = 1``, ``c(1) = rho``.

    The last input column is the task ``t`` (0: the DM, 1: the passenger). So
    ``cov(g, g) = k_g``, ``cov(u, g) = rho k_g`` and ``cov(u, u) = rho^2 k_g + k_delta``.
    ``PairwiseGP`` needs a ``ScaleKernel`` outside: its outputscale is then the DM's,
    and ``k_delta``'s own outputscale is relative to it (:func:`discrepancy_covar_module`).

    Args:
        dm_kernel: ``k_g`` over the ``d`` inputs (e.g. an ``RBFKernel``).
        discrepancy_kernel: ``k_delta`` over the ``d`` inputs (e.g. a ``ScaleKernel``).
        rho_prior: Prior of ``rho``; ``Normal(1, 1)`` by default (the DM trusted a
            priori, zero and negative values plausible).
    """

    def __init__(self, dm_kernel: Kernel, discrepancy_kernel: Kernel, rho_prior: Prior | None = None) -> None:
        super().__init__()
        self.dm_kernel, self.discrepancy_kernel = dm_kernel, discrepancy_kernel
        self.register_parameter("rho", torch.nn.Parameter(torch.ones(1, dtype=torch.float64)))
        prior = NormalPrior(torch.tensor(1.0, dtype=torch.float64), torch.tensor(1.0, dtype=torch.float64))
        self.register_prior("rho_prior", rho_prior if rho_prior is not None else prior, lambda m: m.rho)

    def forward(self, x1: Tensor, x2: Tensor, diag: bool = False, **params: Any) -> Tensor:
        t1, t2 = x1[..., -1], x2[..., -1]
        c1, c2 = 1.0 + (self.rho - 1.0) * t1, 1.0 + (self.rho - 1.0) * t2
        g = self.dm_kernel(x1[..., :-1], x2[..., :-1], diag=diag)
        delta = self.discrepancy_kernel(x1[..., :-1], x2[..., :-1], diag=diag)
        if diag:
            return c1 * c2 * g + t1 * t2 * delta
        g, delta = g.to_dense(), delta.to_dense()
        return c1.unsqueeze(-1) * c2.unsqueeze(-2) * g + t1.unsqueeze(-1) * t2.unsqueeze(-2) * delta

    @property
    def lengthscale(self) -> Tensor:
        r"""``k_g``'s lengthscales (what a diagnostic of the kernel reads)."""
        return self.dm_kernel.lengthscale


#: Prior of ``k_delta``'s outputscale relative to the DM's: median a quarter, wide.
DISCREPANCY_SCALE_PRIOR = (0.25, 1.0)


def discrepancy_covar_module(d: int) -> ScaleKernel:
    r"""The default joint kernel: :func:`~botorch_pkpbo.kernels.default_covar_module`'s
    (its outputscale the DM's) around a :class:`DiscrepancyKernel` of its RBF ``k_g`` and an
    RBF ``k_delta`` whose relative outputscale has a log-normal prior
    (:data:`DISCREPANCY_SCALE_PRIOR`: median, log-space standard deviation)."""
    outer = default_covar_module(d)
    median, spread = DISCREPANCY_SCALE_PRIOR
    delta = ScaleKernel(botorch_rbf_kernel(d), outputscale_prior=LogNormalPrior(math.log(median), spread))
    delta.outputscale = median
    outer.base_kernel = DiscrepancyKernel(outer.base_kernel, delta)
    return outer


def with_task(X: Tensor, task: float) -> Tensor:
    r"""``X`` with a last column ``task``: ``batch_shape x n x d`` -> ``batch_shape x n x (d + 1)``."""
    return torch.cat([X, torch.full_like(X[..., :1], task)], dim=-1)


def discrepancy_model(
    X: Tensor,
    C: Tensor,
    dm: ComparisonSet,
    bounds: Tensor,
    covar_module: ScaleKernel | None = None,
    beta: float = 1.0,
    **kwargs: Any,
) -> PriorInformedPairwiseGP:
    r"""The joint model of the DM's comparisons (observing ``g``) and the passenger's (observing ``u``).

    Args:
        X: ``n x d`` rides the passenger judged.
        C: ``m x 2`` answers into ``X`` (winner first).
        dm: The DM's comparisons (e.g. ``ComparisonSet(prior.datapoints, prior.comparisons)``).
        bounds: ``2 x d`` box of ``theta`` (normalized to the unit cube; the task column is not).
        covar_module: A ``ScaleKernel`` around a :class:`DiscrepancyKernel`; by default
            :func:`discrepancy_covar_module`.
        beta: The DM comparisons' noise relative to the answers' (the split likelihood's
            ``beta``); 1 by default, as they observe ``g`` itself, not the passenger.
        **kwargs: Further :class:`~botorch_pkpbo.models.PriorInformedPairwiseGP` arguments
            (``likelihood``, ...).

    Returns:
        The model over ``d + 1`` inputs (not fitted), the answers' comparisons first.
    """
    d = X.shape[-1]
    transform = Normalize(d + 1, bounds=bounds.to(X), indices=list(range(d)))
    return PriorInformedPairwiseGP.from_comparison_sets(
        with_task(X, PASSENGER_TASK),
        C,
        with_task(dm.datapoints.to(X), DM_TASK),
        dm.comparisons,
        beta=beta,
        covar_module=covar_module if covar_module is not None else discrepancy_covar_module(d),
        input_transform=transform,
        **kwargs,
    )


class PassengerUtility(Model):
    r"""The passenger's utility ``u(theta)`` of a joint model over ``(theta, task)``.

    Args:
        model: A fitted model with a :class:`DiscrepancyKernel` (:func:`discrepancy_model`).

    Example:
        >>> utility = PassengerUtility(fitted)                           # doctest: +SKIP
        >>> acqf = AnalyticExpectedUtilityOfBestOption(pref_model=utility)  # doctest: +SKIP
    """

    def __init__(self, model: PriorInformedPairwiseGP) -> None:
        super().__init__()
        base = getattr(model.covar_module, "base_kernel", None)
        if not isinstance(base, DiscrepancyKernel):
            raise TypeError(
                f"the model's kernel must be a ScaleKernel around a DiscrepancyKernel, got {type(base).__name__}."
            )
        self.joint, self.discrepancy = model, base

    @property
    def num_outputs(self) -> int:
        return 1

    @property
    def batch_shape(self) -> torch.Size:
        return self.joint.batch_shape

    @property
    def covar_module(self) -> Kernel:
        r"""The joint kernel (its outputscale the DM's, its lengthscales ``k_g``'s)."""
        return self.joint.covar_module

    @property
    def rho(self) -> float:
        r"""The fitted ``rho``: how much of the DM's utility carries over."""
        return float(self.discrepancy.rho.detach())

    @property
    def likelihood(self) -> Any:
        return self.joint.likelihood

    @property
    def datapoints(self) -> Tensor:
        r"""The passenger's rides (task column dropped; BoTorch's EUBO reads their dtype)."""
        points = self.joint.datapoints
        return points[points[..., -1] == PASSENGER_TASK][..., :-1]

    def posterior(self, X: Tensor, *args: Any, **kwargs: Any) -> Posterior:
        r"""The posterior of ``u`` at ``batch_shape x q x d`` points."""
        return self.joint.posterior(with_task(X, PASSENGER_TASK), *args, **kwargs)
