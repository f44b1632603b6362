import numpy as np
import pandas as pd
import pytest
from scipy.stats import multivariate_normal

from planner.drivers.driver_model import DriverModel
from planner.drivers.laps import LapDataError

LENGTH = 400.0


def synthetic(n_laps=20, n=100, seed=0, noise=None, mean_shift=0.0, style="a", first_lap=0):
    rng = np.random.default_rng(seed)
    s = np.arange(n) * LENGTH / n
    mean = 15 + 3 * np.sin(2 * np.pi * s / LENGTH) + mean_shift
    noise = 0.2 + 0.6 * (1 + np.cos(2 * np.pi * s / LENGTH)) / 2 if noise is None else noise
    rows = [
        pd.DataFrame({"lap": first_lap + lap, "style": style, "s": s, "v": mean + noise * rng.standard_normal(n)})
        for lap in range(n_laps)
    ]
    laps = pd.concat(rows, ignore_index=True)
    laps.attrs["length_m"] = LENGTH
    return laps, s, mean, noise


def test_recovers_input_dependent_noise():
    laps, s, mean, noise = synthetic(n_laps=30)
    model = DriverModel.fit(laps, correlated_noise=False)
    estimated = np.sqrt(model.noise_variance(s))
    ratio = estimated / noise
    assert np.all(np.abs(ratio - 1) < 0.3), ratio.round(2)
    predicted_mean, variance = model.predict(s)
    assert np.abs(predicted_mean - mean).max() < 0.3
    assert np.all(variance >= model.noise_variance(s))  # predictive includes the noise


def test_log_likelihood_equals_scipy_on_small_case():
    laps, s, _, _ = synthetic(n_laps=6, n=40, seed=1)
    model = DriverModel.fit(laps)
    points = s[::4] + 1.3
    v = 15 + np.random.default_rng(2).normal(size=points.size)
    mean, cov = model.predictive_distribution(points)
    assert model.log_likelihood(points, v) == pytest.approx(multivariate_normal(mean, cov).logpdf(v), rel=1e-9)
    assert not np.allclose(cov, np.diag(np.diag(cov)))  # full covariance along s


def test_periodic_model_has_no_seam():
    laps, _, _, _ = synthetic(n_laps=8)
    model = DriverModel.fit(laps)
    mean, var = model.predict(np.array([0.0, LENGTH, 1e-6, LENGTH - 1e-6]))
    assert mean[0] == pytest.approx(mean[1], abs=1e-8) and mean[2] == pytest.approx(mean[3], abs=1e-4)
    assert var[0] == pytest.approx(var[1], rel=1e-8)


def test_own_style_scores_higher_than_another():
    fast, _, _, _ = synthetic(n_laps=8, mean_shift=3.0, style="fast", seed=3)
    slow, s, _, _ = synthetic(n_laps=8, mean_shift=0.0, style="slow", seed=4, first_lap=100)
    laps = pd.concat([fast, slow], ignore_index=True)
    laps.attrs["length_m"] = LENGTH
    model = DriverModel.fit(laps, styles=["slow"])
    held_out_slow, _, _, _ = synthetic(n_laps=1, mean_shift=0.0, seed=10)
    held_out_fast, _, _, _ = synthetic(n_laps=1, mean_shift=3.0, seed=11)
    assert model.log_likelihood(s, held_out_slow.v) > model.log_likelihood(s, held_out_fast.v)
    assert model.styles == ["slow"]


def test_correlated_noise_shrinks_utility_differences():
    laps, s, _, _ = synthetic(n_laps=10, seed=5)
    diag = DriverModel.fit(laps, correlated_noise=False)
    corr = DriverModel.fit(laps)
    assert corr.correlated and not diag.correlated
    a, b = 15 + 3 * np.sin(2 * np.pi * s / LENGTH), 16 + 3 * np.sin(2 * np.pi * s / LENGTH)
    assert diag.log_likelihood(s, a) > diag.log_likelihood(s, b)
    assert corr.log_likelihood(s, a) > corr.log_likelihood(s, b)
    assert abs(diag.log_likelihood(s, a) - diag.log_likelihood(s, b)) > abs(
        corr.log_likelihood(s, a) - corr.log_likelihood(s, b)
    )


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d.drop(columns="v"), "lacks column"),
        (lambda d: d.assign(v=d.v.where(d.index != 5)), "NaN"),
        (lambda d: d.assign(v=-d.v), "positive"),
        (lambda d: d.assign(s=d.s.where(d.index != 3, 0.0)), "increase strictly"),
        (lambda d: d.assign(v=12.0), "do not vary"),  # before: ModelFittingError from BoTorch
    ],
)
def test_bad_laps_raise(mutate, match):
    laps, _, _, _ = synthetic(n_laps=3, n=30)
    with pytest.raises(LapDataError, match=match):
        DriverModel.fit(mutate(laps))


def test_unknown_style_and_bad_query():
    laps, s, _, _ = synthetic(n_laps=3, n=30)
    with pytest.raises(LapDataError, match="no laps of style"):
        DriverModel.fit(laps, styles=["nope"])
    model = DriverModel.fit(laps)
    with pytest.raises(ValueError, match="finite"):
        model.log_likelihood(s, np.full(s.size, np.nan))
    with pytest.raises(ValueError, match="finite path positions"):
        model.predict(np.array([np.inf]))


def test_laps_on_different_grids_are_interpolated():
    laps, s, _, _ = synthetic(n_laps=4, n=50)
    shifted = laps.copy()
    shifted.loc[shifted.lap == 3, "s"] += 1.0
    model = DriverModel.fit(shifted)
    assert np.isfinite(model.log_likelihood(s, np.full(s.size, 15.0)))


def test_the_factor_cache_gives_the_uncached_log_likelihood_bitwise():
    laps, s, _, _ = synthetic(n_laps=6, n=40, seed=1)
    model = DriverModel.fit(laps)
    rng = np.random.default_rng(3)
    speeds = [15 + rng.normal(size=s.size) for _ in range(3)]
    cached = [model.log_likelihood(s, v) for v in speeds]  # one factorization for the three
    uncached = []
    for v in speeds:
        model._factors.clear()
        uncached.append(model.log_likelihood(s, v))
    assert cached == uncached


def test_fit_reports_each_round():
    laps, _, _, _ = synthetic(n_laps=6, n=40, seed=1)
    rounds = []
    with_calls = DriverModel.fit(laps, iterations=2, on_round=lambda: rounds.append(1))
    plain = DriverModel.fit(laps, iterations=2)
    assert len(rounds) == 3  # the first fit and two rounds
    s = np.linspace(0, LENGTH, 30, endpoint=False)
    np.testing.assert_array_equal(with_calls.predict(s)[0], plain.predict(s)[0])
