r"""How far to trust each source of prior knowledge: rank-weighting by the passenger's answers.

After RGPE (ranking-weighted Gaussian process ensembles, [Feurer2018rgpe]_), made
pairwise: a source's model (e.g. the virtual DM's simulated comparisons and the
passenger's answers, :class:`~botorch_pkpbo.models.PriorInformedPairwiseGP`) and the
model of the answers alone are judged by one thing, how well each predicts the
passenger's answers. Each answer ``k`` is held out in turn; the model fitted to the
other answers (its kernel fixed, so a held-out answer cannot tune it) gives the
posterior of the utility difference ``f(winner_k) - f(loser_k)``, and a sample that
puts the loser first misranks it. A model's *ranking loss* in a joint sample is the
number of answers it misranks; the weight of a model is the share of samples in which
its loss is the lowest. Ties go to the model listed first (the sources before the
answers model), so the prior is trusted until the answers rank better without it, and
with no answer at all it is trusted alone.

The weights need no threshold and no noise model of their own: a noisy passenger's
wrong answers count against every model alike. They combine the models in a
:class:`~botorch_pkpbo.model_average.PairwiseModelAverage` (the mixture's exact mean and
covariance), which BoTorch's acquisition functions take unchanged; several sources
(the DM, earlier passengers) are weighed the same way, each against the others.

.. [Feurer2018rgpe] M. Feurer, B. Letham, E. Bakshy. Scalable Meta-Learning for
   Bayesian Optimization using Ranking-Weighted Gaussian Process Ensembles. AutoML
   Workshop at ICML 2018.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import cast

import torch
from botorch.models.model import Model
from botorch.posteriors import GPyTorchPosterior
from torch import Tensor

#: Joint samples of every model's held-out predictions behind the weights.
RANK_SAMPLES = 512


def misranked(differences: Tensor) -> Tensor:
    r"""Which sampled utility differences ``f(winner) - f(loser)`` rank an answer wrongly.

    Args:
        differences: ``S x m`` samples of the winner's utility minus the loser's.

    Returns:
        ``S x m`` bool: the loser sampled above the winner (a tie is no error).
    """
    return differences < 0


def ranking_losses(utilities: Tensor, comparisons: Tensor) -> Tensor:
    r"""The number of answers each sampled utility misranks.

    Args:
        utilities: ``S x n`` sampled utilities of the rides.
        comparisons: ``m x 2`` comparisons into the rides (winner first).

    Returns:
        ``S`` counts.
    """
    if comparisons.ndim != 2 or comparisons.shape[-1] != 2:
        raise ValueError(f"comparisons must be m x 2, got shape {tuple(comparisons.shape)}.")
    differences = utilities[..., comparisons[:, 0]] - utilities[..., comparisons[:, 1]]
    return misranked(differences).sum(-1)


def held_out_differences(
    model_given: Callable[[Tensor], Model], datapoints: Tensor, comparisons: Tensor, normals: Tensor
) -> Tensor:
    r"""Samples of each answer's utility difference predicted without that answer.

    Args:
        model_given: ``comparisons -> model`` of ``datapoints`` and those comparisons
            (and whatever else the model holds, e.g. simulated comparisons), at fixed
            hyperparameters.
        datapoints: ``n x d`` rides.
        comparisons: ``m x 2`` answers into ``datapoints`` (winner first).
        normals: ``S x m`` standard normal draws (shared by every model judged).

    Returns:
        ``S x m`` samples of ``f(winner_k) - f(loser_k)`` under the model without answer ``k``.
    """
    m = len(comparisons)
    out = torch.empty(normals.shape[0], m, dtype=normals.dtype)
    for k in range(m):
        others = torch.cat([comparisons[:k], comparisons[k + 1 :]])
        posterior = cast(GPyTorchPosterior, model_given(others).posterior(datapoints[comparisons[k]]))
        mean = posterior.mean.reshape(2)
        covariance = posterior.distribution.covariance_matrix.reshape(2, 2)
        variance = (covariance[0, 0] + covariance[1, 1] - 2 * covariance[0, 1]).clamp_min(0.0)
        out[:, k] = (mean[0] - mean[1]) + variance.sqrt() * normals[:, k]
    return out


def rank_weights(losses: Sequence[Tensor]) -> Tensor:
    r"""Each model's share of samples in which its ranking loss is the lowest.

    Args:
        losses: ``K`` tensors of ``S`` ranking losses, one per model, the same samples;
            on a tie the model listed first takes the sample.

    Returns:
        ``K`` weights, non-negative, summing to 1.
    """
    if not losses:
        raise ValueError("rank_weights needs at least one model's losses.")
    table = torch.stack([torch.as_tensor(loss, dtype=torch.float64) for loss in losses])
    if table.ndim != 2 or table.shape[1] == 0:
        raise ValueError(f"losses must be K tensors of S > 0 samples, got shape {tuple(table.shape)}.")
    winners = table.argmin(dim=0)  # the first of the lowest: ties to the model listed first
    return torch.bincount(winners, minlength=len(losses)).to(torch.float64) / table.shape[1]


def held_out_rank_weights(
    models_given: Sequence[Callable[[Tensor], Model]],
    datapoints: Tensor,
    comparisons: Tensor,
    num_samples: int = RANK_SAMPLES,
    seed: int = 0,
) -> Tensor:
    r"""The rank weights of models judged by their held-out predictions of the answers.

    Args:
        models_given: ``K`` builders ``comparisons -> model`` (the sources first, the
            answers model last).
        datapoints: ``n x d`` rides.
        comparisons: ``m x 2`` answers (winner first); with none every weight goes to
            the first model.
        num_samples: Joint samples of the held-out predictions.
        seed: Seed of the samples (common to every model).

    Returns:
        ``K`` weights summing to 1.
    """
    if len(comparisons) == 0:
        return torch.nn.functional.one_hot(torch.tensor(0), len(models_given)).to(torch.float64)
    generator = torch.Generator().manual_seed(seed)
    normals = torch.randn(num_samples, len(comparisons), generator=generator, dtype=torch.float64)
    losses = [
        misranked(held_out_differences(given, datapoints, comparisons, normals)).sum(-1) for given in models_given
    ]
    return rank_weights(losses)
