r"""How ``fit_gpytorch_mll`` fits a prior-informed preference GP (the model's ``custom_fit``).

BoTorch's fit, with two changes where BoTorch's would mislead or fail:

* a learned ``beta`` is fitted by the passenger's answers, not by the joint evidence;
* with ``PairwiseGP``'s kernel, a fit that ends on the wall of its outputscale box prior
  is accepted (:func:`wall_tolerant_warning_handler`).

**Fitting the simulated comparisons' ``beta`` by the passenger's answers.**

A learned ``beta`` (``learn_beta=True``) fitted with the kernel on the joint evidence
``log p(D, D_sim)`` runs to its lower bound 1 whether the simulated answers are
slightly or badly wrong: ``p(D_sim)`` rewards a simulation that agrees with itself, and
243 simulated comparisons outweigh 10 answers. :func:`fit_beta_by_answers` chooses
``beta`` by the conditional evidence of the answers given the simulation,

.. math::

    \hat\beta = \arg\max_\beta \; \log p(D \mid D_{sim}, \beta) + \log p(\beta),

at the fitted kernel (``log p(beta)`` the likelihood's ``beta`` prior): how well the
simulation at that weight predicts what the passenger said. ``fit_gpytorch_mll`` on a
:class:`~botorch_pkpbo.models.PriorInformedPairwiseGP` with a learned ``beta`` does
both steps: the kernel on the joint evidence with ``beta`` held, then ``beta`` by the
answers.

**The outputscale wall.** Without BoTorch's probit clamp, consistent answers keep
rewarding a larger outputscale, so under ``PairwiseGP``'s ``SmoothedBoxPrior(0.01,
100)`` the evidence's maximum lies on the prior's steep wall at 100, where L-BFGS-B
ends ``ABNORMAL``; BoTorch's fit counts that as a failure, retries from prior samples
and raises ``ModelFittingError``. Measured on 30 random noise-free comparison sets
(4-11 rides, 2-11 comparisons): ``PairwiseGP`` 0 errors (its outputscale above 90 in
6), this model with ``PairwiseGP``'s kernel 3 errors before, none with the wall
accepted. A maximum on the wall is a maximum: the fit keeps it.
"""

from __future__ import annotations

import copy
import math
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast
from warnings import WarningMessage

import torch
from botorch.exceptions.warnings import OptimizationWarning
from botorch.fit import DEFAULT_WARNING_HANDLER, _fit_fallback
from gpytorch.mlls import MarginalLogLikelihood
from gpytorch.priors import SmoothedBoxPrior
from scipy.optimize import minimize_scalar
from torch import Tensor

from botorch_pkpbo.laplace import distance_to_map, laplace_log_evidence

if TYPE_CHECKING:
    from botorch_pkpbo.models import PriorInformedPairwiseGP

#: The largest ``beta`` searched: at 1000 the simulation no longer moves the posterior.
BETA_UPPER = 1000.0
#: A fitted model whose Newton step to the MAP exceeds this (relative to ``1 + max |f|``) warns.
MAP_WARNING_RTOL = 1e-3


def has_learned_beta(model: PriorInformedPairwiseGP) -> bool:
    r"""Whether ``model`` learns ``beta`` and holds both kinds of comparisons."""
    simulated = model.likelihood.simulated
    return bool(model.likelihood.learn_beta and simulated is not None and simulated.any() and not simulated.all())


def conditional_log_evidence(model: PriorInformedPairwiseGP, beta: float) -> float:
    r"""``log p(D | D_sim, beta)`` at ``model``'s kernel (Laplace), ``D`` the primary comparisons.

    Args:
        model: A prior-informed model with primary and simulated comparisons.
        beta: The simulated comparisons' ``beta``.

    Returns:
        ``log p(D, D_sim | beta) - log p(D_sim | beta)``.
    """
    return _log_evidence(model, beta, simulated_only=False) - _log_evidence(model, beta, simulated_only=True)


def fit_beta_by_answers(model: PriorInformedPairwiseGP, upper: float = BETA_UPPER) -> float:
    r"""Set ``model``'s ``beta`` to the maximizer of the answers' conditional evidence (plus its prior).

    A bounded scalar search over ``log beta`` between the likelihood's lower bound and
    ``upper``; the model's MAP utilities are recomputed at the result.

    Args:
        model: A prior-informed model with primary and simulated comparisons.
        upper: The largest ``beta`` searched.

    Returns:
        The fitted ``beta``.
    """
    likelihood = model.likelihood
    if not has_learned_beta(model):
        raise ValueError("fit_beta_by_answers needs learn_beta=True and both primary and simulated comparisons.")
    lower = max(float(likelihood.raw_beta_constraint.lower_bound), 0.0) + 1e-6
    prior = getattr(likelihood, "beta_prior", None)

    def negative_objective(log_beta: float) -> float:
        beta = math.exp(log_beta)
        log_prior = 0.0 if prior is None else float(prior.log_prob(torch.tensor(beta, dtype=torch.float64)))
        return -(conditional_log_evidence(model, beta) + log_prior)

    result = minimize_scalar(
        negative_objective, bounds=(math.log(lower), math.log(upper)), method="bounded", options={"xatol": 1e-2}
    )
    beta = math.exp(float(result.x))
    likelihood.beta = beta
    _refresh(model)
    return beta


def at_outputscale_wall(covar_module: Any, tolerance: float = 0.01) -> bool:
    r"""Whether a kernel's outputscale lies at the upper end ``b`` of its ``SmoothedBoxPrior``.

    Args:
        covar_module: A kernel (``ScaleKernel`` or not).
        tolerance: Relative distance below ``b`` that counts as the wall.

    Returns:
        ``False`` for kernels without a box prior on the outputscale.
    """
    prior = getattr(covar_module, "outputscale_prior", None)
    if not isinstance(prior, SmoothedBoxPrior):
        return False
    return bool((covar_module.outputscale.detach() >= (1 - tolerance) * prior.b).all())


def wall_tolerant_warning_handler(covar_module: Any) -> Callable[[WarningMessage], bool]:
    r"""BoTorch's fit warning handler that also resolves an ``ABNORMAL`` line search ending
    on the outputscale's box-prior wall (:func:`at_outputscale_wall`).

    Args:
        covar_module: The kernel being fitted.

    Returns:
        A ``warning_handler`` for ``fit_gpytorch_mll``.
    """

    def handler(warning: WarningMessage) -> bool:
        if DEFAULT_WARNING_HANDLER(warning):
            return True
        return "ABNORMAL" in str(warning.message) and at_outputscale_wall(covar_module)

    return handler


def custom_fit(model: PriorInformedPairwiseGP, mll: MarginalLogLikelihood, **kwargs: Any) -> MarginalLogLikelihood:
    r"""``fit_gpytorch_mll`` for a prior-informed model: BoTorch's fit, the outputscale wall
    accepted under a box prior, and with a learned ``beta`` the kernel first (``beta``
    held) and then :func:`fit_beta_by_answers`. A model that computes as ``PairwiseGP``
    (:meth:`~botorch_pkpbo.models.PriorInformedPairwiseGP.computes_as_pairwise_gp`) is
    fitted as ``PairwiseGP`` is: BoTorch's retries after an abnormal line search, its MAP kept."""
    learned = has_learned_beta(model)
    if model.computes_as_pairwise_gp() and not learned:
        mll = _fit_fallback(mll, **kwargs)
        warn_if_away_from_map(model)
        return mll
    boxed = isinstance(getattr(model.covar_module, "outputscale_prior", None), SmoothedBoxPrior)
    if boxed:
        kwargs.setdefault("warning_handler", wall_tolerant_warning_handler(model.covar_module))
    if learned:
        model.likelihood.raw_beta.requires_grad_(False)
    try:
        mll = _fit_fallback(mll, **kwargs)
    finally:
        if learned:
            model.likelihood.raw_beta.requires_grad_(True)
    if learned:
        fit_beta_by_answers(model)
    elif boxed:  # a line search stopped at the wall last evaluated another point: the MAP of the result
        _refresh(model)
    return mll


def warn_if_away_from_map(model: PriorInformedPairwiseGP, rtol: float = MAP_WARNING_RTOL) -> None:
    r"""Warn where the fitted model's utilities are not its MAP: ``PairwiseGP``'s search keeps
    MINPACK's point where it stops without converging (the Laplace approximation is then
    taken away from the mode), and a model that computes as ``PairwiseGP`` keeps it too.

    Args:
        model: A fitted model.
        rtol: The Newton step to the MAP, relative to ``1 + max |f|``, beyond which it warns.
    """
    transformed = model.transform_inputs(model.datapoints)
    prior_mean = model._prior_mean(transformed).detach().expand_as(model.utility)
    distance = distance_to_map(model.utility, prior_mean, model.covar_chol.detach(), model.D, model.likelihood)
    if bool((distance > rtol).any()):
        warnings.warn(
            f"the fitted utilities are {distance.max().item():.2e} (relative) from the MAP: PairwiseGP's "
            "MAP search (MINPACK's fsolve) stopped without converging, and this model, computing as "
            "PairwiseGP, kept its point as PairwiseGP does. For the exact MAP build the likelihood with "
            "clamp=False (SplitProbitLikelihood(clamp=False)).",
            OptimizationWarning,
            stacklevel=3,
        )


def _log_evidence(model: PriorInformedPairwiseGP, beta: float, simulated_only: bool) -> float:
    from botorch_pkpbo.models import PriorInformedPairwiseGP

    likelihood = copy.deepcopy(model.likelihood)
    likelihood.beta = beta
    comparisons, mask = cast(Tensor, model.unconsolidated_comparisons), cast(Tensor, likelihood.simulated)
    if simulated_only:
        comparisons = comparisons[..., mask, :]
    used, local = torch.unique(comparisons, return_inverse=True)
    other = PriorInformedPairwiseGP(
        cast(Tensor, model.unconsolidated_datapoints)[..., used, :],
        local,
        likelihood,
        simulated=mask[mask] if simulated_only else mask,
        covar_module=copy.deepcopy(model.covar_module),
        input_transform=copy.deepcopy(getattr(model, "input_transform", None)),
        utility_prior=copy.deepcopy(model.utility_prior),
    )
    return float(laplace_log_evidence(other))


def _refresh(model: PriorInformedPairwiseGP) -> None:
    with torch.no_grad():
        model._update(model.transform_inputs(model.datapoints))
