import pytest

from pkpbo.simulation.scorecard_report import trust_goal_lines
from pkpbo.simulation.trust_goals import trust_goals

BUDGETS = (5, 10, 20, 30)


def method(rec: float, simple: float | None = None, trials: int = 3, uncomfortable: float = 0.1, wall: float = 10.0):
    r"""A method whose every trial has recommendation regret ``rec`` at every budget."""
    simple = rec if simple is None else simple
    return {
        "recommendation_regret_median": [rec] * 31,
        "simple_regret_median": [simple] * 31,
        "recommendation_regret_per_trial": {str(i): {str(t): rec for t in range(trials)} for i in BUDGETS},
        "uncomfortable_share": uncomfortable,
        "wall_time_per_trial_median_s": wall,
    }


def case(passenger, noise="none", study="loo", people=3, **methods):
    passengers = {str(t): {"grid_utilities_sha256": f"{passenger}{t % people}"} for t in range(3)}
    return {
        "study": study,
        "passenger": passenger,
        "noise": noise,
        "uncomfortable_regret_threshold": 1000.0,
        "passengers": passengers,
        "methods": methods,
    }


def by_name(goals):
    return {goal.name: goal for goal in goals}


def test_an_interior_case_is_held_to_half_the_best_baseline_and_the_headline():
    cases = [case("brisk", ours=method(40.0), standard_pbo=method(100.0), glisp=method(200.0))]
    goals = by_name(trust_goals(cases, "ours"))
    assert goals["interior <= 0.5x best baseline @5"].met and goals["all cases <= 0.7x best baseline @10"].met
    assert goals["interior <= 0.5x best baseline @5"].numbers() == "0.4 [0.4, 0.4] over 1 cases"
    assert goals["loo brisk none: headline rec @10 <= standard PBO @30"].met
    assert "loo brisk none: rec <= 1.5x standard PBO @10" not in goals  # an extreme passenger's goal only
    assert goals["loo brisk none: distinct passengers"].met


def test_an_extreme_case_is_held_to_standard_pbo_and_its_own_simple_regret():
    cases = [case("racing", "noisy", ours=method(140.0, simple=100.0), standard_pbo=method(100.0))]
    goals = by_name(trust_goals(cases, "ours"))
    assert goals["loo racing noisy: rec <= 1.5x standard PBO @10"].met  # 1.4x
    assert not goals["loo racing noisy: rec <= 1.25x standard PBO @20"].met
    assert goals["loo racing noisy: rec <= 1.5x own simple @10"].met  # noisy: 1.5x allowed
    noise_free = by_name(trust_goals([case("racing", ours=method(140.0, simple=100.0))], "ours"))
    assert not noise_free["loo racing none: rec <= 1.2x own simple @10"].met


def test_comfort_cost_and_shared_passengers_are_goals_of_the_course():
    cases = [
        case(
            "relaxed",
            people=2,
            ours=method(10.0, uncomfortable=0.04, wall=14.0),
            pk_pbo_paper=method(10.0, uncomfortable=0.05),
            standard_pbo=method(10.0, uncomfortable=0.1),
            pibo_pbo=method(10.0, wall=10.0),
        )
    ]
    goals = by_name(trust_goals(cases, "ours"))
    assert goals["uncomfortable share <= 1.0x pk_pbo_paper"].met
    assert goals["uncomfortable share <= 0.5x standard_pbo"].met  # 0.04 <= 0.05
    assert goals["wall time of a trial <= 1.5x pibo_pbo"].met
    shared = goals["loo relaxed none: distinct passengers"]
    assert not shared.met and shared.numbers() == "3 trials, 2 passengers"


def test_the_summary_lists_the_goals_only_for_scorecards_with_per_trial_regrets():
    cases = [case("brisk", ours=method(40.0), standard_pbo=method(100.0))]
    lines = trust_goal_lines(cases, "ours")
    assert lines[0].startswith("\n## Goals of ours") and lines[-1].startswith("\nMissed: ")
    assert any("| interior <= 0.5x best baseline @10 | yes | 0.4" in line for line in lines)
    old = [{**cases[0], "methods": {"ours": {"recommendation_regret_median": [1.0]}}}]
    assert trust_goal_lines(old, "ours") == []


@pytest.mark.parametrize("missing", ["standard_pbo", "ours"])
def test_goals_are_decided_only_where_the_runs_give_both_numbers(missing):
    methods = {"ours": method(40.0), "standard_pbo": method(100.0)}
    methods.pop(missing)
    names = by_name(trust_goals([case("racing", **methods)], "ours"))
    assert "loo racing none: rec <= 1.5x standard PBO @10" not in names
