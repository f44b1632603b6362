import itertools

import numpy as np
import pytest

from botorch_pkpbo.prior_data import grid, select_pairs


def test_grid_covers_box_corners_and_size():
    points = grid([[-3.0, -1.0, 0.0], [1.0, 1.0, 2.0]], points_per_dim=5)
    assert points.shape == (125, 3)
    assert points.min(0).tolist() == [-3.0, -1.0, 0.0]
    assert points.max(0).tolist() == [1.0, 1.0, 2.0]
    assert len(np.unique(points, axis=0)) == 125


@pytest.mark.parametrize("bad", [[[0.0, 0.0]], [[1.0], [0.0]], [[0.0], [np.nan]]])
def test_grid_rejects_bad_bounds(bad):
    with pytest.raises(ValueError, match="bounds"):
        grid(bad)


@pytest.mark.parametrize("seed", range(5))
def test_largest_difference_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    points = grid([[0.0, 0.0], [1.0, 1.0]], points_per_dim=5)
    u = rng.normal(size=len(points))
    n_pairs = 3**2
    pairs = select_pairs(u, n_pairs)
    assert pairs.shape == (n_pairs, 2) and pairs.dtype == np.int64
    assert len({tuple(p) for p in pairs}) == n_pairs
    assert (u[pairs[:, 0]] > u[pairs[:, 1]]).all()
    all_diffs = sorted((abs(u[i] - u[j]) for i, j in itertools.combinations(range(len(u)), 2)), reverse=True)
    np.testing.assert_allclose(np.sort(u[pairs[:, 0]] - u[pairs[:, 1]])[::-1], all_diffs[:n_pairs])


def test_largest_difference_with_ties_still_distinct():
    u = np.array([1.0, 1.0, 1.0, 0.0, 0.0])
    pairs = select_pairs(u, 6)
    assert len({tuple(p) for p in pairs}) == 6
    assert (u[pairs[:, 0]] > u[pairs[:, 1]]).all()


def test_spread_covers_utility_range():
    u = np.linspace(0, 1, 101)
    pairs = select_pairs(u, 20, strategy="spread")
    assert len({tuple(p) for p in pairs}) == 20
    assert (u[pairs[:, 0]] > u[pairs[:, 1]]).all()
    assert u[pairs[:, 0]].min() < 0.3 and u[pairs[:, 0]].max() == 1.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"utilities": [1.0, np.nan], "n_pairs": 1}, "NaN"),
        ({"utilities": [1.0, 2.0], "n_pairs": 2}, r"\[1, 1\]"),
        ({"utilities": [1.0, 2.0, 3.0], "n_pairs": 1, "strategy": "best"}, "unknown strategy"),
        ({"utilities": [[1.0, 2.0]], "n_pairs": 1}, "one-dimensional"),
    ],
)
def test_select_pairs_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        select_pairs(**kwargs)


def test_pairs_that_contradict_their_utilities_and_utilities_that_say_nothing_are_named():
    import warnings

    from botorch_pkpbo.prior_data import PriorData, PriorDataWarning

    points = np.array([[0.0], [0.5], [1.0]])
    with pytest.warns(PriorDataWarning, match=r"1 of 2 prior pairs contradict .*pair 1: winner 0 has utility 1"):
        PriorData.from_pairs(points, np.array([1.0, 2.0, 3.0]), np.array([[2, 1], [0, 1]]))
    with pytest.warns(PriorDataWarning, match="the prior utilities are all 0"):
        PriorData.from_pairs(points, np.zeros(3), np.array([[2, 1]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        PriorData.from_pairs(points, np.array([1.0, 2.0, 3.0]), np.array([[2, 1], [1, 0]]))  # consistent: silent


def test_comparisons_alone_give_estimated_utilities_that_say_so_and_survive_a_save(tmp_path):
    import warnings

    from botorch_pkpbo.loop import PBOLoop
    from botorch_pkpbo.prior_data import PriorData
    from botorch_pkpbo.settings import PBOSettings

    bounds = np.array([[0.0, 0.0], [1.0, 1.0]])
    points = grid(bounds, 4)
    truth = -((points - 0.7) ** 2).sum(1)
    pairs = np.array([(i, j) if truth[i] > truth[j] else (j, i) for i, j in itertools.combinations(range(16), 2)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # comparisons alone: no warning about utilities never given
        prior = PriorData.from_comparisons(points, pairs)
    assert prior.utilities_estimated and not PriorData.from_pairs(points, truth, pairs).utilities_estimated
    np.random.seed(1)  # PairwiseGP's search draws from NumPy's generator: the estimate does not depend on it
    np.testing.assert_array_equal(PriorData.from_comparisons(points, pairs).utilities, prior.utilities)
    assert np.argmax(prior.utilities) == np.argmax(truth)  # the DM's best ride is the comparisons' best
    won = prior.utilities[pairs[:, 0]] > prior.utilities[pairs[:, 1]]
    assert won.mean() >= 0.9
    prior.save(tmp_path / "prior.npz")
    loaded = PriorData.load(tmp_path / "prior.npz")
    assert loaded.utilities_estimated and np.array_equal(loaded.utilities, prior.utilities)
    loop = PBOLoop(PBOSettings.for_method("pk_pbo_checked", bounds, num_restarts=2, raw_samples=16), prior)
    a, b = loop.ask()
    assert np.array_equal(a, points[np.argmax(prior.utilities)])  # the first ride: the DM's best
    with pytest.raises(ValueError, match="compares grid point 1 with itself"):
        PriorData.from_comparisons(points, np.array([[1, 1]]))
