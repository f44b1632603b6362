r"""Kernel defaults of the prior-informed preference GP [Theiner2025prior]_.

Without prior knowledge the model's kernel is ``PairwiseGP``'s
(:func:`pairwise_gp_covar_module`). With prior knowledge it is BoTorch's ``PairwiseGP``
kernel (RBF with its lengthscale prior) with a log-normal prior on the outputscale
instead of BoTorch's box prior: without the clamp of BoTorch's probit, consistent
comparisons keep rewarding a larger outputscale, so the prior needs a tail rather than
a wall (:func:`default_covar_module`); :func:`default_kernel` chooses.
"""

from __future__ import annotations

import math
from typing import cast

import torch
from gpytorch.constraints import GreaterThan, Interval
from gpytorch.kernels import RBFKernel, ScaleKernel
from gpytorch.priors import GammaPrior, LogNormalPrior, SmoothedBoxPrior
from torch import Tensor
from torch.nn import Module

#: Named outputscale priors of :func:`default_covar_module`: ``(median, log-space
#: standard deviation, upper bound)`` of a log-normal prior on the outputscale.
OUTPUTSCALE_PRIORS: dict[str, tuple[float, float, float]] = {
    "moderate": (4.0, 0.5, 50.0),
    "wide": (10.0, 1.5, 200.0),
}

#: Priors whose outputscale is sigmoid-bounded and started at 1 (the kernel of
#: ``pk_pbo_paper``); the others are fitted on the log scale of
#: :func:`_bounded_log_constraint`, started at the prior's median.
_SIGMOID_BOUNDED_PRIORS = frozenset({"wide"})


def botorch_rbf_kernel(dim: int | None, batch_shape: torch.Size = torch.Size()) -> RBFKernel:
    r"""``PairwiseGP``'s RBF kernel: ``Gamma(2.4, 2.7)`` lengthscale prior, started at its mode.

    Args:
        dim: Input dimension ``d`` (one lengthscale per dimension), or ``None``.
        batch_shape: Batch shape of the kernel.

    Returns:
        A float64 ``RBFKernel``.
    """
    lengthscale_prior = GammaPrior(concentration=2.4, rate=2.7)
    lengthscale_mode = (lengthscale_prior.concentration - 1) / lengthscale_prior.rate
    return RBFKernel(
        batch_shape=batch_shape,
        ard_num_dims=dim,
        lengthscale_prior=lengthscale_prior,
        lengthscale_constraint=GreaterThan(lower_bound=1e-4, transform=None, initial_value=lengthscale_mode),
        dtype=torch.float64,
    )


def default_covar_module(
    dim: int | None, batch_shape: torch.Size = torch.Size(), outputscale_prior: str = "moderate"
) -> ScaleKernel:
    r"""``PairwiseGP``'s default kernel with a log-normal prior on the outputscale.

    The RBF kernel, its ``Gamma(2.4, 2.7)`` lengthscale prior and the outputscale's
    lower bound 0.005 are BoTorch's. BoTorch's ``SmoothedBoxPrior(0.01, 100)`` on the
    outputscale is replaced by a log-normal: without the clamp of BoTorch's probit,
    consistent comparisons keep rewarding a larger outputscale (a posterior that is
    ever surer of every answer), so the evidence maximum would land on the box
    prior's steep wall at 100, where L-BFGS-B stops with ``ABNORMAL``.

    * ``"moderate"`` (the default): ``LogNormal(log 4, 0.5)``, at most 50: a utility
      standard deviation of about 2 probit noise units (95% range of the outputscale
      about [1.5, 10.7]). Measured on the scorecard's cases, it keeps EUBO exploring
      where ``"wide"`` let a noise-free passenger's answers drive the outputscale to
      its bound and the search stall (``docs/experiment.rst``). The outputscale starts
      at the median and is fitted on a log scale whose bound L-BFGS-B enforces.
    * ``"wide"``: ``LogNormal(log 10, 1.5)``, at most 200 (95% range about
      [0.5, 190]), with gpytorch's sigmoid-bounded outputscale started at 1: the
      kernel of ``pk_pbo_paper``.

    Args:
        dim: Input dimension ``d`` (one lengthscale per dimension), or ``None`` for
            one shared lengthscale (a prior-only model, as ``PairwiseGP(None, None)``).
        batch_shape: Batch shape of the kernel.
        outputscale_prior: A key of :data:`OUTPUTSCALE_PRIORS`.

    Returns:
        A float64 ``ScaleKernel(RBFKernel)``.
    """
    if outputscale_prior not in OUTPUTSCALE_PRIORS:
        raise ValueError(f"outputscale_prior must be one of {sorted(OUTPUTSCALE_PRIORS)}, got {outputscale_prior!r}.")
    median, log_sd, upper = OUTPUTSCALE_PRIORS[outputscale_prior]
    return ScaleKernel(
        botorch_rbf_kernel(dim, batch_shape),
        outputscale_prior=LogNormalPrior(loc=math.log(median), scale=log_sd),
        outputscale_constraint=(
            Interval(lower_bound=0.005, upper_bound=upper, initial_value=1.0)
            if outputscale_prior in _SIGMOID_BOUNDED_PRIORS
            else _bounded_log_constraint(0.005, upper, initial_value=median)
        ),
        dtype=torch.float64,
    )


def _bounded_log_constraint(lower: float, upper: float, initial_value: float) -> Interval:
    r"""``lower + (upper - lower) exp(raw)`` with ``raw <= 0``: a log scale whose upper
    bound L-BFGS-B enforces as a bound on ``raw``.

    Consistent comparisons push the outputscale to its upper bound. Behind gpytorch's
    default sigmoid the bound lies at ``raw = +inf``: L-BFGS-B crawls towards it with
    a vanishing gradient (at 600 points / 300 comparisons of ``benchmarks/bench_model.py``
    46 evidence evaluations behind the sigmoid, 22 on this scale, same optimum).
    """
    return Interval(
        lower_bound=lower,
        upper_bound=upper,
        transform=torch.exp,
        inv_transform=torch.log,
        initial_value=initial_value,
    )


def pairwise_gp_covar_module(dim: int | None, batch_shape: torch.Size = torch.Size()) -> ScaleKernel:
    r"""BoTorch's ``PairwiseGP`` default kernel, for a model that should be ``PairwiseGP``'s.

    The RBF kernel with the ``Gamma(2.4, 2.7)`` lengthscale prior, a
    ``SmoothedBoxPrior(0.01, 100)`` on the outputscale, bounded in ``[0.005, 200]``
    (``botorch.models.pairwise_gp.PairwiseGP.__init__``). With it and no simulated
    comparisons, :class:`~botorch_pkpbo.models.PriorInformedPairwiseGP` has
    ``PairwiseGP``'s posterior (BoTorch's probit clamp included), and loads a
    ``PairwiseGP``'s ``state_dict`` exactly.

    Args:
        dim: Input dimension ``d`` (one lengthscale per dimension), or ``None``.
        batch_shape: Batch shape of the kernel.

    Returns:
        A float64 ``ScaleKernel(RBFKernel)``.
    """
    return ScaleKernel(
        botorch_rbf_kernel(dim, batch_shape),
        outputscale_prior=SmoothedBoxPrior(a=0.01, b=100.0),
        outputscale_constraint=Interval(lower_bound=0.005, upper_bound=200.0, initial_value=1.0),
        dtype=torch.float64,
    )


def default_kernel(datapoints: Tensor | None, simulated: Tensor | None, utility_prior: Module | None) -> ScaleKernel:
    r"""A prior-informed model's default kernel: ``PairwiseGP``'s without prior knowledge
    (:func:`pairwise_gp_covar_module`, so a class swap changes nothing), ours with
    simulated comparisons or a utility prior (:func:`default_covar_module`).

    Args:
        datapoints: The model's ``batch_shape x n x d`` datapoints, or ``None``.
        simulated: The model's simulated mask, or ``None``.
        utility_prior: The model's utility prior (its ``points`` give ``d`` without
            datapoints), or ``None``.

    Returns:
        A float64 ``ScaleKernel(RBFKernel)`` of the data's ``d`` and batch shape.
    """
    dim: int | None = None
    batch_shape = torch.Size()
    if torch.is_tensor(datapoints):
        dim, batch_shape = (1 if datapoints.ndim == 1 else datapoints.shape[-1]), datapoints.shape[:-2]
    elif utility_prior is not None:
        dim = int(cast(Tensor, utility_prior.points).shape[-1])
    if utility_prior is not None or (simulated is not None and bool(simulated.any())):
        return default_covar_module(dim, batch_shape)
    return pairwise_gp_covar_module(dim, batch_shape)


def outputscale_bounds_error(state_dict: dict[str, Tensor], prefix: str, covar_module: Module) -> str | None:
    r"""Why a kernel's saved raw outputscale cannot be loaded into ``covar_module``, if it cannot.

    The raw value means an outputscale only under its constraint's bounds, which a
    ``state_dict`` records; under other bounds it would mean another outputscale.

    Args:
        state_dict: The state being loaded.
        prefix: The kernel's prefix in it, e.g. ``"covar_module."``.
        covar_module: The kernel the state is loaded into.

    Returns:
        A message naming both bounds and the fix, or ``None`` if the bounds agree.
    """
    key = prefix + "raw_outputscale_constraint.upper_bound"
    bound = getattr(getattr(covar_module, "raw_outputscale_constraint", None), "upper_bound", None)
    if key not in state_dict or bound is None or torch.equal(state_dict[key].cpu(), bound.cpu()):
        return None
    return (
        f"the state_dict's outputscale is bounded above by {float(state_dict[key]):g}, this model's by "
        f"{float(bound):g}: its raw values would mean another outputscale. A PairwiseGP's state_dict "
        "loads into a model built with covar_module=botorch_pkpbo.kernels.pairwise_gp_covar_module(d)."
    )
