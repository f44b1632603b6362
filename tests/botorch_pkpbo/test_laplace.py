import copy

import numpy as np
import pytest
import torch
from botorch.models import PairwiseGP
from botorch.models.likelihoods.pairwise import PairwiseProbitLikelihood
from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood

from botorch_pkpbo import PriorInformedPairwiseGP
from botorch_pkpbo.laplace import (
    LaplaceCovarianceLinearOperator,
    distance_to_map,
    find_map_utility,
    fsolve_map_utility,
    negative_log_posterior_gradient,
    pairwise_gp_map_utility,
    whitened_likelihood_hessian,
    win_count_start,
)


def comparison_model(n: int, m: int, seed: int = 0) -> PriorInformedPairwiseGP:
    g = torch.Generator().manual_seed(seed)
    X = torch.rand(n, 3, generator=g, dtype=torch.float64)
    i = torch.randint(n, (m,), generator=g)
    j = (i + 1 + torch.randint(n - 1, (m,), generator=g)) % n
    simulated = torch.arange(m) % 3 == 0
    return PriorInformedPairwiseGP(X, torch.stack([i, j], -1), simulated=simulated, beta=4.0)


@pytest.mark.parametrize("n, m", [(30, 12), (12, 40), (20, 20)])
def test_whitened_hessian_equals_the_dense_product(n, m):
    model = comparison_model(n, m)
    f, D, L = model.utility.detach(), model.D, model.covar_chol.detach()
    W = model.likelihood.negative_log_hessian_sum(utility=f, D=D)
    dense = L.transpose(-1, -2) @ W @ L
    torch.testing.assert_close(whitened_likelihood_hessian(model.likelihood, f, D, L), dense, rtol=1e-12, atol=1e-12)


def test_whitened_hessian_of_a_likelihood_without_curvature_is_the_dense_product():
    model = comparison_model(15, 10)
    f, D, L = model.utility.detach(), model.D, model.covar_chol.detach()
    botorch_probit = PairwiseProbitLikelihood()
    dense = L.T @ botorch_probit.negative_log_hessian_sum(utility=f, D=D) @ L
    torch.testing.assert_close(whitened_likelihood_hessian(botorch_probit, f, D, L), dense)


def evidence(model, *, backward: bool = False) -> float:
    mll = PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model)
    model.train()
    value = mll(model(model.unconsolidated_datapoints), model.unconsolidated_comparisons)
    if backward:
        value.backward()
    return value.item()


def named_raw_parameters(model):
    return {name: p for name, p in model.named_parameters() if p.requires_grad}


@pytest.mark.parametrize("learn_beta", [False, True])
def test_evidence_gradient_matches_finite_differences(learn_beta):
    model = comparison_model(25, 30, seed=3)
    if learn_beta:
        model = PriorInformedPairwiseGP(model.datapoints, model.comparisons, simulated=model.simulated, learn_beta=True)
    params = named_raw_parameters(model)
    model.zero_grad()
    evidence(model, backward=True)
    analytic = {name: p.grad.clone() for name, p in params.items()}
    h = 1e-6
    for name, p in params.items():
        for k in range(p.numel()):
            values = []
            for sign in (1.0, -1.0):
                with torch.no_grad():
                    p.view(-1)[k] += sign * h
                values.append(evidence(model))
                with torch.no_grad():
                    p.view(-1)[k] -= sign * h
            numeric = (values[0] - values[1]) / (2 * h)
            assert analytic[name].view(-1)[k].item() == pytest.approx(numeric, rel=1e-5, abs=1e-7), name


def test_evidence_gradient_equals_pairwise_gps_where_its_clamp_is_inactive():
    g = torch.Generator().manual_seed(4)
    X = torch.rand(15, 3, generator=g, dtype=torch.float64)
    C = torch.tensor([[i, (i + 1 + 3 * i) % 15] for i in range(12)])
    theirs = PairwiseGP(X, C)
    ours = PriorInformedPairwiseGP(X, C, covar_module=copy.deepcopy(theirs.covar_module))
    for model in (theirs, ours):
        model.zero_grad()
        evidence(model, backward=True)
    assert ((ours.D @ ours.utility.detach().unsqueeze(-1)).abs() / 2**0.5).max() < 3
    theirs_grads = dict(theirs.covar_module.named_parameters())
    for name, p in ours.covar_module.named_parameters():
        torch.testing.assert_close(p.grad, theirs_grads[name].grad, rtol=1e-6, atol=1e-9)


def test_training_covariance_is_pairwise_gps_without_forming_it():
    model = comparison_model(20, 15, seed=5)
    model.train()
    covariance = model(model.unconsolidated_datapoints).lazy_covariance_matrix
    assert isinstance(covariance, LaplaceCovarianceLinearOperator)
    K, W = model.covar.detach(), model.likelihood_hess.detach()
    expected = K - K @ torch.linalg.solve(W @ K + torch.eye(20, dtype=K.dtype), W @ K)  # PairwiseGP's formula
    torch.testing.assert_close(covariance.to_dense(), expected, rtol=1e-9, atol=1e-9)
    rhs = torch.rand(20, 2, dtype=K.dtype)
    torch.testing.assert_close(covariance @ rhs, expected @ rhs, rtol=1e-9, atol=1e-9)


def test_map_search_returns_the_factor_of_its_last_step():
    model = comparison_model(18, 25, seed=6)
    f, D, L = model.utility.detach(), model.D, model.covar_chol.detach()
    prior_mean = torch.zeros_like(f)
    found, factor = find_map_utility(
        f + 0.3, prior_mean, model.covar.detach(), L, D, model.likelihood, return_factor=True
    )
    torch.testing.assert_close(found, f, atol=1e-8, rtol=0)
    B = torch.eye(18, dtype=f.dtype) + whitened_likelihood_hessian(model.likelihood, found, D, L)
    torch.testing.assert_close(factor @ factor.T, B, rtol=1e-7, atol=1e-7)


def test_evidence_value_and_gradient_are_pairwise_gps_where_botorchs_clamp_binds():
    # BoTorch's gradient there is not the clamped evidence's derivative; a fit with the exact
    # one ended elsewhere, and seeded loops did worse than PairwiseGP's own run-to-run spread
    g = torch.Generator().manual_seed(1)
    X = torch.rand(30, 5, generator=g, dtype=torch.float64)
    pairs = torch.randint(0, 30, (20, 2), generator=g)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    value = -(X - 0.5).square().sum(-1)
    C = torch.where((value[pairs[:, 0]] >= value[pairs[:, 1]]).unsqueeze(-1), pairs, pairs.flip(-1))
    results = []
    for model in (PriorInformedPairwiseGP(X, C), PairwiseGP(X, C)):  # no prior knowledge: BoTorch's clamp
        with torch.no_grad():
            model.covar_module.outputscale = torch.tensor(40.0, dtype=torch.float64)
        model.set_train_data(X, C, update_model=True)
        model.zero_grad()
        results.append(
            (evidence(model, backward=True), {n: p.grad.clone() for n, p in named_raw_parameters(model).items()})
        )
    z = (model.D @ model.utility.detach().unsqueeze(-1)).abs() / 2**0.5
    assert bool((z > 3).any())  # the clamp binds
    (ours, our_grads), (theirs, their_grads) = results
    assert ours == pytest.approx(theirs, rel=1e-9)
    assert our_grads.keys() == their_grads.keys()
    for name in their_grads:
        torch.testing.assert_close(our_grads[name], their_grads[name], rtol=1e-6, atol=1e-9, msg=name)


def clamped_data(seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    r"""30 points in 5-D, 20 noise-free comparisons (``benchmarks/bench_fit.py``'s smallest size)."""
    g = torch.Generator().manual_seed(seed)
    X = torch.rand(30, 5, generator=g, dtype=torch.float64)
    pairs = torch.stack([torch.randperm(30, generator=g)[:2] for _ in range(20)])
    value = -(X - 0.3).square().sum(-1)
    return X, torch.where((value[pairs[:, 0]] >= value[pairs[:, 1]]).unsqueeze(-1), pairs, pairs.flip(-1))


@pytest.mark.parametrize("seed", [3, 4])
def test_a_fit_without_prior_knowledge_is_pairwise_gps_bit_for_bit(seed, monkeypatch):
    # an exact MAP at every evaluation took 49 and 113 evaluations here where PairwiseGP took 30 and 24
    from botorch.acquisition.preference import AnalyticExpectedUtilityOfBestOption
    from botorch.fit import fit_gpytorch_mll
    from botorch.optim.closures import core

    counted, closure_call = [], core.ForwardBackwardClosure.__call__

    def counting(self, *args, **kwargs):
        counted[-1] += 1
        return closure_call(self, *args, **kwargs)

    monkeypatch.setattr(core.ForwardBackwardClosure, "__call__", counting)
    X, C = clamped_data(seed)
    test_points = torch.rand(4, 2, 5, dtype=torch.float64, generator=torch.Generator().manual_seed(seed))
    fitted = []
    for model_class in (PairwiseGP, PriorInformedPairwiseGP):
        np.random.seed(seed)  # PairwiseGP's first MAP search starts from NumPy's generator
        counted.append(0)
        model = model_class(X, C)
        fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
        with torch.no_grad():
            posterior = model.posterior(test_points.reshape(-1, 5))
            eubo = AnalyticExpectedUtilityOfBestOption(pref_model=model)(test_points)
        parameters = {name: p.detach() for name, p in model.named_parameters() if "beta" not in name}
        fitted.append((parameters, model.utility.detach(), posterior.mean, posterior.mvn.covariance_matrix, eubo))
    assert counted[1] == counted[0]
    (theirs, *their_values), (ours, *our_values) = fitted
    assert theirs.keys() == ours.keys() and all(torch.equal(theirs[k], ours[k]) for k in theirs)
    assert all(torch.equal(a, b) for a, b in zip(their_values, our_values, strict=True))


def test_pairwise_gp_map_search_stops_as_fsolve_does_and_else_finds_the_exact_root():
    X, C = clamped_data(2)
    model = PriorInformedPairwiseGP(X, C)
    D, L, covar, inverse = model.D, model.covar_chol.detach(), model.covar.detach(), model.covar_inv.detach()
    start, prior_mean = torch.zeros(30, dtype=torch.float64), torch.zeros(30, dtype=torch.float64)
    exact = find_map_utility(start, prior_mean, covar, L, D, model.likelihood)
    found = fsolve_map_utility(start, prior_mean, L, inverse, D, model.likelihood)
    assert found is not None and 0 < (found - exact).abs().max() < 1e-5
    gradient = negative_log_posterior_gradient(found, prior_mean, L, D, model.likelihood)
    assert gradient.abs().max() < 1e-4
    searched = pairwise_gp_map_utility(start, prior_mean, covar, L, inverse, D, model.likelihood)
    torch.testing.assert_close(searched, found, rtol=0, atol=0)  # from the previous MAP: fsolve's
    stopped = fsolve_map_utility(start, prior_mean, L, inverse, D, model.likelihood, maxfev=1)
    assert stopped is not None and distance_to_map(stopped, prior_mean, L, D, model.likelihood) > 1e-3
    unconverged = pairwise_gp_map_utility(start, prior_mean, covar, L, inverse, D, model.likelihood, max_iter=1)
    torch.testing.assert_close(unconverged, stopped, rtol=0, atol=0)  # MINPACK's point kept, as PairwiseGP does
    assert distance_to_map(exact, prior_mean, L, D, model.likelihood) < 1e-9
    np.random.seed(7)
    fresh = pairwise_gp_map_utility(None, prior_mean, covar, L, inverse, D, model.likelihood, max_iter=1)
    np.random.seed(7)
    from_counts = fsolve_map_utility(win_count_start(D, None), prior_mean, L, inverse, D, model.likelihood, maxfev=1)
    torch.testing.assert_close(fresh, from_counts, rtol=0, atol=0)  # no previous MAP: PairwiseGP's start
    batched = pairwise_gp_map_utility(
        start.expand(2, 30),
        prior_mean.expand(2, 30),
        covar.expand(2, 30, 30),
        L.expand(2, 30, 30),
        inverse.expand(2, 30, 30),
        D.expand(2, *D.shape),
        model.likelihood,
    )
    torch.testing.assert_close(batched, exact.expand(2, 30), rtol=0, atol=1e-8)


def test_the_lazy_training_covariance_is_the_laplace_covariance():
    from botorch_pkpbo.laplace import LazyLaplaceCovarianceLinearOperator

    X, C = clamped_data(0)
    model = PriorInformedPairwiseGP(X, C)
    L, W = model.covar_chol.detach(), model.likelihood_hess.detach()
    lazy = LazyLaplaceCovarianceLinearOperator(L, W)
    assert lazy._factor is None  # nothing formed until asked
    expected = torch.linalg.inv(torch.cholesky_inverse(L) + W)
    torch.testing.assert_close(lazy.to_dense(), expected, rtol=1e-8, atol=1e-10)
    model.train()
    covariance = model(model.unconsolidated_datapoints).lazy_covariance_matrix
    assert isinstance(covariance, LazyLaplaceCovarianceLinearOperator)


def test_the_first_start_is_pairwise_gps_standardized_win_counts_with_its_numpy_noise():
    D = torch.tensor([[1.0, -1.0, 0.0], [1.0, 0.0, -1.0]], dtype=torch.float64)  # 0 beats 1 and 2
    counts = torch.tensor([2.0, -1.0, -1.0], dtype=torch.float64) / 2.0**0.5
    noise = torch.from_numpy(0.05 * np.random.RandomState(3).standard_normal(3))
    np.random.seed(3)
    torch.testing.assert_close(win_count_start(D, torch.tensor(4.0, dtype=torch.float64)), (counts + noise) * 2.0)
    np.random.seed(3)
    torch.testing.assert_close(win_count_start(D, None), counts + noise)


def test_a_fit_that_ends_away_from_the_map_warns_and_one_at_the_map_does_not():
    import warnings

    from botorch.exceptions.warnings import OptimizationWarning
    from botorch.fit import fit_gpytorch_mll

    from botorch_pkpbo.model_fit import warn_if_away_from_map

    X, C = clamped_data(3)
    np.random.seed(3)
    model = PriorInformedPairwiseGP(X, C)
    with warnings.catch_warnings():
        warnings.simplefilter("error", OptimizationWarning)  # the fit's MAP is a root: no warning
        fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
    model.utility = model.utility.detach() + 0.5 * torch.linspace(-1.0, 1.0, 30, dtype=torch.float64)
    with pytest.warns(OptimizationWarning, match="from the MAP.*clamp=False"):
        warn_if_away_from_map(model)
