import math

import mpmath
import pytest
import torch
from botorch.models.likelihoods.pairwise import PairwiseLogitLikelihood, PairwiseProbitLikelihood

from botorch_pkpbo.likelihoods import (
    SplitLogitLikelihood,
    SplitPairwiseLikelihood,
    SplitProbitLikelihood,
    inverse_mills_ratio,
    probit_curvature,
)

SPLIT_LINKS = (SplitProbitLikelihood, SplitLogitLikelihood)


def comparison_matrix(comparisons, n):
    D = torch.zeros(len(comparisons), n, dtype=torch.float64)
    D[torch.arange(len(comparisons)), comparisons[:, 0]] = 1.0
    D[torch.arange(len(comparisons)), comparisons[:, 1]] = -1.0
    return D


@pytest.fixture
def problem():
    n = 6
    comparisons = torch.tensor([[0, 1], [2, 3], [4, 5], [1, 2], [5, 0], [3, 4]])
    simulated = torch.tensor([False, True, False, True, True, False])
    return comparison_matrix(comparisons, n), simulated


@pytest.mark.parametrize("spread", [0.5, 4.0, 30.0])
@pytest.mark.parametrize("link", SPLIT_LINKS)
def test_gradient_and_hessian_match_autograd(problem, spread, link):
    D, simulated = problem
    lik = link(beta=3.0)
    lik.simulated = simulated
    utility = spread * torch.tensor([1.0, -2.0, 0.5, 3.0, -1.0, 2.0], dtype=torch.float64)
    z = (D @ utility) / (lik.link_scale * lik.noise_scale(len(D), utility))
    if spread >= 30:
        assert z.abs().max() > 8  # the regime BoTorch clamps (probit at 3, logit at 8)

    def nll(u):
        return -lik.log_p(u, D).sum()

    grad = torch.autograd.functional.jacobian(nll, utility)
    hess = torch.autograd.functional.hessian(nll, utility)
    torch.testing.assert_close(lik.negative_log_gradient_sum(utility, D), grad, atol=1e-10, rtol=1e-8)
    torch.testing.assert_close(lik.negative_log_hessian_sum(utility, D), hess, atol=1e-10, rtol=1e-7)


def test_hessian_far_in_the_tail_matches_mpmath(problem):
    # torch's autograd of log_ndtr loses digits at |z| ~ 1e3; exact arithmetic does not
    D, simulated = problem
    lik = SplitProbitLikelihood(beta=3.0)
    lik.simulated = simulated
    utility = 300 * torch.tensor([1.0, -2.0, 0.5, 3.0, -1.0, 2.0], dtype=torch.float64)
    scale = lik.noise_scale(len(D), utility)
    z = (D @ utility) / (math.sqrt(2) * scale)
    mpmath.mp.dps = 60
    weights = []
    for zl, sl in zip(z.tolist(), scale.tolist()):
        lam = mpmath.npdf(zl) / mpmath.ncdf(zl)
        weights.append(float(lam * (lam + zl)) / (2 * sl**2))
    expected = D.T @ torch.diag(torch.tensor(weights, dtype=torch.float64)) @ D
    torch.testing.assert_close(lik.negative_log_hessian_sum(utility, D), expected, rtol=1e-10, atol=1e-300)
    grad = torch.autograd.functional.jacobian(lambda u: -lik.log_p(u, D).sum(), utility)
    torch.testing.assert_close(lik.negative_log_gradient_sum(utility, D), grad)


@pytest.mark.parametrize("link", SPLIT_LINKS)
def test_batched_gradient_matches_autograd(problem, link):
    D, simulated = problem
    lik = link(beta=2.0)
    lik.simulated = simulated
    utility = 5 * torch.randn(3, 6, dtype=torch.float64)
    grads = lik.negative_log_gradient_sum(utility, D.expand(3, -1, -1))
    for b in range(3):
        expected = torch.autograd.functional.jacobian(lambda u: -lik.log_p(u, D).sum(), utility[b])
        torch.testing.assert_close(grads[b], expected)


@pytest.mark.parametrize("z", [-1e6, -1e3, -150.0, -99.0, -40.0, -8.0, -1.0, 0.0, 2.0, 7.0, 30.0])
def test_inverse_mills_ratio_and_curvature_against_mpmath(z):
    mpmath.mp.dps = 60
    zz = mpmath.mpf(z)
    lam = mpmath.npdf(zz) / mpmath.ncdf(zz)
    t = torch.tensor([z], dtype=torch.float64)
    assert inverse_mills_ratio(t).item() == pytest.approx(float(lam), rel=1e-12, abs=1e-300)
    assert probit_curvature(t).item() == pytest.approx(float(lam * (lam + zz)), rel=1e-10, abs=1e-300)


@pytest.mark.parametrize("make", [lambda: SplitProbitLikelihood(clamp=False), "simulated"])
def test_no_saturation_beyond_botorch_clamp_with_prior_knowledge_or_when_told(make):
    D = comparison_matrix(torch.tensor([[0, 1], [1, 0]]), 2)
    if make == "simulated":
        lik = SplitProbitLikelihood(beta=1.0 + 1e-9)  # a simulated row: no clamp by default
        lik.simulated = torch.tensor([False, True])
        assert not lik.clamps()
    else:
        lik = make()
    values = [lik.log_p(torch.tensor([0.0, d], dtype=torch.float64), D)[0].item() for d in (5.0, 10.0, 20.0)]
    assert values[0] > values[1] > values[2]  # BoTorch's clamp makes these equal
    grad = lik.negative_log_gradient_sum(torch.tensor([0.0, 20.0], dtype=torch.float64), D)
    assert grad[0].item() < -5  # still pulls the winner up


@pytest.mark.parametrize(
    ("ours", "theirs"),
    [(SplitProbitLikelihood, PairwiseProbitLikelihood), (SplitLogitLikelihood, PairwiseLogitLikelihood)],
)
def test_without_prior_knowledge_it_is_botorchs_likelihood_beyond_the_clamp_too(ours, theirs):
    D = comparison_matrix(torch.tensor([[0, 1], [2, 1], [0, 2]]), 3)
    utility = torch.tensor([-15.0, 12.0, 0.5], dtype=torch.float64)  # |z| far beyond 3 and 8
    mine, botorch = ours(), theirs()
    assert mine.clamps()
    torch.testing.assert_close(mine.p(utility, D), botorch.p(utility, D))
    torch.testing.assert_close(mine.log_p(utility, D), botorch.log_p(utility, D))
    torch.testing.assert_close(
        mine.negative_log_gradient_sum(utility, D), botorch.negative_log_gradient_sum(utility, D)
    )
    torch.testing.assert_close(mine.negative_log_hessian_sum(utility, D), botorch.negative_log_hessian_sum(utility, D))
    mine.utility_offset = torch.zeros(3, dtype=torch.float64)  # a prior mean: prior knowledge
    assert not mine.clamps() and not ours(clamp=False).clamps() and ours(clamp=True).clamps()


def test_matches_botorch_probit_inside_clamp(problem):
    D, _ = problem
    utility = torch.tensor([0.3, -0.8, 0.5, 1.1, -0.4, 0.9], dtype=torch.float64)
    ours, theirs = SplitProbitLikelihood(), PairwiseProbitLikelihood()
    torch.testing.assert_close(ours.p(utility, D), theirs.p(utility, D))
    torch.testing.assert_close(ours.negative_log_gradient_sum(utility, D), theirs.negative_log_gradient_sum(utility, D))
    torch.testing.assert_close(ours.negative_log_hessian_sum(utility, D), theirs.negative_log_hessian_sum(utility, D))


def test_split_logit_matches_botorch_logit_inside_clamp(problem):
    D, _ = problem
    utility = torch.tensor([0.3, -0.8, 0.5, 1.1, -0.4, 0.9], dtype=torch.float64)
    ours, theirs = SplitLogitLikelihood(), PairwiseLogitLikelihood()
    assert isinstance(ours, PairwiseLogitLikelihood)
    torch.testing.assert_close(ours.p(utility, D), theirs.p(utility, D))
    torch.testing.assert_close(ours.log_p(utility, D), theirs.log_p(utility, D))
    torch.testing.assert_close(ours.negative_log_gradient_sum(utility, D), theirs.negative_log_gradient_sum(utility, D))
    torch.testing.assert_close(ours.negative_log_hessian_sum(utility, D), theirs.negative_log_hessian_sum(utility, D))


def test_split_logit_is_the_logistic_closed_form_and_does_not_saturate():
    D = comparison_matrix(torch.tensor([[0, 1], [1, 0]]), 2)
    lik = SplitLogitLikelihood(beta=4.0)
    lik.simulated = torch.tensor([False, True])
    utility = torch.tensor([20.0, 0.0], dtype=torch.float64)  # BoTorch clamps the logit at 8
    expected = torch.tensor([-math.log1p(math.exp(-20.0)), -math.log1p(math.exp(20.0 / 4.0))], dtype=torch.float64)
    torch.testing.assert_close(lik.log_p(utility, D), expected, rtol=1e-12, atol=0)
    far = [lik.log_p(torch.tensor([d, 0.0], dtype=torch.float64), D)[1].item() for d in (10.0, 40.0, 80.0)]
    assert far[0] > far[1] > far[2]  # a contradicted comparison keeps costing


@pytest.mark.parametrize("link", SPLIT_LINKS)
def test_both_links_are_split_likelihoods_of_botorch_kind(link):
    botorch_kind = PairwiseProbitLikelihood if link is SplitProbitLikelihood else PairwiseLogitLikelihood
    lik = link(beta=2.0, learn_beta=True)
    assert isinstance(lik, SplitPairwiseLikelihood) and isinstance(lik, botorch_kind)
    assert lik.beta.item() == pytest.approx(2.0) and lik.raw_beta.requires_grad


def test_simulated_comparisons_use_beta(problem):
    D, simulated = problem
    lik = SplitProbitLikelihood(beta=7.0)
    lik.simulated = simulated
    scale = lik.noise_scale(len(D), D)
    assert torch.equal(scale, torch.where(simulated, 7.0, 1.0).double())


@pytest.mark.parametrize("beta", [0.0, -1.0, float("nan"), float("inf")])
def test_invalid_beta_raises(beta):
    with pytest.raises(ValueError, match="beta"):
        SplitProbitLikelihood(beta=beta)


def test_mask_length_mismatch_raises(problem):
    D, _ = problem
    lik = SplitProbitLikelihood()
    lik.simulated = torch.tensor([True, False])
    with pytest.raises(ValueError, match="simulated mask"):
        lik.log_p(torch.zeros(6, dtype=torch.float64), D)


def test_learned_beta_has_prior_and_gradient():
    lik = SplitProbitLikelihood(beta=10.0, learn_beta=True)
    assert lik.raw_beta.requires_grad
    assert [name for name, *_ in lik.named_priors()] == ["beta_prior"]
    assert lik.beta.item() == pytest.approx(10.0)
    fixed = SplitProbitLikelihood(beta=10.0)
    assert not fixed.raw_beta.requires_grad and list(fixed.named_priors()) == []


def test_learned_beta_is_kept_above_one():
    lik = SplitProbitLikelihood(beta=10.0, learn_beta=True)
    with pytest.raises(ValueError, match="above 1"):
        lik.beta = 0.5
    with pytest.raises(ValueError, match="lower bound"):
        SplitProbitLikelihood(beta=0.8, learn_beta=True)
    assert SplitProbitLikelihood(beta=0.8).beta.item() == pytest.approx(0.8)  # fixed: any positive value


@pytest.mark.parametrize(
    "split, botorch_link",
    [(SplitProbitLikelihood, PairwiseProbitLikelihood), (SplitLogitLikelihood, PairwiseLogitLikelihood)],
)
def test_without_prior_knowledge_the_split_computes_as_botorchs_likelihood(split, botorch_link):
    g = torch.Generator().manual_seed(0)
    utility = 4.0 * torch.randn(6, generator=g, dtype=torch.float64)  # beyond the clamp in places
    D = torch.zeros(5, 6, dtype=torch.float64)
    for row, (i, j) in enumerate([(0, 1), (2, 3), (4, 5), (1, 2), (5, 0)]):
        D[row, i], D[row, j] = 1.0, -1.0
    ours, theirs = split(), botorch_link()
    ours.simulated = torch.zeros(5, dtype=torch.bool)
    assert ours.is_botorchs(D)
    for method in ("p", "log_p", "negative_log_gradient_sum", "negative_log_hessian_sum"):
        assert torch.equal(getattr(ours, method)(utility, D), getattr(theirs, method)(utility, D)), method
    ours.simulated = torch.tensor([False, True, False, False, False])
    assert not ours.is_botorchs(D)  # a simulated comparison: the split's own, unclamped
