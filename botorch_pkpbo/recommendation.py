r"""Recommendation rules: the ``theta`` a PBO loop recommends after its answers, by name.

A rule maps a :class:`RecommendationContext` (the loop's models, judged rides, bounds
and seeds) to ``(theta, posterior mean utility)``. The recommendation never changes
which rides are asked, so one run can log every rule at no extra ride
(:meth:`~botorch_pkpbo.loop.PBOLoop.recommend`). :data:`RECOMMENDATION_RULES` maps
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
from botorch.models.model import Model
from botorch.optim import optimize_acqf
from botorch.posteriors import GPyTorchPosterior
from torch import Tensor

Array = npt.NDArray[np.float64]


@dataclass
class RecommendationContext:
    r"""What a rule may use to recommend after at least one comparison.

    Attributes:
        rides: ``n x d`` rides the passenger judged (with repeats), in the order asked.
        comparisons: ``m x 2`` comparisons into ``rides`` (winner first), in order.
        bounds: ``2 x d`` box of ``theta``.
        model: The selected model.
        answers_model: The model of the passenger's comparisons alone.
        prior_weight: The posterior probability of the prior-informed model against
            the answers model (``sigmoid`` of the conditional log evidence gain); 0
            without a prior.
        prior_model: The prior-informed model (the selected one if the prior is used).
        seeded: A context manager that seeds the rule's optimization.
        num_restarts: ``optimize_acqf`` restarts.
        raw_samples: ``optimize_acqf`` raw samples.
        prior_agrees: Whether the passenger's answers agree with the virtual DM
            (:func:`~botorch_pkpbo.prior_agreement.prior_agrees`; ``False`` without a prior).
        recommend: Another rule's result by name, for a rule that hands over to one
            (a loop passes its cached :meth:`~botorch_pkpbo.loop.PBOLoop.recommend`, so
            logging both optimizes once); ``None`` calls the rule on this context.
    """

    rides: Tensor
    comparisons: Tensor
    bounds: Tensor
    model: Callable[[], Model]
    answers_model: Callable[[], PairwiseGP]
    prior_weight: Callable[[], float]
    prior_model: Callable[[], Model]
    seeded: Callable[[], AbstractContextManager[None]]
    num_restarts: int = 8
    raw_samples: int = 256
    prior_agrees: Callable[[], bool] = lambda: False
    recommend: Callable[[str], tuple[Array, float]] | None = None

    def by_rule(self, rule: str) -> tuple[Array, float]:
        r"""The result of the rule named ``rule`` (a key of :data:`RECOMMENDATION_RULES`)."""
        return RECOMMENDATION_RULES[rule](self) if self.recommend is None else self.recommend(rule)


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


def best_asked_ride(model: Model, rides: Tensor) -> tuple[Array, float]:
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


def _unique_in_order(rides: Tensor) -> Tensor:
    r"""The distinct rides in the order first asked: ``k x d``."""
    unique, inverse = torch.unique(rides, dim=0, return_inverse=True)
    first = torch.full((len(unique),), len(rides), dtype=torch.long).scatter_reduce(
        0, inverse, torch.arange(len(rides)), reduce="amin"
    )
    return unique[torch.argsort(first)]


def best_asked_by_average(context: RecommendationContext) -> tuple[Array, float]:
    r"""The judged ride of largest model-averaged posterior mean: the prior-informed and
    the answers model weighted by their posterior probabilities (Bayesian model averaging
    of the two, from the evidence of the passenger's answers given each)."""
    weight = context.prior_weight()
    unique = torch.unique(context.rides, dim=0)
    answers_model = context.answers_model()  # fitted outside no_grad: a fit needs gradients
    prior_model = context.prior_model() if weight > 0 else None
    with torch.no_grad():
        answers = cast(GPyTorchPosterior, answers_model.posterior(unique)).mean.reshape(-1)
        if prior_model is not None:
            prior = cast(GPyTorchPosterior, prior_model.posterior(unique)).mean.reshape(-1)
            answers = weight * prior + (1 - weight) * answers
    index = int(torch.argmax(answers))
    return unique[index].numpy().copy(), float(answers[index])


def latest_winner(context: RecommendationContext) -> tuple[Array, float]:
    r"""The winner of the latest comparison (GLISp's incumbent)."""
    winner = context.rides[context.comparisons[-1, 0]]
    model = context.model()  # fitted outside no_grad: a fit needs gradients
    with torch.no_grad():
        value = cast(GPyTorchPosterior, model.posterior(winner.unsqueeze(0))).mean.reshape(-1)
    return winner.numpy().copy(), float(value[0])


#: How sure the answers model must be that a later ride is better before the
#: :func:`hysteresis` recommendation moves to it.
HYSTERESIS_PROBABILITY = 0.75


def hysteresis(context: RecommendationContext) -> tuple[Array, float]:
    r"""A recommendation that moves only when the passenger's answers give evidence.

    Walking through the judged rides in the order asked, from the first, it moves to a
    ride only if the answers model holds it better than the current one with
    probability at least :data:`HYSTERESIS_PROBABILITY`; a function of the data, so a
    restored session recommends the same ride.
    """
    model = context.answers_model()
    rides = _unique_in_order(context.rides)
    with torch.no_grad():
        posterior = cast(GPyTorchPosterior, model.posterior(rides))
        mean, covariance = posterior.mean.reshape(-1), posterior.covariance_matrix.reshape(len(rides), len(rides))
    current = 0
    for candidate in range(1, len(rides)):
        variance = covariance[candidate, candidate] + covariance[current, current] - 2 * covariance[candidate, current]
        z = (mean[candidate] - mean[current]) / variance.clamp_min(1e-12).sqrt()
        if float(torch.special.ndtr(z)) >= HYSTERESIS_PROBABILITY:
            current = candidate
    return rides[current].numpy().copy(), float(mean[current])


def agreement(context: RecommendationContext) -> tuple[Array, float]:
    r"""The latest winner while the passenger's answers agree with the virtual DM (the
    ride :class:`~botorch_pkpbo.policies.AgreementKeepPair` keeps), the box maximizer
    once they speak against it (where both rides explore)."""
    return context.by_rule("latest_winner" if context.prior_agrees() else "box")


#: ``PBOSettings.recommendation`` -> its rule.
RECOMMENDATION_RULES: dict[str, Callable[[RecommendationContext], tuple[Array, float]]] = {
    "box": box_maximizer,
    "asked": best_asked,
    "answers": best_asked_by_answers,
    "average": best_asked_by_average,
    "latest_winner": latest_winner,
    "hysteresis": hysteresis,
    "agreement": agreement,
}
