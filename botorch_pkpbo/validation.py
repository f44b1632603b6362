r"""Checks of preference data that name the problem instead of failing later.

BoTorch's :class:`~botorch.models.PairwiseGP` accepts malformed comparisons silently
(an ``(i, i)`` row becomes a lone ``-1`` in ``D`` and lowers that point's utility).
These checks run before any data reach the model.
"""

from __future__ import annotations

import warnings
from typing import Any

import torch
from botorch.exceptions.warnings import InputDataWarning
from torch import Tensor


def check_datapoints(datapoints: Tensor, name: str = "datapoints") -> None:
    r"""Raise if ``datapoints`` is not a finite floating ``batch_shape x n x d`` tensor.

    Args:
        datapoints: The candidate tensor of training inputs.
        name: The argument's name, for the message.
    """
    if not torch.is_tensor(datapoints):
        raise TypeError(
            f"{name} must be a torch.Tensor, got {type(datapoints).__name__}; "
            "convert with torch.as_tensor(x, dtype=torch.float64)."
        )
    if datapoints.ndim < 2:
        raise ValueError(f"{name} must be `batch_shape x n x d`, got shape {tuple(datapoints.shape)}.")
    if not datapoints.is_floating_point():
        raise TypeError(
            f"{name} must be a floating-point tensor, got {datapoints.dtype}; convert with {name}.double() "
            "(BoTorch works in float64)."
        )
    bad = ~torch.isfinite(datapoints).all(dim=-1)
    if bad.any():
        rows = bad.nonzero()[:, -1].unique().tolist()
        raise ValueError(f"{name} contain NaN or inf in row(s) {rows[:10]}.")


def check_comparisons(comparisons: Tensor, n: int, batch_shape: torch.Size, name: str = "comparisons") -> Tensor:
    r"""Raise if ``comparisons`` is not a valid ``batch_shape x m x 2`` index tensor.

    Args:
        comparisons: Winner-first index pairs into the ``n`` datapoints.
        n: Number of datapoints.
        batch_shape: Batch shape of the datapoints.
        name: The argument's name, for the message.

    Returns:
        The comparisons as a ``long`` tensor.
    """
    if not torch.is_tensor(comparisons):
        raise TypeError(
            f"{name} must be a torch.Tensor, got {type(comparisons).__name__}; "
            "convert with torch.as_tensor(c, dtype=torch.long)."
        )
    if comparisons.ndim < 2 or comparisons.shape[-1] != 2:
        raise ValueError(f"{name} must be `batch_shape x m x 2`, got shape {tuple(comparisons.shape)}.")
    if comparisons.shape[:-2] != batch_shape:
        raise ValueError(
            f"{name} have batch shape {tuple(comparisons.shape[:-2])} but datapoints "
            f"have batch shape {tuple(batch_shape)}."
        )
    if comparisons.is_floating_point():
        if not torch.isfinite(comparisons).all() or (comparisons != comparisons.round()).any():
            raise ValueError(f"{name} must hold integer indices.")
    long = comparisons.long()
    if long.numel() and (long.min() < 0 or long.max() >= n):
        raise IndexError(
            f"{name}' indices must lie in [0, {n - 1}] for {n} datapoints; "
            f"got range [{long.min().item()}, {long.max().item()}]."
        )
    self_rows = (long[..., 0] == long[..., 1]).nonzero()
    if len(self_rows):
        row = int(self_rows[0, -1])
        raise ValueError(
            f"{name} row {row} compares datapoint {long[..., row, 0].flatten()[0].item()} "
            f"with itself ({len(self_rows)} self-comparison(s) in total); a point cannot be "
            "preferred over itself."
        )
    return long


def check_new_comparisons(X: Tensor, Y: Tensor) -> None:
    r"""Raise if ``condition_on_observations``' comparisons ``Y`` do not index the new ``X``
    (positions in the caller's ``X``, not in the merged datapoints); a ``Y`` of utilities
    (a fantasy) is left to BoTorch, which refuses it.

    Args:
        X: ``batch_shape x n' x d`` new datapoints.
        Y: ``batch_shape x m' x 2`` comparisons into ``X``.
    """
    if not (torch.is_tensor(Y) and torch.is_tensor(X) and Y.ndim >= 2 and Y.shape[-1] == 2 and X.ndim >= 2):
        return
    n, long = X.shape[-2], Y.long()
    if long.numel() and (long.min() < 0 or long.max() >= n):
        raise IndexError(
            f"Y's comparisons index the new X, so they must lie in [0, {n - 1}] for its {n} points; "
            f"got range [{long.min().item()}, {long.max().item()}]."
        )


def check_simulated_mask(simulated: Tensor | None, m: int, batch_shape: torch.Size = torch.Size()) -> Tensor | None:
    r"""Raise unless there are comparisons and ``simulated`` is ``None`` or a bool tensor
    whose last dim is ``m`` and whose batch shape is the comparisons'.

    Args:
        simulated: Candidate mask over comparisons.
        m: Number of comparisons (``> 0``).
        batch_shape: The comparisons' batch shape.

    Returns:
        The mask, unchanged.
    """
    if m == 0:
        raise ValueError(
            "comparisons is empty (0 x 2): a PairwiseGP needs at least one comparison; for the prior alone "
            "build the model with datapoints=None, comparisons=None."
        )
    if simulated is None:
        return None
    if not torch.is_tensor(simulated) or simulated.dtype != torch.bool:
        kind = simulated.dtype if torch.is_tensor(simulated) else type(simulated).__name__
        raise TypeError(f"simulated must be a bool tensor over comparisons, got {kind}.")
    if simulated.ndim < 1 or simulated.shape[-1] != m:
        raise ValueError(
            f"simulated has shape {tuple(simulated.shape)} but there are {m} comparisons; "
            "it must have one entry per comparison."
        )
    if simulated.ndim > 1 and simulated.shape[:-1] != batch_shape:
        raise ValueError(
            f"simulated has batch shape {tuple(simulated.shape[:-1])} but the comparisons have "
            f"{tuple(batch_shape)}; give one mask of {m} entries, or one per batch."
        )
    return simulated


def check_consolidated_comparisons(datapoints: Tensor, comparisons: Tensor, consolidated_indices: Tensor) -> None:
    r"""Raise if merging near-duplicate datapoints turned a comparison into ``(i, i)``.

    Args:
        datapoints: The ``n x d`` datapoints before consolidation.
        comparisons: The ``m x 2`` comparisons before consolidation.
        consolidated_indices: The ``n`` new index of every original datapoint.
    """
    merged = consolidated_indices[comparisons]
    collapsed = (merged[:, 0] == merged[:, 1]).nonzero().flatten()
    if len(collapsed) == 0:
        return
    row = int(collapsed[0])
    i, j = comparisons[row].tolist()
    distance = (datapoints[i] - datapoints[j]).abs().max().item()
    raise ValueError(
        f"comparison {row} between datapoints {i} and {j} (max abs difference "
        f"{distance:.3g}) would be merged into a self-comparison by duplicate "
        f"consolidation ({len(collapsed)} such comparison(s)). Query distinguishable "
        "points, drop the comparison, or lower `consolidate_atol`/`consolidate_rtol`."
    )


def beta_state_error(state_dict: dict[str, Tensor], prefix: str, constraint: Any, learn_beta: bool) -> str | None:
    r"""Why a saved ``beta`` would mean another ``beta`` in a likelihood: a raw value saved
    under other constraint bounds, or a learned ``beta`` loaded as a fixed one (or back).

    Args:
        state_dict: The state being loaded.
        prefix: The likelihood's prefix in it.
        constraint: The likelihood's ``raw_beta_constraint``.
        learn_beta: Whether the likelihood learns ``beta``.

    Returns:
        A message naming both and the fix, or ``None`` if the state means the same ``beta``
        (or holds none, as a ``PairwiseGP``'s).
    """
    lower, upper = (state_dict.get(prefix + f"raw_beta_constraint.{b}") for b in ("lower_bound", "upper_bound"))
    own = (constraint.lower_bound, constraint.upper_bound)
    if lower is None or upper is None:
        return None
    learned = any(k.startswith(prefix + "beta_prior.") for k in state_dict)
    moved = not (torch.equal(lower.cpu(), own[0].cpu()) and torch.equal(upper.cpu(), own[1].cpu()))
    if not moved and learned == learn_beta:
        return None
    return (
        f"the state_dict's beta is {'learned' if learned else 'fixed'}, constrained to [{float(lower):g}, "
        f"{float(upper):g}], this model's {'learned' if learn_beta else 'fixed'} in [{float(own[0]):g}, "
        f"{float(own[1]):g}]: its raw value would mean another beta. Build the model with learn_beta={learned} "
        "(and the same beta_constraint) before loading."
    )


def mask_state_error(saved: Tensor | None, own: Tensor | None) -> str | None:
    r"""Why a saved simulated mask cannot load into a likelihood whose mask is ``own``.

    Args:
        saved: The state's ``simulated`` buffer (``None``: a ``PairwiseGP``'s state).
        own: The likelihood's mask.

    Returns:
        A message naming both and the fix, or ``None`` if they agree (a state without a
        mask loads into a model without simulated comparisons).
    """
    if saved is not None and not (own is not None and torch.equal(own.cpu(), saved.cpu())):
        here = "no simulated comparisons" if own is None else _mask_text(own)
        return (
            f"the saved model's simulated mask ({_mask_text(saved)}) is not this model's ({here}): build the "
            "model from the same comparisons with simulated=<the saved model's .simulated> before loading."
        )
    if saved is None and own is not None and bool(own.any()):
        return (
            f"the state_dict holds no simulated mask but this model has {_mask_text(own)}: it was "
            "saved from a model without simulated comparisons (a PairwiseGP?); load it into one built the same way."
        )
    return None


def clamp_state_text(saved: bool | None, own: bool | None, clamps_here: bool) -> str:
    r"""The refusal of a saved likelihood ``clamp`` setting that would change the posterior."""
    return (
        f"the saved likelihood was built with clamp={saved} and this one with clamp={own}: BoTorch's clamp of z "
        f"would {'' if clamps_here else 'not '}apply here, another posterior from the same state. Build the model "
        f"with clamp={saved} (SplitPairwiseLikelihood / ModelBuilder) before loading."
    )


def _mask_text(mask: Tensor) -> str:
    return f"{int(mask.sum())} of {mask.shape[-1]} comparisons simulated"


def warn_about_merged_points(datapoints: Tensor, kept: Tensor, model: object) -> None:
    r"""Warn where ``PairwiseGP``'s consolidation moved a datapoint onto another (``kept``:
    each datapoint's consolidated point), naming the model's tolerances."""
    if torch.equal(kept, datapoints):
        return
    n_moved = (kept != datapoints).any(dim=-1).sum().item()
    warnings.warn(
        f"{n_moved} datapoint(s) lie within consolidate_atol={getattr(model, '_consolidate_atol', None)} / "
        f"rtol={getattr(model, '_consolidate_rtol', None)} of another datapoint but are not identical; "
        "they were merged into it.",
        InputDataWarning,
        stacklevel=5,
    )
