import numpy as np
import pytest

from planner import Track
from planner.drivers.demonstrations import STYLES, driving_line, synthetic_laps


@pytest.fixture(scope="module")
def course():
    return Track.handling_course()


@pytest.fixture(scope="module")
def laps(course):
    return synthetic_laps(course, seed=0)


def test_default_data_set_has_22_laps_of_five_styles(laps, course):
    assert laps.lap.nunique() == 22 and laps["style"].nunique() == 5
    assert set(STYLES) == set(laps["style"])
    assert laps.attrs["synthetic"] and laps.attrs["length_m"] == course.length_m
    assert (laps.v > 0).all() and not laps.isna().any().any()
    assert laps.groupby("lap").s.apply(lambda s: s.is_monotonic_increasing).all()


def test_styles_are_ordered_and_comfortable_ones_gentler(laps):
    mean_speed = laps.groupby("style").v.mean()
    assert mean_speed.idxmin() == "relaxed" and mean_speed.idxmax() == "racing"
    peak_lateral = laps.groupby("style").a_y.apply(lambda a: a.abs().quantile(0.99))
    comfortable = [s for s, st in STYLES.items() if st.kind == "comfortable"]
    quick = [s for s, st in STYLES.items() if st.kind == "quick"]
    assert peak_lateral[comfortable].max() < peak_lateral[quick].min()


def test_seed_reproduces_and_laps_vary(course):
    a = synthetic_laps(course, styles=["smooth"], laps_per_style=3, seed=5)
    b = synthetic_laps(course, styles=["smooth"], laps_per_style=3, seed=5)
    assert a.equals(b)
    v = a.pivot(index="s", columns="lap", values="v")
    assert (v.std(axis=1) > 0).all()


def test_driving_line_stays_within_its_share_and_straightens(course):
    s = np.arange(0, course.length_m, 5.0)[:478]
    d, kappa = driving_line(course, 0.6, s)
    d_min, d_max = course.d_bounds(s)
    assert np.all(d <= 0.6 * d_max + 0.2) and np.all(d >= 0.6 * d_min - 0.2)
    assert np.abs(kappa).max() < np.abs(course.kappa_ref(s)).max()


def test_unknown_style(course):
    with pytest.raises(ValueError, match="unknown style"):
        synthetic_laps(course, styles=["nascar"])


def test_a_person_of_a_style_is_reproducible_distinct_and_near_the_style():
    from planner.drivers.demonstrations import INDIVIDUAL_SPREAD, individual_style

    people = [individual_style("brisk", k) for k in range(8)]
    assert individual_style("brisk", 3) == people[3]  # a function of (style, person, seed) alone
    assert len({p.a_lat0 for p in people}) == 8  # no two people alike
    assert individual_style("brisk", 3, seed=1) != people[3]
    nominal = STYLES["brisk"]
    for person in people:
        assert person.name == "brisk" and person.laps == nominal.laps
        for field, spread in INDIVIDUAL_SPREAD.items():
            ratio = getattr(person, field) / getattr(nominal, field)
            assert np.exp(-2 * spread) - 1e-12 <= ratio <= np.exp(2 * spread) + 1e-12
        assert 1.0 <= person.envelope_exponent <= 2.0 and 0 < person.line_share <= 1.0
    # nearer its own style than the neighbouring ones
    assert all(STYLES["smooth"].a_lat0 < p.a_lat0 < STYLES["sporty"].a_lat0 for p in people)


def test_a_person_of_an_unknown_style_or_a_negative_index_is_refused():
    from planner.drivers.demonstrations import individual_style

    with pytest.raises(ValueError, match="unknown style 'nascar'"):
        individual_style("nascar", 0)
    with pytest.raises(ValueError, match="individual must be >= 0"):
        individual_style("brisk", -1)


def test_laps_of_a_person_are_that_persons_and_fit_the_style_name(course):
    from planner.drivers.demonstrations import individual_style

    person = individual_style("racing", 2)
    laps = synthetic_laps(course, styles=[person], laps_per_style=2, seed=[0, 2])
    nominal = synthetic_laps(course, styles=["racing"], laps_per_style=2, seed=[0, 2])
    assert set(laps["style"]) == {"racing"}
    ratio = laps.v.mean() / nominal.v.mean()
    assert ratio != 1.0 and abs(np.log(ratio)) < 0.15
