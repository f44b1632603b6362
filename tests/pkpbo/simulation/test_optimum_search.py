import numpy as np
import pytest

from botorch_pkpbo.prior_data import grid
from pkpbo.pipeline import ThetaSpace
from pkpbo.simulation.optimum_search import grid_local_maxima, search_optimum


class Quadratic:
    r"""A passenger whose utility is known: two bumps, the higher off the grid."""

    def __init__(self, peak: np.ndarray, other: np.ndarray) -> None:
        self.peak, self.other, self.calls = peak, other, 0

    def utility(self, theta):
        self.calls += 1
        theta = np.asarray(theta, dtype=np.float64)
        main = -np.sum((theta - self.peak) ** 2)
        second = -0.5 - 4 * np.sum((theta - self.other) ** 2)
        return float(max(main, second))


def test_grid_local_maxima_by_hand():
    u = np.array([[0.0, 1.0, 0.5], [0.2, 0.1, 0.3], [2.0, 0.4, np.nan]]).ravel()
    assert grid_local_maxima(u, 3).tolist() == [6, 1]  # (2, 0) then (0, 1); NaN is never a maximum
    with pytest.raises(ValueError, match="not a full grid"):
        grid_local_maxima(np.zeros(8), 3)


def test_the_search_finds_an_optimum_off_the_grid_better_than_the_grids_best():
    space = ThetaSpace([0, 1, 2], -1.5)
    points = grid(space.bounds, 5)
    passenger = Quadratic(peak=np.array([-1.37, 0.21, -2.64]), other=np.array([-3.0, -3.0, 1.0]))
    utilities = np.array([passenger.utility(p) for p in points])
    passenger.calls = 0
    theta, best = search_optimum(passenger, space, points, utilities, starts=3, evaluations=200)
    assert best >= utilities.max()
    assert best == pytest.approx(0.0, abs=1e-8) and np.allclose(theta, passenger.peak, atol=1e-4)
    assert passenger.calls <= 3 * 200 + 4 * 100  # the starts and the polishes, no more


def test_the_search_stays_in_the_box_and_returns_the_grids_best_when_nothing_beats_it():
    space = ThetaSpace([0, 1], -1.5)
    points = grid(space.bounds, 5)
    corner = np.array([1.0, 1.0])  # the box's corner, a grid point: nothing inside beats it

    class Ramp:
        def utility(self, theta):
            theta = np.asarray(theta, dtype=np.float64)
            assert np.all(theta >= space.bounds[0]) and np.all(theta <= space.bounds[1])
            return float(np.sum(theta))

    utilities = np.array([Ramp().utility(p) for p in points])
    theta, best = search_optimum(Ramp(), space, points, utilities, starts=2, evaluations=60)
    assert best == pytest.approx(2.0) and np.allclose(theta, corner)
