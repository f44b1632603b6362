import itertools
import math

import numpy as np
import pandas as pd
import pytest

from botorch_pkpbo.prior_data import build_prior
from planner.drivers.decision_makers import FailedTrajectoryWarning, SimulatedPassenger, VirtualDecisionMaker
from planner.drivers.driver_model import DriverModel

from .test_driver_model import LENGTH, synthetic


class FakePlanner:
    """theta -> a speed profile; theta[0] shifts the speed, theta[1] > 0.9 fails."""

    def __init__(self):
        self.s = np.arange(100) * LENGTH / 100
        self.calls = 0

    def __call__(self, theta):
        self.calls += 1
        if theta[1] > 0.9:
            raise RuntimeError("planner did not converge")
        v = 15 + 3 * np.sin(2 * np.pi * self.s / LENGTH) + 2 * theta[0] + 0.1 * theta[1]
        return pd.DataFrame({"s": self.s, "v": v})


@pytest.fixture(scope="module")
def model():
    laps, _, _, _ = synthetic(n_laps=6, seed=7)
    return DriverModel.fit(laps)


def test_preferences_are_transitive_and_follow_utilities(model):
    dm = VirtualDecisionMaker(model, FakePlanner())
    thetas = np.array([[x, y] for x in (-1.0, -0.3, 0.0, 0.4) for y in (0.0, 0.5)])
    u = dm.utility(thetas)
    for i, j in itertools.permutations(range(len(thetas)), 2):
        assert dm.prefer(thetas[i], thetas[j]) == (u[i] >= u[j])
    for i, j, k in itertools.permutations(range(len(thetas)), 3):
        if dm.prefer(thetas[i], thetas[j]) and dm.prefer(thetas[j], thetas[k]):
            assert dm.prefer(thetas[i], thetas[k])
    assert np.argmax(u) in (4, 5)  # theta_0 = 0 matches the driver model's mean
    np.testing.assert_array_equal(dm.prefer(thetas[:3], thetas[3:6]), u[:3] >= u[3:6])


def test_failed_solve_gets_worst_utility_and_warning(model):
    dm = VirtualDecisionMaker(model, FakePlanner())
    with pytest.warns(FailedTrajectoryWarning, match="did not converge"):
        u = dm.utility(np.array([0.0, 1.0]))
    assert u == -math.inf
    assert dm.prefer(np.array([-1.0, 0.0]), np.array([0.0, 1.0]))


def test_utilities_are_cached(model):
    planner = FakePlanner()
    dm = VirtualDecisionMaker(model, planner)
    dm.utility(np.zeros((3, 2)))
    assert planner.calls == 1


def test_noisy_passenger_is_sometimes_inconsistent_and_counts(model):
    exact = SimulatedPassenger(model, FakePlanner())
    a, b = np.array([0.0, 0.0]), np.array([0.05, 0.0])
    gap = exact.utility(a) - exact.utility(b)
    noisy = SimulatedPassenger(model, FakePlanner(), noise_std=abs(gap), seed=1)
    answers = [noisy.prefer(a, b) for _ in range(400)]
    expected = 0.5 * (1 + math.erf(gap / (math.sqrt(2) * abs(gap)) / math.sqrt(2)))
    assert abs(np.mean(answers) - expected) < 0.07
    assert noisy.n_queries == 400
    assert all(exact.prefer(a, b) for _ in range(5)) == (gap >= 0)
    with pytest.raises(ValueError, match="noise_std"):
        SimulatedPassenger(model, FakePlanner(), noise_std=-1.0)


def test_build_prior_selects_and_caches(model, tmp_path):
    planner = FakePlanner()
    dm = VirtualDecisionMaker(model, planner)
    bounds = np.array([[-1.0, 0.0], [1.0, 0.8]])
    prior = build_prior(dm, bounds, points_per_dim=4, cache_dir=tmp_path, cache_key="fake")
    assert prior.comparisons.shape == (9, 2) and prior.simulated.all()
    u = prior.utilities
    assert (u[prior.pairs[:, 0]] > u[prior.pairs[:, 1]]).all()
    winners = prior.datapoints[prior.comparisons[:, 0]].numpy()
    np.testing.assert_allclose(winners, prior.grid[prior.pairs[:, 0]])
    calls = planner.calls
    again = build_prior(dm, bounds, points_per_dim=4, cache_dir=tmp_path, cache_key="fake")
    assert planner.calls == calls and np.array_equal(again.pairs, prior.pairs)
    with pytest.raises(ValueError, match="cache_key"):
        build_prior(dm, bounds, points_per_dim=4, cache_dir=tmp_path)


def test_calibrated_noise_answers_a_median_neighbour_pair_wrongly_at_the_asked_rate():
    from scipy.stats import norm

    from planner.drivers.decision_makers import calibrated_noise_std

    u = np.add.outer([0.0, 1.0, 2.0], [0.0, 1.0, 3.5])  # neighbour differences: 1 (x6), 1 (x3), 2.5 (x3)
    sigma = calibrated_noise_std(u.ravel(), 3, wrong_answer_rate=0.2)
    assert sigma == pytest.approx(1.0 / (np.sqrt(2) * norm.ppf(0.8)))
    passenger = SimulatedPassenger(None, None, noise_std=sigma, seed=3)
    passenger._cache = {np.round(np.array([0.0]), 12).tobytes(): 1.0, np.round(np.array([1.0]), 12).tobytes(): 0.0}
    answers = np.array([passenger.prefer(np.array([0.0]), np.array([1.0])) for _ in range(4000)])
    assert abs((1 - answers.mean()) - 0.2) < 0.02  # a noise-free passenger would never be wrong
    with pytest.raises(ValueError, match="full grid"):
        calibrated_noise_std(np.arange(10.0), 3)
