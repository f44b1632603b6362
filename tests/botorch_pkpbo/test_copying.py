r"""A model that holds data and a utility prior copies, pickles, conditions, fantasizes and fits."""

import copy
import pickle

import numpy as np
import pytest
import torch
from botorch.fit import fit_gpytorch_mll
from botorch.models.pairwise_gp import PairwiseGP, PairwiseLaplaceMarginalLogLikelihood
from botorch.sampling import SobolQMCNormalSampler

from botorch_pkpbo import PriorInformedPairwiseGP
from botorch_pkpbo.copying import graph_free
from botorch_pkpbo.likelihoods import SplitProbitLikelihood
from botorch_pkpbo.loop import PBOLoop
from botorch_pkpbo.methods import METHODS
from botorch_pkpbo.prior_data import PriorData, grid, select_pairs
from botorch_pkpbo.settings import PBOSettings
from botorch_pkpbo.utility_prior import UtilityPrior
from tests.botorch_pkpbo.helpers import random_problem

BOUNDS = np.array([[0.0, 0.0], [1.0, 1.0]])


def utility_prior(scale: float = 2.0) -> UtilityPrior:
    points = grid(BOUNDS, 5)
    return UtilityPrior.from_grid(points, -((points - 0.4) ** 2).sum(1), BOUNDS, scale=scale)


def model(with_data: bool, fitted: bool = False, learn_beta: bool = False) -> PriorInformedPairwiseGP:
    X, C, _ = random_problem(n=10, d=2, m=8, seed=0)
    if not with_data:
        return PriorInformedPairwiseGP(None, None, utility_prior=utility_prior())
    simulated = torch.zeros(len(C), dtype=torch.bool)
    simulated[:4] = True
    built = PriorInformedPairwiseGP(
        X, C, simulated=simulated, beta=3.0, learn_beta=learn_beta, utility_prior=utility_prior()
    )
    if fitted:
        fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(built.likelihood, built))
    return built


def same_posterior(a, b) -> bool:
    test = torch.rand(4, 2, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    pa, pb = a.posterior(test), b.posterior(test)
    return torch.allclose(pa.mean, pb.mean) and torch.allclose(pa.variance, pb.variance)


@pytest.mark.parametrize("with_data, fitted", [(False, False), (True, False), (True, True)])
def test_deepcopy_and_pickle_keep_the_posterior(with_data, fitted):
    original = model(with_data, fitted)
    for copied in (copy.deepcopy(original), pickle.loads(pickle.dumps(original))):
        assert same_posterior(copied, original)
        assert copied.utility_prior is not original.utility_prior
        assert torch.equal(copied.utility_prior.scale, original.utility_prior.scale)


def test_a_copy_leaves_the_originals_gradient_graph_in_place():
    original = model(True, fitted=True)
    offset = original.likelihood.utility_offset
    assert offset is not None and offset.grad_fn is not None
    copy.deepcopy(original)
    assert original.likelihood.utility_offset is offset  # restored, with its graph
    with graph_free(original):
        assert original.likelihood.utility_offset.grad_fn is None
    assert original.likelihood.utility_offset.grad_fn is not None


def test_condition_on_observations_and_fantasize_with_a_utility_prior():
    original = model(True, fitted=True)
    X_new = torch.rand(2, 2, dtype=torch.float64)
    conditioned = original.condition_on_observations(X_new, torch.tensor([[0, 1]]))
    assert conditioned.comparisons.shape[-2] == original.comparisons.shape[-2] + 1
    assert conditioned.utility_prior is not None and same_posterior(
        conditioned, original.condition_on_observations(X_new, torch.tensor([[0, 1]]))
    )
    # fantasies are utilities, not comparisons: refused as BoTorch's PairwiseGP refuses them,
    # no longer by the copy that comes first
    with pytest.raises(RuntimeError, match="non-pairwise comparison observations"):
        original.fantasize(X_new.unsqueeze(0), sampler=SobolQMCNormalSampler(torch.Size([2])))


def test_fit_with_a_learned_beta_and_a_utility_prior():
    fitted = model(True, fitted=True, learn_beta=True)
    assert 1.0 < float(fitted.likelihood.beta) and torch.isfinite(fitted.likelihood.beta)


# the discrepancy model carries the DM over through rho g and refuses a prior mean by name (test_discrepancy.py)
@pytest.mark.parametrize(
    "method",
    [
        m
        for m, v in METHODS.items()
        if v.get("simulated_comparisons", True) and v.get("model_selection") != "discrepancy"
    ],
)
def test_every_named_method_with_the_prior_mean_asks_and_answers(method):
    points = grid(BOUNDS, 5)
    dm = -((points - 0.3) ** 2).sum(1)
    prior = PriorData.from_pairs(points, dm, select_pairs(dm, 9))
    settings = PBOSettings.for_method(method, BOUNDS, prior_mean=True, num_restarts=2, raw_samples=16)
    loop = PBOLoop(settings, prior)
    for _ in range(2):
        a, b = loop.ask()
        loop.tell("a" if -((a - 0.5) ** 2).sum() >= -((b - 0.5) ** 2).sum() else "b")
    assert np.all(np.isfinite(loop.best()[0]))


def test_a_learned_beta_never_loads_as_a_fixed_one_or_under_other_bounds():
    X, C, _ = random_problem(n=10, d=2, m=8, seed=0)
    mask = torch.arange(8) < 4
    learned = PriorInformedPairwiseGP(X, C, simulated=mask, beta=3.0, learn_beta=True)
    fixed = PriorInformedPairwiseGP(X, C, simulated=mask, beta=10.0)
    with pytest.raises(RuntimeError, match=r"beta is learned, constrained to \[1, inf\].*learn_beta=True"):
        fixed.load_state_dict(learned.state_dict())
    assert float(fixed.likelihood.beta) == pytest.approx(10.0)  # unchanged
    with pytest.raises(RuntimeError, match="beta is fixed.*learn_beta=False"):
        learned.load_state_dict(fixed.state_dict())
    again = PriorInformedPairwiseGP(X, C, simulated=mask, beta=5.0, learn_beta=True)
    again.load_state_dict(learned.state_dict())  # the same kind: restored exactly
    assert float(again.likelihood.beta) == pytest.approx(3.0)


def test_a_clamp_that_would_change_the_posterior_is_refused_on_load():
    X, C, _ = random_problem(n=10, d=2, m=8, seed=0)
    clamped = PriorInformedPairwiseGP(X, C)  # no prior knowledge: BoTorch's clamp by default
    unclamped = PriorInformedPairwiseGP(X, C, likelihood=SplitProbitLikelihood(clamp=False))
    assert clamped.likelihood.clamps() and not unclamped.likelihood.clamps()
    with pytest.raises(RuntimeError, match=r"built with clamp=False .* Build the model with clamp=False"):
        clamped.load_state_dict(unclamped.state_dict())
    with pytest.raises(RuntimeError, match=r"built with clamp=None .* clamp=None"):
        unclamped.load_state_dict(clamped.state_dict())
    # the same behaviour on this data: None resolves to the clamp without prior knowledge
    PriorInformedPairwiseGP(X, C, likelihood=SplitProbitLikelihood(clamp=True)).load_state_dict(clamped.state_dict())
    # BoTorch's PairwiseGP saves no setting: accepted as before
    PriorInformedPairwiseGP(X, C).load_state_dict(PairwiseGP(X, C).state_dict(), strict=False)
    assert int(clamped.state_dict()["likelihood._extra_state"]) == -1  # None


def test_a_utility_prior_is_restored_exactly_or_the_load_is_refused():
    X, C, _ = random_problem(n=10, d=2, m=8, seed=0)
    mask = torch.arange(8) < 4
    with_prior = PriorInformedPairwiseGP(X, C, simulated=mask, utility_prior=utility_prior(scale=3.5))
    without = PriorInformedPairwiseGP(X, C, simulated=mask)
    with pytest.raises(RuntimeError, match="holds a utility prior .* but this model has none"):
        without.load_state_dict(with_prior.state_dict())
    with pytest.raises(RuntimeError, match="this model has a utility prior but the state_dict holds none"):
        PriorInformedPairwiseGP(X, C, simulated=mask, utility_prior=utility_prior()).load_state_dict(
            without.state_dict()
        )
    points = grid(BOUNDS, 5)
    other = UtilityPrior.from_grid(points, ((points - 0.4) ** 2).sum(1), BOUNDS)
    restored = PriorInformedPairwiseGP(X, C, simulated=mask, utility_prior=other)
    restored.load_state_dict(with_prior.state_dict())  # another interpolation: the saved one restored exactly
    assert float(restored.utility_prior.scale) == pytest.approx(3.5) and same_posterior(restored, with_prior)


def test_unclear_inputs_get_errors_that_name_the_argument_and_the_fix():
    X, C, _ = random_problem(n=6, d=2, m=5, seed=3)
    with pytest.raises(ValueError, match=r"comparisons is empty \(0 x 2\).*datapoints=None, comparisons=None"):
        PriorInformedPairwiseGP(X, torch.empty(0, 2, dtype=torch.long))
    with pytest.raises(ValueError, match=r"simulated has batch shape \(3,\) but the comparisons have \(2,\)"):
        PriorInformedPairwiseGP(X.expand(2, 6, 2), C.expand(2, 5, 2), simulated=torch.zeros(3, 5, dtype=torch.bool))
    model = PriorInformedPairwiseGP(X, C)
    with pytest.raises(ValueError, match=r"the posterior's X contain NaN or inf in row\(s\) \[1\]"):
        model.posterior(torch.tensor([[0.1, 0.2], [float("nan"), 0.0]], dtype=torch.float64))
    with pytest.raises(IndexError, match=r"index the new X, so they must lie in \[0, 1\] for its 2 points; got range"):
        model.condition_on_observations(torch.rand(2, 2, dtype=torch.float64), torch.tensor([[0, 7]]))
