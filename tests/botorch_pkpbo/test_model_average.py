import math

import numpy as np
import pytest
import torch
from botorch.acquisition import PosteriorMean
from botorch.acquisition.preference import AnalyticExpectedUtilityOfBestOption, qExpectedUtilityOfBestOption
from botorch.sampling import SobolQMCNormalSampler

from botorch_pkpbo import (
    BETA_GRID,
    PairwiseModelAverage,
    PBOLoop,
    PBOSettings,
    PriorInformedPairwiseGP,
    SettingsError,
    beta_weights,
    laplace_log_evidence,
)
from botorch_pkpbo.fitting import ModelBuilder

from .test_fitting import BOUNDS, answers, prior, settings, utility


def two_models() -> tuple[PriorInformedPairwiseGP, PriorInformedPairwiseGP]:
    X, C = answers(4)
    agreeing = PriorInformedPairwiseGP(X, C)
    flipped = PriorInformedPairwiseGP(X, C.flip(-1))
    return agreeing, flipped


def test_the_posterior_has_the_mixtures_mean_and_covariance():
    first, second = two_models()
    w = torch.tensor([0.3, 0.7], dtype=torch.float64)
    X = torch.rand(3, 2, 2, dtype=torch.float64)
    posterior = PairwiseModelAverage([first, second], w).posterior(X)
    p1, p2 = first.posterior(X).distribution, second.posterior(X).distribution
    mean = 0.3 * p1.mean + 0.7 * p2.mean
    torch.testing.assert_close(posterior.mean.squeeze(-1), mean)
    # the law of total covariance: E[Cov | k] + Cov(E[. | k])
    expected = 0.3 * p1.covariance_matrix + 0.7 * p2.covariance_matrix
    for wk, pk in ((0.3, p1), (0.7, p2)):
        delta = (pk.mean - mean).unsqueeze(-1)
        expected = expected + wk * delta * delta.transpose(-1, -2)
    torch.testing.assert_close(posterior.covariance_matrix, expected)


def test_the_moments_match_samples_of_the_mixture():
    first, second = two_models()
    X = torch.rand(1, 2, 2, dtype=torch.float64)
    posterior = PairwiseModelAverage([first, second], torch.tensor([0.25, 0.75])).posterior(X)
    torch.manual_seed(0)
    n = 200_000
    pick = torch.rand(n) < 0.25
    samples = torch.where(
        pick.view(-1, 1, 1),
        first.posterior(X).distribution.sample(torch.Size([n])),
        second.posterior(X).distribution.sample(torch.Size([n])),
    ).reshape(n, 2)
    torch.testing.assert_close(posterior.mean.reshape(2), samples.mean(0), atol=0.02, rtol=0.0)
    torch.testing.assert_close(posterior.covariance_matrix.reshape(2, 2), samples.T.cov(), atol=0.03, rtol=0.02)


def test_one_model_of_weight_one_is_that_model():
    first, second = two_models()
    average = PairwiseModelAverage([first, second], torch.tensor([1.0, 0.0]))
    pair = torch.rand(5, 2, 2, dtype=torch.float64)
    eubo = AnalyticExpectedUtilityOfBestOption(pref_model=average)
    torch.testing.assert_close(eubo(pair), AnalyticExpectedUtilityOfBestOption(pref_model=first)(pair))
    torch.testing.assert_close(PosteriorMean(average)(pair[:, :1]), PosteriorMean(first)(pair[:, :1]))


def test_botorchs_preference_acquisitions_take_the_average():
    first, second = two_models()
    average = PairwiseModelAverage([first, second], torch.tensor([0.5, 0.5]))
    pair = torch.rand(4, 2, 2, dtype=torch.float64)
    analytic = AnalyticExpectedUtilityOfBestOption(pref_model=average)(pair)
    sampler = SobolQMCNormalSampler(torch.Size([4096]), seed=0)
    mc = qExpectedUtilityOfBestOption(pref_model=average, sampler=sampler)(pair)
    torch.testing.assert_close(mc, analytic, atol=0.02, rtol=0.02)


@pytest.mark.parametrize(
    "weights, message",
    [([0.5], "one entry per model"), ([0.5, 0.6], "sum to 1"), ([1.5, -0.5], "non-negative"), ([math.nan, 1], "sum")],
)
def test_bad_weights_are_named(weights, message):
    first, second = two_models()
    with pytest.raises(ValueError, match=message):
        PairwiseModelAverage([first, second], torch.tensor(weights, dtype=torch.float64))


def test_beta_weights_are_the_softmax_without_negligible_models():
    log_evidence = torch.tensor([-3.0, -2.0, -12.0], dtype=torch.float64)
    softmax = torch.softmax(log_evidence, 0)
    weights = beta_weights(log_evidence)
    assert float(weights[2]) == 0.0
    torch.testing.assert_close(weights[:2], softmax[:2] / softmax[:2].sum())
    torch.testing.assert_close(beta_weights(log_evidence, min_weight=0.0), softmax)
    with pytest.raises(ValueError, match="finite"):
        beta_weights(torch.tensor([0.0, math.nan]))


def test_the_weights_are_the_conditional_evidences_of_the_grid():
    X, C = answers(6)
    builder = ModelBuilder(settings(model_selection="average"), prior())
    prior_model = builder.prior_model(X, C, beta=10.0)
    fitted = builder.beta_average(X, C, prior_model)
    expected = []
    for beta in BETA_GRID:
        model = builder._at_kernel(prior_model, X, C, beta=None if math.isinf(beta) else beta)
        evidence = laplace_log_evidence(model) if math.isinf(beta) else builder.evidence_given_prior(model)
        expected.append(float(evidence))
    weights = beta_weights(torch.tensor(expected, dtype=torch.float64))
    average = fitted.model
    assert isinstance(average, PairwiseModelAverage) and fitted.name == "average"
    kept = [b for b, w in zip(BETA_GRID, weights, strict=True) if w > 0]
    assert average.labels == tuple(kept)
    torch.testing.assert_close(average.model_weights, weights[weights > 0] / weights[weights > 0].sum())
    assert fitted.log_evidence_gain == pytest.approx(math.log((1 - float(weights[-1])) / float(weights[-1])))


def test_answers_against_the_prior_move_the_weight_to_no_prior():
    X, C = answers(10)
    strong, weak = {}, {}
    for sign in (1.0, -1.0):
        builder = ModelBuilder(settings(model_selection="average"), prior(sign))
        average = builder.select(X, C, beta=10.0).model
        weights = dict(zip(average.labels, average.model_weights.tolist(), strict=True))
        strong[sign] = sum(w for beta, w in weights.items() if beta <= 10.0)
        weak[sign] = sum(w for beta, w in weights.items() if beta >= 100.0)
    assert strong[1.0] > 0.5 > strong[-1.0]
    assert weak[-1.0] > 0.5 > weak[1.0]


def test_the_average_needs_simulated_comparisons():
    with pytest.raises(SettingsError, match="simulated_comparisons"):
        PBOSettings(bounds=BOUNDS, model_selection="average", simulated_comparisons=False, prior_mean=True)


def test_a_loop_runs_on_the_average_and_reports_its_beta():
    loop = PBOLoop(PBOSettings.for_method("pk_pbo_bma", np.array(BOUNDS), num_restarts=2, raw_samples=32), prior())
    for _ in range(3):
        a, b = loop.ask()
        loop.tell("a" if utility(a) >= utility(b) else "b")
    loop.ask()
    model = loop.model()
    assert isinstance(model, PairwiseModelAverage) and loop.selected_model == "average"
    assert loop.diagnostics()["beta"] == model.most_probable_label
    assert 0.0 < loop.prior_weight() < 1.0
    for rule in ("box", "asked", "answers", "average", "latest_winner", "hysteresis"):
        theta, value = loop.recommend(rule)
        assert theta.shape == (2,) and math.isfinite(value)
