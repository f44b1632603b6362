import numpy as np
import pytest
import torch
from botorch.exceptions.errors import ModelFittingError
from botorch.fit import _fit_fallback, fit_gpytorch_mll
from botorch.models import PairwiseGP
from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood

from botorch_pkpbo import PriorInformedPairwiseGP, SplitProbitLikelihood
from botorch_pkpbo.kernels import default_covar_module, pairwise_gp_covar_module
from tests.botorch_pkpbo.helpers import random_problem


def consistent_six_points():
    torch.manual_seed(0)
    return torch.rand(6, 2, dtype=torch.float64), torch.tensor([[0, 1], [2, 3], [4, 5], [0, 5]])


def test_pairwise_gp_covar_module_is_botorchs_default_kernel():
    X, C, _ = random_problem(n=10, d=3, m=12, seed=4)
    theirs = PairwiseGP(X, C).covar_module.state_dict()
    ours = pairwise_gp_covar_module(3).state_dict()
    assert theirs.keys() == ours.keys()
    for key in theirs:
        assert torch.equal(theirs[key], ours[key]), key


def test_a_pairwise_gp_state_dict_loads_exactly_with_its_kernel():
    X, C, _ = random_problem(n=12, d=2, m=20, seed=1, noise=1.0)
    fitted = PairwiseGP(X, C)
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(fitted.likelihood, fitted))
    ours = PriorInformedPairwiseGP(X, C, covar_module=pairwise_gp_covar_module(2))
    ours.load_state_dict(fitted.state_dict(), strict=False)
    assert ours.covar_module.outputscale.item() == fitted.covar_module.outputscale.item()
    torch.testing.assert_close(ours.covar_module.base_kernel.lengthscale, fitted.covar_module.base_kernel.lengthscale)


def test_a_pairwise_gp_state_dict_is_refused_by_our_kernel():
    X, C, _ = random_problem(n=12, d=2, m=20, seed=1, noise=1.0)
    fitted = PairwiseGP(X, C)
    ours = PriorInformedPairwiseGP(X, C, covar_module=default_covar_module(2))
    with pytest.raises(RuntimeError, match="pairwise_gp_covar_module"):  # PairwiseGP allows strict=False only
        ours.load_state_dict(fitted.state_dict(), strict=False)


def test_without_prior_knowledge_the_default_kernel_is_pairwise_gps():
    X, C, _ = random_problem(n=12, d=2, m=20, seed=1, noise=1.0)
    fitted = PairwiseGP(X, C)
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(fitted.likelihood, fitted))
    swapped = PriorInformedPairwiseGP(X, C)
    assert swapped.covar_module.state_dict().keys() == pairwise_gp_covar_module(2).state_dict().keys()
    swapped.load_state_dict(fitted.state_dict(), strict=False)
    assert swapped.covar_module.outputscale.item() == fitted.covar_module.outputscale.item()
    for knowing in (
        PriorInformedPairwiseGP(X, C, simulated=torch.arange(20) >= 15),
        PriorInformedPairwiseGP(None, None, utility_prior=None, covar_module=None),
    ):
        expected = "LogNormalPrior" if knowing.likelihood.simulated is not None else "SmoothedBoxPrior"
        assert type(knowing.covar_module.outputscale_prior).__name__ == expected


def noise_free_sets(seeds=range(30)):
    r"""Random noise-free comparison sets: 4-11 rides, 2-11 comparisons (consistent answers)."""
    for seed in seeds:
        generator = torch.Generator().manual_seed(seed)
        n = 4 + seed % 8
        X = torch.rand(n, 2, dtype=torch.float64, generator=generator)
        u = -((X - 0.3) ** 2).sum(-1)
        pairs = torch.randint(0, n, (2 + seed % 10, 2), generator=generator)
        pairs = pairs[pairs[:, 0] != pairs[:, 1]]
        first_wins = (u[pairs[:, 0]] > u[pairs[:, 1]]).unsqueeze(-1)
        yield seed, X, torch.where(first_wins, pairs, pairs.flip(-1))


def test_why_our_kernel_is_the_default_with_a_prior():
    r"""Without BoTorch's probit clamp, consistent answers push the outputscale to the wall
    of PairwiseGP's box prior (whether BoTorch's own fit then raises depends on the
    machine's arithmetic; ours keeps the wall); our log-normal prior fits them inside
    its bounds."""
    X, C = consistent_six_points()
    unclamped = SplitProbitLikelihood(clamp=False)  # as with simulated comparisons
    boxed = PriorInformedPairwiseGP(X, C, unclamped, covar_module=pairwise_gp_covar_module(2))
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(boxed.likelihood, boxed))
    assert boxed.covar_module.outputscale.item() > 99.0
    ours = PriorInformedPairwiseGP(X, C, SplitProbitLikelihood(clamp=False), covar_module=default_covar_module(2))
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(ours.likelihood, ours))
    assert 0.005 < ours.covar_module.outputscale.item() < 50.0
    clamped = PairwiseGP(X, C)  # BoTorch's own: its clamp bounds the evidence
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(clamped.likelihood, clamped))
    assert default_covar_module(2).outputscale_prior.__class__.__name__ == "LogNormalPrior"


def test_noise_free_answers_fit_without_a_prior_as_pairwise_gps_do():
    r"""BoTorch's fit raised on 3 of 30 such sets (seeds 9, 13, 28) with PairwiseGP's
    kernel and no clamp; PairwiseGP raises on none, and neither does the swapped model
    (which keeps BoTorch's clamp without prior knowledge)."""
    failed_before = []
    for seed, X, C in noise_free_sets((0, 9, 13, 28)):
        model = PriorInformedPairwiseGP(X, C, SplitProbitLikelihood(clamp=False))
        torch.manual_seed(seed)
        try:
            _fit_fallback(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
        except ModelFittingError:
            failed_before.append(seed)
        model = PriorInformedPairwiseGP(X, C)
        torch.manual_seed(seed)
        fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))  # no ModelFittingError
        assert 0.005 <= model.covar_module.outputscale.item() <= 100.0
    assert failed_before  # the wall is met in these sets


def eubo_loop(cls, iterations: int = 6, noise: float = 0.5) -> torch.Tensor:
    r"""A seeded BoTorch EUBO loop with a noisy passenger, as a BoTorch user writes it:
    ``iterations x 2 x 2`` pairs asked."""
    from botorch.acquisition.preference import AnalyticExpectedUtilityOfBestOption
    from botorch.optim import optimize_acqf

    rng = np.random.default_rng(0)
    X = torch.rand(2, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    comparisons, pairs = [], []
    for iteration in range(iterations):
        a, b = (-((X[i] - 0.3) ** 2).sum() + noise * rng.standard_normal() for i in (-2, -1))
        comparisons.append([len(X) - 2, len(X) - 1] if a > b else [len(X) - 1, len(X) - 2])
        torch.manual_seed(iteration)
        model = cls(X, torch.tensor(comparisons))
        fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
        torch.manual_seed(100 + iteration)
        pair, _ = optimize_acqf(
            AnalyticExpectedUtilityOfBestOption(pref_model=model),
            bounds=torch.tensor([[0.0, 0.0], [1.0, 1.0]], dtype=torch.float64),
            q=2,
            num_restarts=4,
            raw_samples=64,
        )
        X = torch.cat([X, pair])
        pairs.append(pair)
    return torch.stack(pairs)


def test_a_class_swap_reproduces_pairwise_gps_eubo_loop_pair_for_pair():
    theirs, ours = eubo_loop(PairwiseGP), eubo_loop(PriorInformedPairwiseGP)
    torch.testing.assert_close(ours, theirs, rtol=0, atol=1e-6)  # measured: within 2e-10 over 6 pairs


def bench_loop():
    r"""``benchmarks/bench_no_prior_swap.py``'s BoTorch user loop (tilted Branin, noise-free)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_no_prior_swap.py"
    spec = importlib.util.spec_from_file_location("bench_no_prior_swap", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.run


@pytest.mark.parametrize("seed", [2, 4])
def test_a_class_swap_keeps_pairwise_gps_noise_free_loop_pair_for_pair(seed):
    # before, the loops parted after answer 1 (seed 4: our first start without NumPy's noise)
    # and after answer 9 (seed 2: our search went on where MINPACK stopped unconverged)
    run = bench_loop()
    theirs, ours = run(PairwiseGP, seed, 10, 0.0), run(PriorInformedPairwiseGP, seed, 10, 0.0)
    assert ours["pairs"] == theirs["pairs"] and ours["regret"] == theirs["regret"]
