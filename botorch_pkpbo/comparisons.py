r"""Comparison data of two decision makers as one data set for a preference GP."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy.typing as npt
import torch
from torch import Tensor

from botorch_pkpbo.validation import check_comparisons, check_datapoints, check_simulated_mask


@dataclass(frozen=True)
class ComparisonSet:
    r"""One decision maker's comparisons, without utilities: e.g. an earlier passenger's
    answers, a source of :class:`~botorch_pkpbo.fitting.ModelBuilder` beside the virtual DM.

    Attributes:
        datapoints: ``n x d`` float64 rides (or any points of theta).
        comparisons: ``m x 2`` long indices into ``datapoints``, winner first.
    """

    datapoints: Tensor
    comparisons: Tensor

    def __post_init__(self) -> None:
        check_datapoints(self.datapoints, "datapoints")
        if self.datapoints.ndim != 2:
            raise ValueError(f"datapoints must be n x d, got shape {tuple(self.datapoints.shape)}.")
        object.__setattr__(
            self, "comparisons", check_comparisons(self.comparisons, self.datapoints.shape[-2], torch.Size())
        )

    @classmethod
    def from_rides(cls, winners: Sequence[npt.ArrayLike], losers: Sequence[npt.ArrayLike], d: int) -> ComparisonSet:
        r"""The comparisons of answered pairs of rides, ``winners[k]`` preferred to ``losers[k]``.

        Args:
            winners: ``m`` rides preferred, each ``d`` values of theta.
            losers: The ``m`` rides they were preferred to.
            d: The dimension of theta (the set may be empty).

        Returns:
            ``2 m`` datapoints (winners, then losers) and ``m`` comparisons.
        """
        if len(winners) != len(losers):
            raise ValueError(f"{len(winners)} winners for {len(losers)} losers: give one of each per answer.")
        rides = [torch.as_tensor(x, dtype=torch.float64).reshape(-1) for x in (*winners, *losers)]
        datapoints = torch.stack(rides) if rides else torch.empty(0, d, dtype=torch.float64)
        m = len(winners)
        return cls(datapoints, torch.stack([torch.arange(m), torch.arange(m) + m], dim=-1))

    @property
    def dim(self) -> int:
        r"""The dimension ``d`` of theta."""
        return int(self.datapoints.shape[-1])


def merge_comparison_sets(
    datapoints: Tensor,
    comparisons: Tensor,
    simulated_datapoints: Tensor,
    simulated_comparisons: Tensor,
    return_index: bool = False,
) -> tuple[Tensor, ...]:
    r"""One data set from a primary and a simulated one, identical points merged.

    The merged datapoints are the distinct points in sorted order (``torch.unique``),
    not the inputs' order; ``return_index`` gives where each input point went. The
    comparisons keep their order, the primary ones first: so a new answer goes
    before the simulated comparisons, and a model updated with such data needs the
    new mask (``set_train_data(..., simulated=mask)``).

    Args:
        datapoints: ``n x d`` primary datapoints (may have ``n = 0``).
        comparisons: ``m x 2`` primary comparisons into ``datapoints``.
        simulated_datapoints: ``n_sim x d`` datapoints of the virtual DM.
        simulated_comparisons: ``m_sim x 2`` comparisons into those.
        return_index: Also return the ``n + n_sim`` row of the merged datapoints of
            each input point (primary ones first).

    Returns:
        ``(datapoints, comparisons, simulated)``: the unique points, the primary
        comparisons first and then the simulated ones, and the ``m + m_sim`` mask;
        with ``return_index`` the index as a fourth tensor.
    """
    for X, C, names in (
        (datapoints, comparisons, ("datapoints", "comparisons")),
        (simulated_datapoints, simulated_comparisons, ("simulated_datapoints", "simulated_comparisons")),
    ):
        check_datapoints(X, names[0])
        check_comparisons(C, X.shape[-2], torch.Size(), names[1])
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
    return (unique, all_comparisons, mask, inverse) if return_index else (unique, all_comparisons, mask)


def extends_comparisons(
    old_datapoints: Tensor | None, old_comparisons: Tensor | None, datapoints: Tensor, comparisons: Tensor
) -> bool:
    r"""Whether ``comparisons`` begin with the old ones, comparing the same points in order
    (new comparisons appended, as ``condition_on_observations`` does).

    Args:
        old_datapoints: ``n_old x d`` datapoints of the old data (``None``: no old data).
        old_comparisons: ``m_old x 2`` comparisons into them.
        datapoints: ``n x d`` new datapoints.
        comparisons: ``m x 2`` new comparisons into them.

    Returns:
        True also where nothing can be compared (no old data, batched data).
    """
    if old_datapoints is None or old_comparisons is None or datapoints.ndim > 2 or old_datapoints.ndim > 2:
        return True
    old = old_datapoints[old_comparisons.long()]
    new = datapoints[comparisons[: len(old_comparisons)].long()].to(old)
    return old.shape == new.shape and torch.equal(old, new)


def check_inside_input_box(
    datapoints: Tensor | None, comparisons: Tensor | None, simulated: Tensor | None, input_transform: object
) -> None:
    r"""Raise if a simulated datapoint lies outside the box of the model's ``Normalize``
    (fixed bounds): it would be compared in another space than the passenger's, e.g. a
    virtual DM's raw parameters against Ax's data after its ``UnitX`` transform. Nothing
    is guessed from the data: without such bounds there is nothing to check."""
    bounds = getattr(input_transform, "bounds", None)
    if (
        not torch.is_tensor(datapoints)
        or not torch.is_tensor(comparisons)
        or simulated is None
        or not bool(simulated.any())
        or not torch.is_tensor(bounds)
        or getattr(input_transform, "learn_bounds", True)
        or datapoints.ndim != 2
        or simulated.ndim != 1
    ):
        return
    lower, upper = bounds[0].to(datapoints), bounds[1].to(datapoints)
    slack = 1e-9 * (upper - lower).abs().clamp_min(1.0)
    indices = getattr(input_transform, "indices", None)  # a transform of some columns only
    columns = datapoints if indices is None else datapoints[..., indices]
    outside = ((columns < lower - slack) | (columns > upper + slack)).any(dim=-1)
    points = torch.unique(comparisons[simulated.to(comparisons.device)].long().flatten())
    bad = points[outside[points]]
    if bad.numel():
        raise ValueError(
            f"{bad.numel()} simulated datapoint(s) lie outside the model's input box {lower.tolist()} - "
            f"{upper.tolist()} (its Normalize bounds), e.g. {datapoints[bad[0]].tolist()}: give them in the space the "
            "model sees the data in. Inside Ax, botorch_pkpbo.ax_space.simulated_model_options maps them by the "
            "adapter's transforms (examples/ax_preference.py)."
        )


def with_simulated(
    inputs: dict[str, Tensor],
    simulated: Tensor | None,
    simulated_datapoints: Tensor | None,
    simulated_comparisons: Tensor | None,
) -> dict[str, Tensor | None]:
    r"""A model's ``datapoints`` / ``comparisons`` inputs with the simulated ones merged in.

    Args:
        inputs: ``datapoints`` and ``comparisons`` of the passenger (e.g. from
            ``PairwiseGP.construct_inputs``).
        simulated: A mask over ``inputs``' comparisons, or ``None``.
        simulated_datapoints: The virtual DM's datapoints, in the space of ``inputs``.
        simulated_comparisons: Its comparisons into those.

    Returns:
        ``inputs`` with the merged data and their ``simulated`` mask.
    """
    if (simulated_datapoints is None) != (simulated_comparisons is None):
        raise ValueError("give simulated_datapoints and simulated_comparisons together.")
    if simulated_datapoints is None or simulated_comparisons is None:
        return {**inputs, "simulated": simulated}
    if simulated is not None:
        raise ValueError("give either a mask over the dataset or simulated comparisons to merge, not both.")
    datapoints, comparisons, mask = merge_comparison_sets(
        inputs["datapoints"], inputs["comparisons"], simulated_datapoints, simulated_comparisons
    )
    return {**inputs, "datapoints": datapoints, "comparisons": comparisons, "simulated": mask}


def resolved_mask(
    current: Tensor | None,
    simulated: Tensor | None,
    old: tuple[Tensor | None, Tensor | None],
    new: tuple[Tensor, Tensor],
) -> Tensor:
    r"""The simulated mask of a model's new data: ``simulated`` where given (checked), else
    the current mask extended with primary comparisons where the new comparisons are the
    old ones with new ones appended (what ``condition_on_observations`` gives).

    Args:
        current: The model's ``batch_shape x m_old`` mask, or ``None`` without one.
        simulated: The caller's mask over the new comparisons, or ``None``.
        old: The model's ``(datapoints, comparisons)`` before.
        new: The new ``(datapoints, comparisons)``.

    Returns:
        The ``batch_shape x m`` mask.

    Raises:
        ValueError: Where the current mask cannot be carried over (fewer comparisons, or
            simulated ones that are not kept in front); the message names ``simulated``.
    """
    comparisons = new[1]
    m = comparisons.shape[-2]
    if simulated is not None:
        return torch.as_tensor(check_simulated_mask(simulated, m)).to(comparisons.device)
    if current is None:
        return torch.zeros(m, dtype=torch.bool, device=comparisons.device)
    if current.shape[-1] > m:
        raise ValueError(
            f"{m} comparisons given but the model's simulated mask has "
            f"{current.shape[-1]} entries; pass `simulated` explicitly."
        )
    if bool(current.any()) and not extends_comparisons(*old, *new):
        raise ValueError(
            f"this model holds {int(current.sum())} simulated comparisons and the new comparisons are not "
            "its old ones with new ones appended (merge_comparison_sets puts new answers before the "
            "simulated comparisons): pass simulated=<a bool mask over all the new comparisons>."
        )
    pad = torch.zeros(*current.shape[:-1], m - current.shape[-1], dtype=torch.bool, device=current.device)
    return torch.cat([current, pad], dim=-1)
