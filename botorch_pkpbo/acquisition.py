r"""Choosing the next pair of a PBO loop with BoTorch's EUBO.

Thin, documented wrappers around ``optimize_acqf`` on
:class:`~botorch.acquisition.preference.AnalyticExpectedUtilityOfBestOption`
[Theiner2025prior]_ that never return a pair the preference GP could not tell apart:

* :func:`next_pair`: both rides by EUBO (``q = 2``), as in the paper;
* :func:`next_pair_against_incumbent`: the model's incumbent (its posterior-mean
  argmax) against EUBO's best challenger (``q = 1`` with ``previous_winner``), so that
  every pair, the first one included, contains what the model believes is best.
"""

from __future__ import annotations

import torch
from botorch.acquisition.preference import AnalyticExpectedUtilityOfBestOption
from botorch.models import PairwiseGP
from botorch.optim import optimize_acqf
from torch import Tensor

# Two rides closer than this (in the model's raw input units, max-norm) would be
# merged by PairwiseGP's duplicate consolidation (atol 1e-4) into a self-comparison.
DISTINCT_ATOL = 1e-3


def next_pair(
    model: PairwiseGP,
    bounds: Tensor,
    num_restarts: int = 8,
    raw_samples: int = 256,
    generator: torch.Generator | None = None,
) -> Tensor:
    r"""The pair maximizing analytic EUBO, made distinguishable if it collapsed.

    EUBO can propose two (nearly) identical points once the posterior concentrates.
    Such a pair carries no information and, after duplicate consolidation, would
    become an ``(i, i)`` comparison. In that case the second point is replaced by a
    uniform draw from ``bounds`` (with ``generator``), an explicit exploration step.

    Args:
        model: A fitted ``PairwiseGP`` (or subclass).
        bounds: A ``2 x d`` tensor of box bounds.
        num_restarts: Restarts of ``optimize_acqf``.
        raw_samples: Raw samples of ``optimize_acqf``.
        generator: Torch generator for the fallback draw.

    Returns:
        A ``2 x d`` tensor ``[theta_a, theta_b]``.
    """
    acqf = AnalyticExpectedUtilityOfBestOption(pref_model=model)
    pair, _ = optimize_acqf(
        acqf, bounds=bounds, q=2, num_restarts=num_restarts, raw_samples=raw_samples
    )
    return _distinct(pair[0], pair[1], bounds, generator)


def next_pair_against_incumbent(
    model: PairwiseGP,
    bounds: Tensor,
    incumbent: Tensor,
    num_restarts: int = 8,
    raw_samples: int = 256,
    generator: torch.Generator | None = None,
) -> Tensor:
    r"""The incumbent and the challenger maximizing EUBO against it.

    Args:
        model: A fitted ``PairwiseGP`` (or subclass).
        bounds: A ``2 x d`` tensor of box bounds.
        incumbent: A ``d`` tensor, e.g. the posterior-mean argmax.
        num_restarts: Restarts of ``optimize_acqf``.
        raw_samples: Raw samples of ``optimize_acqf``.
        generator: Torch generator for the fallback draw (see :func:`next_pair`).

    Returns:
        A ``2 x d`` tensor ``[incumbent, challenger]``.
    """
    acqf = AnalyticExpectedUtilityOfBestOption(pref_model=model, previous_winner=incumbent.reshape(1, -1))
    challenger, _ = optimize_acqf(
        acqf, bounds=bounds, q=1, num_restarts=num_restarts, raw_samples=raw_samples
    )
    return _distinct(incumbent.reshape(-1).to(challenger), challenger[0], bounds, generator)


def _distinct(first: Tensor, second: Tensor, bounds: Tensor, generator: torch.Generator | None) -> Tensor:
    r"""``[first, second]``, with ``second`` replaced by a uniform draw if the two coincide."""
    if (first - second).abs().max() < DISTINCT_ATOL:
        u = torch.rand(bounds.shape[-1], generator=generator, dtype=bounds.dtype)
        second = bounds[0] + u * (bounds[1] - bounds[0])
    return torch.stack([first, second]).detach()
