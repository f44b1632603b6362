r"""What a pair policy may use to choose the next pair (:class:`PairContext`).

The loop hands its fitted models, incumbent, bounds and seeds over as callables, so
that a policy (:mod:`botorch_pkpbo.policies`) fits only what it uses.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass, field

import torch
from botorch.models import PairwiseGP
from botorch.models.model import Model
from torch import Tensor

from botorch_pkpbo.acquisition import ThetaPrior, next_pair, next_pair_against_incumbent


@dataclass
class PairContext:
    r"""What a policy may use to choose the pair after ``n_answers`` answers.

    Attributes:
        bounds: ``2 x d`` box of ``theta``.
        n_comparisons: The passenger's comparisons so far (answers "none" add none).
        n_answers: The answers so far.
        has_prior: Whether the loop holds the virtual DM's data.
        model: The selected model (fitted on first call, then cached by the loop).
        answers_model: The model of the passenger's comparisons alone.
        incumbent: The recommended ``theta`` (``d``), the DM's best grid point before
            any answer.
        theta_prior: piBO's belief over ``theta``.
        seeded: A context manager that seeds the acquisition's optimization.
        generator: Draws a replacement ride when EUBO's two rides collapse.
        num_restarts: ``optimize_acqf`` restarts.
        raw_samples: ``optimize_acqf`` raw samples.
        prior_agrees: Whether the passenger's answers agree with the virtual DM
            (:func:`~botorch_pkpbo.prior_agreement.prior_agrees`; ``False`` without a prior).
        recommended: The ``theta`` (``d``) a recommendation rule gives now, by the rule's
            name (the loop's cached :meth:`~botorch_pkpbo.loop.PBOLoop.recommend`), for a
            policy that asks a recommendation; ``None``: no policy may.
        seed: The loop's seed, for draws that stay the same after every answer.
        comparisons: ``m x 2`` comparisons so far (winner first), the ``k``-th between
            rides ``2k`` (ride A) and ``2k + 1`` (ride B) of the judged rides.
        rides: ``2m x d`` rides judged so far (``None``: not given).
        source_bests: Each source's best ride beside the virtual DM's, ``k x d``
            (:meth:`~botorch_pkpbo.fitting.ModelBuilder.source_best_rides`; ``0 x d``
            without sources; ``None``: not given).
    """

    bounds: Tensor
    n_comparisons: int
    n_answers: int
    has_prior: bool
    model: Callable[[], Model]
    answers_model: Callable[[], PairwiseGP]
    incumbent: Callable[[], Tensor]
    theta_prior: Callable[[], ThetaPrior]
    seeded: Callable[[], AbstractContextManager[None]]
    generator: torch.Generator
    num_restarts: int = 8
    raw_samples: int = 256
    prior_agrees: Callable[[], bool] = lambda: False
    recommended: Callable[[str], Tensor] | None = None
    seed: int = 0
    comparisons: Tensor = field(default_factory=lambda: torch.empty(0, 2, dtype=torch.long))
    rides: Tensor | None = None
    source_bests: Callable[[], Tensor] | None = None

    def challenger_won(self) -> list[bool]:
        r"""Per comparison, whether ride B (the challenger of an incumbent pair) won."""
        rides_b = 2 * torch.arange(len(self.comparisons)) + 1
        return (self.comparisons[:, 0] == rides_b).tolist()

    def eubo_pair(self, model: Model) -> Tensor:
        r"""Both rides by EUBO (``q = 2``) under ``model``: ``2 x d``."""
        with self.seeded():
            return next_pair(model, self.bounds, self.num_restarts, self.raw_samples, self.generator)

    def incumbent_pair(
        self,
        model: Model,
        prior: ThetaPrior | None = None,
        prior_exponent: float = 1.0,
        region: Tensor | None = None,
    ) -> Tensor:
        r"""The incumbent against EUBO's best challenger under ``model``: ``2 x d``."""
        incumbent = self.incumbent()
        with self.seeded():
            return next_pair_against_incumbent(
                model,
                self.bounds,
                incumbent,
                self.num_restarts,
                self.raw_samples,
                self.generator,
                prior=prior,
                prior_exponent=prior_exponent,
                region=region,
            )

    def recommended_pair(self, rule: str, min_distance: float) -> Tensor | None:
        r"""The incumbent against the ride the rule ``rule`` recommends: ``2 x d``, or
        ``None`` where that ride is within ``min_distance`` of the incumbent in every
        coordinate (as a share of the box's width), a pair the passenger could not tell apart."""
        if self.recommended is None:
            raise ValueError(f"this context cannot give the {rule!r} recommendation a policy asks for.")
        incumbent, challenger = self.incumbent(), self.recommended(rule).to(self.bounds)
        width = self.bounds[1] - self.bounds[0]
        if bool((((challenger - incumbent) / width).abs() < min_distance).all()):
            return None
        return torch.stack([incumbent, challenger])
