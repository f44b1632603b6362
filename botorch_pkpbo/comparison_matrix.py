r"""The comparison matrix ``D`` of a preference GP: every row ``e_i - e_j`` (``i`` preferred
over ``j``), as BoTorch's :class:`~botorch.models.PairwiseGP` builds it."""

from __future__ import annotations

import torch
from torch import Tensor


def pairwise_outer_sum(weight: Tensor, D: Tensor) -> Tensor:
    r"""``D^T diag(weight) D`` for a comparison matrix, in ``O(m + n^2)``.

    Every row of ``D`` is ``e_i - e_j``, so its outer product touches only four
    entries; scattering them avoids the dense ``m x n x n`` product (and its backward).

    Args:
        weight: A ``batch_shape x m`` tensor.
        D: A ``batch_shape x m x n`` comparison matrix (one ``+1`` and one ``-1`` a row).

    Returns:
        A ``batch_shape x n x n`` tensor.
    """
    n = D.shape[-1]
    winners, losers = comparison_indices(D)
    batch_shape = torch.broadcast_shapes(weight.shape[:-1], D.shape[:-2])
    weight = weight.expand(*batch_shape, weight.shape[-1])
    winners = winners.expand(*batch_shape, winners.shape[-1])
    losers = losers.expand(*batch_shape, losers.shape[-1])
    index = torch.cat([winners * (n + 1), losers * (n + 1), winners * n + losers, losers * n + winners], dim=-1)
    values = torch.cat([weight, weight, -weight, -weight], dim=-1)
    flat = torch.zeros(*batch_shape, n * n, dtype=weight.dtype, device=weight.device)
    return flat.scatter_add(-1, index, values).view(*batch_shape, n, n)


def comparison_indices(D: Tensor) -> tuple[Tensor, Tensor]:
    r"""Winner and loser index of every row of a comparison matrix.

    Args:
        D: A ``batch_shape x m x n`` comparison matrix (one ``+1`` and one ``-1`` a row).

    Returns:
        Two ``batch_shape x m`` long tensors.
    """
    return D.argmax(dim=-1), D.argmin(dim=-1)
