r"""``benchmarks/population_intervals.py``: geometric means over runs, intervals over orders."""

import numpy as np
import pytest

from tests.benchmarks.conftest import load_benchmark


@pytest.fixture(scope="module")
def intervals():
    return load_benchmark("population_intervals")


def test_the_geometric_mean_pools_every_run_and_the_interval_draws_whole_orders(intervals):
    logs = {"order0": [np.log(2.0), np.log(8.0)], "order1": [np.log(4.0)]}
    result = intervals.geometric_mean_over_orders(logs, replicates=2000)
    assert result["geometric_mean"] == pytest.approx(4.0)  # (2 * 8 * 4) ** (1 / 3)
    assert (result["runs"], result["orders"]) == (3, 2)
    # a replicate holds order0 twice (4.0), order1 twice (4.0) or one of each (4.0): every mean is 4
    assert result["interval"] == pytest.approx([4.0, 4.0])
    spread = intervals.geometric_mean_over_orders({"order0": [0.0], "order1": [np.log(4.0)]}, replicates=2000)
    assert spread["interval"][0] == pytest.approx(1.0) and spread["interval"][1] == pytest.approx(4.0)
    with pytest.raises(ValueError, match="no counted run"):
        intervals.geometric_mean_over_orders({"order0": []})


def record(order, position, passenger, regrets, threshold=1000.0):
    return {
        "order": order,
        "position": position,
        "passenger": passenger,
        "regret": [regrets[0]] * 3 + [regrets[1]] + [regrets[1]] * 6 + [regrets[2]],
        "uncomfortable_threshold": threshold,
    }


def test_log_ratios_count_runs_from_the_5th_passenger_of_the_random_orders(intervals):
    runs = {
        "a.json": record("order0", 4, "x~0", [50.0, 10.0, 5.0]),
        "b.json": record("order0", 3, "y~0", [50.0, 10.0, 5.0]),  # the 4th passenger: not counted
        "c.json": record("after-interior", 5, "racing~0", [50.0, 10.0, 5.0]),  # an extreme one: its own list
        "d.json": record("order1", 6, "y~0", [50.0, 0.0, 5.0]),  # below the floor (1.0): counts as 1.0
    }
    default = {
        "s-x.json": record("single", 0, "x~0", [50.0, 20.0, 5.0]),
        "s-y.json": record("single", 0, "y~0", [50.0, 4.0, 5.0]),
    }
    out = intervals.log_ratios(runs, default, 3, paired=False)
    assert out == {"order0": [pytest.approx(np.log(0.5))], "order1": [pytest.approx(np.log(0.25))]}
    paired = intervals.log_ratios(
        runs, {**runs, "a.json": record("order0", 4, "x~0", [1.0, 40.0, 1.0])}, 3, paired=True
    )
    assert paired == {"order0": [pytest.approx(np.log(0.25))], "order1": [0.0]}
