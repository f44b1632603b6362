import numpy as np
import pandas as pd
import pytest

from pkpbo.simulation.scorecard_summary import (
    challengers,
    diagnostics_summary,
    goals,
    median_interval,
    one_optimum_per_passenger,
    one_passenger,
    win_shares,
)


def test_median_interval_brackets_the_median_and_is_reproducible():
    values = np.array([5.0, 1.0, 3.0, 100.0, 2.0, 4.0, np.nan])
    low, high = median_interval(values)
    assert low <= np.nanmedian(values) <= high and low >= 1.0 and high <= 100.0
    assert median_interval(values) == (low, high)
    assert median_interval(np.array([7.0, 7.0])) == (7.0, 7.0)
    assert median_interval(np.array([np.nan])) is None


def test_win_shares_split_ties_and_skip_unfinished_trials():
    curves = pd.DataFrame(
        [
            {"method": m, "trial": t, "iteration": 10, "simple_regret": r}
            for m, t, r in [
                ("pk_pbo", 0, 1.0),
                ("glisp", 0, 2.0),
                ("pk_pbo", 1, 3.0),
                ("glisp", 1, 3.0),
                ("pk_pbo", 2, 5.0),
            ]
        ]
    )
    shares = win_shares(curves, 10)
    assert shares == {"glisp": pytest.approx(0.25), "pk_pbo": pytest.approx(0.75)}
    assert win_shares(curves, 20) == {}


def method(simple, rec=None):
    return {"simple_regret_median": simple, "recommendation_regret_median": rec or simple}


def test_goals_compare_with_the_best_baseline_per_budget_and_flag_a_stall():
    flat = [None] + [10.0] * 30
    learning = [None] + [20.0] * 9 + [5.0] * 21
    case = {
        "methods": {"pk_pbo": method(flat), "glisp": method(learning), "standard_pbo": method([None] + [50.0] * 30)}
    }
    result = {
        g: (met, numbers) for g, met, numbers in goals(case, ("standard_pbo", "glisp"), interior=True, method="pk_pbo")
    }
    assert result["simple regret @5 <= 1x best baseline"][0] is True
    assert result["simple regret @10 <= 1x best baseline"] == (False, "10 vs 5 (glisp, 2.00x)")
    assert result["no stall: behind the best baseline @20 => regret @20 < @5"][0] is False
    assert result["headline: @10 <= standard PBO @last"][0] is True
    extreme = {g: met for g, met, _ in goals(case, ("standard_pbo", "glisp"), interior=False, method="pk_pbo")}
    assert "simple regret @1 <= 1x best baseline" not in extreme
    assert extreme["simple regret @30 <= 1.25x best baseline"] is False


def test_one_optimum_per_passenger_and_track():
    cases = [
        {"track": "t", "passenger": "brisk", "best_utility": 1.0},
        {"track": "t", "passenger": "brisk", "best_utility": 1.0},
        {"track": "t", "passenger": "relaxed", "best_utility": 2.0},
        {"track": "t", "passenger": "relaxed", "best_utility": 2.5},
    ]
    met = {goal: ok for goal, ok, _ in one_optimum_per_passenger(cases)}
    assert met == {"one optimum for brisk on t": True, "one optimum for relaxed on t": False}


def test_one_passenger_flags_a_ride_with_two_utilities():
    import pandas as pd

    queries = pd.DataFrame(
        {
            "theta_0": [0.0, 0.0, 1.0, 1.0, 2.0],
            "theta_1": [1.0, 1.0, 0.0, 0.0, 2.0],
            "utility": [-10.0, -10.0, -5.0, -5.3, -1.0],
        }
    )
    same = one_passenger(queries.iloc[[0, 1, 2, 4]], ["theta_0", "theta_1"])
    assert same == {"rides": 3, "rides_with_two_utilities": 0, "largest_spread": 0.0}
    within_solve_tolerance = queries.iloc[[0, 1, 2, 4]].assign(utility=lambda q: q.utility * (1 + 1e-8))
    assert (
        one_passenger(pd.concat([queries.iloc[[0, 1, 2, 4]], within_solve_tolerance]), ["theta_0", "theta_1"])[
            "rides_with_two_utilities"
        ]
        == 0
    )
    mixed = one_passenger(queries, ["theta_0", "theta_1"])
    assert mixed["rides_with_two_utilities"] == 1 and mixed["largest_spread"] == pytest.approx(0.3)
    case = {
        "methods": {"pk_pbo": {"simple_regret_median": [1.0], "recommendation_regret_median": [1.0]}},
        "passenger_consistency": mixed,
    }
    (goal,) = [g for g in goals(case, ("glisp",), interior=False, method="pk_pbo") if g[0].startswith("one passenger")]
    assert goal[1] is False and "1 of 3 rides" in goal[2]


def test_one_optimum_for_each_person_of_a_style_across_the_cases_that_meet_them():
    def distinct_case(noise, bests):
        passengers = {str(t): {"passenger": f"racing~{t}", "best_utility": b} for t, b in enumerate(bests)}
        return {
            "track": "t",
            "passenger": "racing",
            "noise": noise,
            "distinct_passengers": True,
            "passengers": passengers,
            "best_utility": float(np.median(bests)),
        }

    agree = [distinct_case("none", [-1.0, -2.0]), distinct_case("noisy", [-1.0, -2.0])]
    assert one_optimum_per_passenger(agree) == [("one optimum for each racing passenger on t", True, "2 passengers")]
    apart = [distinct_case("none", [-1.0, -2.0]), distinct_case("noisy", [-1.0, -2.5])]
    ((goal, met, numbers),) = one_optimum_per_passenger(apart)
    assert not met and numbers == "2 passengers; several optima: racing~1"


def test_the_challenger_is_the_ride_farther_from_earlier_ones_whichever_side_it_takes():
    queries = pd.DataFrame(
        [
            # trial, iteration, side, nearest_distance, won
            (0, 1, "a", np.nan, True),
            (0, 1, "b", np.nan, False),
            (0, 2, "a", 0.0, False),
            (0, 2, "b", 0.3, True),
            (0, 3, "a", 0.1, False),
            (0, 3, "b", 0.0, True),
            (1, 2, "a", 0.0, True),
            (1, 2, "b", 0.2, False),
        ],
        columns=["trial", "iteration", "side", "nearest_distance", "won"],
    )
    queries.index = [0, 1, 2, 3, 4, 5, 2, 3]  # trials concatenated: their labels repeat
    found = challengers(queries)
    assert found[["trial", "iteration"]].values.tolist() == [[0, 2], [0, 3], [1, 2]]
    assert found.nearest_distance.tolist() == [0.3, 0.1, 0.2]
    assert found.won.tolist() == [True, False, False]
    later = queries.assign(iteration=queries.iteration + 5)
    diagnostics = diagnostics_summary(later.assign(face_share=0.0, repeat=False))
    assert diagnostics["challenger_distance_median_after_5"] == pytest.approx(0.2)
    assert diagnostics["challenger_win_share_after_5"] == pytest.approx(1 / 3)


def test_runs_without_sides_record_no_winner_so_no_win_share():
    queries = pd.DataFrame(
        [(0, 6, np.nan, 0.0, False), (0, 6, np.nan, 0.4, False)],
        columns=["trial", "iteration", "side", "nearest_distance", "won"],
    )
    diagnostics = diagnostics_summary(queries.assign(face_share=0.0, repeat=False))
    assert diagnostics["challenger_distance_median_after_5"] == pytest.approx(0.4)
    assert diagnostics["challenger_win_share_after_5"] is None
