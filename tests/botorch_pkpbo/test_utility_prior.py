import math

import numpy as np
import pytest
import torch
from botorch.models.transforms.input import Normalize
from scipy.stats import norm

from botorch_pkpbo import PriorInformedPairwiseGP, find_map_utility, grid
from botorch_pkpbo.laplace import laplace_log_evidence
from botorch_pkpbo.likelihoods import SplitProbitLikelihood
from botorch_pkpbo.utility_prior import UtilityPrior, rank_normal_scores

BOUNDS = np.array([[0.0, 0.0], [1.0, 1.0]])


def test_rank_normal_scores_closed_form_ties_and_failures():
    scores = rank_normal_scores([3.0, -np.inf, 1.0, 1.0])
    # ranks: -inf -> 1, the two 1.0 share (2 + 3) / 2, 3.0 -> 4; N = 4
    np.testing.assert_allclose(scores, norm.ppf((np.array([4.0, 1.0, 2.5, 2.5]) - 0.5) / 4))
    with pytest.raises(ValueError, match="NaN"):
        rank_normal_scores([1.0, np.nan])


def test_interpolant_reproduces_the_grid_and_keeps_the_optimum():
    points = grid(BOUNDS, 6)
    u = -((points - 0.62) ** 2).sum(1)
    prior = UtilityPrior.from_grid(points, u, BOUNDS)
    unit = torch.as_tensor(points)
    g = prior.standardized(unit)
    # kernel regression with a nugget and a LOO-chosen lengthscale smooths a little
    np.testing.assert_allclose(g.detach().numpy(), rank_normal_scores(u), atol=0.15)
    assert np.corrcoef(g.detach().numpy(), rank_normal_scores(u))[0, 1] > 0.99
    assert int(g.argmax()) == int(np.argmax(u))
    assert prior(unit).shape == (36,) and prior(unit.reshape(6, 6, 2)).shape == (6, 6)


def model_pair(scale: float):
    torch.manual_seed(0)
    points = grid(BOUNDS, 5)
    prior = UtilityPrior.from_grid(points, -((points - 0.3) ** 2).sum(1), BOUNDS, scale=scale, lengthscale=0.3)
    X = torch.rand(8, 2, dtype=torch.float64)
    C = torch.tensor([[0, 1], [2, 3], [4, 5], [6, 7], [1, 2]])
    model = PriorInformedPairwiseGP(
        X, C, utility_prior=prior, input_transform=Normalize(2, bounds=torch.tensor(BOUNDS))
    )
    return model, prior, X, C


def test_prior_mean_model_equals_a_direct_map_search_with_that_mean():
    model, prior, X, C = model_pair(scale=1.7)
    m = prior(X).detach()  # Normalize on the unit box is the identity
    plain = SplitProbitLikelihood()
    f = find_map_utility(
        x0=m.clone(),
        prior_mean=m,
        covar=model.covar.detach(),
        covar_chol=model.covar_chol.detach(),
        D=model.D,
        likelihood=plain,
        xtol=1e-12,
    )
    # the model searches the residual h = f - m with m as an offset in every comparison
    torch.testing.assert_close(model.utility.detach() + m, f, atol=1e-7, rtol=0)
    model.eval()
    torch.testing.assert_close(model.posterior(X).mean.squeeze(-1).detach(), f, atol=1e-6, rtol=0)


def test_scale_gradient_of_the_evidence_matches_finite_differences():
    from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood

    model, prior, X, C = model_pair(scale=1.3)
    mll = PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model)
    model.train()
    mll(model(X), C).backward()
    analytic = prior.raw_scale.grad.item()

    def value(raw: float) -> float:
        with torch.no_grad():
            prior.raw_scale.fill_(raw)
        return mll(model(X), C).item()

    raw, h = prior.raw_scale.item(), 1e-5
    numeric = (value(raw + h) - value(raw - h)) / (2 * h)
    assert analytic == pytest.approx(numeric, rel=1e-4, abs=1e-6)


def test_prior_only_model_predicts_the_prior_mean():
    points = grid(BOUNDS, 4)
    prior = UtilityPrior.from_grid(points, -points.sum(1), BOUNDS, scale=2.0, lengthscale=0.3)
    model = PriorInformedPairwiseGP(
        None, None, utility_prior=prior, input_transform=Normalize(2, bounds=torch.tensor(BOUNDS))
    )
    model.eval()
    T = torch.rand(5, 2, dtype=torch.float64)
    posterior = model.posterior(T)
    torch.testing.assert_close(posterior.mean.squeeze(-1).detach(), prior(T).detach())
    assert torch.allclose(posterior.variance.squeeze(-1).detach(), model.covar_module.outputscale.detach().expand(5))


def test_evidence_is_the_laplace_formula():
    model, _, _, _ = model_pair(scale=1.0)
    f = model.utility.detach()
    K, W = model.covar.detach(), model.likelihood.negative_log_hessian_sum(utility=f, D=model.D).detach()
    expected = (
        model.likelihood.log_p(f, model.D).sum()
        - 0.5 * f @ torch.linalg.solve(K, f)
        - 0.5 * torch.logdet(torch.eye(len(f), dtype=f.dtype) + K @ W)
    )
    assert float(laplace_log_evidence(model)) == pytest.approx(float(expected), rel=1e-8)
    assert math.isfinite(float(expected))
