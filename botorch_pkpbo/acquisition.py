r"""Choosing the next pair of a PBO loop with BoTorch's EUBO.

Thin, documented wrappers around ``optimize_acqf`` on
:class:`~botorch.acquisition.preference.AnalyticExpectedUtilityOfBestOption`
[Theiner2025prior]_ that never return a pair the preference GP could not tell apart:

* :func:`next_pair`: both rides by EUBO (``q = 2``), as in the paper;
* :func:`next_pair_against_incumbent`: the model's incumbent (its posterior-mean
  argmax) against EUBO's best challenger (``q = 1`` with ``previous_winner``), so that
  every pair, the first one included, contains what the model believes is best;
  optionally prior-guided (piBO [Hvarfner2022pibo]_): the challenger's EUBO times
  ``pi(x)^gamma_n`` through BoTorch's
  :class:`~botorch.acquisition.prior_guided.PriorGuidedAcquisitionFunction`, with
  ``pi`` a :class:`ThetaPrior` from the virtual DM's utilities. piBO's product needs a
  non-negative acquisition: BoTorch's EUBO against a ``previous_winner`` is
  ``E[(f(x) - f(w))^+] >= 0`` (it leaves out the winner's mean), while the ``q = 2``
  EUBO is not (a utility has no zero), so only the challenger is prior-guided.

.. [Hvarfner2022pibo] C. Hvarfner, D. Stoll, A. Souza, M. Lindauer, F. Hutter,
   L. Nardi. piBO: Augmenting Acquisition Functions with User Beliefs for Bayesian
   Optimization. ICLR 2022.
.. [Eriksson2019turbo] D. Eriksson, M. Pearce, J. Gardner, R. Turner, M. Poloczek.
   Scalable Global Optimization via Local Bayesian Optimization. NeurIPS 2019.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from botorch.acquisition import AcquisitionFunction
from botorch.acquisition.preference import AnalyticExpectedUtilityOfBestOption
from botorch.acquisition.prior_guided import PriorGuidedAcquisitionFunction
from botorch.models.model import Model
from botorch.optim import optimize_acqf
from torch import Tensor
from torch.nn import Module

from botorch_pkpbo.utility_prior import UtilityPrior

# Two rides closer than this (in the model's raw input units, max-norm) would be
# merged by PairwiseGP's duplicate consolidation (atol 1e-4) into a self-comparison.
DISTINCT_ATOL = 1e-3


def next_pair(
    model: Model,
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
        model: A fitted preference model (``PairwiseGP``, a subclass, or a
            :class:`~botorch_pkpbo.model_average.PairwiseModelAverage`).
        bounds: A ``2 x d`` tensor of box bounds.
        num_restarts: Restarts of ``optimize_acqf``.
        raw_samples: Raw samples of ``optimize_acqf``.
        generator: Torch generator for the fallback draw.

    Returns:
        A ``2 x d`` tensor ``[theta_a, theta_b]``.
    """
    acqf = AnalyticExpectedUtilityOfBestOption(pref_model=model)
    pair, _ = optimize_acqf(acqf, bounds=bounds, q=2, num_restarts=num_restarts, raw_samples=raw_samples)
    return _distinct(pair[0], pair[1], bounds, generator)


class ThetaPrior(Module):
    r"""piBO's belief ``pi(x) = exp(g(x) / temperature)`` over raw ``theta`` (unnormalized).

    ``g`` is a :class:`~botorch_pkpbo.utility_prior.UtilityPrior`'s standardized,
    interpolated virtual-DM utility (rank normal scores, standard deviation about 1 on
    the grid), so ``pi`` is largest where the virtual DM's best rides are. A
    normalizing constant would only scale every weight alike, so it is left out.

    Args:
        utility_prior: The interpolated DM utilities (on the unit cube).
        bounds: ``2 x d`` box that maps raw ``theta`` to the unit cube.
        temperature: Divides ``g``; larger flattens the belief.
    """

    bounds: Tensor

    def __init__(self, utility_prior: UtilityPrior, bounds: Tensor, temperature: float = 1.0) -> None:
        super().__init__()
        if not temperature > 0:
            raise ValueError(f"temperature must be positive, got {temperature}.")
        self.utility_prior = utility_prior
        self.register_buffer("bounds", torch.as_tensor(bounds, dtype=torch.float64))
        self.temperature = float(temperature)

    def log_prob(self, X: Tensor) -> Tensor:
        r"""``log pi`` of ``batch_shape x q x d`` raw points (``batch_shape x q``)."""
        unit = (X - self.bounds[0]) / (self.bounds[1] - self.bounds[0])
        return self.utility_prior.standardized(unit) / self.temperature

    def forward(self, X: Tensor) -> Tensor:
        r"""``pi`` of ``batch_shape x q x d`` raw points (``batch_shape x q``)."""
        return self.log_prob(X).exp()


def trust_region(center: Tensor, bounds: Tensor, half_width: float) -> Tensor:
    r"""The box of ``half_width`` (a share of each side of ``bounds``) around ``center``, clipped.

    Args:
        center: A ``d`` tensor inside ``bounds``.
        bounds: A ``2 x d`` tensor of box bounds.
        half_width: Half the side of the region, as a share of the box's side (``> 0``).

    Returns:
        A ``2 x d`` tensor of the region's bounds (within ``bounds``).
    """
    if not half_width > 0:
        raise ValueError(f"half_width must be positive, got {half_width}.")
    span = (bounds[1] - bounds[0]) * half_width
    return torch.stack([torch.maximum(center - span, bounds[0]), torch.minimum(center + span, bounds[1])])


def refine_half_width(n_comparisons: int, initial: float = 0.25, floor: float = 0.05) -> float:
    r"""Half-width of the refinement region after ``n`` comparisons: ``initial / (1 + n / 10)``, at least ``floor``."""
    if n_comparisons < 0:
        raise ValueError(f"n_comparisons must be >= 0, got {n_comparisons}.")
    return max(initial / (1.0 + n_comparisons / 10.0), floor)


def challenger_half_width(
    challenger_won: Sequence[bool],
    initial: float = 0.2,
    minimum: float = 0.025,
    maximum: float = 0.5,
    success_tolerance: int = 2,
    failure_tolerance: int = 3,
) -> float:
    r"""Half-width of the region around the kept ride where its challenger is sought.

    TuRBO's rule [Eriksson2019turbo]_ for answers: the region doubles after
    ``success_tolerance`` challengers in a row beat the kept ride (the passenger's
    favourites lie further out) and halves after ``failure_tolerance`` in a row lose to
    it (the kept ride is near what the passenger likes), between ``minimum`` and ``maximum``.

    Args:
        challenger_won: Per answered pair of kept ride and challenger, in order, whether
            the challenger won.
        initial: The half-width before any answer (a share of each side of the box).
        minimum: The smallest half-width.
        maximum: The largest half-width.
        success_tolerance: Wins in a row that double it.
        failure_tolerance: Losses in a row that halve it.

    Returns:
        The half-width, a share of each side of the box.
    """
    if not 0 < minimum <= initial <= maximum:
        raise ValueError(f"need 0 < minimum <= initial <= maximum, got {minimum}, {initial}, {maximum}.")
    if success_tolerance < 1 or failure_tolerance < 1:
        raise ValueError("success_tolerance and failure_tolerance must be >= 1.")
    half_width, wins, losses = initial, 0, 0
    for won in challenger_won:
        wins, losses = (wins + 1, 0) if won else (0, losses + 1)
        if wins >= success_tolerance:
            half_width, wins = min(2 * half_width, maximum), 0
        if losses >= failure_tolerance:
            half_width, losses = max(half_width / 2, minimum), 0
    return half_width


def prior_guided_exponent(gamma: float, n_comparisons: int) -> float:
    r"""piBO's decaying exponent ``gamma / (n + 1)`` after ``n`` comparisons [Hvarfner2022pibo]_."""
    if gamma < 0 or n_comparisons < 0:
        raise ValueError(f"gamma and n_comparisons must be >= 0, got {gamma} and {n_comparisons}.")
    return gamma / (n_comparisons + 1)


def next_pair_against_incumbent(
    model: Model,
    bounds: Tensor,
    incumbent: Tensor,
    num_restarts: int = 8,
    raw_samples: int = 256,
    generator: torch.Generator | None = None,
    prior: ThetaPrior | None = None,
    prior_exponent: float = 1.0,
    region: Tensor | None = None,
) -> Tensor:
    r"""The incumbent and the challenger maximizing EUBO against it.

    Args:
        model: A fitted preference model (``PairwiseGP``, a subclass, or a
            :class:`~botorch_pkpbo.model_average.PairwiseModelAverage`).
        bounds: A ``2 x d`` tensor of box bounds.
        incumbent: A ``d`` tensor, e.g. the posterior-mean argmax.
        num_restarts: Restarts of ``optimize_acqf``.
        raw_samples: Raw samples of ``optimize_acqf``.
        generator: Torch generator for the fallback draw (see :func:`next_pair`).
        prior: If given, the challenger maximizes piBO's
            ``EUBO(x) * prior(x)^prior_exponent`` (BoTorch's
            ``PriorGuidedAcquisitionFunction``) instead of EUBO.
        prior_exponent: piBO's exponent (see :func:`prior_guided_exponent`).
        region: A ``2 x d`` box within ``bounds`` the challenger is searched in
            (e.g. :func:`trust_region` around the incumbent); ``bounds`` if ``None``.

    Returns:
        A ``2 x d`` tensor ``[incumbent, challenger]``.
    """
    acqf: AcquisitionFunction = AnalyticExpectedUtilityOfBestOption(
        pref_model=model, previous_winner=incumbent.reshape(1, -1)
    )
    if prior is not None:
        acqf = PriorGuidedAcquisitionFunction(acqf, prior, prior_exponent=prior_exponent)
    challenger, _ = optimize_acqf(
        acqf, bounds=bounds if region is None else region, q=1, num_restarts=num_restarts, raw_samples=raw_samples
    )
    return _distinct(incumbent.reshape(-1).to(challenger), challenger[0], bounds, generator)


def _distinct(first: Tensor, second: Tensor, bounds: Tensor, generator: torch.Generator | None) -> Tensor:
    r"""``[first, second]``, with ``second`` replaced by a uniform draw if the two coincide."""
    if (first - second).abs().max() < DISTINCT_ATOL:
        u = torch.rand(bounds.shape[-1], generator=generator, dtype=bounds.dtype)
        second = bounds[0] + u * (bounds[1] - bounds[0])
    return torch.stack([first, second]).detach()


def pair_eubo(model: Model, pair: Tensor) -> float:
    r"""Analytic EUBO ``E[max(f(a), f(b))]`` of a ``2 x d`` pair under ``model`` (a diagnostic)."""
    with torch.no_grad():
        return float(AnalyticExpectedUtilityOfBestOption(pref_model=model)(pair.reshape(1, 2, -1)))
