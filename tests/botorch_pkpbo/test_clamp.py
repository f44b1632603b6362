import pytest
import torch
from botorch.models.likelihoods.pairwise import PairwiseProbitLikelihood

from botorch_pkpbo.clamp import ClampedMapObjective, map_objective
from botorch_pkpbo.likelihoods import SplitLogitLikelihood, SplitProbitLikelihood

from .test_likelihoods import comparison_matrix

#: Comparisons of 4 utilities, some far beyond BoTorch's clamps (|z| <= 3, |logit| <= 8).
D = comparison_matrix(torch.tensor([[0, 1], [2, 1], [3, 0], [2, 3]]), 4)
UTILITY = torch.tensor([-12.0, 9.0, 0.4, 1.1], dtype=torch.float64)


@pytest.mark.parametrize("link", [SplitProbitLikelihood, SplitLogitLikelihood])
def test_the_objective_integrates_the_likelihoods_clamped_slope_and_its_curvature_is_exact(link):
    objective = map_objective(link())
    assert isinstance(objective, ClampedMapObjective)
    utility = UTILITY.clone().requires_grad_(True)
    (gradient,) = torch.autograd.grad(-objective.log_p(utility, D).sum(), utility, create_graph=True)
    torch.testing.assert_close(gradient, objective.negative_log_gradient_sum(UTILITY, D))
    hessian = torch.stack([torch.autograd.grad(g, utility, retain_graph=True)[0] for g in gradient])
    torch.testing.assert_close(hessian, objective.negative_log_hessian_sum(UTILITY, D))


def test_the_probit_objective_has_botorchs_slope_and_is_its_log_p_inside_the_clamp():
    ours, theirs = SplitProbitLikelihood(), PairwiseProbitLikelihood()
    objective = map_objective(ours)
    torch.testing.assert_close(
        objective.negative_log_gradient_sum(UTILITY, D), theirs.negative_log_gradient_sum(UTILITY, D)
    )
    inside = torch.tensor([0.3, -0.2, 0.5, 0.1], dtype=torch.float64)
    torch.testing.assert_close(objective.log_p(inside, D), theirs.log_p(inside, D))
    beyond = objective.comparison_curvature(UTILITY, D)
    z = (D @ UTILITY) / 2**0.5  # rows 0-2 beyond the clamp, row 3 inside
    assert (beyond[:3] == 0).all() and beyond[3] > 0 and (z[:3].abs() > 3).all() and z[3].abs() < 3


def test_without_a_clamp_the_search_sees_the_likelihood_itself():
    unclamped = SplitProbitLikelihood(clamp=False)
    assert map_objective(unclamped) is unclamped
    botorch = PairwiseProbitLikelihood()  # BoTorch's own: its clamps are its own business
    assert map_objective(botorch) is botorch
