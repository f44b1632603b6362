import numpy as np
import pytest

from pkpbo.pipeline import PlannerSpec
from pkpbo.rides import COMFORT_BANDS_G, G, comfort_hint, ride_profile, ride_summary
from planner import PlannerSettings


@pytest.mark.parametrize(
    "typical, word",
    [
        (0.0, "gentle"),
        (COMFORT_BANDS_G[0], "gentle"),
        (COMFORT_BANDS_G[0] + 1e-6, "moderate"),
        (COMFORT_BANDS_G[1], "moderate"),
        (COMFORT_BANDS_G[1] + 1e-6, "sporty"),
    ],
)
def test_comfort_bands(typical, word):
    assert comfort_hint(typical).startswith(word)


def test_ride_summary_in_g_of_a_planned_lap():
    lap = PlannerSpec(None, PlannerSettings(step_m=10.0)).planner().solve(np.full(5, -1.0))
    ride, s = ride_summary(np.full(5, -1.0), lap), lap.summary()
    assert ride["lap_time_s"] == pytest.approx(lap.lap_time_s, abs=0.01)
    assert ride["peak_cornering_g"] == pytest.approx(s["peak_abs_a_y"] / G, abs=1e-3)
    assert ride["peak_braking_g"] == pytest.approx(-lap.df.a_x.min() / G, abs=1e-3)
    assert ride["typical_g"] == pytest.approx(np.hypot(s["rms_a_x"], s["rms_a_y"]) / G, abs=1e-3)
    profile = ride_profile(lap, points=50)
    assert len(profile["s_m"]) <= 2 * 50 and max(profile["v_kmh"]) == pytest.approx(lap.df.v.max() * 3.6, rel=0.05)
