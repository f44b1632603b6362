import math

import pytest
import torch
from botorch.fit import fit_gpytorch_mll
from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood

from botorch_pkpbo import PriorInformedPairwiseGP, laplace_log_evidence
from botorch_pkpbo.model_fit import conditional_log_evidence, fit_beta_by_answers


def utility(x: torch.Tensor) -> torch.Tensor:
    return -((x - 0.3) ** 2).sum(-1)


def winner_first(points: torch.Tensor, n: int) -> torch.Tensor:
    return torch.tensor(
        [
            [2 * i, 2 * i + 1] if utility(points[2 * i]) > utility(points[2 * i + 1]) else [2 * i + 1, 2 * i]
            for i in range(n)
        ]
    )


def user_problem(agreeing: int):
    r"""8 answers of a noise-free passenger and 120 simulated comparisons of which
    ``agreeing`` agree with the passenger's utility (the others are reversed)."""
    generator = torch.Generator().manual_seed(0)
    X = torch.rand(16, 2, dtype=torch.float64, generator=generator)
    S = torch.rand(240, 2, dtype=torch.float64, generator=generator)
    right = winner_first(S, 120)
    reversed_ = (torch.arange(120) >= agreeing).unsqueeze(-1)
    return X, winner_first(X, 8), S, torch.where(reversed_, right.flip(-1), right)


def fitted(agreeing: int) -> PriorInformedPairwiseGP:
    model = PriorInformedPairwiseGP.from_comparison_sets(*user_problem(agreeing), beta=10.0, learn_beta=True)
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
    return model


def test_a_wrong_simulation_does_not_run_beta_to_its_bound():
    wrong, right = fitted(34), fitted(120)
    assert wrong.likelihood.beta.item() > 10.0  # the joint evidence ran it to 1.25 (issue 30)
    assert right.likelihood.beta.item() < wrong.likelihood.beta.item()
    X, C, _, _ = user_problem(34)
    mean = wrong.posterior(X).mean.reshape(-1)
    assert all(bool(mean[a] > mean[b]) for a, b in C.tolist())  # no answer contradicted


def test_the_conditional_evidence_is_the_joint_minus_the_simulations():
    X, C, S, SC = user_problem(90)
    model = PriorInformedPairwiseGP.from_comparison_sets(X, C, S, SC, beta=4.0)
    simulation = PriorInformedPairwiseGP(S, SC, simulated=torch.ones(120, dtype=torch.bool), beta=4.0)
    expected = float(laplace_log_evidence(model)) - float(laplace_log_evidence(simulation))
    assert conditional_log_evidence(model, 4.0) == pytest.approx(expected, rel=1e-6, abs=1e-6)


def test_the_fitted_beta_maximizes_the_conditional_evidence_and_its_prior():
    model = fitted(90)
    beta = model.likelihood.beta.item()
    prior = model.likelihood.beta_prior

    def objective(b: float) -> float:
        return conditional_log_evidence(model, b) + float(prior.log_prob(torch.tensor(b, dtype=torch.float64)))

    best = objective(beta)
    assert all(best >= objective(beta * factor) - 1e-6 for factor in (0.8, 1.25))
    # the model's MAP is the one at the fitted beta
    again = PriorInformedPairwiseGP.from_comparison_sets(*user_problem(90), beta=beta, covar_module=model.covar_module)
    torch.testing.assert_close(model.utility.detach(), again.utility.detach(), atol=1e-6, rtol=1e-6)


def test_a_fixed_beta_is_botorchs_fit_unchanged():
    model = PriorInformedPairwiseGP.from_comparison_sets(*user_problem(34), beta=10.0)
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
    assert model.likelihood.beta.item() == pytest.approx(10.0)
    with pytest.raises(ValueError, match="learn_beta=True"):
        fit_beta_by_answers(model)


def test_a_learned_beta_without_simulated_comparisons_fits_the_kernel_only():
    X, C, _, _ = user_problem(34)
    model = PriorInformedPairwiseGP(X, C, beta=10.0, learn_beta=True)
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
    assert math.isfinite(float(model.covar_module.outputscale))
