r"""Bayesian model averaging over the simulated comparisons' weight ``beta``.

How much the virtual decision maker's comparisons should count is judged by the
passenger's answers alone. For every ``beta`` of a grid, and for "no prior"
(``beta = inf``), the model ``M_beta`` holds the passenger's comparisons ``D`` and the
simulated ones ``D_sim`` with noise ``beta * sigma``, all with one kernel. Its weight is
the posterior probability of ``M_beta`` given the answers, from the conditional
evidence (Laplace, [Chu2005preference]_)

.. math::

    \log p(D \mid D_{sim}, \beta) = \log p(D, D_{sim} \mid \beta) - \log p(D_{sim} \mid \beta),

``log p(D)`` for "no prior": how well the simulation at that weight predicts what the
passenger said, not how well it explains itself. The joint evidence would not do: it
grows with the simulation's own self-consistency, so a fitted ``beta`` runs to its
lower bound even when the simulated answers are wrong.

:class:`PairwiseModelAverage` is the mixture as one BoTorch ``Model``: its posterior is
the Gaussian with the mixture's mean and covariance (exact first two moments), so
BoTorch's acquisition functions (EUBO, qEUBO, ``PosteriorMean``) take it unchanged,
and the models' disagreement adds to the variance where EUBO looks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, cast

import torch
from botorch.models.model import Model
from botorch.posteriors import GPyTorchPosterior
from botorch.posteriors.transformed import TransformedPosterior
from gpytorch.distributions import MultivariateNormal
from linear_operator.operators import DenseLinearOperator
from torch import Tensor
from torch.nn import ModuleList

#: The ``beta`` grid of :func:`beta_weights` (``inf``: no prior), log-spaced around the
#: paper's ``beta = 10``.
BETA_GRID: tuple[float, ...] = (3.0, 10.0, 30.0, 100.0, math.inf)

#: Components below this posterior weight are left out of the mixture (their weight
#: goes to the others), so that the acquisition evaluates only models that matter.
MIN_WEIGHT = 1e-3


def beta_weights(log_evidences: Tensor, min_weight: float = MIN_WEIGHT) -> Tensor:
    r"""Posterior model probabilities from log evidences under a uniform model prior.

    Args:
        log_evidences: ``K`` log evidences ``log p(D | M_k)``.
        min_weight: Weights below it are set to zero and the rest renormalized.

    Returns:
        ``K`` weights, non-negative, summing to 1.
    """
    if log_evidences.ndim != 1 or len(log_evidences) == 0:
        raise ValueError(f"log_evidences must be a non-empty 1-d tensor, got shape {tuple(log_evidences.shape)}.")
    if not torch.isfinite(log_evidences).all():
        raise ValueError(f"log_evidences must be finite, got {log_evidences.tolist()}.")
    weights = torch.softmax(log_evidences, dim=0)
    weights = torch.where(weights < min_weight, torch.zeros_like(weights), weights)
    return weights / weights.sum()


class PairwiseModelAverage(Model):
    r"""A weighted mixture of single-output models, its posterior moment-matched to a Gaussian.

    For ``q`` points the posterior is ``N(mu, Sigma)`` with ``mu = sum_k w_k mu_k`` and
    ``Sigma = sum_k w_k (Sigma_k + mu_k mu_k^T) - mu mu^T``: the mixture's mean and
    covariance. The posterior mean, and with it ``PosteriorMean`` and any argmax of it,
    is the mixture's exactly.

    Args:
        models: ``K`` fitted models of the same inputs (e.g. ``PairwiseGP``).
        weights: ``K`` non-negative weights summing to 1.
        labels: ``K`` names of the models (e.g. their ``beta``), for diagnostics.

    Example:
        >>> average = PairwiseModelAverage([prior_model, answers_model], torch.tensor([0.3, 0.7]))
        >>> acqf = AnalyticExpectedUtilityOfBestOption(pref_model=average)
    """

    def __init__(self, models: Sequence[Model], weights: Tensor, labels: Sequence[float] | None = None) -> None:
        super().__init__()
        if len(models) == 0:
            raise ValueError("models must hold at least one model.")
        weights = torch.as_tensor(weights, dtype=torch.float64)
        if weights.shape != (len(models),):
            raise ValueError(
                f"weights must have one entry per model ({len(models)}), got shape {tuple(weights.shape)}."
            )
        if not (torch.isfinite(weights).all() and (weights >= 0).all()) or abs(float(weights.sum()) - 1.0) > 1e-6:
            raise ValueError(f"weights must be non-negative and sum to 1, got {weights.tolist()}.")
        if labels is not None and len(labels) != len(models):
            raise ValueError(f"labels must have one entry per model ({len(models)}), got {len(labels)}.")
        if any(m.num_outputs != 1 for m in models):
            raise ValueError("every model of the average must have a single output (a utility).")
        self.models = ModuleList(models)
        self.register_buffer("weights", weights)
        self.labels: tuple[float, ...] = tuple(labels) if labels is not None else tuple(range(len(models)))

    @property
    def components(self) -> list[Model]:
        r"""The averaged models, in order."""
        return [cast(Model, m) for m in self.models]

    @property
    def model_weights(self) -> Tensor:
        r"""``K`` weights of :attr:`components`."""
        return cast(Tensor, self.weights)

    @property
    def num_outputs(self) -> int:
        return 1

    @property
    def batch_shape(self) -> torch.Size:
        return self.components[0].batch_shape

    @property
    def covar_module(self) -> Any:
        r"""The kernel of the most probable model (one kernel for all in a ``beta`` average)."""
        return self.components[int(torch.argmax(self.model_weights))].covar_module

    @property
    def datapoints(self) -> Tensor:
        r"""The first model's datapoints (BoTorch's EUBO reads their dtype and device)."""
        return cast(Tensor, self.components[0].datapoints)

    @property
    def most_probable_label(self) -> float:
        r"""The label of the model of largest weight."""
        return self.labels[int(torch.argmax(self.model_weights))]

    def posterior(
        self,
        X: Tensor,
        output_indices: list[int] | None = None,
        observation_noise: bool | Tensor = False,
        posterior_transform: Any = None,
        **kwargs: Any,
    ) -> GPyTorchPosterior | TransformedPosterior:
        r"""The moment-matched mixture posterior at ``X``.

        Args:
            X: ``batch_shape x q x d`` inputs.
            output_indices: Must be ``None`` or ``[0]`` (one output).
            observation_noise: Passed to every model.
            posterior_transform: Applied to the mixture's posterior.

        Returns:
            A ``GPyTorchPosterior`` over ``batch_shape x q`` (mean ``batch_shape x q x 1``).
        """
        if output_indices not in (None, [0]):
            raise ValueError(f"a model average has one output; got output_indices={output_indices}.")
        weights = self.model_weights.to(X)
        mean = torch.zeros(())
        second = torch.zeros(())
        for weight, model in zip(weights, self.components, strict=True):
            distribution = cast(GPyTorchPosterior, model.posterior(X, observation_noise=observation_noise)).distribution
            component_mean = distribution.mean
            mean = mean + weight * component_mean
            outer = component_mean.unsqueeze(-1) * component_mean.unsqueeze(-2)
            second = second + weight * (distribution.covariance_matrix + outer)
        covariance = second - mean.unsqueeze(-1) * mean.unsqueeze(-2)
        covariance = 0.5 * (covariance + covariance.transpose(-1, -2))
        # lazy, as PairwiseGP's: a covariance of many points is near singular, and a dense
        # MultivariateNormal would factorize it at construction
        posterior = GPyTorchPosterior(MultivariateNormal(mean, DenseLinearOperator(covariance)))
        return posterior_transform(posterior) if posterior_transform is not None else posterior
