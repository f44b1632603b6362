r"""``benchmarks/population_ceiling.py``: which runs were a passenger's sources, and the ceilings."""

import numpy as np
import pytest

from tests.benchmarks.conftest import load_benchmark


@pytest.fixture(scope="module")
def ceiling():
    return load_benchmark("population_ceiling")


def run(order, position, passenger, winners=(), losers=(), regret0=10.0):
    return {
        "order": order,
        "position": position,
        "passenger": passenger,
        "winners": [list(w) for w in winners],
        "losers": [list(v) for v in losers],
        "regret": [regret0],
    }


def test_a_random_orders_sources_are_the_runs_before_it_in_that_order(ceiling):
    runs = [run("order0", 2, "c~0"), run("order0", 0, "a~0"), run("order1", 0, "b~0"), run("order0", 1, "b~1")]
    earlier = ceiling.earlier_runs(runs[0], runs)
    assert [r["passenger"] for r in earlier] == ["a~0", "b~1"]
    assert ceiling.earlier_runs(runs[1], runs) == []


def test_an_extreme_passenger_after_the_interior_ones_has_the_interior_ones_alone(ceiling):
    runs = [
        run("after-interior", 0, "brisk~0"),
        run("after-interior", 1, "sporty~0"),
        run("after-interior", 2, "racing~0"),
    ]
    runs.append(run("after-interior", 3, "relaxed~0"))
    assert [r["passenger"] for r in ceiling.earlier_runs(runs[3], runs)] == ["brisk~0", "sporty~0"]
    assert [ceiling.counted(r) for r in runs] == [False, False, True, True]
    assert [ceiling.counted(run("order3", k, "brisk~1")) for k in (3, 4)] == [False, True]


def test_the_ceilings_are_the_best_of_the_dms_ride_and_the_earlier_rides(ceiling):
    earlier = [run("order0", 0, "a~0", winners=[(1.0, 0.0)], losers=[(0.0, 0.0)])]
    regret = {(1.0, 0.0): 4.0, (0.0, 0.0): 2.0, (0.5, 0.5): 6.0}
    found = ceiling.ceilings(
        run("order0", 1, "b~0", regret0=5.0), earlier, np.array([[1.0, 0.0], [0.5, 0.5]]), lambda r: regret[tuple(r)]
    )
    assert found == {"best_of_best_rides": 4.0, "best_of_all_rides": 2.0}
    found = ceiling.ceilings(
        run("order0", 1, "b~0", regret0=1.0), earlier, np.array([[1.0, 0.0]]), lambda r: regret[tuple(r)]
    )
    assert found == {"best_of_best_rides": 1.0, "best_of_all_rides": 1.0}  # the DM's best ride stays a choice


def test_the_summary_pools_the_random_orders_and_lists_the_extreme_passengers(ceiling):
    ratio = lambda v: {kind: {str(a): v for a in (3, 5, 10)} for kind in ceiling.KINDS}  # noqa: E731
    rows = [
        {"order": "order0", "position": 4, "passenger": "a~0", "ratio": ratio(0.25)},
        {"order": "order1", "position": 5, "passenger": "a~0", "ratio": ratio(1.0)},
        {"order": "after-interior", "position": 6, "passenger": "racing~0", "ratio": ratio(3.0)},
    ]
    summary = ceiling.summarize(rows)
    pooled = summary["from_fifth_passenger"]["best_of_all_rides"]["5"]
    assert (
        pooled["runs"] == 2
        and pooled["median"] == pytest.approx(0.625)
        and pooled["geometric_mean"] == pytest.approx(0.5)
    )
    assert list(summary["extreme_after_interior"]) == ["racing~0"]
