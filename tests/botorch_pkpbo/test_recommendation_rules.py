import contextlib

import numpy as np
import pytest
import torch
from botorch.fit import fit_gpytorch_mll
from botorch.models import PairwiseGP
from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood

from botorch_pkpbo import PBOLoop, PBOSettings, PriorData, grid, recommendation, select_pairs
from botorch_pkpbo.loop import LoopError
from botorch_pkpbo.recommendation import (
    HYSTERESIS_PROBABILITY,
    RECOMMENDATION_RULES,
    RecommendationContext,
    best_asked_ride,
    hysteresis,
    latest_winner,
)

BOUNDS = ((0.0, 0.0), (1.0, 1.0))


def utility(theta):
    return -float(((np.asarray(theta) - 0.3) ** 2).sum())


def prior(sign=1.0):
    points = grid(np.array(BOUNDS), 4)
    u = np.array([sign * utility(p) for p in points])
    return PriorData.from_pairs(points, u, select_pairs(u, 9))


def answered_loop(acquisition="eubo_hedge", answers=5, **kwargs):
    loop = PBOLoop(
        PBOSettings(bounds=BOUNDS, num_restarts=2, raw_samples=32, acquisition=acquisition, **kwargs), prior()
    )
    for _ in range(answers):
        a, b = loop.ask()
        loop.tell("a" if utility(a) >= utility(b) else "b")
    return loop


def context_of(X, C, model):
    return RecommendationContext(
        rides=X,
        comparisons=C,
        bounds=torch.tensor(BOUNDS, dtype=torch.float64),
        model=lambda: model,
        answers_model=lambda: model,
        prior_weight=lambda: 0.0,
        prior_model=lambda: model,
        seeded=contextlib.nullcontext,
    )


def test_rules_do_not_change_the_pairs():
    plain, logged = answered_loop(answers=0), answered_loop(answers=0)
    for _ in range(6):
        pair, same = plain.ask(), logged.ask()
        np.testing.assert_array_equal(pair[0], same[0])
        np.testing.assert_array_equal(pair[1], same[1])
        for rule in RECOMMENDATION_RULES:
            logged.recommend(rule)
        winner = "a" if utility(pair[0]) >= utility(pair[1]) else "b"
        plain.tell(winner)
        logged.tell(winner)


def test_before_any_answer_every_rule_gives_the_dms_best_grid_point():
    loop = answered_loop(answers=0)
    best = prior().grid[np.argmax(prior().utilities)]
    for rule in RECOMMENDATION_RULES:
        np.testing.assert_array_equal(loop.recommend(rule)[0], best)


def test_rules_that_pick_an_asked_ride_pick_one():
    loop = answered_loop()
    asked = {tuple(row) for row in loop.X.numpy()}
    for rule in ("asked", "answers", "average", "latest_winner", "hysteresis"):
        assert tuple(loop.recommend(rule)[0]) in asked
    np.testing.assert_array_equal(loop.best()[0], loop.recommend("box")[0])
    with pytest.raises(LoopError, match="unknown recommendation rule"):
        loop.recommend("median")


def test_latest_winner_is_the_winner_of_the_last_comparison():
    loop = answered_loop()
    np.testing.assert_array_equal(loop.recommend("latest_winner")[0], loop.X[loop.C[-1, 0]].numpy())


def test_the_prior_weight_is_the_sigmoid_of_the_evidence_gain():
    agree = answered_loop(model_selection="evidence")
    weight = agree.prior_weight()
    gain = agree._log_evidence_gain
    assert weight == pytest.approx(1 / (1 + np.exp(-gain)))
    fixed = answered_loop(model_selection="none")  # computed on demand when the selection did not
    assert 0.0 < fixed.prior_weight() < 1.0 and fixed._log_evidence_gain is not None
    plain = PBOLoop(PBOSettings(bounds=BOUNDS, simulated_comparisons=False))
    assert plain.prior_weight() == 0.0


def test_the_average_is_the_answers_rule_at_weight_zero_and_the_prior_rule_at_one():
    loop = answered_loop(model_selection="none")
    context = loop._recommendation_context()
    for weight, model in ((0.0, loop.answers_model()), (1.0, loop.model())):
        context.prior_weight = lambda weight=weight: weight
        theta, _ = RECOMMENDATION_RULES["average"](context)
        np.testing.assert_array_equal(theta, best_asked_ride(model, loop.X)[0])


def walk(model, rides):
    r"""The hysteresis walk written out: move to a later ride when P(better) >= 0.75."""
    current = 0
    for candidate in range(1, len(rides)):
        posterior = model.posterior(rides[[current, candidate]])
        mean, cov = posterior.mean.reshape(-1), posterior.covariance_matrix.reshape(2, 2)
        z = (mean[1] - mean[0]) / (cov[0, 0] + cov[1, 1] - 2 * cov[0, 1]).sqrt()
        if float(torch.distributions.Normal(0.0, 1.0).cdf(z)) >= HYSTERESIS_PROBABILITY:
            current = candidate
    return rides[current]


@pytest.mark.parametrize("wins", [1, 4])
def test_hysteresis_moves_only_on_evidence(wins):
    X = torch.tensor([[0.1, 0.1], [0.9, 0.9], [0.3, 0.3], [0.31, 0.3]], dtype=torch.float64)
    # ride 2 beats ride 0 `wins` times; ride 3 won its only comparison, against ride 1
    C = torch.tensor([[0, 1], *[[2, 0]] * wins, [2, 1], [3, 1]])
    model = PairwiseGP(X, C)
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
    theta, _ = hysteresis(context_of(X, C, model))
    np.testing.assert_array_equal(theta, walk(model, X).numpy())
    if wins == 4:
        assert not np.array_equal(theta, X[0].numpy())  # repeated wins moved it off the first ride
    np.testing.assert_array_equal(latest_winner(context_of(X, C, model))[0], X[3].numpy())


@pytest.mark.parametrize("agrees, rule", [(True, "latest_winner"), (False, "box")])
def test_the_agreement_rule_keeps_the_latest_winner_only_while_the_answers_agree(agrees, rule):
    loop = answered_loop()
    context = loop._recommendation_context()
    context.prior_agrees = lambda: agrees
    expected = loop.recommend(rule)
    for recommend in (loop.recommend, None):  # the loop's cache, or the rule called on the context
        context.recommend = recommend
        theta, value = RECOMMENDATION_RULES["agreement"](context)
        np.testing.assert_array_equal(theta, expected[0])
        assert value == pytest.approx(expected[1])


def test_a_loop_logging_box_and_agreement_optimizes_the_box_once(monkeypatch):
    loop = answered_loop(answers=3, model_selection="agreement", recommendation="agreement")
    loop.prior_agrees = lambda: False
    calls = []
    original = recommendation.optimize_acqf
    monkeypatch.setattr(recommendation, "optimize_acqf", lambda *a, **k: calls.append(1) or original(*a, **k))
    box, agreement = loop.recommend("box"), loop.recommend("agreement")
    assert len(calls) == 1
    np.testing.assert_array_equal(box[0], agreement[0])
