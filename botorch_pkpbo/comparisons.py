r"""Comparison data of two decision makers as one data set for a preference GP."""

from __future__ import annotations

import torch
from torch import Tensor

from botorch_pkpbo.validation import check_comparisons, check_datapoints


def merge_comparison_sets(
    datapoints: Tensor,
    comparisons: Tensor,
    simulated_datapoints: Tensor,
    simulated_comparisons: Tensor,
) -> tuple[Tensor, Tensor, Tensor]:
    r"""One data set from a primary and a simulated one, identical points merged.

    Args:
        datapoints: ``n x d`` primary datapoints (may have ``n = 0``).
        comparisons: ``m x 2`` primary comparisons into ``datapoints``.
        simulated_datapoints: ``n_sim x d`` datapoints of the virtual DM.
        simulated_comparisons: ``m_sim x 2`` comparisons into those.

    Returns:
        ``(datapoints, comparisons, simulated)``: the unique points, the primary
        comparisons first and then the simulated ones, and the ``m + m_sim`` mask.
    """
    for X, C in ((datapoints, comparisons), (simulated_datapoints, simulated_comparisons)):
        check_datapoints(X)
        check_comparisons(C, X.shape[-2], torch.Size())
    if datapoints.shape[-1] != simulated_datapoints.shape[-1]:
        raise ValueError(
            f"primary datapoints have d={datapoints.shape[-1]} but simulated ones "
            f"have d={simulated_datapoints.shape[-1]}."
        )
    stacked = torch.cat([datapoints, simulated_datapoints.to(datapoints)], dim=-2)
    unique, inverse = torch.unique(stacked, dim=0, return_inverse=True)
    n = datapoints.shape[-2]
    all_comparisons = torch.cat([inverse[comparisons.long()], inverse[simulated_comparisons.long() + n]], dim=0)
    mask = torch.cat(
        [torch.zeros(len(comparisons), dtype=torch.bool), torch.ones(len(simulated_comparisons), dtype=torch.bool)]
    )
    return unique, all_comparisons, mask
