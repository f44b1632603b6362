r"""Recommendation rules: the ``theta`` a PBO loop recommends after its answers, by name.

A rule maps a :class:`RecommendationContext` (the loop's models, judged rides, bounds
and seeds) to ``(theta, posterior mean utility)``. :data:`RECOMMENDATION_RULES` maps
``PBOSettings.recommendation`` to the rule; a new rule is one function here, its name
in :data:`botorch_pkpbo.names.Recommendation`, and its tests.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import cast

import numpy as np
import numpy.typing as npt
import torch
from botorch.acquisition import PosteriorMean
from botorch.models import PairwiseGP
from botorch.optim import optimize_acqf
from botorch.posteriors import GPyTorchPosterior
from torch import Tensor

Array = npt.NDArray[np.float64]


@dataclass
class RecommendationContext:
    r"""What a rule may use to recommend after at least one comparison.

    Attributes:
        rides: ``n x d`` rides the passenger judged (with repeats).
        bounds: ``2 x d`` box of ``theta``.
        model: The selected model.
        answers_model: The model of the passenger's comparisons alone.
        seeded: A context manager that seeds the rule's optimization.
        num_restarts: ``optimize_acqf`` restarts.
        raw_samples: ``optimize_acqf`` raw samples.
    """

    rides: Tensor
    bounds: Tensor
    model: Callable[[], PairwiseGP]
    answers_model: Callable[[], PairwiseGP]
    seeded: Callable[[], AbstractContextManager[None]]
    num_restarts: int = 8
    raw_samples: int = 256


def box_maximizer(context: RecommendationContext) -> tuple[Array, float]:
    r"""The posterior-mean argmax of the selected model over the box (the paper's)."""
    model = context.model()
    with context.seeded():
        candidate, value = optimize_acqf(
            PosteriorMean(model),
            bounds=context.bounds,
            q=1,
            num_restarts=context.num_restarts,
            raw_samples=context.raw_samples,
        )
    return candidate[0].detach().numpy().copy(), float(cast(Tensor, value))


def best_asked_ride(model: PairwiseGP, rides: Tensor) -> tuple[Array, float]:
    r"""The judged ride of largest posterior mean under ``model`` (the first of equals: stable order).

    Args:
        model: A fitted preference model.
        rides: ``n x d`` judged rides (repeats allowed).

    Returns:
        ``(theta, posterior mean)`` of that ride.
    """
    unique = torch.unique(rides, dim=0)
    with torch.no_grad():
        mean = cast(GPyTorchPosterior, model.posterior(unique)).mean.reshape(-1)
    index = int(torch.argmax(mean))
    return unique[index].numpy().copy(), float(mean[index])


def best_asked(context: RecommendationContext) -> tuple[Array, float]:
    r"""The judged ride the selected model ranks highest: a ride the passenger knows."""
    return best_asked_ride(context.model(), context.rides)


def best_asked_by_answers(context: RecommendationContext) -> tuple[Array, float]:
    r"""The judged ride the answers model ranks highest: the prior never outvotes the passenger."""
    return best_asked_ride(context.answers_model(), context.rides)


#: ``PBOSettings.recommendation`` -> its rule.
RECOMMENDATION_RULES: dict[str, Callable[[RecommendationContext], tuple[Array, float]]] = {
    "box": box_maximizer,
    "asked": best_asked,
    "answers": best_asked_by_answers,
}
