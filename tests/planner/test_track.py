import numpy as np
import pytest

from planner import Track, TrackError
from planner.geometry import first_self_crossing


@pytest.fixture(scope="module")
def course():
    return Track.handling_course()


def test_handling_course_geometry(course):
    assert 2300 < course.length_m < 2500
    step = course.length_m / course.s.size
    closing = np.hypot(course.x[-1] - course.x[0], course.y[-1] - course.y[0])
    assert abs(closing - step) < 0.5  # the last point is one step before the first
    assert np.sum(course.kappa) * step == pytest.approx(2 * np.pi, abs=1e-9)
    assert np.abs(np.diff(course.kappa)).max() / step < 5e-3  # smooth: no curvature jumps
    assert course.kappa.max() > 1 / 25 and np.abs(course.kappa.min()) > 1 / 60  # hairpins, chicane
    width = course.w_left + course.w_right
    assert 7.0 - 1e-9 <= width.min() and width.max() <= 10.0 + 1e-9
    assert first_self_crossing(course.x[::3], course.y[::3]) is None


def test_queries_are_periodic_and_bounds_leave_clearance(course):
    s = np.array([10.0, 500.0, 1200.0])
    np.testing.assert_allclose(course.kappa_ref(s), course.kappa_ref(s + course.length_m))
    d_min, d_max = course.d_bounds(s)
    width = course.w_left + course.w_right
    assert np.all(d_max - d_min <= width.max() - 2 * course.footprint.clearance_m + 1e-9)
    assert np.all(d_min < 0) and np.all(d_max > 0)
    x, y = course.xy(np.array([0.0]), np.array([2.0]))
    assert np.hypot(x[0] - course.x[0], y[0] - course.y[0]) == pytest.approx(2.0, abs=1e-6)


def three_point_curvature(x, y):
    p = np.stack([x, y], 1)
    a, b, c = np.roll(p, 1, 0), p, np.roll(p, -1, 0)
    ab, bc, ca = (np.linalg.norm(u - v, axis=1) for u, v in ((a, b), (b, c), (c, a)))
    cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    return 2 * cross / (ab * bc * ca)


def test_csv_round_trip_smooths_noisy_centreline(course, tmp_path):
    rng = np.random.default_rng(0)
    idx = np.arange(0, course.s.size, 4)  # 4 m spacing, like recorded centrelines
    raw = Track(
        course.x[idx] + rng.normal(0, 0.1, idx.size),
        course.y[idx] + rng.normal(0, 0.1, idx.size),
        course.kappa[idx],
        course.w_left[idx],
        course.w_right[idx],
    )
    path = tmp_path / "noisy.csv"
    raw.to_csv(path)
    loaded = Track.from_csv(path)
    step = loaded.length_m / loaded.s.size
    assert loaded.length_m == pytest.approx(course.length_m, rel=0.01)
    assert np.sum(loaded.kappa) * step == pytest.approx(2 * np.pi, abs=1e-9)
    truth = course.kappa_ref(loaded.s)
    raw_error = np.abs(three_point_curvature(raw.x, raw.y) - course.kappa[idx]).max()
    smooth_error = np.abs(loaded.kappa - truth).max()
    # the remaining error is the smoothing's pull towards the inside of the hairpins
    assert smooth_error < 0.015 and raw_error > 3 * smooth_error
    assert np.abs(loaded.kappa - truth).mean() < 0.002
    assert (
        np.abs((loaded.w_left + loaded.w_right) - np.interp(loaded.s, course.s, course.w_left + course.w_right)).max()
        < 0.5
    )


def write(path, text):
    path.write_text(text)
    return path


def circle_rows(n, radius=100.0, close=True, width=4.0):
    angle = np.linspace(0, 2 * np.pi if close else np.pi, n, endpoint=not close)
    return "\n".join(f"{radius * np.cos(a):.3f},{radius * np.sin(a):.3f},{width},{width}" for a in angle)


HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n"


def test_circle_loads_with_exact_curvature(tmp_path):
    track = Track.from_csv(write(tmp_path / "circle.csv", HEADER + circle_rows(200)))
    shrink = np.exp(-(6.0**2) / (2 * 100.0**2))  # Gaussian smoothing of a circle
    assert track.length_m == pytest.approx(2 * np.pi * 100 * shrink, rel=1e-4)
    np.testing.assert_allclose(track.kappa, 0.01 / shrink, rtol=3e-3)


@pytest.mark.parametrize(
    "name, text, match",
    [
        ("columns.csv", "# x_m,y_m,width\n" + "1,2,3\n" * 30, "missing w_tr_right_m"),
        ("nan.csv", HEADER + circle_rows(40).replace("4.0,4.0", "nan,4.0", 1), "NaN"),
        ("few.csv", HEADER + circle_rows(10), "at least 20"),
        ("open.csv", HEADER + circle_rows(60, close=False), "open"),
        ("text.csv", HEADER + circle_rows(40).replace("4.0,4.0", "wide,4.0", 1), "non-numeric"),
    ],
)
def test_loader_errors(tmp_path, name, text, match):
    with pytest.raises(TrackError, match=match):
        Track.from_csv(write(tmp_path / name, text))


def test_missing_file(tmp_path):
    with pytest.raises(TrackError, match="not found"):
        Track.from_csv(tmp_path / "nope.csv")


def test_self_crossing_line(tmp_path):
    t = np.linspace(0, 2 * np.pi, 80, endpoint=False) + 0.013  # no vertex on the crossing
    rows = "\n".join(f"{200 * np.sin(a):.3f},{100 * np.sin(2 * a):.3f},4,4" for a in t)  # figure eight
    with pytest.raises(TrackError, match="crosses itself"):
        Track.from_csv(write(tmp_path / "eight.csv", HEADER + rows))


def write_loop(path, x, y, width=4.0):
    import pandas as pd

    pd.DataFrame({"x_m": x, "y_m": y, "w_tr_right_m": width, "w_tr_left_m": width}).to_csv(path, index=False)
    return path


@pytest.mark.parametrize(
    "shape, match",
    [
        ("inf_width", "inf"),
        ("inf_x", "inf"),
        ("tiny_circle", "long; a track must be"),
        ("huge_circle", "long; a track must be"),
        ("twice", "turns 2 times|crosses itself"),
        ("figure_eight", "turns 0 times|crosses itself"),
        ("out_and_back", "no area|crosses itself|coincide|turns 0 times"),
    ],
)
def test_degenerate_tracks_are_refused(tmp_path, shape, match):
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    x, y, width = 200 * np.cos(t), 200 * np.sin(t), np.full(t.size, 4.0)
    if shape == "inf_width":
        width[7] = np.inf
    elif shape == "inf_x":
        x[7] = np.inf
    elif shape == "tiny_circle":
        x, y = x / 200, y / 200
    elif shape == "huge_circle":
        x, y = x * 5e6, y * 5e6
    elif shape == "twice":
        x, y = 200 * np.cos(2 * t), 200 * np.sin(2 * t)
    elif shape == "figure_eight":
        x, y = 200 * np.sin(t), 100 * np.sin(2 * t)
    elif shape == "out_and_back":
        x, y = 500 * np.abs(np.linspace(-1, 1, 200, endpoint=False)), np.zeros(200)
    with pytest.raises(TrackError, match=match):
        Track.from_csv(write_loop(tmp_path / f"{shape}.csv", x, y, width))


def test_a_repeated_closing_point_is_dropped_with_a_warning(tmp_path):
    from planner.track import TrackWarning

    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    x, y = 200 * np.cos(t), 150 * np.sin(t)
    plain = Track.from_csv(write_loop(tmp_path / "plain.csv", x, y))
    with pytest.warns(TrackWarning, match="repeats the first"):
        closed = Track.from_csv(write_loop(tmp_path / "closed.csv", np.r_[x, x[0]], np.r_[y, y[0]]))
    assert closed.length_m == pytest.approx(plain.length_m, rel=1e-9)
