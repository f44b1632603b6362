import math

import numpy as np
import pytest

from pkpbo.simulation.baseline_ratio import REGRET_FLOOR_SHARE, geometric_mean_ratio, ratio_table


def case(passenger: str, regrets: dict[str, list[float]], study: str = "loo", threshold: float = 1000.0) -> dict:
    r"""A scorecard case whose methods have ``regrets`` (one per trial) after 10 answers."""
    return {
        "study": study,
        "passenger": passenger,
        "uncomfortable_regret_threshold": threshold,
        "methods": {
            m: {"recommendation_regret_per_trial": {"10": {str(t): v for t, v in enumerate(values)}}}
            for m, values in regrets.items()
        },
    }


def test_the_ratio_is_the_median_over_the_best_baselines_median_by_hand():
    one = case("brisk", {"ours": [10, 20, 30], "standard_pbo": [40, 50, 60], "glisp": [20, 25, 100]})
    result = geometric_mean_ratio([one], "ours", 10, replicates=0)
    assert result == {"ratio": pytest.approx(20 / 25), "ci": None, "cases": 1}


def test_the_geometric_mean_over_cases_by_hand():
    a = case("brisk", {"ours": [10.0], "standard_pbo": [40.0]})
    b = case("racing", {"ours": [90.0], "standard_pbo": [10.0]})
    result = geometric_mean_ratio([a, b], "ours", 10, replicates=0)
    assert result["ratio"] == pytest.approx(math.sqrt(0.25 * 9.0)) and result["cases"] == 2


def test_regrets_at_the_optimum_count_as_the_floor():
    both_at_optimum = case("brisk", {"ours": [0.0, 0.0], "standard_pbo": [0.0, 0.0]})
    assert geometric_mean_ratio([both_at_optimum], "ours", 10, replicates=0)["ratio"] == 1.0
    ours_only = case("brisk", {"ours": [0.0], "standard_pbo": [5.0]}, threshold=1000.0)
    assert geometric_mean_ratio([ours_only], "ours", 10, replicates=0)["ratio"] == pytest.approx(
        REGRET_FLOOR_SHARE * 1000.0 / 5.0
    )


def test_the_interval_brackets_the_ratio_and_is_a_point_where_passengers_agree():
    rng = np.random.default_rng(0)
    cases = [
        case(s, {"ours": list(rng.lognormal(3, 1, 8)), "standard_pbo": list(rng.lognormal(3.5, 1, 8))})
        for s in ("relaxed", "brisk", "racing")
    ]
    result = geometric_mean_ratio(cases, "ours", 10, replicates=500)
    low, high = result["ci"]
    assert low < result["ratio"] < high
    assert geometric_mean_ratio(cases, "ours", 10, replicates=500) == result  # seeded
    same = [case("brisk", {"ours": [5.0] * 8, "standard_pbo": [10.0] * 8})]
    assert geometric_mean_ratio(same, "ours", 10, replicates=200)["ci"] == [pytest.approx(0.5), pytest.approx(0.5)]


def test_only_the_trials_every_method_ran_are_compared_and_missing_methods_give_none():
    partial = case("brisk", {"ours": [10.0, 1e6], "standard_pbo": [20.0]})
    assert geometric_mean_ratio([partial], "ours", 10, replicates=0)["ratio"] == pytest.approx(0.5)
    assert geometric_mean_ratio([case("brisk", {"ours": [1.0]})], "ours", 10) is None
    assert geometric_mean_ratio([partial], "ours", 20) is None


def test_a_baseline_is_held_against_the_other_baselines():
    one = case("brisk", {"standard_pbo": [10.0], "glisp": [40.0], "pibo_pbo": [20.0]})
    assert geometric_mean_ratio([one], "standard_pbo", 10, replicates=0)["ratio"] == pytest.approx(0.5)


def test_the_table_reports_interior_and_extreme_passengers_apart():
    cases = [
        case("brisk", {"ours": [1.0], "standard_pbo": [4.0]}),
        case("racing", {"ours": [4.0], "standard_pbo": [1.0]}),
        case("racing", {"ours": [4.0], "standard_pbo": [1.0]}, study="misleading"),
    ]
    rows = {(r["group"], r["method"]): r for r in ratio_table(cases, ["ours"], [10])}
    assert rows[("interior passengers", "ours")]["ratio"] == pytest.approx(0.25)
    assert rows[("extreme passengers and the misleading prior", "ours")]["cases"] == 2
    assert rows[("all cases", "ours")]["ratio"] == pytest.approx((0.25 * 4 * 4) ** (1 / 3))


def test_every_replicate_measures_against_the_baseline_best_on_all_passengers():
    # glisp's median ties standard PBO's, but a resample of its alternating regrets often
    # has the lower median: taking the lowest per replicate would raise the ratio to 2
    spread = [5.0, 15.0] * 4
    one = case("brisk", {"ours": [10.0] * 8, "standard_pbo": [10.0] * 8, "glisp": spread})
    result = geometric_mean_ratio([one], "ours", 10, replicates=500)
    assert result["ratio"] == pytest.approx(1.0)
    assert result["ci"] == [pytest.approx(1.0), pytest.approx(1.0)]
