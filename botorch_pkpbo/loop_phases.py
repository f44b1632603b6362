r"""Which settings, models and pair policy a loop uses at each answer count.

A loop runs one method throughout, or, with
:attr:`PBOSettings.handover_method <botorch_pkpbo.settings.PBOSettings>`, a first method
up to ``handover_after`` answers and the handover method after them: its model fitted to
every answer so far (the first method's pairs included), its pairs and its
recommendation; with ``handover_once_sources_asked`` sooner where the sources offer fewer
distinct best rides than the first pairs ask for (:func:`first_phase_answers`). The
sources (e.g. a study's earlier passengers) go to a phase whose
method weighs them (``model_selection="rank"``); the virtual DM's interpolated utilities
are solved once and shared.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import torch

from botorch_pkpbo.acquisition import DISTINCT_ATOL
from botorch_pkpbo.comparisons import ComparisonSet
from botorch_pkpbo.fitting import ModelBuilder
from botorch_pkpbo.policies import POPULATION_PAIRS, PairPolicy, pair_policy
from botorch_pkpbo.prior_data import PriorData
from botorch_pkpbo.settings import PBOSettings


@dataclass(frozen=True)
class LoopPhase:
    r"""The settings of one phase, its model builder and its pair policy."""

    settings: PBOSettings
    builder: ModelBuilder
    policy: PairPolicy

    @classmethod
    def of(
        cls, settings: PBOSettings, prior: PriorData | None, sources: Mapping[str, ComparisonSet] | None
    ) -> LoopPhase:
        r"""The phase of ``settings`` (``sources`` as :class:`~botorch_pkpbo.fitting.ModelBuilder` checks them)."""
        return cls(settings, ModelBuilder(settings, prior, sources), pair_policy(settings))


def offered_best_rides(bests: torch.Tensor, dm_best: torch.Tensor | None) -> int:
    r"""How many of the sources' best rides (``k x d``) :class:`~botorch_pkpbo.policies.PopulationPair`
    can ask: those apart (``DISTINCT_ATOL``, max norm) from each other and from the DM's
    best ride (``d``; the first pair's kept ride), counted once each."""
    kept = [] if dm_best is None else [dm_best.to(bests)]
    for ride in bests:
        if all(float((ride - other).abs().max()) > DISTINCT_ATOL for other in kept):
            kept.append(ride)
    return len(kept) - (dm_best is not None)


def first_phase_answers(settings: PBOSettings, builder: ModelBuilder, prior: PriorData | None) -> int:
    r"""The answers after which the handover method takes over: ``settings.handover_after``,
    or with ``handover_once_sources_asked`` and sources offering ``k`` best rides
    (:func:`offered_best_rides`) fewer than :data:`~botorch_pkpbo.policies.POPULATION_PAIRS`,
    ``k - 1`` if smaller (``-1``: from the first pair), as the first method asks one pair
    more than the answers it holds: its first ``k`` pairs ask those rides, the next is the
    handover method's."""
    if not settings.handover_once_sources_asked:
        return settings.handover_after
    dm_best = None if prior is None else torch.as_tensor(prior.grid[int(np.argmax(prior.utilities))])
    offered = offered_best_rides(builder.source_best_rides(), dm_best)
    return settings.handover_after if offered >= POPULATION_PAIRS else min(settings.handover_after, offered - 1)


@dataclass
class LoopPhases:
    r"""A loop's phases: the first, and the handover method's once it has taken over.

    Args:
        settings: The loop's settings (with or without a handover).
        prior: The virtual decision maker's comparisons; ``None`` for standard PBO.
        sources: Further comparisons by name, for the phases whose method uses them.

    Raises:
        ValueError: Where a phase's builder refuses ``sources`` or ``prior``.
    """

    first: LoopPhase
    handover: LoopPhase | None
    handover_after: int
    _shared: bool = field(default=False, repr=False)

    @classmethod
    def of(
        cls, settings: PBOSettings, prior: PriorData | None, sources: Mapping[str, ComparisonSet] | None = None
    ) -> LoopPhases:
        first = LoopPhase.of(settings, prior, sources)
        later = settings.handover_settings()
        if later is None:
            return cls(first, None, 0)
        uses_sources = later.model_selection == "rank"
        after = first_phase_answers(settings, first.builder, prior)
        return cls(first, LoopPhase.of(later, prior, sources if uses_sources else None), after)

    def at(self, n_answers: int) -> LoopPhase:
        r"""The phase of a loop holding ``n_answers`` answers (ties included)."""
        if self.handover is None or n_answers <= self.handover_after:
            return self.first
        if not self._shared and (solved := self.first.builder.interpolation()) is not None:
            self.handover.builder.use_interpolation(solved)
        self._shared = True
        return self.handover

    def interpolation(self) -> dict | None:
        r"""The virtual DM's interpolation as a phase's builder built it (``None`` before)."""
        for phase in (self.first, self.handover):
            if phase is not None and (solved := phase.builder.interpolation()) is not None:
                return solved
        return None

    def use_interpolation(self, state: dict) -> None:
        r"""Every phase's builder takes an interpolation solved before
        (:meth:`ModelBuilder.use_interpolation <botorch_pkpbo.fitting.ModelBuilder.use_interpolation>`)."""
        for phase in (self.first, self.handover):
            if phase is not None:
                phase.builder.use_interpolation(state)
        self._shared = True
