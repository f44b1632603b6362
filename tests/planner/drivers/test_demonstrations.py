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
