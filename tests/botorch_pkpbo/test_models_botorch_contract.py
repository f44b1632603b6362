r"""The behaviour BoTorch's own ``PairwiseGP`` tests ask of a preference model, asked of
``PairwiseGP`` and of ``PriorInformedPairwiseGP`` alike.

Each test runs on both classes: BoTorch's model is the reference, so a check that
fails for ours while it passes for BoTorch's is a drop-in gap. The intended
differences are tested as differences (``INTENDED`` below, also listed in
``docs/methods.rst``): BoTorch's probit and logit likelihoods are taken as
the split likelihood of their link, without BoTorch's clamps, the outputscale prior is log-normal, and
comparisons that consolidation would turn into ``(i, i)`` raise instead of being
merged silently.
"""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
import torch
from botorch.acquisition import PosteriorMean
from botorch.acquisition.logei import qLogNoisyExpectedImprovement
from botorch.acquisition.objective import ScalarizedPosteriorTransform
from botorch.acquisition.preference import (
    AnalyticExpectedUtilityOfBestOption,
    PairwiseBayesianActiveLearningByDisagreement,
    qExpectedUtilityOfBestOption,
)
from botorch.exceptions.errors import UnsupportedError
from botorch.exceptions.warnings import OptimizationWarning
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from botorch.models.deterministic import FixedSingleSampleModel
from botorch.models.likelihoods.pairwise import PairwiseLogitLikelihood, PairwiseProbitLikelihood
from botorch.models.pairwise_gp import PairwiseGP, PairwiseLaplaceMarginalLogLikelihood
from botorch.models.transforms.input import Normalize
from botorch.posteriors import GPyTorchPosterior
from botorch.sampling.pairwise_samplers import PairwiseSobolQMCNormalSampler
from gpytorch.kernels import LinearKernel, RBFKernel, ScaleKernel
from gpytorch.means import ConstantMean
from gpytorch.priors import GammaPrior, LogNormalPrior, SmoothedBoxPrior
from torch.distributions import Bernoulli

from botorch_pkpbo import PriorInformedPairwiseGP, SplitLogitLikelihood, SplitProbitLikelihood, UtilityPrior

CLASSES = (PairwiseGP, PriorInformedPairwiseGP)
BATCH_SHAPES = (torch.Size(), torch.Size([2]))
DTYPES = (torch.float32, torch.float64)

#: What ours does on purpose where BoTorch's tests expect BoTorch's behaviour.
INTENDED = {
    "likelihood": "BoTorch's probit or logit likelihood is used as our split likelihood of that link, "
    "with BoTorch's clamps (|z| <= 3, |logit| <= 8) without prior knowledge and without them with it",
    "outputscale_prior": "LogNormalPrior(log 4, 0.5) on [0.005, 50] instead of SmoothedBoxPrior(0.01, 100)",
    "consolidation": "comparisons that merging would turn into (i, i) raise ValueError",
}


def probit(cls: type) -> PairwiseProbitLikelihood | SplitProbitLikelihood:
    r"""Each class's probit likelihood."""
    return SplitProbitLikelihood() if cls is PriorInformedPairwiseGP else PairwiseProbitLikelihood()


def mini_data(batch_shape: torch.Size, d: int = 2, dtype: torch.dtype = torch.float64, n: int = 2):
    r"""``n`` random points with utility ``sum(x)`` and their top-2 comparison, as BoTorch's tests."""
    X = torch.rand(*batch_shape, n, d, dtype=dtype)
    Y = X.sum(dim=-1, keepdim=True)
    C = torch.topk(Y, k=2, dim=-2).indices.transpose(-1, -2)
    return X, C


def six_points():
    r"""Six seeded points and four comparisons among them."""
    torch.manual_seed(0)
    return torch.rand(6, 2, dtype=torch.float64), torch.tensor([[0, 1], [2, 3], [4, 5], [0, 5]])


def combos():
    return list(itertools.product(CLASSES, BATCH_SHAPES, DTYPES))


def ids(combo) -> str:
    cls, batch, dtype = combo
    return f"{cls.__name__}-batch{list(batch)}-{str(dtype).split('.')[-1]}"


@pytest.fixture(params=combos(), ids=ids)
def case(request):
    torch.manual_seed(0)
    cls, batch_shape, dtype = request.param
    X, C = mini_data(batch_shape, dtype=dtype)
    return cls, batch_shape, dtype, X, C


@pytest.mark.parametrize("cls", CLASSES)
def test_likelihood_by_keyword_position_and_none(cls):
    X, C = mini_data(torch.Size())
    for model in (cls(X, C), cls(X, C, likelihood=None), cls(X, C, probit(cls)), cls(X, C, likelihood=probit(cls))):
        assert model.posterior(torch.rand(3, 2, dtype=X.dtype)).mean.shape == (3, 1)


@pytest.mark.parametrize("botorch_likelihood", [PairwiseProbitLikelihood, PairwiseLogitLikelihood])
def test_botorch_likelihoods_are_taken_as_their_split(botorch_likelihood):
    X, C = mini_data(torch.Size())
    theirs = PairwiseGP(X, C, likelihood=botorch_likelihood())
    ours = PriorInformedPairwiseGP(X, C, likelihood=botorch_likelihood())
    assert isinstance(ours.likelihood, botorch_likelihood) and isinstance(theirs.likelihood, botorch_likelihood)
    assert isinstance(ours.likelihood, (SplitProbitLikelihood, SplitLogitLikelihood))


@pytest.mark.parametrize("botorch_likelihood", [PairwiseProbitLikelihood, PairwiseLogitLikelihood])
def test_fit_and_posterior_shapes(case, botorch_likelihood):
    cls, batch_shape, dtype, X, C = case
    model = cls(X, C, likelihood=botorch_likelihood())
    mll = PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model).to(dtype=dtype)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=OptimizationWarning)
        fit_gpytorch_mll(mll, optimizer_kwargs={"options": {"maxiter": 2}}, max_attempts=1)
    test_X = torch.rand(*batch_shape, 3, 2, dtype=dtype)
    posterior = model.posterior(test_X)
    assert isinstance(posterior, GPyTorchPosterior)
    assert posterior.mean.shape == batch_shape + torch.Size([3, 1])
    assert posterior.variance.shape == batch_shape + torch.Size([3, 1])
    assert posterior.mean.dtype == dtype
    scalarized = model.posterior(test_X, posterior_transform=ScalarizedPosteriorTransform(weights=torch.ones(1)))
    assert torch.equal(posterior.mean, scalarized.mean)
    with pytest.raises(RuntimeError):
        model.posterior(test_X, output_indices=[0])
    model.utility = None  # re-evaluated on demand
    assert isinstance(model.posterior(test_X), GPyTorchPosterior)
    outer = torch.rand(2, *batch_shape, 3, 2, dtype=dtype)
    assert model.posterior(outer).mean.shape == torch.Size([2]) + batch_shape + torch.Size([3, 1])


def test_prior_model_and_training_mode_errors(case):
    cls, batch_shape, dtype, X, C = case
    prior_model = cls(None, None).to(dtype=dtype)
    with pytest.raises(RuntimeError):
        prior_model(X)
    prior_model.eval()
    assert isinstance(prior_model.posterior(X), GPyTorchPosterior)
    model = cls(X, C)
    other_X = torch.rand(*batch_shape, 3, 2, dtype=dtype)
    with pytest.raises(RuntimeError):
        model(other_X)
    mll = PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model)
    with pytest.raises(RuntimeError):
        mll(model(X), C.clone())


def test_init_defaults(case):
    cls, batch_shape, dtype, X, C = case
    model = cls(X, C)
    assert isinstance(model.mean_module, ConstantMean)
    assert isinstance(model.covar_module, ScaleKernel)
    assert isinstance(model.covar_module.base_kernel, RBFKernel)
    assert isinstance(model.covar_module.base_kernel.lengthscale_prior, GammaPrior)
    assert isinstance(model.covar_module.outputscale_prior, SmoothedBoxPrior)  # PairwiseGP's without a prior
    assert model.num_outputs == 1
    assert model.batch_shape == batch_shape
    custom = cls(X, C, covar_module=ScaleKernel(LinearKernel(batch_shape=batch_shape), batch_shape=batch_shape))
    assert isinstance(custom.covar_module.base_kernel, LinearKernel)
    order = torch.topk(model.utility, k=2, dim=-1).indices.unsqueeze(-2)
    assert torch.equal(order, C)


def test_input_transform_keeps_raw_datapoints(case):
    cls, _, dtype, X, C = case
    transform = Normalize(d=2, bounds=torch.tensor([[0.0, 0.0], [0.5, 1.5]], dtype=dtype))
    assert torch.equal(cls(X, C, input_transform=transform).datapoints, X)


def test_set_train_data_strict(case):
    cls, _, _, X, C = case
    model = cls(X, C)
    with pytest.raises(RuntimeError):
        model.set_train_data(X.unsqueeze(0), C.unsqueeze(0), strict=True)
    with pytest.raises(RuntimeError):
        model.set_train_data(X, C.unsqueeze(0), strict=True)


def test_singular_covariance_without_jitter():
    singular = torch.ones(10, 2, dtype=torch.float64)
    C = torch.tensor([[0, 1]])
    with pytest.raises(RuntimeError), warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=RuntimeWarning)
        PairwiseGP(singular, C, jitter=0).posterior(singular)
    with pytest.raises(ValueError, match="self-comparison"):  # INTENDED["consolidation"]
        PriorInformedPairwiseGP(singular, C, jitter=0)


def test_condition_on_observations(case):
    cls, batch_shape, dtype, X, C = case
    model = cls(X, C)
    model.posterior(torch.rand(4, 2, dtype=dtype))
    prior_model = cls(None, None).to(dtype=dtype)
    conditioned = prior_model.condition_on_observations(X, C)
    assert conditioned.datapoints is X and conditioned.comparisons is C
    assert conditioned.posterior(torch.rand(3, 2, dtype=dtype)).mean.dtype == dtype
    fantasy_shape = torch.Size([2])
    X_f, C_f = mini_data(fantasy_shape + batch_shape, dtype=dtype)
    with pytest.raises(RuntimeError):
        model.condition_on_observations(X_f, C_f[..., 0])
    fantasy = model.condition_on_observations(X_f, C_f)
    assert fantasy is not model
    same_inputs = model.condition_on_observations(X_f[0], C_f)
    for test_X in (
        torch.rand(4, 2, dtype=dtype),
        torch.rand(*batch_shape, 4, 2, dtype=dtype),
        torch.rand(*fantasy_shape, *batch_shape, 4, 2, dtype=dtype),
    ):
        expected = fantasy_shape + batch_shape + torch.Size([4, 1])
        assert fantasy.posterior(test_X).mean.shape == expected
        assert same_inputs.posterior(test_X).mean.shape == expected


def test_batched_fantasies_match_unbatched_ones():
    torch.manual_seed(1)
    for cls in CLASSES:
        X, C = mini_data(torch.Size([2]))
        model = cls(X, C)
        model.posterior(torch.rand(4, 2, dtype=X.dtype))
        X_f, C_f = mini_data(torch.Size([2, 2]))
        same_inputs = model.condition_on_observations(X_f[0], C_f)
        single = cls(X[0], C[0])
        single.load_state_dict({k: (v[0] if v.numel() > 1 else v) for k, v in model.state_dict().items()})
        single.eval()
        single.posterior(torch.rand(4, 2, dtype=X.dtype))
        single_fantasy = single.condition_on_observations(X_f[0][0], C_f[:, 0, :])
        test_X = torch.rand(4, 2, dtype=X.dtype)
        batched, unbatched = same_inputs.posterior(test_X), single_fantasy.posterior(test_X)
        assert torch.allclose(batched.mean[:, 0], unbatched.mean, atol=1e-3), cls.__name__
        assert torch.allclose(batched.mvn.covariance_matrix[:, 0], unbatched.mvn.covariance_matrix, atol=1e-3)


def test_fantasize(case):
    cls, batch_shape, dtype, X, C = case
    model = cls(X, C)
    X_f = torch.rand(*batch_shape, 4, 2, dtype=dtype)
    sampler = PairwiseSobolQMCNormalSampler(sample_shape=torch.Size([3]))
    fantasy = model.fantasize(X=X_f, sampler=sampler)
    assert isinstance(fantasy, cls)
    assert fantasy.posterior(X_f).mean.shape == torch.Size([3]) + batch_shape + torch.Size([4, 1])


@pytest.mark.parametrize("cls", CLASSES)
def test_load_state_dict_recomputes_the_posterior(cls):
    X, C = six_points()
    fitted = cls(X, C)
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(fitted.likelihood, fitted))
    fitted.eval()
    fresh = cls(X, C)
    fresh.posterior(X)  # caches built at the default hyperparameters must not survive the load
    with pytest.raises(UnsupportedError):
        fresh.load_state_dict(fitted.state_dict(), strict=True)
    fresh.load_state_dict(fitted.state_dict())
    fresh.eval()
    test_X = torch.rand(5, 2, dtype=torch.float64)
    expected, got = fitted.posterior(test_X), fresh.posterior(test_X)
    assert torch.allclose(got.mean, expected.mean, atol=1e-6)
    assert torch.allclose(got.variance, expected.variance, atol=1e-6)


@pytest.mark.parametrize("cls", CLASSES)
@pytest.mark.parametrize(
    "acqf_class", [AnalyticExpectedUtilityOfBestOption, PairwiseBayesianActiveLearningByDisagreement]
)
def test_preference_acquisition_q(cls, acqf_class):
    torch.manual_seed(0)
    X, Y = torch.rand(2, 3, dtype=torch.float64), torch.rand(2, 2, dtype=torch.float64)
    comparisons = torch.tensor([[1, 0]])
    outcome = FixedSingleSampleModel(model=SingleTaskGP(X, Y))
    for outcome_model, pref_model, d in ((outcome, cls(Y, comparisons), 2), (None, cls(X, comparisons), 3)):
        acqf = acqf_class(pref_model=pref_model, outcome_model=outcome_model)
        for q in (1, 3):
            with pytest.raises((UnsupportedError, AssertionError)):
                acqf(torch.rand(q, 3, dtype=torch.float64))
        assert torch.isfinite(acqf(torch.rand(2, 3, dtype=torch.float64))).all()
        if acqf_class is AnalyticExpectedUtilityOfBestOption:
            acqf = acqf_class(
                pref_model=pref_model,
                outcome_model=outcome_model,
                previous_winner=torch.rand(1, d, dtype=torch.float64),
            )
            assert torch.isfinite(acqf(torch.rand(1, 3, dtype=torch.float64))).all()
            for q in (2, 3):
                with pytest.raises((UnsupportedError, AssertionError)):
                    acqf(torch.rand(q, 3, dtype=torch.float64))


@pytest.mark.parametrize("cls", CLASSES)
def test_mc_acquisitions_run_on_the_model(cls):
    X, C = six_points()
    model = cls(X, C)
    candidates = torch.rand(4, 2, 2, dtype=torch.float64)
    assert qExpectedUtilityOfBestOption(pref_model=model)(candidates).shape == (4,)
    assert PosteriorMean(model)(candidates[:, :1]).shape == (4,)
    assert torch.isfinite(qLogNoisyExpectedImprovement(model, X_baseline=X)(candidates)).all()


@pytest.mark.parametrize("cls", CLASSES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_prior_only_model_conditions_on_data_of_any_dtype(cls, dtype):
    X, C = mini_data(torch.Size(), dtype=dtype, n=4)
    for prior_model in (cls(None, None), cls(None, None).to(dtype=dtype)):
        conditioned = prior_model.condition_on_observations(X, C)
        assert conditioned.posterior(X).mean.dtype == dtype
        fresh = cls(None, None)
        fresh.set_train_data(X, C)
        assert fresh.posterior(X).mean.dtype == dtype


def test_a_prior_only_model_gets_our_kernel_prior_with_a_utility_prior():
    points = torch.rand(9, 2, dtype=torch.float64)
    utility_prior = UtilityPrior(points, -(points**2).sum(-1))
    with_prior = PriorInformedPairwiseGP(None, None, utility_prior=utility_prior)
    assert isinstance(with_prior.covar_module.outputscale_prior, LogNormalPrior)
    assert isinstance(PriorInformedPairwiseGP(None, None).covar_module.outputscale_prior, SmoothedBoxPrior)


@pytest.mark.parametrize("cls", CLASSES)
def test_one_dimensional_datapoints_are_a_column(cls):
    x = torch.rand(4, dtype=torch.float64)
    model = cls(x, torch.tensor([[0, 1], [2, 3]]))
    assert model.datapoints.shape == (4, 1)
    assert model.posterior(torch.rand(3, 1, dtype=torch.float64)).mean.shape == (3, 1)


def test_numpy_inputs_are_refused_with_the_conversion():
    with pytest.raises(TypeError, match=r"torch.as_tensor"):
        PriorInformedPairwiseGP(np.random.rand(4, 2), torch.tensor([[0, 1]]))
    with pytest.raises(TypeError, match=r"torch.as_tensor"):
        PriorInformedPairwiseGP(torch.rand(4, 2, dtype=torch.float64), np.array([[0, 1]]))


@pytest.mark.parametrize("batch_shape", BATCH_SHAPES, ids=str)
@pytest.mark.parametrize("likelihood_cls", [PairwiseProbitLikelihood, SplitProbitLikelihood])
def test_likelihood_interface(batch_shape, likelihood_cls):
    torch.manual_seed(0)
    n, m = 4, 3
    X = torch.rand(*batch_shape, n, 4, dtype=torch.float64)
    C = torch.stack([torch.randperm(n)[:2] for _ in range(int(torch.tensor(batch_shape).prod()) * m)])
    model = PairwiseGP(datapoints=X, comparisons=C.reshape(*batch_shape, m, 2)).eval()
    model.posterior(X)
    utility, D = model.utility, model.D
    likelihood = likelihood_cls()
    assert isinstance(likelihood(utility, D), Bernoulli)
    probs = likelihood.p(utility=utility, D=D)
    assert probs.shape == (*batch_shape, m) and ((probs >= 0) & (probs <= 1)).all()
    assert torch.allclose(likelihood.log_p(utility=utility, D=D), probs.log())
    assert likelihood.negative_log_gradient_sum(utility=utility, D=D).shape == (*batch_shape, n)
    assert likelihood.negative_log_hessian_sum(utility=utility, D=D).shape == (*batch_shape, n, n)
    reference = PairwiseProbitLikelihood()  # inside BoTorch's |z| <= 3 clamp the two agree
    assert torch.allclose(probs, reference.p(utility=utility, D=D))
    assert torch.allclose(
        likelihood.negative_log_hessian_sum(utility=utility, D=D),
        reference.negative_log_hessian_sum(utility=utility, D=D),
    )
