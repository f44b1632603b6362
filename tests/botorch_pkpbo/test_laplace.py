import pytest
import torch
from botorch.models.likelihoods.pairwise import PairwiseProbitLikelihood

from botorch_pkpbo import PriorInformedPairwiseGP
from botorch_pkpbo.laplace import whitened_likelihood_hessian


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
