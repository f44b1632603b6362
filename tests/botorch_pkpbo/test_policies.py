import contextlib
from typing import get_args

import pytest
import torch
from botorch.utils.sampling import draw_sobol_samples

import botorch_pkpbo.pair_context as pair_context
from botorch_pkpbo import PBOSettings
from botorch_pkpbo.acquisition import prior_guided_exponent, refine_half_width, trust_region
from botorch_pkpbo.names import ACQUISITIONS, Acquisition
from botorch_pkpbo.policies import (
    PAIR_POLICIES,
    AgreementAnswersOpeningPair,
    AgreementExploitPair,
    AgreementKeepPair,
    AgreementMixPair,
    AgreementPiBOPair,
    AgreementSobolPair,
    AnswersChallenger,
    EUBOPair,
    HedgePair,
    IncumbentFirst,
    IncumbentPair,
    KeepHedgePair,
    KeepPair,
    PairContext,
    PopulationPair,
    RefinePair,
    pair_policy,
)

BOUNDS = ((0.0, 0.0), (1.0, 1.0))
SELECTED, ANSWERS, BELIEF = object(), object(), object()
INCUMBENT = torch.tensor([0.4, 0.6], dtype=torch.float64)


@pytest.fixture
def calls(monkeypatch):
    r"""Every pair the policies ask BoTorch for: ``(kind, model, keyword arguments)``."""
    made = []

    def eubo(model, bounds, num_restarts, raw_samples, generator):
        made.append(("eubo", model, {}))
        return torch.zeros(2, 2, dtype=torch.float64)

    def incumbent(model, bounds, incumbent, num_restarts, raw_samples, generator, **kwargs):
        made.append(("incumbent", model, kwargs))
        return torch.stack([incumbent, torch.ones(2, dtype=torch.float64)])

    monkeypatch.setattr(pair_context, "next_pair", eubo)
    monkeypatch.setattr(pair_context, "next_pair_against_incumbent", incumbent)
    return made


def context(n_comparisons, n_answers=None, has_prior=True):
    return PairContext(
        bounds=torch.tensor(BOUNDS, dtype=torch.float64),
        n_comparisons=n_comparisons,
        n_answers=n_comparisons if n_answers is None else n_answers,
        has_prior=has_prior,
        model=lambda: SELECTED,
        answers_model=lambda: ANSWERS,
        incumbent=lambda: INCUMBENT,
        theta_prior=lambda: BELIEF,
        seeded=contextlib.nullcontext,
        generator=torch.Generator().manual_seed(0),
    )


def test_the_registry_is_the_settings_vocabulary():
    assert tuple(PAIR_POLICIES) == ACQUISITIONS == get_args(Acquisition)
    for name, cls in PAIR_POLICIES.items():
        assert cls.name == name
        assert isinstance(pair_policy(PBOSettings(bounds=BOUNDS, acquisition=name)), cls)


def test_policies_hold_their_own_options():
    assert pair_policy(PBOSettings(bounds=BOUNDS, acquisition="eubo_hedge", hedge_from=7)) == HedgePair(7)
    assert pair_policy(PBOSettings(bounds=BOUNDS, acquisition="eubo_refine", refine_from=4)) == RefinePair(4)
    piBO = PBOSettings(bounds=BOUNDS, acquisition="eubo_incumbent", prior_exponent=3.0)
    assert pair_policy(piBO) == IncumbentPair(3.0)


def test_eubo_asks_both_rides_every_time(calls):
    for n in (0, 1, 5):
        EUBOPair().next_pair(context(n))
    assert [(kind, model) for kind, model, _ in calls] == [("eubo", SELECTED)] * 3


def test_incumbent_first_asks_the_incumbent_once(calls):
    first = IncumbentFirst().next_pair(context(0))
    IncumbentFirst().next_pair(context(1))
    assert torch.equal(first[0], INCUMBENT)
    assert [(kind, model) for kind, model, _ in calls] == [("incumbent", SELECTED), ("eubo", SELECTED)]


def test_pibo_weights_the_challenger_with_a_fading_exponent(calls):
    IncumbentPair(prior_exponent=3.0).next_pair(context(4))
    IncumbentPair().next_pair(context(4))
    (_, _, weighted), (_, _, plain) = calls
    assert weighted["prior"] is BELIEF and weighted["prior_exponent"] == prior_guided_exponent(3.0, 4) == 0.6
    assert plain["prior"] is None


def test_refine_challenges_the_incumbent_nearby_on_even_answers(calls):
    policy = RefinePair(refine_from=2)
    for n in range(1, 6):
        policy.next_pair(context(n))
    kinds = [kind for kind, _, _ in calls]
    assert kinds == ["eubo", "incumbent", "eubo", "incumbent", "eubo"]
    region = calls[1][2]["region"]
    assert torch.equal(region, trust_region(INCUMBENT, torch.tensor(BOUNDS, dtype=torch.float64), refine_half_width(2)))


@pytest.mark.parametrize("hedge_from, hedged", [(1, [1, 3, 5]), (3, [3, 5]), (10, [])])
def test_hedge_asks_every_second_pair_by_the_answers(calls, hedge_from, hedged):
    policy = HedgePair(hedge_from)
    for n in range(1, 7):
        assert policy.uses_answers_model(context(n)) == (n in hedged)
        policy.next_pair(context(n))
    assert [model is ANSWERS for _, model, _ in calls] == [n in hedged for n in range(1, 7)]
    assert not policy.uses_answers_model(context(3, has_prior=False))  # no prior: one model only


def test_answers_challenger_beats_the_incumbent_with_the_answers(calls):
    policy = AnswersChallenger()
    policy.next_pair(context(0))
    policy.next_pair(context(2))
    policy.next_pair(context(2, has_prior=False))
    assert [(kind, model) for kind, model, _ in calls] == [
        ("incumbent", SELECTED),
        ("incumbent", ANSWERS),
        ("eubo", SELECTED),
    ]


@pytest.mark.parametrize(
    "keep_from, kinds",
    [
        (1, ["incumbent", "incumbent", "incumbent", "incumbent", "incumbent"]),
        (3, ["incumbent", "eubo", "eubo", "incumbent", "incumbent"]),
    ],
)
def test_keep_holds_the_incumbent_in_every_pair_from_keep_from(calls, keep_from, kinds):
    policy = KeepPair(keep_from)
    pairs = [policy.next_pair(context(n)) for n in range(5)]
    assert [kind for kind, _, _ in calls] == kinds
    assert all(torch.equal(pair[0], INCUMBENT) for pair, kind in zip(pairs, kinds) if kind == "incumbent")
    assert all(model is SELECTED for _, model, _ in calls)
    assert pair_policy(PBOSettings(bounds=BOUNDS, acquisition="eubo_keep", keep_from=7)) == KeepPair(7)


def test_keep_hedge_holds_the_incumbent_except_in_the_hedged_pairs(calls):
    policy = KeepHedgePair(hedge_from=3)
    pairs = [policy.next_pair(context(n)) for n in range(7)]
    assert [(kind, model) for kind, model, _ in calls] == [
        ("incumbent", SELECTED),  # the first pair, as every incumbent-first policy's
        ("incumbent", SELECTED),
        ("incumbent", SELECTED),
        ("eubo", ANSWERS),
        ("incumbent", SELECTED),
        ("eubo", ANSWERS),
        ("incumbent", SELECTED),
    ]
    assert all(torch.equal(pairs[n][0], INCUMBENT) for n in (0, 1, 2, 4, 6))
    assert not policy.uses_answers_model(context(3, has_prior=False))
    assert pair_policy(PBOSettings(bounds=BOUNDS, acquisition="eubo_keep_hedge", hedge_from=7)) == KeepHedgePair(7)


def agreeing_context(n_comparisons, agrees):
    made = context(n_comparisons)
    made.prior_agrees = lambda: agrees
    return made


def test_agreement_keep_holds_the_incumbent_while_the_answers_agree_with_the_dm(calls):
    policy = AgreementKeepPair(hedge_from=3)
    for n in range(6):
        pair = policy.next_pair(agreeing_context(n, True))
        assert torch.equal(pair[0], INCUMBENT)
        assert not policy.uses_answers_model(agreeing_context(n, True))
    assert [(kind, model) for kind, model, _ in calls] == [("incumbent", SELECTED)] * 6


def test_agreement_keep_explores_as_hedge_pair_once_the_answers_disagree(calls):
    policy, hedge = AgreementKeepPair(hedge_from=3), HedgePair(hedge_from=3)
    for n in range(1, 7):
        policy.next_pair(agreeing_context(n, False))
        assert policy.uses_answers_model(agreeing_context(n, False)) == hedge.uses_answers_model(context(n))
    assert [(kind, model) for kind, model, _ in calls] == [
        ("eubo", SELECTED),
        ("eubo", SELECTED),
        ("eubo", ANSWERS),
        ("eubo", SELECTED),
        ("eubo", ANSWERS),
        ("eubo", SELECTED),
    ]
    assert pair_policy(PBOSettings(bounds=BOUNDS, acquisition="eubo_keep_agree", hedge_from=7)) == AgreementKeepPair(7)


def test_agreement_pibo_keeps_the_incumbent_against_pibos_challenger_while_the_answers_agree(calls):
    policy = AgreementPiBOPair(hedge_from=3, prior_exponent=3.0)
    for n in range(5):
        pair = policy.next_pair(agreeing_context(n, True))
        assert torch.equal(pair[0], INCUMBENT)
        assert policy.uses_answers_model(agreeing_context(n, True)) == (n > 0)
    first, *later = calls
    assert first[:2] == ("incumbent", SELECTED)  # no answers model before the first answer
    assert [(kind, model) for kind, model, _ in later] == [("incumbent", ANSWERS)] * 4
    for n, (_, _, weights) in enumerate(later, start=1):
        assert weights["prior"] is BELIEF and weights["prior_exponent"] == prior_guided_exponent(3.0, n)


def test_agreement_pibo_explores_as_agreement_keep_once_the_answers_disagree(calls):
    policy, keep = AgreementPiBOPair(hedge_from=3, prior_exponent=3.0), AgreementKeepPair(hedge_from=3)
    for n in range(1, 7):
        disagreeing = agreeing_context(n, False)
        policy.next_pair(disagreeing)
        keep.next_pair(disagreeing)
        assert policy.uses_answers_model(disagreeing) == keep.uses_answers_model(disagreeing)
    assert [call[:2] for call in calls[0::2]] == [call[:2] for call in calls[1::2]]
    assert all(kind == "eubo" for kind, _, _ in calls)


def test_agreement_pibo_reads_gamma_and_hedge_from_the_settings():
    settings = PBOSettings(bounds=BOUNDS, acquisition="eubo_keep_agree_pibo", hedge_from=7, prior_exponent=2.0)
    assert pair_policy(settings) == AgreementPiBOPair(hedge_from=7, prior_exponent=2.0)
    assert pair_policy(PBOSettings.for_method("pk_pbo_agree_pibo", BOUNDS)) == AgreementPiBOPair(10, 3.0)


def guessing_context(n_answers, agrees, guess):
    made = agreeing_context(n_answers, agrees)
    made.recommended = lambda rule: {"box": guess}[rule]
    return made


GUESS = torch.tensor([0.9, 0.1], dtype=torch.float64)


def test_agreement_exploit_asks_the_best_guess_against_the_kept_ride_on_odd_answers(calls):
    policy = AgreementExploitPair(hedge_from=3)
    pairs = [policy.next_pair(guessing_context(n, True, GUESS)) for n in range(5)]
    assert all(torch.equal(pair[0], INCUMBENT) for pair in pairs)
    assert [torch.equal(pair[1], GUESS) for pair in pairs] == [False, True, False, True, False]
    assert [(kind, model) for kind, model, _ in calls] == [("incumbent", SELECTED)] * 3  # answers 0, 2 and 4


def test_agreement_exploit_asks_eubos_challenger_where_the_guess_is_the_kept_ride(calls):
    near = INCUMBENT + 0.01  # 1% of the box's width away in each coordinate
    pair = AgreementExploitPair().next_pair(guessing_context(1, True, near))
    assert not torch.equal(pair[1], near)
    assert [(kind, model) for kind, model, _ in calls] == [("incumbent", SELECTED)]


def test_agreement_exploit_explores_as_agreement_keep_once_the_answers_disagree(calls):
    policy, keep = AgreementExploitPair(hedge_from=3), AgreementKeepPair(hedge_from=3)
    for n in range(1, 7):
        policy.next_pair(guessing_context(n, False, GUESS))
        keep.next_pair(agreeing_context(n, False))
    assert [call[:2] for call in calls[0::2]] == [call[:2] for call in calls[1::2]]


def test_a_context_without_recommendations_refuses_the_exploit_pair():
    with pytest.raises(ValueError, match="'box' recommendation"):
        AgreementExploitPair().next_pair(agreeing_context(1, True))


def test_agreement_mix_alternates_pibos_challenger_and_the_selected_models(calls):
    policy = AgreementMixPair(hedge_from=3, prior_exponent=3.0)
    for n in range(1, 5):
        pair = policy.next_pair(agreeing_context(n, True))
        assert torch.equal(pair[0], INCUMBENT)
        assert policy.uses_answers_model(agreeing_context(n, True)) == (n % 2 == 1)
    assert [(kind, model) for kind, model, _ in calls] == [
        ("incumbent", ANSWERS),
        ("incumbent", SELECTED),
        ("incumbent", ANSWERS),
        ("incumbent", SELECTED),
    ]
    assert calls[0][2]["prior"] is BELIEF and calls[1][2]["prior"] is None


def seeded_context(n_answers, agrees, seed):
    made = agreeing_context(n_answers, agrees)
    made.seed = seed
    return made


def test_agreement_sobol_opens_with_the_seeds_sobol_rides_against_the_kept_one(calls):
    policy = AgreementSobolPair(hedge_from=3, opening_rides=3)
    sobol = draw_sobol_samples(torch.tensor(BOUNDS, dtype=torch.float64), n=3, q=1, seed=7)[:, 0]
    pairs = [policy.next_pair(seeded_context(n, True, seed=7)) for n in range(5)]
    assert all(torch.equal(pair[0], INCUMBENT) for pair in pairs)
    assert all(torch.equal(pairs[n][1], sobol[n]) for n in range(3))
    assert len({tuple(sobol[n].tolist()) for n in range(3)}) == 3
    assert [(kind, model) for kind, model, _ in calls] == [("incumbent", SELECTED)] * 2  # answers 3 and 4
    other_seed = policy.next_pair(seeded_context(0, True, seed=8))
    assert not torch.equal(other_seed[1], sobol[0])


def test_agreement_sobol_opens_only_while_the_answers_agree_and_with_a_prior(calls):
    policy, keep = AgreementSobolPair(hedge_from=3, opening_rides=2), AgreementKeepPair(hedge_from=3)
    policy.next_pair(seeded_context(1, False, seed=0))
    keep.next_pair(agreeing_context(1, False))
    without_prior = seeded_context(0, True, seed=0)
    without_prior.has_prior = False
    policy.next_pair(without_prior)
    assert [call[:2] for call in calls] == [("eubo", SELECTED), ("eubo", SELECTED), ("incumbent", SELECTED)]
    settings = PBOSettings.for_method("pk_pbo_agree_sobol", BOUNDS, opening_rides=4)
    assert pair_policy(settings) == AgreementSobolPair(hedge_from=10, opening_rides=4)


def test_agreement_answers_opening_takes_the_answers_models_challenger_after_answers_1_to_k(calls):
    policy = AgreementAnswersOpeningPair(hedge_from=3, opening_rides=2)
    for n in range(5):
        pair = policy.next_pair(agreeing_context(n, True))
        assert torch.equal(pair[0], INCUMBENT)
        assert policy.uses_answers_model(agreeing_context(n, True)) == (n in (1, 2))
    models = [model for kind, model, _ in calls]
    assert models == [SELECTED, ANSWERS, ANSWERS, SELECTED, SELECTED]
    policy.next_pair(agreeing_context(1, False))
    assert calls[-1][:2] == ("eubo", SELECTED)  # AgreementKeepPair's, before hedge_from
    opening = PBOSettings.for_method("pk_pbo_agree_open_answers", BOUNDS)
    assert pair_policy(opening) == AgreementAnswersOpeningPair(hedge_from=10, opening_rides=2)


def test_opening_rides_must_be_a_positive_integer():
    with pytest.raises(ValueError, match="opening_rides must be a positive integer"):
        PBOSettings(bounds=BOUNDS, acquisition="eubo_keep_agree_sobol", opening_rides=0)


def test_the_challengers_region_doubles_on_two_wins_in_a_row_and_halves_on_three_losses():
    from botorch_pkpbo.acquisition import challenger_half_width

    assert challenger_half_width([]) == 0.2
    assert challenger_half_width([True]) == 0.2 and challenger_half_width([True, True]) == 0.4
    assert challenger_half_width([True, False, True]) == 0.2  # not in a row
    assert challenger_half_width([False, False, False]) == 0.1
    assert challenger_half_width([False] * 6) == 0.05 and challenger_half_width([False] * 60) == 0.025  # the floor
    assert challenger_half_width([True] * 10) == 0.5  # the ceiling
    assert challenger_half_width([False] * 3 + [True] * 2) == 0.2  # losses, then wins: back to where it was
    with pytest.raises(ValueError, match="minimum <= initial <= maximum"):
        challenger_half_width([], initial=0.6)
    with pytest.raises(ValueError, match=">= 1"):
        challenger_half_width([], failure_tolerance=0)


def test_the_context_reads_the_challengers_wins_from_the_comparisons():
    ctx = context(3)
    ctx.comparisons = torch.tensor([[0, 1], [3, 2], [5, 4]])  # A won, then B twice
    assert ctx.challenger_won() == [False, True, True]
    assert context(0).challenger_won() == []


def test_trust_region_pair_seeks_the_challenger_in_the_region_the_answers_set(calls):
    from botorch_pkpbo.acquisition import challenger_half_width
    from botorch_pkpbo.policies import TrustRegionPair

    ctx = context(3)
    ctx.comparisons = torch.tensor([[0, 1], [2, 3], [4, 5]])  # the kept ride won three times
    pair = TrustRegionPair().next_pair(ctx)
    (kind, model, kwargs), bounds = calls[0], torch.tensor(BOUNDS, dtype=torch.float64)
    assert kind == "incumbent" and model is SELECTED and torch.equal(pair[0], INCUMBENT)
    assert torch.equal(kwargs["region"], trust_region(INCUMBENT, bounds, challenger_half_width([False] * 3)))
    TrustRegionPair().next_pair(context(0))
    assert torch.equal(calls[1][2]["region"], trust_region(INCUMBENT, bounds, 0.2))


def test_population_pair_asks_the_unasked_best_ride_of_highest_eubo_first(calls):
    from botorch.models import PairwiseGP

    from botorch_pkpbo.policies import POPULATION_PAIRS

    X = torch.tensor([[0.1, 0.1], [0.9, 0.9], [0.5, 0.5]], dtype=torch.float64)
    model = PairwiseGP(X, torch.tensor([[1, 2], [2, 0], [1, 0]]))  # 0.9 > 0.5 > 0.1
    bests = torch.tensor([[0.12, 0.1], [0.88, 0.9], [0.7, 0.2]], dtype=torch.float64)
    given = context(0)
    given.model, given.source_bests = (lambda: model), (lambda: bests)
    pair = PopulationPair().next_pair(given)
    assert torch.equal(pair[0], INCUMBENT) and torch.equal(pair[1], bests[1]) and calls == []
    given.rides = torch.stack([INCUMBENT, bests[1]])  # asked: the next best ride is another one
    assert not torch.equal(PopulationPair().next_pair(given)[1], bests[1])
    for late in (context(POPULATION_PAIRS), context(0)):  # answers enough, or no sources: EUBO's challenger
        late.source_bests = (lambda: bests) if late.n_answers else None
        assert torch.equal(PopulationPair().next_pair(late)[1], torch.ones(2, dtype=torch.float64))
    assert [kind for kind, _, _ in calls] == ["incumbent", "incumbent"]
