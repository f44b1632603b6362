import torch

from botorch_pkpbo.comparison_matrix import comparison_indices, pairwise_outer_sum


def comparison_matrix(pairs: list[tuple[int, int]], n: int) -> torch.Tensor:
    D = torch.zeros(len(pairs), n, dtype=torch.float64)
    for row, (winner, loser) in enumerate(pairs):
        D[row, winner], D[row, loser] = 1.0, -1.0
    return D


def test_the_outer_sum_is_the_dense_product_batched_or_not():
    D = comparison_matrix([(0, 2), (3, 1), (2, 3), (0, 2)], n=4)
    weight = torch.tensor([0.5, 2.0, 1.5, 0.25], dtype=torch.float64)
    torch.testing.assert_close(pairwise_outer_sum(weight, D), D.T @ torch.diag(weight) @ D)
    batched = torch.stack([weight, 2 * weight])
    expected = torch.stack([D.T @ torch.diag(w) @ D for w in batched])
    torch.testing.assert_close(pairwise_outer_sum(batched, D.expand(2, *D.shape)), expected)


def test_comparison_indices_are_each_rows_winner_and_loser():
    winners, losers = comparison_indices(comparison_matrix([(0, 2), (3, 1)], n=4))
    assert winners.tolist() == [0, 3] and losers.tolist() == [2, 1]
