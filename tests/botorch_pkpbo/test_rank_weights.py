import numpy as np
import pytest
import torch
from botorch.models import PairwiseGP
from botorch.posteriors import GPyTorchPosterior
from gpytorch.distributions import MultivariateNormal

from botorch_pkpbo.loop import PBOLoop
from botorch_pkpbo.model_average import PairwiseModelAverage
from botorch_pkpbo.prior_data import PriorData, grid, select_pairs
from botorch_pkpbo.rank_weights import (
    held_out_differences,
    held_out_rank_weights,
    misranked,
    rank_weights,
    ranking_losses,
)
from botorch_pkpbo.settings import PBOSettings
from tests.botorch_pkpbo.helpers import random_problem


def test_ranking_loss_counts_the_answers_a_sample_puts_the_wrong_way_by_hand():
    utilities = torch.tensor([[3.0, 2.0, 1.0], [1.0, 2.0, 3.0], [1.0, 1.0, 0.0]])
    comparisons = torch.tensor([[0, 1], [0, 2], [1, 2]])  # 0 > 1 > 2
    assert ranking_losses(utilities, comparisons).tolist() == [0, 3, 0]  # a tie misranks nothing
    assert misranked(torch.tensor([[-1.0, 0.0, 2.0]])).tolist() == [[True, False, False]]
    with pytest.raises(ValueError, match="m x 2"):
        ranking_losses(utilities, torch.tensor([0, 1]))


def test_rank_weights_at_the_extremes_and_ties_to_the_model_listed_first():
    low, high = torch.zeros(4), torch.ones(4)
    assert rank_weights([low, high]).tolist() == [1.0, 0.0]
    assert rank_weights([high, low]).tolist() == [0.0, 1.0]
    assert rank_weights([low, low]).tolist() == [1.0, 0.0]  # the prior keeps what the answers cannot decide
    mixed = rank_weights([torch.tensor([0.0, 2.0, 1.0, 3.0]), torch.tensor([1.0, 1.0, 1.0, 1.0])])
    assert mixed.tolist() == [0.5, 0.5] and float(mixed.sum()) == 1.0
    three = rank_weights([torch.tensor([2.0, 2.0]), torch.tensor([1.0, 3.0]), torch.tensor([1.0, 0.0])])
    assert three.tolist() == [0.0, 0.5, 0.5]
    with pytest.raises(ValueError, match="at least one"):
        rank_weights([])


class KnownPosterior:
    r"""A model whose posterior at any two rides is ``N(mean, covariance)``, recording
    the comparisons it was given."""

    def __init__(self, mean, covariance, given):
        self.mean, self.covariance, self.given = torch.tensor(mean), torch.tensor(covariance), given

    def posterior(self, X):
        return GPyTorchPosterior(MultivariateNormal(self.mean, self.covariance))


def test_held_out_differences_are_the_closed_form_difference_without_that_answer():
    given = []

    def model_given(others):
        given.append(others.tolist())
        return KnownPosterior([1.0, 0.25], [[0.5, 0.1], [0.1, 0.3]], given)

    X = torch.zeros(4, 2, dtype=torch.float64)
    C = torch.tensor([[0, 1], [3, 2]])
    normals = torch.tensor([[0.0, 1.0], [-2.0, 0.5]], dtype=torch.float64)
    out = held_out_differences(model_given, X, C, normals)
    sd = (0.5 + 0.3 - 2 * 0.1) ** 0.5
    assert torch.allclose(out, 0.75 + sd * normals)
    assert given == [[[3, 2]], [[0, 1]]]  # each answer predicted by the model of the other


def test_with_no_answer_the_first_model_takes_every_weight():
    X = torch.rand(3, 2, dtype=torch.float64)
    weights = held_out_rank_weights([lambda c: None, lambda c: None], X, torch.empty(0, 2, dtype=torch.long))
    assert weights.tolist() == [1.0, 0.0]


def test_held_out_rank_weights_prefer_the_model_that_predicts_the_answers():
    X, C, _ = random_problem(n=10, d=2, m=12, seed=1)

    right, wrong = PairwiseGP(X, C), PairwiseGP(X, C.flip(-1))  # every answer known, or every one reversed

    def always(model):
        return lambda others: model

    assert held_out_rank_weights([always(wrong), always(right)], X, C, num_samples=256).tolist() == [0.0, 1.0]
    assert held_out_rank_weights([always(right), always(wrong)], X, C, num_samples=256).tolist() == [1.0, 0.0]


def test_the_combined_posterior_is_a_component_at_weight_one_and_zero():
    X, C, _ = random_problem(n=8, d=2, m=10, seed=2)
    a, b = PairwiseGP(X, C), PairwiseGP(X, C[:4])
    test = torch.rand(5, 2, dtype=torch.float64)
    for weights, component in (([1.0, 0.0], a), ([0.0, 1.0], b)):
        mixed = PairwiseModelAverage([a, b], torch.tensor(weights)).posterior(test)
        alone = component.posterior(test)
        assert torch.allclose(mixed.mean, alone.mean) and torch.allclose(
            mixed.covariance_matrix, alone.covariance_matrix, atol=1e-10
        )


def _loop_against(passenger_optimum: float, answers: int = 8) -> PBOLoop:
    bounds = np.array([[0.0, 0.0], [1.0, 1.0]])
    points = grid(bounds, 5)
    dm = -((points - 0.3) ** 2).sum(1)
    prior = PriorData.from_pairs(points, dm, select_pairs(dm, 9))
    loop = PBOLoop(PBOSettings.for_method("pk_pbo_rank", bounds, num_restarts=2, raw_samples=32), prior)
    for _ in range(answers):
        a, b = loop.ask()
        u_a, u_b = (-((np.asarray(x) - passenger_optimum) ** 2).sum() for x in (a, b))
        loop.tell("a" if u_a >= u_b else "b")
    return loop


def test_a_passenger_like_the_dm_keeps_the_prior_and_one_unlike_it_moves_the_weight_to_the_answers():
    like = _loop_against(0.3)  # the DM's own utility: the prior model predicts most answers best
    assert like.selected_model == "rank" and like.prior_weight() > 0.75
    unlike = _loop_against(0.95)  # the optimum in the DM's worst corner
    assert unlike.prior_weight() < 0.5
