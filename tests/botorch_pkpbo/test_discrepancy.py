import numpy as np
import pytest
import torch
from botorch.acquisition.preference import AnalyticExpectedUtilityOfBestOption
from gpytorch.kernels import RBFKernel, ScaleKernel

from botorch_pkpbo import PriorInformedPairwiseGP
from botorch_pkpbo.comparisons import ComparisonSet
from botorch_pkpbo.discrepancy import (
    DM_TASK,
    PASSENGER_TASK,
    DiscrepancyKernel,
    PassengerUtility,
    discrepancy_covar_module,
    discrepancy_model,
    with_task,
)
from botorch_pkpbo.fitting import fit_model

BOUNDS = torch.tensor([[0.0, 0.0], [1.0, 1.0]], dtype=torch.float64)


def g(x):
    return -((x - 0.3) ** 2).sum(-1)


def kernel(rho: float) -> DiscrepancyKernel:
    dm, delta = RBFKernel(ard_num_dims=2), ScaleKernel(RBFKernel(ard_num_dims=2))
    dm.lengthscale, delta.base_kernel.lengthscale, delta.outputscale = 0.4, 0.2, 0.3
    k = DiscrepancyKernel(dm.double(), delta.double())
    k.rho.data.fill_(rho)
    return k


@pytest.mark.parametrize("rho", [1.0, 0.0, -0.7, 2.5])
def test_the_kernel_is_g_for_the_dm_rho_g_across_and_rho2_g_plus_delta_for_the_passenger(rho):
    k = kernel(rho)
    x1, x2 = torch.rand(4, 2, dtype=torch.float64), torch.rand(3, 2, dtype=torch.float64)
    with torch.no_grad():
        g12, d12 = k.dm_kernel(x1, x2).to_dense(), k.discrepancy_kernel(x1, x2).to_dense()
        torch.testing.assert_close(k(with_task(x1, DM_TASK), with_task(x2, DM_TASK)).to_dense(), g12)
        torch.testing.assert_close(k(with_task(x1, PASSENGER_TASK), with_task(x2, DM_TASK)).to_dense(), rho * g12)
        both = k(with_task(x1, PASSENGER_TASK), with_task(x2, PASSENGER_TASK)).to_dense()
        torch.testing.assert_close(both, rho**2 * g12 + d12)
        mixed = torch.cat([with_task(x1, DM_TASK), with_task(x2, PASSENGER_TASK)])
        full = k(mixed, mixed).to_dense()
        torch.testing.assert_close(k(mixed, mixed, diag=True), torch.diagonal(full))
        assert torch.linalg.eigvalsh(full + 1e-9 * torch.eye(7, dtype=torch.float64)).min() > 0


def comparisons(X, utility):
    u = utility(X)
    pairs = torch.arange(len(X)).reshape(-1, 2)
    return torch.where((u[pairs[:, 0]] >= u[pairs[:, 1]]).unsqueeze(-1), pairs, pairs.flip(-1))


@pytest.fixture(scope="module")
def dm():
    generator = torch.Generator().manual_seed(0)
    X = torch.rand(60, 2, generator=generator, dtype=torch.float64)
    return ComparisonSet(X, comparisons(X, g))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_answers_set_how_much_of_the_dms_utility_carries_over(dm, sign):
    generator = torch.Generator().manual_seed(1)
    X = torch.rand(16, 2, generator=generator, dtype=torch.float64)
    model = fit_model(discrepancy_model(X, comparisons(X, lambda x: sign * g(x)), dm, BOUNDS))
    utility = PassengerUtility(model)
    assert np.sign(utility.rho) == sign  # a passenger opposite to the DM: rho turns negative
    test = torch.rand(200, 2, generator=generator, dtype=torch.float64)
    with torch.no_grad():
        mean = utility.posterior(test).mean.reshape(-1)
    assert sign * np.corrcoef(mean.numpy(), g(test).numpy())[0, 1] > 0.8  # the DM's shape, carried over signed


def test_the_passengers_utility_is_the_joint_models_passenger_task(dm):
    X = torch.rand(6, 2, dtype=torch.float64)
    model = discrepancy_model(X, comparisons(X, g), dm, BOUNDS)
    utility = PassengerUtility(model)
    test = torch.rand(5, 2, dtype=torch.float64)
    with torch.no_grad():
        ours, joint = utility.posterior(test), model.posterior(with_task(test, PASSENGER_TASK))
        torch.testing.assert_close(ours.mean, joint.mean)
        torch.testing.assert_close(ours.variance, joint.variance)
    assert utility.datapoints.shape[-1] == 2 and len(utility.datapoints) == len(torch.unique(X, dim=0))
    assert int(model.simulated.sum()) == 30 and int((~model.simulated).sum()) == 3  # the DM's observe g alone
    pair = torch.rand(1, 2, 2, dtype=torch.float64)
    assert torch.isfinite(AnalyticExpectedUtilityOfBestOption(pref_model=utility)(pair)).all()


def test_a_model_without_the_discrepancy_kernel_is_refused():
    X = torch.rand(4, 2, dtype=torch.float64)
    with pytest.raises(TypeError, match="ScaleKernel around a DiscrepancyKernel"):
        PassengerUtility(PriorInformedPairwiseGP(X, torch.tensor([[0, 1], [2, 3]])))
    assert isinstance(discrepancy_covar_module(2).base_kernel, DiscrepancyKernel)


def test_a_loop_on_the_discrepancy_model_asks_recommends_and_reports():
    from botorch_pkpbo import PBOLoop, PBOSettings, PriorData, grid, select_pairs
    from botorch_pkpbo.recommendation import RECOMMENDATION_RULES

    bounds = ((0.0, 0.0), (1.0, 1.0))
    points = grid(np.array(bounds), 4)
    prior = PriorData.from_pairs(
        points, g(torch.as_tensor(points)).numpy(), select_pairs(g(torch.as_tensor(points)).numpy(), 9)
    )
    loop = PBOLoop(PBOSettings.for_method("pk_pbo_discrepancy", bounds, num_restarts=2, raw_samples=32), prior)
    for _ in range(3):
        a, b = loop.ask()
        loop.tell("a" if g(torch.as_tensor(a)) >= g(torch.as_tensor(b)) else "b")
    assert isinstance(loop.model(), PassengerUtility) and loop.selected_model == "discrepancy"
    for rule in RECOMMENDATION_RULES:
        theta, value = loop.recommend(rule)
        assert np.all((theta >= 0) & (theta <= 1)) and np.isfinite(value)
    assert 0.0 < loop.prior_weight() < 1.0
    loop.ask()
    assert loop.diagnostics()["selected_model"] == "discrepancy" and loop.diagnostics()["beta"] == 1.0


@pytest.mark.parametrize(
    "fields, match", [({"prior_mean": True}, "prior_mean=False"), ({"simulated_comparisons": False}, "simulated")]
)
def test_the_discrepancy_model_needs_the_dms_comparisons_and_no_prior_mean(fields, match):
    from botorch_pkpbo import PBOSettings
    from botorch_pkpbo.settings import SettingsError

    with pytest.raises(SettingsError, match=match):
        PBOSettings.for_method("pk_pbo_discrepancy", ((0.0,), (1.0,)), **fields)
