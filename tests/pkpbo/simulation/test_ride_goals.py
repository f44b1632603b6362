import pytest

from pkpbo.simulation.ride_goals import RideGoal, best_baseline, ride_goals
from pkpbo.simulation.scorecard_report import summary_goals

ANSWERS = 31  # medians after 0..30 answers


def curves(simple: float, recommended: float | None = None) -> dict:
    return {
        "simple_regret_median": [simple] * ANSWERS,
        "recommendation_regret_median": [simple if recommended is None else recommended] * ANSWERS,
    }


def case(study: str = "loo", passenger: str = "brisk", noise: str = "none", **methods: dict) -> dict:
    return {"study": study, "passenger": passenger, "noise": noise, "methods": methods}


def by_name(goals: list[RideGoal]) -> dict[str, RideGoal]:
    return {goal.name: goal for goal in goals}


def test_an_interior_passenger_is_held_to_the_best_baseline_at_every_early_budget():
    judged = case(
        mine=curves(100.0, 110.0),
        standard_pbo=curves(300.0),
        glisp=curves(105.0),
        pibo_pbo=curves(200.0),
        pk_pbo_paper=curves(500.0),
    )
    goals = by_name(ride_goals(judged, "mine"))
    assert sorted(goals) == sorted(
        [f"rec <= 1.0x best baseline @{i}" for i in (5, 10, 20)]
        + [f"rec <= 1.2x own simple @{i}" for i in (10, 20, 30)]
        + [f"simple <= 1.0x best baseline @{i}" for i in (1, 5, 10, 20)]
        + ["simple <= 1.1x best baseline @30"]
        + [f"rec <= 1.0x paper @{i}" for i in (5, 10, 20, 30)]
        + ["headline: rec @10 <= standard PBO rec @30", "no stall @20"]
    )
    rec = goals["rec <= 1.0x best baseline @10"]
    assert (rec.value, rec.reference, rec.against, rec.met) == (110.0, 105.0, "glisp", False)
    assert rec.numbers() == "110 vs 105 (glisp, 1.05x)"
    assert goals["rec <= 1.2x own simple @10"].met  # 110 <= 1.2 * 100
    assert goals["simple <= 1.0x best baseline @1"].met
    assert goals["headline: rec @10 <= standard PBO rec @30"].met
    assert goals["no stall @20"].met  # not behind at 20 answers
    assert "rec <= 1.5x standard PBO @10" not in goals  # only the misleading prior, noisy


def test_an_extreme_passenger_or_a_misleading_prior_gets_the_wider_limits_at_later_budgets():
    noisy = case("misleading", "racing", "noisy", mine=curves(100.0, 140.0), standard_pbo=curves(100.0))
    goals = by_name(ride_goals(noisy, "mine"))
    assert {"rec <= 1.25x best baseline @10", "rec <= 1.5x own simple @30", "simple <= 1.25x best baseline @30"} <= set(
        goals
    )
    assert not any(name.startswith("headline") for name in goals)
    assert "rec <= 1.0x paper @5" not in goals  # no paper runs: not decided
    wrong = goals["rec <= 1.5x standard PBO @10"]
    assert wrong.met and not goals["rec <= 1.25x standard PBO @20"].met  # 140 vs 150 and 125
    assert goals["rec <= 1.5x own simple @10"].met  # noisy: 1.5x


def test_a_value_at_its_limit_meets_the_goal_and_the_paper_is_not_held_to_itself():
    judged = case(pk_pbo_paper=curves(125.0), standard_pbo=curves(100.0))
    goals = by_name(ride_goals(judged, "pk_pbo_paper"))
    assert not goals["simple <= 1.0x best baseline @5"].met
    assert not any("paper" in name for name in goals)
    limit = RideGoal("g", value=125.0, reference=100.0, limit=1.25, against="x")
    assert limit.met and not RideGoal("g", 125.0 + 1e-6, 100.0, 1.25, "x").met


def test_a_method_that_stops_learning_behind_the_baselines_stalls():
    stalled = curves(300.0)
    improving = curves(300.0)
    improving["simple_regret_median"] = [300.0] * 20 + [250.0] * 11
    for mine, expected in ((stalled, True), (improving, False)):
        (goal,) = [g for g in ride_goals(case(mine=mine, glisp=curves(100.0)), "mine") if g.name == "no stall @20"]
        assert bool(goal.value) is expected and goal.met is not expected
    assert goal.numbers() == "@5 300, @20 250, best baseline @20 100 (glisp)"


def test_goals_are_decided_only_where_the_runs_give_both_numbers():
    assert ride_goals(case(glisp=curves(1.0)), "mine") == []
    assert ride_goals(case(mine=curves(1.0)), "mine") == [
        RideGoal(f"rec <= 1.2x own simple @{i}", 1.0, 1.0, 1.2, "own simple") for i in (10, 20, 30)
    ]
    assert best_baseline(case(glisp=curves(3.0), pibo_pbo=curves(2.0)), "simple_regret_median", 4) == (
        "pibo_pbo",
        2.0,
    )


@pytest.mark.parametrize("utilities, met", [(0, True), (2, False)])
def test_the_summary_lists_the_ride_goals_and_the_one_passenger_check(utilities, met):
    judged = case(mine=curves(1.0), glisp=curves(1.0))
    judged["passenger_consistency"] = {"rides": 10, "rides_with_two_utilities": utilities, "largest_spread": 0.0}
    listed = summary_goals(judged, "mine")
    assert [name for name, _, _ in listed[:-1]] == [goal.name for goal in ride_goals(judged, "mine")]
    assert listed[-1][0].startswith("one passenger") and listed[-1][1] is met
