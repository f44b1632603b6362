import math

import pytest

from planner.ocp.solver import IPOPT_OPTIONS, WARM_BARRIERS, ipopt_warm_options, warm_barrier


def test_warm_barrier_grows_with_the_distance():
    distances = [0.0, 0.02, 0.07, 0.1, 0.2, 0.5, 1.0, 3.0]
    barriers = [warm_barrier(d) for d in distances]
    mus = [mu for mu, _ in barriers]
    assert mus == sorted(mus)
    assert mus[0] == WARM_BARRIERS[0][1] and mus[-1] == WARM_BARRIERS[-1][1]
    assert warm_barrier(0.07) == WARM_BARRIERS[0][1:]  # a limit belongs to its level
    assert warm_barrier(math.nextafter(0.07, 1.0)) == WARM_BARRIERS[1][1:]


def test_warm_barrier_levels_cover_every_distance():
    limits = [limit for limit, _, _ in WARM_BARRIERS]
    assert limits == sorted(limits) and limits[-1] == math.inf


@pytest.mark.parametrize("distance", [-0.1, math.nan])
def test_warm_barrier_refuses_a_bad_distance(distance):
    with pytest.raises(ValueError, match="non-negative"):
        warm_barrier(distance)


def test_ipopt_warm_options():
    options = ipopt_warm_options(1e-3, 1e-4)
    assert options["ipopt.warm_start_init_point"] == "yes"
    assert options["ipopt.mu_init"] == 1e-3
    pushes = {
        key: value
        for key, value in options.items()
        if key.startswith("ipopt.warm_start_") and "push" in key or key.endswith("_frac")
    }
    assert len(pushes) == 5 and set(pushes.values()) == {1e-4}
    assert {key: options[key] for key in IPOPT_OPTIONS} == IPOPT_OPTIONS  # the cold lap's settings otherwise
