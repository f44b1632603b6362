import numpy as np
import pytest

from botorch_pkpbo import PBOLoop, PBOSettings, SettingsError
from botorch_pkpbo.comparisons import ComparisonSet
from botorch_pkpbo.methods import METHODS
from tests.botorch_pkpbo.test_loop import BOUNDS, answer, quadratic_prior, utility

FAST = {"num_restarts": 2, "raw_samples": 32}


def handover_loop(after: int = 2, sources=None) -> PBOLoop:
    settings = PBOSettings.for_method(
        "pk_pbo_rank", BOUNDS, handover_method="pk_pbo_checked", handover_after=after, **FAST
    )
    return PBOLoop(settings, quadratic_prior(optimum=0.4), sources=sources)


def run(loop: PBOLoop, n: int) -> list[tuple[np.ndarray, np.ndarray, str]]:
    answers = []
    for _ in range(n):
        pair = loop.ask()
        winner = answer(pair)
        answers.append((pair[0], pair[1], winner))
        loop.tell(winner)
    return answers


def test_up_to_handover_after_answers_the_loop_is_the_first_methods():
    loop = handover_loop(after=2)
    first = PBOLoop(PBOSettings.for_method("pk_pbo_rank", BOUNDS, **FAST), quadratic_prior(optimum=0.4))
    for _ in range(3):  # the pairs after 0, 1 and 2 answers, the recommendations with them
        pair, expected = loop.ask(), first.ask()
        np.testing.assert_array_equal(np.stack(pair), np.stack(expected))
        np.testing.assert_array_equal(loop.best()[0], first.best()[0])
        assert loop.rank_weights == first.rank_weights
        loop.tell(answer(pair))
        first.tell(answer(expected))


def test_after_handover_after_answers_the_loop_is_the_handover_methods_on_the_same_answers():
    loop = handover_loop(after=2)
    answers = run(loop, 4)
    later = PBOLoop(PBOSettings.for_method("pk_pbo_checked", BOUNDS, **FAST), quadratic_prior(optimum=0.4))
    later.restore(answers)
    np.testing.assert_array_equal(np.stack(loop.ask()), np.stack(later.ask()))
    np.testing.assert_array_equal(loop.best()[0], later.best()[0])
    assert loop.rank_weights == {}  # the default's model weighs no sources
    assert loop.settings.handover_method == "pk_pbo_checked"  # the settings stay as given


def test_a_tie_that_ends_the_first_phase_refits_under_the_handover_method():
    loop = handover_loop(after=2)
    answers = run(loop, 2)
    rank_best = loop.best()[0].copy()
    loop.ask()
    loop.tell("none")
    pending = loop.pending
    later = PBOLoop(PBOSettings.for_method("pk_pbo_checked", BOUNDS, **FAST), quadratic_prior(optimum=0.4))
    later.restore([*answers, (*loop._ties[-1], "none")])
    assert pending is None
    np.testing.assert_array_equal(loop.best()[0], later.best()[0])
    assert loop.selected_model == later.selected_model != "rank"
    assert rank_best.shape == loop.best()[0].shape


def test_the_handover_method_solves_no_second_interpolation():
    settings = PBOSettings.for_method("pk_pbo_checked", BOUNDS, handover_method="pk_pbo_rank", handover_after=1, **FAST)
    loop = PBOLoop(settings, quadratic_prior(optimum=0.4))  # the agreement check solves the DM's interpolation
    run(loop, 2)
    loop.best()
    solved = loop._phases.first.builder.interpolation()
    assert solved is not None
    np.testing.assert_array_equal(loop.prior_interpolation()["weights"], solved["weights"])


def test_an_interpolation_given_by_a_session_reaches_the_handover_method():
    loop = handover_loop(after=1)
    answers = run(loop, 3)
    state = loop.prior_interpolation()  # solved by the default's agreement check
    assert state is not None
    restored = handover_loop(after=1)
    restored.use_prior_interpolation(state)
    restored.restore(answers)
    assert restored._phases.handover.builder._interpolation == state
    np.testing.assert_array_equal(np.stack(restored.ask()), np.stack(loop.ask()))


def test_sources_stay_with_the_phase_that_weighs_them():
    rng = np.random.default_rng(1)
    rides = [(rng.random(2), rng.random(2)) for _ in range(6)]
    ordered = [(a, b) if utility(a) >= utility(b) else (b, a) for a, b in rides]
    earlier = ComparisonSet.from_rides([w for w, _ in ordered], [lo for _, lo in ordered], d=2)
    loop = handover_loop(after=2, sources={"P001": earlier})
    run(loop, 2)
    loop.model()
    assert list(loop.rank_weights) == ["prior", "P001", "answers"]
    run(loop, 1)
    loop.model()
    assert loop.rank_weights == {} and loop._phases.handover.builder.sources == {}
    assert list(loop.sources) == ["P001"]


def test_the_named_handover_method_hands_over_to_the_default_after_5_answers():
    settings = PBOSettings.for_method("pk_pbo_population_handover", BOUNDS)
    later = settings.handover_settings()
    assert (settings.handover_method, settings.handover_after) == ("pk_pbo_checked", 5)
    assert later == PBOSettings.for_method("pk_pbo_checked", BOUNDS)
    assert PBOSettings.for_method("pk_pbo_checked", BOUNDS).handover_settings() is None
    assert PBOSettings.from_dict(settings.asdict()) == settings


@pytest.mark.parametrize(
    "fields, match",
    [
        ({"handover_after": 3}, "needs a handover_method"),
        ({"handover_method": "pk_pbo_checked"}, "handover_after >= 1"),
        ({"handover_method": "pk_pbo_nonsense", "handover_after": 3}, "handover_method must name"),
        ({"handover_method": 5, "handover_after": 3}, "handover_method must name"),
        ({"handover_method": "pk_pbo_population_handover", "handover_after": 3}, "without a handover of its own"),
        ({"handover_method": "pk_pbo_checked", "handover_after": -1}, "non-negative integer"),
        ({"handover_method": "pk_pbo_checked", "handover_after": True}, "non-negative integer"),
    ],
)
def test_settings_refuse_a_handover_that_cannot_run(fields, match):
    with pytest.raises(SettingsError, match=match):
        PBOSettings(bounds=BOUNDS, **fields)


def test_every_named_handover_names_a_plain_method():
    for entry in METHODS.values():
        if entry.get("handover_method") is not None:
            assert METHODS[entry["handover_method"]].get("handover_method") is None
