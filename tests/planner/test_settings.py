import json

import pytest

from planner import Limits, PlannerSettings, PlannerSettingsError, Track


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"step_m": 0.0}, "step_m"),
        ({"step_m": float("nan")}, "step_m"),
        ({"step_m": True}, "step_m"),
        ({"solver": "snopt"}, "unknown solver 'snopt'"),
        ({"derivatives": "jit"}, "unknown derivatives 'jit'"),
        ({"linear_solver": "ma57"}, "unknown linear_solver 'ma57'"),
        ({"limits": {"v_max": 3.0}}, "limits must be a planner Limits"),
        ({"warm_start": 1}, "warm_start"),
    ],
)
def test_bad_settings_name_the_field(bad, match):
    with pytest.raises(PlannerSettingsError, match=match):
        PlannerSettings(**bad)


def test_one_default_solver():
    assert PlannerSettings().solver == "fatrop" and PlannerSettings().step_m == 5.0


def test_settings_round_trip_as_json():
    settings = PlannerSettings(step_m=10.0, limits=Limits(v_max=20.0), solver="ipopt", warm_start=True)
    again = PlannerSettings.from_dict(json.loads(json.dumps(settings.asdict())))
    assert again == settings
    with pytest.raises(PlannerSettingsError, match="unknown planner setting"):
        PlannerSettings.from_dict({"step": 5.0})


def test_resolved_settings_say_what_auto_became():
    track = Track.handling_course()
    resolved = PlannerSettings(step_m=10.0).resolved(track)
    assert resolved.derivatives in ("compiled", "symbolic") and resolved.linear_solver in ("ldl", "mumps")
    assert resolved.resolved(track) is resolved  # nothing left to resolve
    explicit = PlannerSettings(step_m=10.0, derivatives="symbolic", linear_solver="mumps")
    assert explicit.resolved(track) is explicit
