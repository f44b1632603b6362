r"""Write ``benchmarks/tracks/polar_course.csv``: a second closed course, in the TUMFTM format.

The scorecard's default is chosen on the built-in handling course; this course checks it
on a track it was not chosen on. The centreline is a star-shaped polar curve
``r(phi) = 260 (1 + 0.22 cos 2phi + 0.14 sin(3phi + 0.4) + 0.07 cos(5phi + 1) + 0.04 sin 7phi)`` m
(never self-intersecting, because ``r > 0``), about 1.86 km long with a tightest radius of
16 m and right-hand bends on about a fifth of the lap; the road is 7-9 m wide.
Deterministic: running it again writes the same file.
"""

from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "tracks" / "polar_course.csv"


def centreline(points: int = 20_000) -> tuple[np.ndarray, np.ndarray]:
    phi = np.linspace(0.0, 2 * np.pi, points, endpoint=False)
    r = 260.0 * (
        1
        + 0.22 * np.cos(2 * phi)
        + 0.14 * np.sin(3 * phi + 0.4)
        + 0.07 * np.cos(5 * phi + 1.0)
        + 0.04 * np.sin(7 * phi)
    )
    return r * np.cos(phi), r * np.sin(phi)


def resampled(x: np.ndarray, y: np.ndarray, step_m: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s = np.r_[0.0, np.cumsum(np.hypot(np.diff(np.r_[x, x[0]]), np.diff(np.r_[y, y[0]])))]
    length = s[-1]
    grid = np.linspace(0.0, length, int(round(length / step_m)), endpoint=False)
    return np.interp(grid, s, np.r_[x, x[0]]), np.interp(grid, s, np.r_[y, y[0]]), grid / length


def main() -> None:
    x, y, fraction = resampled(*centreline())
    half_width = 4.0 + 0.5 * np.sin(2 * np.pi * 4 * fraction + 1.3)
    OUT.parent.mkdir(exist_ok=True)
    with OUT.open("w") as f:
        f.write("# x_m,y_m,w_tr_right_m,w_tr_left_m\n")
        for row in zip(x, y, half_width, half_width):
            f.write(",".join(f"{v:.4f}" for v in row) + "\n")
    print(f"wrote {OUT} ({len(x)} points)")


if __name__ == "__main__":
    main()
