r"""Which settings, models and pair policy a loop uses at each answer count.

A loop runs one method throughout, or, with
:attr:`PBOSettings.handover_method <botorch_pkpbo.settings.PBOSettings>`, a first method
up to ``handover_after`` answers and the handover method after them: its model fitted to
every answer so far (the first method's pairs included), its pairs and its
recommendation. The sources (e.g. a study's earlier passengers) go to a phase whose
method weighs them (``model_selection="rank"``); the virtual DM's interpolated utilities
are solved once and shared.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from botorch_pkpbo.comparisons import ComparisonSet
from botorch_pkpbo.fitting import ModelBuilder
from botorch_pkpbo.policies import PairPolicy, pair_policy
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
        return cls(first, LoopPhase.of(later, prior, sources if uses_sources else None), settings.handover_after)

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
