import copy
import math

import pytest
import torch
from botorch.acquisition.input_constructors import get_acqf_input_constructor
from botorch.acquisition.preference import (
    AnalyticExpectedUtilityOfBestOption,
    qExpectedUtilityOfBestOption,
)
from botorch.exceptions.warnings import InputDataWarning
from botorch.fit import fit_gpytorch_mll
from botorch.models import PairwiseGP
from botorch.models.likelihoods.pairwise import PairwiseLogitLikelihood, PairwiseProbitLikelihood
from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood
from botorch.models.transforms.input import Normalize
from botorch.optim import optimize_acqf
from botorch.utils.containers import DenseContainer, SliceContainer
from botorch.utils.datasets import RankingDataset

from botorch_pkpbo import (
    OUTPUTSCALE_PRIORS,
    PriorInformedPairwiseGP,
    SplitLogitLikelihood,
    SplitProbitLikelihood,
    default_covar_module,
)
from botorch_pkpbo.kernels import pairwise_gp_covar_module

from .helpers import random_problem


def set_hypers(model, lengthscale, outputscale):
    model.covar_module.base_kernel.lengthscale = lengthscale
    model.covar_module.outputscale = outputscale
    model.set_train_data(model.unconsolidated_datapoints, model.unconsolidated_comparisons)


def max_abs_z(model):
    return ((model.D @ model.utility.unsqueeze(-1)) / math.sqrt(2)).abs().max().item()


def assert_same_posterior(a, b, X):
    pa, pb = a.posterior(X), b.posterior(X)
    torch.testing.assert_close(pa.mean, pb.mean, atol=1e-8, rtol=0)
    torch.testing.assert_close(pa.covariance_matrix, pb.covariance_matrix, atol=1e-8, rtol=0)


def max_abs_logit(model):
    return (model.D @ model.utility.unsqueeze(-1)).abs().max().item()


#: BoTorch's likelihood class, and where it is not clamped (|z| < 3, |logit| < 8).
LINKS = {
    "probit": (PairwiseProbitLikelihood, lambda m: max_abs_z(m) < 3),
    "logit": (PairwiseLogitLikelihood, lambda m: max_abs_logit(m) < 8),
}


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("with_beta_one", [False, True])
@pytest.mark.parametrize("link", sorted(LINKS))
def test_equals_pairwise_gp_where_clamp_inactive(seed, with_beta_one, link):
    likelihood_cls, unclamped = LINKS[link]
    X, C, _ = random_problem(n=15, d=3, m=25, seed=seed)
    g = torch.Generator().manual_seed(seed)
    lengthscale = 0.3 + torch.rand(3, generator=g, dtype=torch.float64)
    outputscale = 0.2 + 0.8 * torch.rand((), generator=g, dtype=torch.float64)
    theirs = PairwiseGP(X, C, likelihood=likelihood_cls())
    kwargs = {"simulated": torch.rand(len(C), generator=g) < 0.5, "beta": 1.0} if with_beta_one else {}
    ours = PriorInformedPairwiseGP(X, C, likelihood_cls(), covar_module=copy.deepcopy(theirs.covar_module), **kwargs)
    set_hypers(theirs, lengthscale, outputscale)
    set_hypers(ours, lengthscale, outputscale)
    assert unclamped(ours)
    assert_same_posterior(theirs, ours, torch.rand(7, 3, dtype=torch.float64))
    for model in (theirs, ours):
        model.train()
    evidence = [PairwiseLaplaceMarginalLogLikelihood(m.likelihood, m)(m(X), C).item() for m in (theirs, ours)]
    assert evidence[0] == pytest.approx(evidence[1], rel=1e-7)


def test_equals_pairwise_gp_in_batch_mode():
    problems = [random_problem(n=10, d=2, m=14, seed=s) for s in (1, 2)]
    X = torch.stack([p[0] for p in problems])
    C = torch.stack([p[1] for p in problems])
    theirs = PairwiseGP(X, C)
    ours = PriorInformedPairwiseGP(X, C, covar_module=copy.deepcopy(theirs.covar_module))
    for model in (theirs, ours):
        set_hypers(model, torch.tensor([0.5, 0.7], dtype=torch.float64), torch.tensor(0.5, dtype=torch.float64))
    assert max_abs_z(ours) < 3
    assert_same_posterior(theirs, ours, torch.rand(2, 5, 2, dtype=torch.float64))


def test_large_beta_removes_simulated_influence():
    X, C, _ = random_problem(n=20, d=2, m=30, seed=3)
    primary, sim = C[:8], C[8:].flip(-1)  # simulated comparisons all contradict
    mask = torch.cat([torch.zeros(8, dtype=torch.bool), torch.ones(22, dtype=torch.bool)])
    reference = PriorInformedPairwiseGP(X, primary)
    Xt = torch.rand(6, 2, dtype=torch.float64)
    gaps = []
    for beta in (1.0, 1e2, 1e4, 1e6):
        model = PriorInformedPairwiseGP(
            X,
            torch.cat([primary, sim]),
            simulated=mask,
            beta=beta,
            covar_module=copy.deepcopy(reference.covar_module),
        )
        gaps.append((model.posterior(Xt).mean - reference.posterior(Xt).mean).abs().max().item())
    assert gaps == sorted(gaps, reverse=True)
    assert gaps[-1] < 1e-5 < gaps[0]


def fitted_beta(flip_simulated: bool) -> float:
    X, C, _ = random_problem(n=30, d=2, m=60, seed=4)
    sim = C[20:].flip(-1) if flip_simulated else C[20:]
    mask = torch.cat([torch.zeros(20, dtype=torch.bool), torch.ones(40, dtype=torch.bool)])
    model = PriorInformedPairwiseGP(X, torch.cat([C[:20], sim]), simulated=mask, beta=10.0, learn_beta=True)
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
    return model.likelihood.beta.item()


def test_learned_beta_grows_when_simulated_comparisons_contradict():
    agreeing, contradicting = fitted_beta(False), fitted_beta(True)
    # beta is identified relative to the outputscale; the contrast is what must show
    assert contradicting > 3.0 * agreeing


def test_fit_is_reproducible_after_seeding():
    X, C, _ = random_problem(n=25, d=3, m=40, seed=5)
    results = []
    for _ in range(2):
        torch.manual_seed(7)
        model = PriorInformedPairwiseGP(X, C, simulated=torch.arange(40) >= 10)
        fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
        results.append(model.utility.detach())
    assert torch.equal(results[0], results[1])


# ---------------------------------------------------------------- bad input
@pytest.fixture
def data():
    X, C, _ = random_problem(n=8, d=2, m=6, seed=0)
    return X, C


@pytest.mark.parametrize(
    "mutate, error, match",
    [
        (lambda X, C: (X[:, :, None], C, {}), ValueError, "batch shape"),
        (lambda X, C: (X, C[:, :1], {}), ValueError, "m x 2"),
        (lambda X, C: (X, torch.cat([C, torch.tensor([[0, 8]])]), {}), IndexError, r"\[0, 7\]"),
        (lambda X, C: (X, torch.cat([C, torch.tensor([[-1, 2]])]), {}), IndexError, "indices"),
        (lambda X, C: (X, torch.cat([C, torch.tensor([[3, 3]])]), {}), ValueError, "itself"),
        (
            lambda X, C: (X.index_put((torch.tensor([2]),), torch.tensor(float("nan"), dtype=torch.float64)), C, {}),
            ValueError,
            r"NaN or inf in row\(s\) \[2\]",
        ),
        (
            lambda X, C: (X.index_put((torch.tensor([1]),), torch.tensor(float("inf"), dtype=torch.float64)), C, {}),
            ValueError,
            "NaN or inf",
        ),
        (lambda X, C: (X, C, {"simulated": torch.ones(5, dtype=torch.bool)}), ValueError, "one entry per comparison"),
        (lambda X, C: (X, C, {"simulated": torch.ones(6)}), TypeError, "bool tensor"),
        (lambda X, C: (X, C, {"beta": 0.0}), ValueError, "beta"),
        (lambda X, C: (X, C, {"beta": -2.0}), ValueError, "beta"),
        (lambda X, C: (X, C + 0.5, {}), ValueError, "integer"),
    ],
)
def test_bad_input_raises_clear_error(data, mutate, error, match):
    X, C, kwargs = mutate(*data)
    with pytest.raises(error, match=match):
        PriorInformedPairwiseGP(X, C, **kwargs)


def test_near_duplicate_pair_raises_instead_of_silent_self_comparison(data):
    X, C = data
    X_new = torch.cat([X, X[:1] + 1e-6])  # within PairwiseGP's consolidate_atol=1e-4
    C_new = torch.cat([C, torch.tensor([[8, 0]])])
    botorch = PairwiseGP(X_new, C_new)  # BoTorch merges silently ...
    assert (botorch.comparisons[:, 0] == botorch.comparisons[:, 1]).any()
    with pytest.raises(ValueError, match="self-comparison by duplicate consolidation"):
        PriorInformedPairwiseGP(X_new, C_new)
    # ... and lowering the tolerance keeps the points apart, explicitly
    model = PriorInformedPairwiseGP(X_new, C_new, consolidate_atol=0.0)
    assert model.datapoints.shape[0] == 9


def test_near_duplicate_merge_warns(data):
    X, C = data
    X_new = torch.cat([X, X[:1] + 1e-6])
    C_new = torch.cat([C, torch.tensor([[8, 3]])])
    with pytest.warns(InputDataWarning, match="merged"):
        model = PriorInformedPairwiseGP(X_new, C_new)
    assert model.datapoints.shape[0] == 8


def test_exact_duplicates_merge_silently(data, recwarn):
    X, C = data
    model = PriorInformedPairwiseGP(torch.cat([X, X[:1]]), torch.cat([C, torch.tensor([[8, 3]])]))
    assert model.datapoints.shape[0] == 8
    assert not [w for w in recwarn if issubclass(w.category, InputDataWarning)]


# ------------------------------------------------------- BoTorch interplay
def fitted_model(d=3, n_sim=40, n_primary=6):
    X, C, _ = random_problem(n=30, d=d, m=n_sim + n_primary, seed=11)
    mask = torch.arange(len(C)) >= n_primary
    bounds = torch.stack([torch.zeros(d), torch.ones(d)]).double()
    model = PriorInformedPairwiseGP(X, C, simulated=mask, input_transform=Normalize(d, bounds=bounds))
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
    return model, bounds


@pytest.mark.parametrize("acqf_cls", [AnalyticExpectedUtilityOfBestOption, qExpectedUtilityOfBestOption])
def test_eubo_optimize_acqf_round_trip(acqf_cls):
    model, bounds = fitted_model()
    acqf = acqf_cls(**get_acqf_input_constructor(acqf_cls)(model=model))
    candidates, value = optimize_acqf(acqf, bounds=bounds, q=2, num_restarts=4, raw_samples=64)
    assert candidates.shape == (2, 3) and torch.isfinite(value)
    assert ((candidates >= 0) & (candidates <= 1)).all()
    n_before = model.datapoints.shape[0]
    updated = model.condition_on_observations(candidates, torch.tensor([[0, 1]]))
    assert updated.datapoints.shape[0] == n_before + 2
    assert updated.simulated.tolist() == model.simulated.tolist() + [False]


def test_condition_on_observations_with_explicit_flags():
    model, _ = fitted_model()
    X_new = torch.rand(2, 3, dtype=torch.float64)
    updated = model.condition_on_observations(X_new, torch.tensor([[1, 0]]), simulated=torch.tensor([True]))
    assert updated.simulated[-1].item() is True
    assert model.simulated.shape[0] == updated.simulated.shape[0] - 1


def test_construct_inputs_from_ranking_dataset():
    values = torch.rand(5, 2, dtype=torch.float64)
    indices = torch.tensor([[0, 1], [2, 3], [4, 0]])
    ranking = torch.tensor([[0, 1], [1, 0], [0, 1]])
    dataset = RankingDataset(
        X=SliceContainer(values=values, indices=indices, event_shape=torch.Size([4])),
        Y=DenseContainer(values=ranking, event_shape=torch.Size([2])),
        feature_names=["a", "b"],
        outcome_names=["rank"],
    )
    mask = torch.tensor([False, True, True])
    inputs = PriorInformedPairwiseGP.construct_inputs(dataset, simulated=mask)
    model = PriorInformedPairwiseGP(**inputs)
    assert torch.equal(model.simulated, mask)
    assert model.comparisons.tolist() == PairwiseGP.construct_inputs(dataset)["comparisons"].tolist()
    sim_X, sim_C = torch.rand(4, 2, dtype=torch.float64), torch.tensor([[0, 1], [2, 3]])
    merged = PriorInformedPairwiseGP.construct_inputs(
        dataset, simulated_datapoints=sim_X, simulated_comparisons=sim_C, beta=3.0
    )  # as Ax's model_options
    built = PriorInformedPairwiseGP(**merged)
    expected = PriorInformedPairwiseGP.from_comparison_sets(
        values, PairwiseGP.construct_inputs(dataset)["comparisons"], sim_X, sim_C, beta=3.0
    )
    assert built.simulated.tolist() == [False] * 3 + [True] * 2 and built.likelihood.beta.item() == 3.0
    assert torch.equal(built.datapoints, expected.datapoints) and torch.equal(built.comparisons, expected.comparisons)
    with pytest.raises(ValueError, match="together"):
        PriorInformedPairwiseGP.construct_inputs(dataset, simulated_datapoints=sim_X)
    with pytest.raises(ValueError, match="not both"):
        PriorInformedPairwiseGP.construct_inputs(
            dataset, simulated=mask, simulated_datapoints=sim_X, simulated_comparisons=sim_C
        )


def test_state_dict_round_trip():
    model, _ = fitted_model()
    clone = PriorInformedPairwiseGP(
        model.unconsolidated_datapoints,
        model.unconsolidated_comparisons,
        simulated=model.simulated,
        input_transform=Normalize(3, bounds=model.input_transform.bounds),
    )
    clone.load_state_dict(model.state_dict())
    X = torch.rand(4, 3, dtype=torch.float64)
    assert_same_posterior(model, clone, X)


def test_learned_beta_state_dict_round_trip():
    X, C, _ = random_problem(n=12, d=2, m=20, seed=2)
    mask = torch.arange(20) >= 5
    model = PriorInformedPairwiseGP(X, C, simulated=mask, learn_beta=True)
    model.likelihood.beta = 4.2
    clone = PriorInformedPairwiseGP(X, C, simulated=mask, learn_beta=True)
    clone.load_state_dict(model.state_dict())
    assert clone.likelihood.beta.item() == pytest.approx(4.2)


def test_from_comparison_sets_merges_identical_points():
    X_sim, C_sim, _ = random_problem(n=10, d=2, m=12, seed=6)
    X = torch.cat([X_sim[:1], torch.rand(1, 2, dtype=torch.float64)])  # ride 0 is grid point 0
    C = torch.tensor([[1, 0]])
    model = PriorInformedPairwiseGP.from_comparison_sets(X, C, X_sim, C_sim, beta=5.0)
    assert model.datapoints.shape[0] == 11
    assert model.simulated.sum().item() == 12 and not model.simulated[0]
    assert model.likelihood.beta.item() == pytest.approx(5.0)
    assert isinstance(model.likelihood, SplitProbitLikelihood)
    winner, loser = model.comparisons[0].tolist()
    torch.testing.assert_close(model.datapoints[winner], X[1])
    torch.testing.assert_close(model.datapoints[loser], X_sim[0])


def test_prior_only_model_predicts():
    model = PriorInformedPairwiseGP(None, None)
    post = model.posterior(torch.rand(3, 2, dtype=torch.float64))
    assert post.mean.shape == (3, 1)


def test_pairwise_gp_signature_likelihood_by_position_and_keyword():
    from botorch.models.likelihoods.pairwise import PairwiseLogitLikelihood, PairwiseProbitLikelihood
    from gpytorch.likelihoods import GaussianLikelihood

    X, C = random_problem(seed=3)[:2]
    for model in (PriorInformedPairwiseGP(X, C, likelihood=None), PriorInformedPairwiseGP(X, C, None, None, None)):
        assert isinstance(model.likelihood, SplitProbitLikelihood)
    given = SplitProbitLikelihood(beta=3.0)
    assert PriorInformedPairwiseGP(X, C, given).likelihood is given
    built = PriorInformedPairwiseGP(X, C, PairwiseProbitLikelihood(), beta=4.0)
    assert isinstance(built.likelihood, SplitProbitLikelihood) and built.likelihood.beta.item() == 4.0
    assert isinstance(PriorInformedPairwiseGP(X, C, PairwiseLogitLikelihood()).likelihood, SplitLogitLikelihood)
    with pytest.raises(TypeError, match="PairwiseLogitLikelihood"):
        PriorInformedPairwiseGP(X, C, GaussianLikelihood())
    with pytest.raises(ValueError, match="to the likelihood"):
        PriorInformedPairwiseGP(X, C, given, beta=4.0)


def test_logit_simulated_comparisons_count_less_with_larger_beta():
    X, C, _ = random_problem(n=12, d=2, m=20, seed=5)
    sim = torch.arange(len(C)) % 2 == 0
    spans = []
    for beta in (1.0, 10.0, 1000.0):
        model = PriorInformedPairwiseGP(X, C, PairwiseLogitLikelihood(), simulated=sim, beta=beta)
        spans.append((model.utility.max() - model.utility.min()).item())
    assert spans[0] > spans[1] > spans[2]


def test_float32_data_fit():
    X, C = random_problem(seed=4)[:2]
    model = PriorInformedPairwiseGP(X.float(), C)
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
    assert model.utility.dtype == torch.float32 and torch.isfinite(model.utility).all()


def test_dtype_change_after_a_posterior_keeps_the_model_working():
    X, C = random_problem(seed=5)[:2]
    model = PriorInformedPairwiseGP(X, C)
    model.eval()
    T = torch.rand(3, X.shape[-1], dtype=torch.float64)
    before = model.posterior(T).mean.detach()
    model.float()
    after_float = model.posterior(T.float()).mean.detach()
    model.double()
    torch.testing.assert_close(after_float.double(), before, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(model.posterior(T).mean.detach(), before, atol=1e-4, rtol=1e-4)


@pytest.mark.parametrize("name", sorted(OUTPUTSCALE_PRIORS))
def test_default_covar_module_outputscale_priors(name):
    median, log_sd, upper = OUTPUTSCALE_PRIORS[name]
    kernel = default_covar_module(3, outputscale_prior=name)
    assert kernel.outputscale_prior.loc.exp().item() == pytest.approx(median)
    assert kernel.outputscale_prior.scale.item() == pytest.approx(log_sd)
    assert kernel.raw_outputscale_constraint.upper_bound.item() == pytest.approx(upper)
    assert kernel.base_kernel.lengthscale.shape[-1] == 3


def test_default_covar_module_refuses_an_unknown_outputscale_prior():
    with pytest.raises(ValueError, match="outputscale_prior must be one of"):
        default_covar_module(2, outputscale_prior="narrow")


def test_moderate_outputscale_bound_is_a_bound_of_the_optimizer():
    from botorch.optim.utils import get_parameters_and_bounds

    median, _, upper = OUTPUTSCALE_PRIORS["moderate"]
    kernel = default_covar_module(3)
    assert kernel.outputscale.item() == pytest.approx(median)  # started at the prior's median
    _, bounds = get_parameters_and_bounds(kernel)
    lower_raw, upper_raw = bounds["raw_outputscale"]
    assert upper_raw == pytest.approx(0.0) and lower_raw == -math.inf  # L-BFGS-B stops on it
    at_bound = kernel.raw_outputscale_constraint.transform(torch.tensor(upper_raw, dtype=torch.float64))
    assert at_bound.item() == pytest.approx(upper)


def test_wide_outputscale_keeps_the_first_releases_parameterization():
    from botorch.optim.utils import get_parameters_and_bounds

    kernel = default_covar_module(3, outputscale_prior="wide")
    assert kernel.outputscale.item() == pytest.approx(1.0)
    _, bounds = get_parameters_and_bounds(kernel)
    assert bounds["raw_outputscale"] == (-math.inf, math.inf)  # gpytorch's sigmoid


def test_prior_only_model_conditioned_on_one_dimensional_data():
    # before: "Expected b and A to have the same dtype" (the prior-only model's float32
    # modules met float64 data), a message that names neither cause
    x = torch.rand(4, dtype=torch.float64)
    model = PriorInformedPairwiseGP(None, None).condition_on_observations(x, torch.tensor([[0, 1], [2, 3]]))
    assert model.datapoints.shape == (4, 1)
    assert model.posterior(torch.rand(3, 1, dtype=torch.float64)).mean.shape == (3, 1)


def test_without_prior_knowledge_equals_pairwise_gp_where_its_clamp_binds_too():
    X, C, _ = random_problem(n=12, d=2, m=30, seed=4)
    theirs = PairwiseGP(X, C)
    ours = PriorInformedPairwiseGP(X, C)
    for model in (theirs, ours):
        set_hypers(model, torch.tensor([0.4, 0.4], dtype=torch.float64), torch.tensor(90.0, dtype=torch.float64))
    assert max_abs_z(theirs) > 3  # the clamp binds at this outputscale
    torch.testing.assert_close(ours.utility, theirs.utility, rtol=1e-7, atol=1e-7)  # both searches' tolerance
    test_points = torch.rand(6, 2, dtype=torch.float64)
    mine, botorch = ours.posterior(test_points), theirs.posterior(test_points)
    torch.testing.assert_close(mine.mean, botorch.mean, rtol=1e-7, atol=1e-7)
    torch.testing.assert_close(mine.covariance_matrix, botorch.covariance_matrix, rtol=1e-7, atol=1e-7)
    told = PriorInformedPairwiseGP(X, C, SplitProbitLikelihood(clamp=False))
    set_hypers(told, torch.tensor([0.4, 0.4], dtype=torch.float64), torch.tensor(90.0, dtype=torch.float64))
    assert not torch.allclose(told.utility, theirs.utility)  # the clamp mattered here


def test_the_same_data_give_the_same_kernel_by_either_route():
    X, C, _ = random_problem(n=10, d=2, m=12, seed=2)
    mask = torch.arange(len(C)) >= 4
    built = PriorInformedPairwiseGP(X, C, simulated=mask)
    conditioned = PriorInformedPairwiseGP(None, None).condition_on_observations(X, C, simulated=mask)
    for model in (built, conditioned):
        assert type(model.covar_module.outputscale_prior).__name__ == "LogNormalPrior"  # ours, with prior knowledge
    assert_same_posterior(built, conditioned, torch.rand(5, 2, dtype=torch.float64))
    plain = PriorInformedPairwiseGP(None, None).condition_on_observations(X, C)  # no prior knowledge: PairwiseGP's
    assert type(plain.covar_module.outputscale_prior).__name__ == "SmoothedBoxPrior"
    chosen = PriorInformedPairwiseGP(X[:4], C[:1], covar_module=pairwise_gp_covar_module(2))
    kept = chosen.condition_on_observations(
        X[4:8], torch.tensor([[0, 1], [2, 3]]), simulated=torch.tensor([True, True])
    )
    assert type(kept.covar_module.outputscale_prior).__name__ == "SmoothedBoxPrior"  # the user's kernel stays
