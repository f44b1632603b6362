r"""Issue-style checks of the class swap: the mask travels with the data, errors name the argument."""

import numpy as np
import pytest
import torch
from botorch.models.likelihoods.pairwise import PairwiseLogitLikelihood, PairwiseProbitLikelihood

from botorch_pkpbo import PriorInformedPairwiseGP, SplitLogitLikelihood, SplitProbitLikelihood
from botorch_pkpbo.comparisons import merge_comparison_sets
from tests.botorch_pkpbo.helpers import random_problem


def prior_and_answers():
    X_sim, C_sim, _ = random_problem(n=8, d=2, m=10, seed=5)
    X, C, _ = random_problem(n=6, d=2, m=4, seed=6)
    return X, C, X_sim, C_sim


def test_a_new_answer_merged_before_the_simulation_needs_the_new_mask():
    X, C, X_sim, C_sim = prior_and_answers()
    model = PriorInformedPairwiseGP.from_comparison_sets(X, C, X_sim, C_sim)
    more = torch.cat([C, torch.tensor([[1, 0]])])
    X2, C2, mask = merge_comparison_sets(X, more, X_sim, C_sim)
    with pytest.raises(ValueError, match="pass simulated="):
        model.set_train_data(X2, C2)  # the user's rebuild, as the issue hit it
    model.set_train_data(X2, C2, simulated=mask)
    assert model.simulated.tolist() == mask.tolist() and int(model.simulated.sum()) == 10


def test_appended_comparisons_are_primary_without_a_mask():
    X, C, X_sim, C_sim = prior_and_answers()
    model = PriorInformedPairwiseGP.from_comparison_sets(X, C, X_sim, C_sim)
    old = model.simulated.clone()
    points, comparisons = model.unconsolidated_datapoints, model.unconsolidated_comparisons
    model.set_train_data(points, torch.cat([comparisons, torch.tensor([[0, 1]])]))
    assert model.simulated.tolist() == [*old.tolist(), False]


def test_the_merge_says_where_each_point_went():
    X, C, X_sim, C_sim = prior_and_answers()
    merged, _, _, index = merge_comparison_sets(X, C, X_sim, C_sim, return_index=True)
    torch.testing.assert_close(merged[index], torch.cat([X, X_sim]), rtol=0, atol=0)


def test_the_mask_is_in_the_state_dict_and_a_model_without_it_refuses_it():
    X, C, X_sim, C_sim = prior_and_answers()
    model = PriorInformedPairwiseGP.from_comparison_sets(X, C, X_sim, C_sim, beta=3.0)
    state = model.state_dict()
    assert torch.equal(state["likelihood.simulated"], model.simulated)
    again = PriorInformedPairwiseGP(
        model.unconsolidated_datapoints, model.unconsolidated_comparisons, simulated=model.simulated
    )
    again.load_state_dict(state)
    assert again.likelihood.beta.item() == pytest.approx(3.0) and torch.equal(again.simulated, model.simulated)
    forgot = PriorInformedPairwiseGP(model.unconsolidated_datapoints, model.unconsolidated_comparisons)
    with pytest.raises(RuntimeError, match="simulated mask"):
        forgot.load_state_dict(state)


def test_integer_and_numpy_inputs_name_the_argument_and_the_fix():
    with pytest.raises(TypeError, match=r"datapoints must be a floating-point tensor.*\.double\(\)"):
        PriorInformedPairwiseGP(torch.tensor([[0, 1], [1, 0]]), torch.tensor([[0, 1]]))
    X = torch.rand(2, 2, dtype=torch.float64)
    with pytest.raises(TypeError, match="simulated_datapoints must be a torch.Tensor"):
        PriorInformedPairwiseGP.from_comparison_sets(
            X, torch.tensor([[0, 1]]), np.random.rand(3, 2), torch.tensor([[0, 1]])
        )
    with pytest.raises(IndexError, match="simulated_comparisons"):
        PriorInformedPairwiseGP.from_comparison_sets(X, torch.tensor([[0, 1]]), X, torch.tensor([[0, 5]]))


@pytest.mark.parametrize(
    "botorch_link, split",
    [(PairwiseProbitLikelihood, SplitProbitLikelihood), (PairwiseLogitLikelihood, SplitLogitLikelihood)],
)
def test_subclasses_of_botorchs_likelihoods_are_accepted_unless_they_change_the_link(botorch_link, split):
    X, C, _ = random_problem(n=6, d=2, m=5, seed=3)

    class Tagged(botorch_link):
        tag = "mine"

    assert isinstance(PriorInformedPairwiseGP(X, C, likelihood=Tagged()).likelihood, split)

    class OwnLink(botorch_link):
        def p(self, utility, D, log=False):
            return super().p(utility, D, log)

    with pytest.raises(TypeError, match=f"overrides p of BoTorch's {botorch_link.__name__}"):
        PriorInformedPairwiseGP(X, C, likelihood=OwnLink())


def _ranking_dataset(values):
    from botorch.utils.containers import DenseContainer, SliceContainer
    from botorch.utils.datasets import RankingDataset

    return RankingDataset(
        X=SliceContainer(values=values, indices=torch.tensor([[0, 1], [2, 3]]), event_shape=torch.Size([4])),
        Y=DenseContainer(values=torch.tensor([[0, 1], [1, 0]]), event_shape=torch.Size([2])),
        feature_names=["a", "b"],
        outcome_names=["rank"],
    )


def test_simulated_points_outside_the_models_input_box_are_refused_and_nothing_is_guessed_from_the_data():
    from botorch.models.transforms.input import Normalize

    raw = torch.tensor([[-3.0, 1.0], [0.5, -2.0]], dtype=torch.float64)  # the DM's grid in raw units
    unit = Normalize(2, bounds=torch.tensor([[0.0, 0.0], [1.0, 1.0]], dtype=torch.float64))  # after Ax's UnitX
    inputs = PriorInformedPairwiseGP.construct_inputs(
        _ranking_dataset(torch.rand(4, 2, dtype=torch.float64)),
        simulated_datapoints=raw,
        simulated_comparisons=torch.tensor([[0, 1]]),
    )
    with pytest.raises(
        ValueError, match=r"2 simulated datapoint\(s\) lie outside the model's input box.*simulated_model_options"
    ):
        PriorInformedPairwiseGP(**inputs, input_transform=unit)
    # a [-1, 1]^2 space whose first answers happen to lie in the unit cube: no misfire (it was refused)
    box = Normalize(2, bounds=torch.tensor([[-1.0, -1.0], [1.0, 1.0]], dtype=torch.float64))
    answers = torch.tensor([[0.2, 0.3], [0.7, 0.9], [0.1, 0.5], [0.6, 0.2]], dtype=torch.float64)
    inputs = PriorInformedPairwiseGP.construct_inputs(
        _ranking_dataset(answers),
        simulated_datapoints=torch.tensor([[-0.5, 0.8], [0.9, -0.7]], dtype=torch.float64),
        simulated_comparisons=torch.tensor([[0, 1]]),
    )
    model = PriorInformedPairwiseGP(**inputs, input_transform=box)
    assert model.simulated.tolist() == [False, False, True]


def test_the_utility_prior_round_trips_with_the_state_dict():
    from botorch_pkpbo import UtilityPrior, grid

    bounds = np.array([[0.0, 0.0], [1.0, 1.0]])
    points = grid(bounds, 3)
    prior = UtilityPrior.from_grid(points, -((points - 0.3) ** 2).sum(-1), bounds)
    X, C, _ = random_problem(n=6, d=2, m=5, seed=3)
    model = PriorInformedPairwiseGP(X, C, utility_prior=prior)
    state = model.state_dict()
    assert "utility_prior_module.interpolation_lengthscale" in state
    other = UtilityPrior.from_grid(points, ((points - 0.8) ** 2).sum(-1), bounds, lengthscale=0.05)
    again = PriorInformedPairwiseGP(X, C, utility_prior=other)
    assert again.utility_prior.lengthscale != model.utility_prior.lengthscale
    again.load_state_dict(state)
    assert again.utility_prior.lengthscale == model.utility_prior.lengthscale
    test_X = torch.rand(4, 2, dtype=torch.float64)
    torch.testing.assert_close(again.posterior(test_X).mean, model.posterior(test_X).mean)
