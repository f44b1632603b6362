import contextlib
from typing import get_args

import numpy as np
import torch
from botorch.fit import fit_gpytorch_mll
from botorch.models import PairwiseGP
from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood

from botorch_pkpbo.names import RECOMMENDATIONS, Recommendation
from botorch_pkpbo.recommendation import (
    RECOMMENDATION_RULES,
    RecommendationContext,
    best_asked_ride,
    box_maximizer,
)
from tests.botorch_pkpbo.helpers import random_problem


def fitted_problem():
    X, C, _ = random_problem(n=10, d=2, m=15, seed=1)
    model = PairwiseGP(X, C)
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
    return X, model


def context(X, model, answers_model=None):
    return RecommendationContext(
        rides=torch.cat([X, X[:3]]),  # a ride asked twice counts once
        comparisons=model.comparisons,
        bounds=torch.tensor([[0.0, 0.0], [1.0, 1.0]], dtype=torch.float64),
        model=lambda: model,
        answers_model=lambda: answers_model or model,
        prior_weight=lambda: 0.0,
        prior_model=lambda: model,
        seeded=contextlib.nullcontext,
        num_restarts=4,
        raw_samples=64,
    )


def test_the_registry_is_the_settings_vocabulary():
    assert tuple(RECOMMENDATION_RULES) == RECOMMENDATIONS == get_args(Recommendation)


def test_best_asked_ride_is_the_argmax_of_the_posterior_mean_among_the_rides():
    X, model = fitted_problem()
    theta, value = best_asked_ride(model, torch.cat([X, X]))
    with torch.no_grad():
        mean = model.posterior(X).mean.reshape(-1)
    index = int(torch.argmax(mean))
    np.testing.assert_array_equal(theta, X[index].numpy())
    assert value == float(mean[index])


def test_the_box_maximizer_is_no_worse_than_any_asked_ride():
    X, model = fitted_problem()
    theta, value = box_maximizer(context(X, model))
    _, best_ride = best_asked_ride(model, X)
    assert value >= best_ride - 1e-9 and np.all((0 <= theta) & (theta <= 1))


def test_the_answers_rule_ranks_with_the_answers_model():
    X, model = fitted_problem()
    other = PairwiseGP(X, torch.flip(model.comparisons, dims=[-1]))  # every answer the other way
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(other.likelihood, other))
    assert np.array_equal(RECOMMENDATION_RULES["asked"](context(X, model, other))[0], best_asked_ride(model, X)[0])
    assert np.array_equal(RECOMMENDATION_RULES["answers"](context(X, model, other))[0], best_asked_ride(other, X)[0])
