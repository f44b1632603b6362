r"""How a PBO loop chooses its next pair: one class per way, found by name.

Each policy is a :class:`PairPolicy` that holds its own options (read from
:class:`~botorch_pkpbo.settings.PBOSettings` by :meth:`PairPolicy.from_settings`) and
chooses a pair from a :class:`PairContext`: the loop's fitted models, its incumbent,
its bounds and seeds, handed over as callables so that a policy fits only what it uses.
:data:`PAIR_POLICIES` maps ``PBOSettings.acquisition`` to the class; a new way of
choosing pairs is one class here, its name in :data:`botorch_pkpbo.names.Acquisition`,
and its tests.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import Field, dataclass, fields, is_dataclass
from typing import Any, ClassVar

import torch
from botorch.acquisition.preference import AnalyticExpectedUtilityOfBestOption
from botorch.utils.sampling import draw_sobol_samples
from torch import Tensor

from botorch_pkpbo.acquisition import (
    DISTINCT_ATOL,
    challenger_half_width,
    prior_guided_exponent,
    refine_half_width,
    trust_region,
)
from botorch_pkpbo.pair_context import PairContext
from botorch_pkpbo.settings import PBOSettings


class PairPolicy(ABC):
    r"""A way of choosing the next pair (after the first answer, or with prior data)."""

    #: The ``PBOSettings.acquisition`` value of the policy.
    name: ClassVar[str]

    @classmethod
    def from_settings(cls, settings: PBOSettings) -> PairPolicy:
        r"""The policy with its options read from ``settings``: a dataclass policy's fields
        are the settings' fields of the same name."""
        options: tuple[Field[Any], ...] = fields(cls) if is_dataclass(cls) else ()
        return cls(**{option.name: getattr(settings, option.name) for option in options})

    def uses_answers_model(self, context: PairContext) -> bool:
        r"""Whether the pair is chosen with the answers model (the diagnostics' ``pair_model``)."""
        return False

    @abstractmethod
    def next_pair(self, context: PairContext) -> Tensor:
        r"""The next pair ``[theta_a, theta_b]``: ``2 x d``."""


class EUBOPair(PairPolicy):
    r"""Both rides by EUBO under the selected model, every pair (the paper's)."""

    name = "eubo"

    def next_pair(self, context: PairContext) -> Tensor:
        return context.eubo_pair(context.model())


class IncumbentFirst(PairPolicy):
    r"""The incumbent (before any answer the virtual DM's best grid point) against EUBO's
    best challenger in the first pair, so the first ride already uses what the prior
    knows; later pairs as :meth:`later_pair` says (both rides by EUBO here)."""

    name = "incumbent_first"

    def next_pair(self, context: PairContext) -> Tensor:
        if context.n_comparisons == 0:
            return context.incumbent_pair(context.model())
        return self.later_pair(context)

    def later_pair(self, context: PairContext) -> Tensor:
        r"""A pair after the first comparison."""
        return context.eubo_pair(context.model())


@dataclass
class IncumbentPair(PairPolicy):
    r"""Every pair is the incumbent against EUBO's best challenger; with
    ``prior_exponent`` ``gamma > 0`` the challenger's EUBO is weighted by
    ``pi(x)^(gamma / (n + 1))`` (piBO [Hvarfner2022pibo]_), ``pi`` the virtual DM's belief.

    Args:
        prior_exponent: piBO's ``gamma``; ``0``: off.
    """

    name: ClassVar[str] = "eubo_incumbent"
    prior_exponent: float = 0.0

    def next_pair(self, context: PairContext) -> Tensor:
        prior = context.theta_prior() if self.prior_exponent > 0 else None
        exponent = prior_guided_exponent(self.prior_exponent, context.n_comparisons)
        return context.incumbent_pair(context.model(), prior=prior, prior_exponent=exponent)


@dataclass
class RefinePair(IncumbentFirst):
    r"""Like :class:`IncumbentFirst`, but from ``refine_from`` answers on every second pair
    is the incumbent against EUBO's best challenger in a region around it
    (:func:`~botorch_pkpbo.acquisition.refine_half_width`), so the winner keeps being
    challenged nearby while EUBO's pairs keep exploring.

    Args:
        refine_from: The number of answers from which on refinement pairs are asked.
    """

    name: ClassVar[str] = "eubo_refine"
    refine_from: int = 2

    def later_pair(self, context: PairContext) -> Tensor:
        if context.n_answers >= self.refine_from and context.n_answers % 2 == 0:
            incumbent = context.incumbent()
            region = trust_region(incumbent, context.bounds, refine_half_width(context.n_comparisons))
            return context.incumbent_pair(context.model(), prior_exponent=0.0, region=region)
        return context.eubo_pair(context.model())


class AnswersChallenger(IncumbentFirst):
    r"""Like :class:`IncumbentFirst`, but every later pair is the incumbent against the
    challenger that maximizes EUBO under the model of the passenger's answers alone, so
    the prior picks the ride to beat and the answers pick where to look."""

    name = "answers_challenger"

    def uses_answers_model(self, context: PairContext) -> bool:
        return context.has_prior and context.n_comparisons > 0

    def later_pair(self, context: PairContext) -> Tensor:
        if not self.uses_answers_model(context):
            return context.eubo_pair(context.model())
        return context.incumbent_pair(context.answers_model())


@dataclass
class HedgePair(IncumbentFirst):
    r"""Like :class:`IncumbentFirst`, but from ``hedge_from`` answers on every second pair
    is EUBO's pair under the answers model, so a prior that misleads cannot keep every
    pair inside its own favourite region.

    Args:
        hedge_from: The number of answers from which on the answers model chooses every
            second pair.
    """

    name: ClassVar[str] = "eubo_hedge"
    hedge_from: int = 1

    def uses_answers_model(self, context: PairContext) -> bool:
        return (
            context.has_prior
            and context.n_comparisons > 0
            and context.n_answers >= self.hedge_from
            and context.n_answers % 2 == 1
        )

    def later_pair(self, context: PairContext) -> Tensor:
        model = context.answers_model() if self.uses_answers_model(context) else context.model()
        return context.eubo_pair(model)


@dataclass
class KeepPair(IncumbentFirst):
    r"""Like :class:`IncumbentFirst` for the first ``keep_from`` answers (both rides by
    EUBO explore); from then on every pair is the incumbent against EUBO's challenger, so
    a ride that wins meets the recommended one and the recommendation is a ride the
    passenger has preferred (with ``recommendation="answers"``: ranked by the answers).

    Args:
        keep_from: The number of answers from which on every pair holds the incumbent.
    """

    name: ClassVar[str] = "eubo_keep"
    keep_from: int = 5

    def later_pair(self, context: PairContext) -> Tensor:
        if context.n_answers >= self.keep_from:
            return context.incumbent_pair(context.model())
        return super().later_pair(context)


@dataclass
class KeepHedgePair(HedgePair):
    r"""Like :class:`HedgePair`, but every pair the selected model chooses is the incumbent
    against EUBO's challenger (as in :class:`KeepPair`), so the recommended ride meets
    every ride that may beat it, while from ``hedge_from`` answers on every second pair is
    still EUBO's pair under the answers model, so a prior that misleads is left.

    Args:
        hedge_from: The number of answers from which on the answers model chooses every
            second pair.
    """

    name: ClassVar[str] = "eubo_keep_hedge"

    def later_pair(self, context: PairContext) -> Tensor:
        if self.uses_answers_model(context):
            return context.eubo_pair(context.answers_model())
        return context.incumbent_pair(context.model())


@dataclass
class AgreementKeepPair(HedgePair):
    r""":class:`HedgePair`'s pairs while the passenger's answers speak against the virtual
    DM, the incumbent against EUBO's challenger (as in :class:`KeepPair`) while they
    agree with it (:func:`~botorch_pkpbo.prior_agreement.prior_agrees`): where the prior
    holds, the recommended ride meets every ride that may beat it; where it fails, both
    rides explore, every second pair by the answers model from ``hedge_from`` answers.

    Args:
        hedge_from: The number of answers from which on the answers model chooses every
            second exploring pair.
    """

    name: ClassVar[str] = "eubo_keep_agree"

    def uses_answers_model(self, context: PairContext) -> bool:
        return super().uses_answers_model(context) and not context.prior_agrees()

    def later_pair(self, context: PairContext) -> Tensor:
        if context.prior_agrees():  # never without a prior
            return context.incumbent_pair(context.model())
        return super().later_pair(context)


@dataclass
class AgreementPiBOPair(AgreementKeepPair):
    r""":class:`AgreementKeepPair`, but while the passenger's answers agree with the
    virtual DM the kept ride's challenger is piBO's [Hvarfner2022pibo]_: it maximizes
    EUBO under the answers model times ``pi(x)^(gamma / (n + 1))``, ``pi`` the DM's
    belief, as ``pibo_pbo``'s does. The prior says where to look, and the passenger's
    answers, not the simulated comparisons, say how good a challenger is, so a prior
    that is close but not exact does not hold every challenger far from the kept ride.
    Once the answers speak against the DM its pairs are :class:`AgreementKeepPair`'s.

    Args:
        hedge_from: The number of answers from which on the answers model chooses every
            second exploring pair.
        prior_exponent: piBO's ``gamma``; ``0``: the answers model's EUBO challenger, unweighted.
    """

    name: ClassVar[str] = "eubo_keep_agree_pibo"
    prior_exponent: float = 3.0

    def uses_answers_model(self, context: PairContext) -> bool:
        if context.has_prior and context.n_comparisons > 0 and context.prior_agrees():
            return True
        return super().uses_answers_model(context)

    def later_pair(self, context: PairContext) -> Tensor:
        if context.prior_agrees():
            prior = context.theta_prior() if self.prior_exponent > 0 else None
            exponent = prior_guided_exponent(self.prior_exponent, context.n_comparisons)
            return context.incumbent_pair(context.answers_model(), prior=prior, prior_exponent=exponent)
        return super().later_pair(context)


class AgreementMixPair(AgreementPiBOPair):
    r""":class:`AgreementPiBOPair`, but while the answers agree with the virtual DM only
    the pairs after an odd number of answers take piBO's challenger; the others take
    EUBO's challenger under the selected model, as :class:`AgreementKeepPair`'s, so the
    kept ride meets challengers near the DM's belief and far from it in turn."""

    name: ClassVar[str] = "eubo_keep_agree_mix"

    def uses_answers_model(self, context: PairContext) -> bool:
        if context.prior_agrees() and context.n_answers % 2 == 0:
            return False
        return super().uses_answers_model(context)

    def later_pair(self, context: PairContext) -> Tensor:
        if context.prior_agrees() and context.n_answers % 2 == 0:
            return context.incumbent_pair(context.model())
        return super().later_pair(context)


#: The smallest distance (a share of the box's width, in some coordinate) between the
#: kept ride and the model's best guess for :class:`AgreementExploitPair` to ask it.
EXPLOIT_MIN_DISTANCE = 0.05


@dataclass
class AgreementExploitPair(AgreementKeepPair):
    r""":class:`AgreementKeepPair`, but while the passenger's answers agree with the
    virtual DM every second pair (odd answer counts) is the kept ride against the
    selected model's best guess, its posterior-mean maximizer over the box (the
    ``"box"`` recommendation), so a ride the prior and the answers together rate best is
    tried at once rather than only once EUBO's challenger reaches it; the other pairs,
    and every pair once the answers speak against the DM, are :class:`AgreementKeepPair`'s.
    Where the best guess is the kept ride itself (within :data:`EXPLOIT_MIN_DISTANCE`)
    the pair is EUBO's challenger's.

    Args:
        hedge_from: The number of answers from which on the answers model chooses every
            second exploring pair.
    """

    name: ClassVar[str] = "eubo_keep_agree_exploit"

    def later_pair(self, context: PairContext) -> Tensor:
        if context.prior_agrees() and context.n_answers % 2 == 1:
            pair = context.recommended_pair("box", EXPLOIT_MIN_DISTANCE)
            if pair is not None:
                return pair
        return super().later_pair(context)


@dataclass
class AgreementSobolPair(AgreementKeepPair):
    r""":class:`AgreementKeepPair`, but its first ``opening_rides`` challengers (while the
    answers agree with the virtual DM) are a scrambled Sobol sequence over the box (the
    loop's seed): the DM's best ride, then the kept one, meets rides spread over the box,
    not only EUBO's, which the simulated comparisons hold near the DM's favourites.

    Args:
        hedge_from: The number of answers from which on the answers model chooses every
            second exploring pair.
        opening_rides: How many challengers the Sobol sequence gives.
    """

    name: ClassVar[str] = "eubo_keep_agree_sobol"
    opening_rides: int = 2

    def next_pair(self, context: PairContext) -> Tensor:
        if context.has_prior and context.n_answers < self.opening_rides and context.prior_agrees():
            rides = draw_sobol_samples(context.bounds, n=self.opening_rides, q=1, seed=context.seed)
            return torch.stack([context.incumbent(), rides[context.n_answers, 0]])
        return super().next_pair(context)


@dataclass
class AgreementAnswersOpeningPair(AgreementKeepPair):
    r""":class:`AgreementKeepPair`, but the kept ride's challengers after 1 to
    ``opening_rides`` answers (while the answers agree with the virtual DM) are EUBO's
    under the answers model, which after so few answers looks far from the rides asked.

    Args:
        hedge_from: The number of answers from which on the answers model chooses every
            second exploring pair.
        opening_rides: The number of answers up to which the answers model chooses the
            challenger.
    """

    name: ClassVar[str] = "eubo_keep_agree_answers"
    opening_rides: int = 2

    def _opens(self, context: PairContext) -> bool:
        early = context.has_prior and 0 < context.n_comparisons and context.n_answers <= self.opening_rides
        return early and context.prior_agrees()

    def uses_answers_model(self, context: PairContext) -> bool:
        return self._opens(context) or super().uses_answers_model(context)

    def later_pair(self, context: PairContext) -> Tensor:
        if self._opens(context):
            return context.incumbent_pair(context.answers_model())
        return super().later_pair(context)


class TrustRegionPair(PairPolicy):
    r"""Every pair is the incumbent (before any answer the virtual DM's best grid point)
    against EUBO's best challenger within a region around it, as TuRBO's trust region
    [Eriksson2019turbo]_: the region's half-width
    (:func:`~botorch_pkpbo.acquisition.challenger_half_width`) doubles after challengers
    win twice in a row and halves after they lose three times in a row, so challengers
    stay where the passenger's favourites are and reach further once they keep winning."""

    name = "eubo_trust_region"

    def next_pair(self, context: PairContext) -> Tensor:
        incumbent = context.incumbent()
        region = trust_region(incumbent, context.bounds, challenger_half_width(context.challenger_won()))
        return context.incumbent_pair(context.model(), region=region)


#: How many first pairs :class:`PopulationPair` gives to the earlier passengers' best rides.
POPULATION_PAIRS = 3


class PopulationPair(PairPolicy):
    r"""The incumbent against a challenger, as :class:`IncumbentPair`, but in the first
    :data:`POPULATION_PAIRS` pairs the challenger is one of the earlier passengers' best
    rides (``PairContext.source_bests``), the one not yet asked with the highest EUBO
    against the incumbent under the selected model: a passenger like an earlier one
    meets that passenger's style within a few answers (as a population prior's first
    suggestions do, Meta-PO). Without sources, or once every best ride was asked, it is
    :class:`IncumbentPair`."""

    name = "eubo_population"

    def next_pair(self, context: PairContext) -> Tensor:
        candidates = self._unasked_bests(context) if context.n_answers < POPULATION_PAIRS else None
        if candidates is None or len(candidates) == 0:
            return context.incumbent_pair(context.model())
        incumbent = context.incumbent().to(candidates)
        acqf = AnalyticExpectedUtilityOfBestOption(pref_model=context.model(), previous_winner=incumbent[None])
        with torch.no_grad():
            values = acqf(candidates.unsqueeze(-2))
        return torch.stack([incumbent, candidates[int(values.argmax())]])

    @staticmethod
    def _unasked_bests(context: PairContext) -> Tensor | None:
        r"""The sources' best rides at least ``DISTINCT_ATOL`` from every ride asked and the incumbent."""
        if context.source_bests is None:
            return None
        bests = context.source_bests().to(context.bounds)
        asked = [context.incumbent().to(bests).reshape(1, -1)]
        if context.rides is not None and len(context.rides):
            asked.append(context.rides.to(bests))
        distance = torch.cdist(bests, torch.cat(asked), p=float("inf"))
        return bests[(distance > DISTINCT_ATOL).all(dim=-1)]


#: ``PBOSettings.acquisition`` -> its policy class.
PAIR_POLICIES: dict[str, type[PairPolicy]] = {
    policy.name: policy
    for policy in (
        EUBOPair,
        IncumbentPair,
        IncumbentFirst,
        RefinePair,
        AnswersChallenger,
        HedgePair,
        KeepPair,
        KeepHedgePair,
        AgreementKeepPair,
        AgreementPiBOPair,
        AgreementMixPair,
        AgreementExploitPair,
        AgreementSobolPair,
        AgreementAnswersOpeningPair,
        TrustRegionPair,
        PopulationPair,
    )
}


def pair_policy(settings: PBOSettings) -> PairPolicy:
    r"""The policy ``settings.acquisition`` names, with its options from ``settings``."""
    return PAIR_POLICIES[settings.acquisition].from_settings(settings)
