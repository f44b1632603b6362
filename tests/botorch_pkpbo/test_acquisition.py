import math

import numpy as np
import pytest
import torch
from botorch.acquisition.preference import AnalyticExpectedUtilityOfBestOption
from botorch.acquisition.prior_guided import PriorGuidedAcquisitionFunction
from botorch.fit import fit_gpytorch_mll
from botorch.models import PairwiseGP
from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood
from scipy.stats import norm

from botorch_pkpbo import UtilityPrior, grid
from botorch_pkpbo.acquisition import (
    ThetaPrior,
    next_pair_against_incumbent,
    pair_eubo,
    prior_guided_exponent,
)

BOUNDS = torch.tensor([[-3.0, -3.0], [1.0, 1.0]], dtype=torch.float64)


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    X = BOUNDS[0] + torch.rand(8, 2, dtype=torch.float64) * (BOUNDS[1] - BOUNDS[0])
    f = -(X + 1.0).square().sum(-1)
    pairs = [(i, j) if f[i] > f[j] else (j, i) for i, j in zip(range(0, 8, 2), range(1, 8, 2))]
    pairs += [(0, 3) if f[0] > f[3] else (3, 0), (2, 5) if f[2] > f[5] else (5, 2)]
    gp = PairwiseGP(X, torch.tensor(pairs))
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(gp.likelihood, gp))
    return gp


@pytest.fixture(scope="module")
def theta_prior():
    points = grid(BOUNDS.numpy(), 5)
    utilities = -((points + 1.0) ** 2).sum(1)
    return ThetaPrior(UtilityPrior.from_grid(points, utilities, BOUNDS.numpy()), BOUNDS)


def test_eubo_against_a_winner_is_the_closed_form_expected_improvement(model):
    # piBO multiplies the acquisition by a prior weight: this EUBO must be >= 0
    winner = torch.tensor([[-1.2, -0.7]], dtype=torch.float64)
    X = torch.tensor([[[0.5, -2.0]], [[-1.0, -1.0]], [[-2.9, 0.9]]], dtype=torch.float64)
    value = AnalyticExpectedUtilityOfBestOption(pref_model=model, previous_winner=winner)(X).detach()
    for x, v in zip(X, value):
        with torch.no_grad():
            joint = model.posterior(torch.cat([x, winner]))
        mean, cov = joint.mean.reshape(-1), joint.covariance_matrix.reshape(2, 2)
        m = float(mean[0] - mean[1])
        s = math.sqrt(float(cov[0, 0] + cov[1, 1] - 2 * cov[0, 1]))
        assert float(v) == pytest.approx(s * norm.pdf(m / s) + m * norm.cdf(m / s), rel=1e-9)
    assert (value >= 0).all()


def test_theta_prior_is_the_interpolated_dm_scores_on_the_unit_cube(theta_prior):
    X = torch.tensor([[[-1.0, -1.0], [1.0, -3.0]]], dtype=torch.float64)
    unit = (X - BOUNDS[0]) / (BOUNDS[1] - BOUNDS[0])
    torch.testing.assert_close(theta_prior.log_prob(X), theta_prior.utility_prior.standardized(unit))
    torch.testing.assert_close(theta_prior(X), theta_prior.log_prob(X).exp())
    assert theta_prior(X)[0, 0] > theta_prior(X)[0, 1]  # the DM's optimum at -1 is more probable than a corner
    assert (
        ThetaPrior(theta_prior.utility_prior, BOUNDS, temperature=2.0).log_prob(X).allclose(theta_prior.log_prob(X) / 2)
    )
    with pytest.raises(ValueError, match="temperature"):
        ThetaPrior(theta_prior.utility_prior, BOUNDS, temperature=0.0)


def test_prior_guided_weight_multiplies_the_improvement_by_the_decayed_prior(model, theta_prior):
    winner = torch.tensor([[-1.2, -0.7]], dtype=torch.float64)
    X = torch.tensor([[[0.5, -2.0]], [[-1.0, -1.0]]], dtype=torch.float64)
    exponent = prior_guided_exponent(3.0, 5)
    assert exponent == pytest.approx(0.5)
    eubo = AnalyticExpectedUtilityOfBestOption(pref_model=model, previous_winner=winner)
    guided = PriorGuidedAcquisitionFunction(eubo, theta_prior, prior_exponent=exponent)
    expected = eubo(X) * theta_prior(X).squeeze(-1) ** exponent
    torch.testing.assert_close(guided(X), expected)
    with pytest.raises(ValueError):
        prior_guided_exponent(-1.0, 0)


def test_a_strong_prior_pulls_the_challenger_to_the_dms_optimum(model, theta_prior):
    incumbent = torch.tensor([0.9, 0.9], dtype=torch.float64)
    torch.manual_seed(1)
    plain = next_pair_against_incumbent(model, BOUNDS, incumbent, 4, 64)
    torch.manual_seed(1)
    guided = next_pair_against_incumbent(model, BOUNDS, incumbent, 4, 64, prior=theta_prior, prior_exponent=50.0)
    torch.testing.assert_close(plain[0], incumbent)
    torch.testing.assert_close(guided[0], incumbent)
    dm_optimum = torch.tensor([-1.0, -1.0], dtype=torch.float64)
    assert (guided[1] - dm_optimum).norm() < 0.5
    assert (guided[1] - dm_optimum).norm() <= (plain[1] - dm_optimum).norm() + 1e-9


def test_pair_eubo_equals_botorch_eubo(model):
    pair = torch.tensor([[-1.0, 0.0], [0.5, 0.5]], dtype=torch.float64)
    expected = AnalyticExpectedUtilityOfBestOption(pref_model=model)(pair.unsqueeze(0))
    assert pair_eubo(model, pair) == pytest.approx(float(expected))
    assert np.isfinite(pair_eubo(model, pair))


def test_trust_region_is_clipped_to_the_box_and_shrinks_with_the_answers():
    from botorch_pkpbo.acquisition import refine_half_width, trust_region

    region = trust_region(torch.tensor([0.5, -3.0], dtype=torch.float64), BOUNDS, 0.25)
    torch.testing.assert_close(region, torch.tensor([[-0.5, -3.0], [1.0, -2.0]], dtype=torch.float64))
    assert refine_half_width(0) == 0.25 and refine_half_width(10) == pytest.approx(0.125)
    assert refine_half_width(1000) == 0.05
    with pytest.raises(ValueError):
        trust_region(BOUNDS[0], BOUNDS, 0.0)
    with pytest.raises(ValueError):
        refine_half_width(-1)


def test_a_challenger_in_a_region_stays_in_it(model):
    from botorch_pkpbo.acquisition import trust_region

    incumbent = torch.tensor([-1.0, -1.0], dtype=torch.float64)
    region = trust_region(incumbent, BOUNDS, 0.1)
    pair = next_pair_against_incumbent(model, BOUNDS, incumbent, 2, 32, region=region)
    assert ((pair[1] >= region[0] - 1e-12) & (pair[1] <= region[1] + 1e-12)).all()
