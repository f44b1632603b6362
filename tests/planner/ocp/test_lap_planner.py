import dataclasses
import itertools

import numpy as np
import pandas as pd
import pytest

from planner import DEFAULT_THETA_BOUNDS, LapPlanner, Limits, PlannerError, PlannerSettings, Track

STEP = 10.0
CORNERS = np.array(list(itertools.product(*DEFAULT_THETA_BOUNDS.T)))


@pytest.fixture(scope="module")
def planner():
    return LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP))


@pytest.fixture(scope="module")
def corner_laps(planner):
    return [planner.solve(theta) for theta in CORNERS]


def assert_constraints_hold(planner, lap):
    lim, grid, df = planner.limits, planner.grid, lap.df
    ellipse = (df.a_x / lim.a_x_max) ** 2 + (df.a_y / lim.a_y_max) ** 2
    assert ellipse.max() <= 1 + 1e-6
    assert df.v.min() >= lim.v_min - 1e-6 and df.v.max() <= lim.v_max + 1e-6
    d_min, d_max = planner.track.d_bounds(df.s)
    assert (df.d >= d_min - 1e-6).all() and (df.d <= d_max + 1e-6).all()
    assert (grid.kappa_ref * df.d).max() <= 1 - lim.singularity_margin + 1e-6
    assert df.chi.abs().max() <= lim.chi_max + 1e-6
    assert df.kappa.abs().max() <= lim.kappa_max + 1e-6


def test_every_box_corner_solves_within_constraints(planner, corner_laps):
    assert all(lap.success for lap in corner_laps)
    for lap in corner_laps:
        assert_constraints_hold(planner, lap)


def test_euler_lap_time_agrees_with_mean_speed_recount_at_5m_steps():
    # the planner's default step; at 10 m the discretization error alone reaches 1.6%
    planner = LapPlanner(Track.handling_course(), PlannerSettings(step_m=5.0))
    deviation = [abs(lap.lap_time_s / lap.trapezoidal_lap_time() - 1) for lap in map(planner.solve, CORNERS)]
    assert max(deviation) < 0.01


def test_recount_detects_a_speed_jump():
    planner = LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP))
    lap = planner.solve(np.full(5, -1.0))
    honest = lap.lap_time_s / lap.trapezoidal_lap_time() - 1
    lap.df.loc[10, "v"] = 2.0  # slow at one node, back at speed at the next
    lap.lap_time_s = float((lap.step_m * (1 - lap.kappa_ref * lap.df.d) / (lap.df.v * np.cos(lap.df.chi))).sum())
    assert lap.lap_time_s / lap.trapezoidal_lap_time() - 1 > honest + 0.01


def test_lap_closes_through_the_dynamics(planner, corner_laps):
    model, grid = planner.model, planner.grid
    for lap in corner_laps[::7]:
        v, d, chi, a_x, kappa = (lap.df[c].to_numpy() for c in ("v", "d", "chi", "a_x", "kappa"))
        q1, d1, chi1 = model.step(v**2, d, chi, a_x, kappa, grid.kappa_ref, grid.h)
        np.testing.assert_allclose(np.sqrt(q1), np.roll(v, -1), atol=1e-5)
        np.testing.assert_allclose(d1, np.roll(d, -1), atol=1e-5)
        np.testing.assert_allclose(chi1, np.roll(chi, -1), atol=1e-6)
        assert lap.df.t.iloc[-1] < lap.lap_time_s


def rms(lap, column):
    return lap.summary()[f"rms_{column}"]


@pytest.mark.parametrize("index, metric", [(3, "rms_j_x"), (4, "rms_j_y"), (2, "peak_abs_a_y"), (1, "peak_abs_a_x")])
def test_raising_a_weight_lowers_its_feature(planner, index, metric):
    base = np.full(5, -1.5)
    values = []
    for exponent in (-3.0, -1.5, 0.0, 1.0):
        theta = base.copy()
        theta[index] = exponent
        values.append(planner.solve(theta).summary()[metric])
    assert all(a >= b - 1e-6 for a, b in zip(values, values[1:])), values
    assert values[-1] < 0.8 * values[0]


def test_time_weight_dominates_when_comfort_is_cheap(corner_laps):
    quickest, slowest = corner_laps[0], corner_laps[-1]
    assert quickest.lap_time_s < 0.5 * slowest.lap_time_s


def test_impossible_problem_raises_planner_error():
    planner = LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP, limits=Limits(kappa_max=0.01)))
    theta = np.full(5, -1.0)
    with pytest.raises(PlannerError, match="did not converge") as info:
        planner.solve(theta)
    assert info.value.status != "Solve_Succeeded"
    np.testing.assert_array_equal(info.value.theta, theta)
    failed = planner.solve(theta, allow_failure=True)
    assert not failed.success


@pytest.mark.parametrize(
    "theta, match", [([0.0] * 4, "shape"), ([0, 0, 0, 0, 2.0], "outside the box"), ([0, 0, np.nan, 0, 0], "NaN")]
)
def test_bad_theta_raises(planner, theta, match):
    with pytest.raises(ValueError, match=match):
        planner.solve(theta)


@pytest.mark.parametrize("solver", ["ipopt", "fatrop"])
def test_closed_loop_drives_a_feasible_lap_close_to_the_full_lap(solver):
    planner = LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP, solver=solver))
    theta = np.array([-1.0, -2.0, 0.0, -1.0, -2.0])
    lap = planner.solve(theta)
    driven = planner.closed_loop(theta, horizon_m=200.0)
    assert driven.success
    assert_constraints_hold(planner, driven)
    assert driven.lap_time_s == pytest.approx(lap.lap_time_s, rel=0.03)


def test_solvers_agree_on_the_closed_loop():
    track, theta = Track.handling_course(), np.array([-2.0, -1.0, -1.0, -2.0, -1.0])
    laps = [LapPlanner(track, PlannerSettings(step_m=STEP, solver=s)).closed_loop(theta) for s in ("ipopt", "fatrop")]
    np.testing.assert_allclose(laps[0].df.v, laps[1].df.v, atol=5e-3)  # FATROP's tol is 1e-5, Ipopt's 1e-7
    assert laps[1].lap_time_s == pytest.approx(laps[0].lap_time_s, rel=1e-4)


def test_unknown_solver():
    with pytest.raises(ValueError, match="unknown solver"):
        LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP, solver="snopt"))


NEIGHBOURS = [
    (np.array([-1.0, -2.0, -1.0, -3.0, 0.0]), 1, 1.0),
    (np.array([0.0, -3.0, -1.0, -1.0, -2.0]), 3, -1.0),
    (np.array([-2.0, 0.0, 1.0, -1.0, -1.0]), 0, 1.0),
]


@pytest.mark.parametrize("theta, dim, step", NEIGHBOURS)
def test_warm_start_from_a_grid_neighbour_gives_the_cold_lap(planner, theta, dim, step):
    neighbour = theta.copy()
    neighbour[dim] += step
    previous = planner.solve(theta)
    cold = planner.solve(neighbour)
    warm = planner.solve(neighbour, warm_start=previous)
    assert warm.warm_started and not cold.warm_started
    assert warm.lap_time_s == pytest.approx(cold.lap_time_s, rel=1e-3)
    np.testing.assert_allclose(warm.df.v, cold.df.v, atol=0.05)
    again = planner.solve(neighbour)  # a warm solve leaves cold solves as they were
    np.testing.assert_array_equal(again.df.v.to_numpy(), cold.df.v.to_numpy())


@pytest.mark.parametrize("distance, share", [(0.02, 0.5), (0.3, 1.0)])
def test_a_near_warm_start_gives_the_cold_lap_in_fewer_iterations(planner, distance, share):
    theta = np.array([-1.0, -2.0, -1.0, -2.0, -1.0])
    neighbour = theta + np.array([0.0, 0.0, distance, 0.0, 0.0])
    cold = planner.solve(neighbour)
    warm = planner.solve(neighbour, warm_start=planner.solve(theta))
    assert warm.warm_started
    # one barrier for all distances (mu_init = 1e-2) took 20 of 25 cold iterations at 0.02
    assert warm.iterations < share * cold.iterations
    assert warm.lap_time_s == pytest.approx(cold.lap_time_s, rel=1e-5)


def test_bad_warm_starts_are_refused(planner, tmp_path):
    theta = np.array([-1.0, -1.0, -1.0, -2.0, -2.0])
    other_step = LapPlanner(Track.handling_course(), PlannerSettings(step_m=STEP * 2)).solve(theta)
    with pytest.raises(ValueError, match="another problem"):
        planner.solve(theta, warm_start=other_step)
    angle = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    oval = pd.DataFrame(
        {"x_m": 120 * np.cos(angle), "y_m": 70 * np.sin(angle), "w_tr_right_m": 5.0, "w_tr_left_m": 5.0}
    )
    oval.to_csv(tmp_path / "oval.csv", index=False)
    other_track = LapPlanner(Track.from_csv(tmp_path / "oval.csv"), PlannerSettings(step_m=STEP)).solve(theta)
    with pytest.raises(ValueError, match="another problem"):
        planner.solve(theta, warm_start=other_track)
    without = dataclasses.replace(planner.solve(theta), solution=None)
    with pytest.raises(ValueError, match="no solver solution"):
        planner.solve(theta, warm_start=without)
