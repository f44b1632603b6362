import numpy as np
import pandas as pd
import pytest

from pkpbo.simulation.runs import REPEAT_DISTANCE, add_ride_diagnostics


def rows(thetas_by_iteration):
    out = []
    for it, pair in enumerate(thetas_by_iteration, start=1):
        for side, theta in zip("ab", pair):
            out.append({"iteration": it, "kind": "query", "side": side, "free_0": theta[0], "free_1": theta[1]})
        out.append({"iteration": it, "kind": "recommendation", "side": "", "free_0": pair[0][0], "free_1": pair[0][1]})
    return pd.DataFrame(out)


def test_face_share_distance_and_repeats_in_closed_form():
    lower, upper = np.array([-3.0, -3.0]), np.array([1.0, 1.0])
    table = add_ride_diagnostics(rows([[(-3.0, 0.0), (1.0, 1.0)], [(-1.0, 0.0), (-3.0, 0.0)]]), lower, upper)
    queries = table[table.kind == "query"]
    assert queries.face_share.tolist() == [0.5, 1.0, 0.0, 0.5]
    # the first pair has no earlier ride; (-1, 0) is 0.5 (unit cube) from (-3, 0); (-3, 0) repeats it
    assert np.isnan(queries.nearest_distance.iloc[0]) and np.isnan(queries.nearest_distance.iloc[1])
    assert queries.nearest_distance.iloc[2] == pytest.approx(0.5)
    assert queries.nearest_distance.iloc[3] == 0.0
    assert queries.repeat.tolist() == [False, False, False, True]
    recs = table[table.kind == "recommendation"]
    assert recs.face_share.isna().all() and not recs.repeat.any()
    assert not any(c.startswith("free_") for c in table.columns)


def test_a_ride_just_beyond_the_repeat_distance_is_new():
    lower, upper = np.zeros(2), np.ones(2)
    table = add_ride_diagnostics(
        rows([[(0.5, 0.5), (0.2, 0.2)], [(0.5 + 2 * REPEAT_DISTANCE, 0.5), (0.7, 0.7)]]), lower, upper
    )
    assert not table.repeat.any()
