r"""Tracks: a reference path with curvature ``kappa_ref(s)`` and road bounds ``d(s)``.

The lateral offset ``d`` is positive to the left of the reference path and the
curvature positive for left turns, so ``1 - kappa_ref * d`` vanishes on the inside of
a bend, the singularity the planner keeps away from.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd

from planner.geometry import (
    cumulative_length,
    first_self_crossing,
    periodic_derivative,
    periodic_gaussian_smooth,
    resample_closed,
)

Array = npt.NDArray[np.float64]
CSV_COLUMNS = ("x_m", "y_m", "w_tr_right_m", "w_tr_left_m")
MIN_POINTS = 20
#: Plausible lap lengths of a loaded track (m): a handling course to a long circuit.
MIN_LENGTH_M, MAX_LENGTH_M = 100.0, 100_000.0


class TrackWarning(UserWarning):
    r"""A loaded track was changed on the way in (e.g. a repeated closing point dropped)."""


class TrackError(ValueError):
    r"""A track file or definition that cannot be used, with the reason."""


@dataclass(frozen=True)
class VehicleFootprint:
    r"""Lateral room the vehicle needs: half its width plus a safety margin (m)."""

    width_m: float = 1.9
    margin_m: float = 0.5

    @property
    def clearance_m(self) -> float:
        return 0.5 * self.width_m + self.margin_m


class Track:
    r"""A closed reference path sampled at equal arc-length steps.

    Args:
        x: ``n`` x coordinates of the reference path (m).
        y: ``n`` y coordinates (m).
        kappa: ``n`` curvatures (1/m), positive to the left.
        w_left: ``n`` road widths left of the path (m).
        w_right: ``n`` road widths right of the path (m).
        name: A name used in cache keys and plots.
        footprint: The vehicle's lateral clearance.
    """

    def __init__(
        self,
        x: Array,
        y: Array,
        kappa: Array,
        w_left: Array,
        w_right: Array,
        name: str = "track",
        footprint: VehicleFootprint = VehicleFootprint(),
    ) -> None:
        arrays = [np.asarray(a, dtype=np.float64) for a in (x, y, kappa, w_left, w_right)]
        if len({a.shape for a in arrays}) != 1 or arrays[0].ndim != 1:
            raise TrackError("x, y, kappa, w_left and w_right must be 1-D arrays of one length.")
        self.x, self.y, self.kappa, self.w_left, self.w_right = arrays
        self.name = name
        self.footprint = footprint
        self.s = cumulative_length(self.x, self.y)[:-1]
        self.length_m = float(cumulative_length(self.x, self.y)[-1])
        if np.any(self.w_left + self.w_right <= 2 * footprint.clearance_m):
            raise TrackError(
                f"the road is narrower than the vehicle's footprint (2 x {footprint.clearance_m:.2f} m) somewhere."
            )

    # --------------------------------------------------------------- queries
    def _periodic(self, values: Array, s: npt.ArrayLike) -> Array:
        s = np.mod(np.asarray(s, dtype=np.float64), self.length_m)
        return np.interp(s, np.append(self.s, self.length_m), np.append(values, values[0]))

    def kappa_ref(self, s: npt.ArrayLike) -> Array:
        r"""Curvature of the reference path at arc lengths ``s`` (periodic)."""
        return self._periodic(self.kappa, s)

    def widths(self, s: npt.ArrayLike) -> tuple[Array, Array]:
        r"""Road widths ``(right, left)`` of the reference path at ``s`` (m)."""
        return self._periodic(self.w_right, s), self._periodic(self.w_left, s)

    def d_bounds(self, s: npt.ArrayLike) -> tuple[Array, Array]:
        r"""Lateral bounds ``(d_min, d_max)``: road widths less the vehicle clearance."""
        c = self.footprint.clearance_m
        right, left = self.widths(s)
        return -(right - c), left - c

    def heading(self, s: npt.ArrayLike) -> Array:
        r"""Heading of the reference path (rad, wrapped to ``(-pi, pi]``) at ``s``."""
        psi = np.arctan2(np.gradient(self.y), np.gradient(self.x))
        return np.arctan2(self._periodic(np.sin(psi), s), self._periodic(np.cos(psi), s))

    def xy(self, s: npt.ArrayLike, d: npt.ArrayLike = 0.0) -> tuple[Array, Array]:
        r"""Cartesian position of the point at arc length ``s`` and offset ``d``."""
        psi = self.heading(s)
        x, y = self._periodic(self.x, s), self._periodic(self.y, s)
        d = np.asarray(d, dtype=np.float64)
        return x - d * np.sin(psi), y + d * np.cos(psi)

    def cache_key(self) -> str:
        r"""A hash of the geometry, widths and footprint (for on-disk caches)."""
        h = hashlib.sha256()
        for a in (self.x, self.y, self.kappa, self.w_left, self.w_right):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(repr(self.footprint).encode())
        return h.hexdigest()[:16]

    def __repr__(self) -> str:
        return f"Track({self.name!r}, length_m={self.length_m:.1f}, points={self.s.size})"

    # ---------------------------------------------------------- constructors
    @classmethod
    def handling_course(cls, step_m: float = 1.0) -> Track:
        r"""The built-in closed handling course of about 2.4 km.

        Two hairpins (R 18 and 20 m), a 30 m chicane, fast sweepers (R 110-180 m)
        and straights, defined from curvature segments. The piecewise-constant
        curvature is smoothed by a periodic Gaussian (sigma 10 m), which keeps its
        integral at exactly ``2 pi``; two non-parallel straights are then lengthened
        so the course closes (position error below 1e-6 m). The road is 7-10 m wide.

        Args:
            step_m: Sampling step of the stored path.

        Returns:
            The course as a :class:`Track`.
        """
        lengths = np.array([seg[1] for seg in _HANDLING_LAYOUT], dtype=np.float64)
        for _ in range(8):
            x, y, kappa, _ = _integrate_layout(lengths, step_m)
            gap = np.array([x[-1] - x[0], y[-1] - y[0]])
            if np.hypot(*gap) < 1e-9:
                break
            lengths[list(_CLOSING_STRAIGHTS)] += np.linalg.solve(_closing_directions(), -gap)
        x, y, kappa, s = _integrate_layout(lengths, step_m)
        x, y, kappa, s = x[:-1], y[:-1], kappa[:-1], s[:-1]
        length = s[-1] + step_m
        width = 8.5 + 1.5 * np.sin(2 * np.pi * 3 * s / length + 0.7)
        return cls(x, y, kappa, 0.5 * width, 0.5 * width, name="handling_course")

    @classmethod
    def from_csv(
        cls,
        path: str | Path,
        step_m: float = 1.0,
        smoothing_m: float = 6.0,
        footprint: VehicleFootprint = VehicleFootprint(),
    ) -> Track:
        r"""Load a closed centreline in the race-track CSV format.

        The file has the columns ``x_m, y_m, w_tr_right_m, w_tr_left_m`` (the header
        may start with ``#``); the loop closes from the last point back to the first.
        Raw three-point curvature of such data is noisy, so the centreline is
        resampled at ``step_m``, smoothed by a periodic Gaussian of ``smoothing_m``
        (standard deviation) and resampled evenly again; its curvature is the
        wrapped heading change per step, so ``sum(kappa) * step`` is exactly ``2 pi``
        times the turning number. Gaussian smoothing pulls the line towards the
        inside of tight bends (by about ``R (1 - exp(-sigma^2 / 2 R^2))``, 1.1 m for
        a 15 m hairpin at the default 6 m); the road edges do not move, because the
        widths are re-derived for the smoothed line: the smoothed point's offset
        from the raw one along the raw normal is added to one side and taken from
        the other.

        Args:
            path: The CSV file.
            step_m: Sampling step of the stored path (m).
            smoothing_m: Standard deviation of the smoothing kernel (m).
            footprint: The vehicle's lateral clearance.

        Returns:
            The track.
        """
        raw = _read_centreline(Path(path))
        x, y, w_right, w_left = (raw[c].to_numpy(dtype=np.float64) for c in CSV_COLUMNS)
        if np.hypot(x[-1] - x[0], y[-1] - y[0]) <= 1e-9 * (1.0 + np.abs(np.r_[x, y]).max()):
            # exported loops often repeat their first point at the end; the format closes by itself
            warnings.warn(f"{path}: the last point repeats the first; it was dropped.", TrackWarning, stacklevel=2)
            x, y, w_right, w_left = x[:-1], y[:-1], w_right[:-1], w_left[:-1]
        s = cumulative_length(x, y)
        if not MIN_LENGTH_M <= s[-1] <= MAX_LENGTH_M:
            raise TrackError(
                f"{path}: the loop is {s[-1]:.4g} m long; a track must be {MIN_LENGTH_M:g} to "
                f"{MAX_LENGTH_M:g} m (are x_m, y_m in metres?)."
            )
        steps = np.diff(s)
        if steps[-1] > 5 * np.median(steps[:-1]) + 1e-9:
            raise TrackError(
                f"{path}: the line is open (the last point is {steps[-1]:.1f} m from the "
                f"first, the median spacing is {np.median(steps[:-1]):.1f} m); the format "
                "describes a closed loop."
            )
        if np.any(steps <= 0):
            raise TrackError(f"{path}: consecutive points coincide (row {int(np.argmin(steps)) + 1}).")
        crossing = first_self_crossing(x, y)
        if crossing is not None:
            raise TrackError(f"{path}: the centreline crosses itself (segments {crossing[0]} and {crossing[1]}).")
        n = max(MIN_POINTS, int(round(s[-1] / step_m)))
        xr, yr, wr, wl = resample_closed([x, y, w_right, w_left], s, s[-1], n)
        step = s[-1] / n
        xs = periodic_gaussian_smooth(xr, smoothing_m / step)
        ys = periodic_gaussian_smooth(yr, smoothing_m / step)
        psi_raw = np.arctan2(periodic_derivative(yr, step), periodic_derivative(xr, step))
        offset = -(xs - xr) * np.sin(psi_raw) + (ys - yr) * np.cos(psi_raw)
        # smoothing changes the spacing slightly: resample evenly before the curvature
        s_smooth = cumulative_length(xs, ys)
        xs, ys, wl, wr = resample_closed([xs, ys, wl - offset, wr + offset], s_smooth, s_smooth[-1], n)
        kappa = _heading_curvature(xs, ys)
        turns = int(round(float(np.sum(kappa)) * (s_smooth[-1] / n) / (2 * np.pi)))
        if abs(turns) != 1:
            raise TrackError(
                f"{path}: the centreline turns {turns} times around (a figure-eight, an "
                "out-and-back line or a loop traced more than once); a track is one simple loop."
            )
        area = 0.5 * abs(float(np.dot(xs, np.roll(ys, -1)) - np.dot(ys, np.roll(xs, -1))))
        if area < 1e-3 * s_smooth[-1] ** 2:
            raise TrackError(
                f"{path}: the centreline encloses almost no area ({area:.3g} m^2 for "
                f"{s_smooth[-1]:.0f} m): an out-and-back line, not a loop."
            )
        return cls(xs, ys, kappa, wl, wr, name=Path(path).stem, footprint=footprint)

    def to_csv(self, path: str | Path) -> None:
        r"""Write the path in the race-track CSV format read by :meth:`from_csv`."""
        table = pd.DataFrame({"x_m": self.x, "y_m": self.y, "w_tr_right_m": self.w_right, "w_tr_left_m": self.w_left})
        with open(path, "w") as f:
            f.write("# " + ",".join(CSV_COLUMNS) + "\n")
            table.to_csv(f, header=False, index=False, float_format="%.4f")


def _heading_curvature(x: Array, y: Array) -> Array:
    r"""Curvature at the vertices of a closed, equally spaced polyline.

    The turn at vertex ``i`` is the wrapped heading change between the segments into
    and out of it; the turns of a closed loop sum to exactly ``2 pi`` times its
    turning number, and so does ``sum(kappa) * step``.
    """
    dx, dy = np.diff(np.append(x, x[0])), np.diff(np.append(y, y[0]))
    heading = np.arctan2(dy, dx)
    turn = np.angle(np.exp(1j * (heading - np.roll(heading, 1))))
    step = np.hypot(dx, dy).sum() / x.size
    return turn / step


def _read_centreline(path: Path) -> pd.DataFrame:
    if not path.is_file():
        raise TrackError(f"track file not found: {path}")
    try:
        table = pd.read_csv(path, comment=None, skipinitialspace=True)
    except (pd.errors.ParserError, UnicodeDecodeError, pd.errors.EmptyDataError) as exc:
        raise TrackError(f"{path}: not a readable CSV file ({exc}).") from exc
    table.columns = [str(c).lstrip("#").strip() for c in table.columns]
    missing = [c for c in CSV_COLUMNS if c not in table.columns]
    if missing:
        raise TrackError(
            f"{path}: expected the columns {', '.join(CSV_COLUMNS)}; missing {', '.join(missing)} "
            f"(found {', '.join(map(str, table.columns))})."
        )
    table = table[list(CSV_COLUMNS)].apply(pd.to_numeric, errors="coerce")
    bad = table.isna().any(axis=1) | ~np.isfinite(table.to_numpy(dtype=np.float64)).all(axis=1)
    if bad.any():
        rows = [int(r) for r in np.flatnonzero(bad.to_numpy())[:10] + 1]
        raise TrackError(f"{path}: NaN, inf or non-numeric values in data row(s) {rows}.")
    if len(table) < MIN_POINTS:
        raise TrackError(f"{path}: {len(table)} points; at least {MIN_POINTS} are needed for a closed track.")
    if (table[["w_tr_right_m", "w_tr_left_m"]] <= 0).any().any():
        raise TrackError(f"{path}: road widths must be positive.")
    return table


# (kind, length or radius, angle in degrees); positive angles turn left.
_HANDLING_LAYOUT = [
    ("straight", 560.0, 0.0),
    ("arc", 20.0, 180.0),  # hairpin
    ("straight", 280.0, 0.0),
    ("arc", 180.0, -50.0),  # fast sweeper right
    ("arc", 110.0, 95.0),  # sweeper left
    ("arc", 30.0, 40.0),  # chicane
    ("arc", 30.0, -80.0),
    ("arc", 30.0, 40.0),
    ("straight", 300.0, 0.0),
    ("arc", 50.0, 70.0),
    ("arc", 80.0, -45.0),
    ("arc", 18.0, 165.0),  # hairpin
    ("straight", 360.0, 0.0),
    ("arc", 140.0, -55.0),
]
_CLOSING_STRAIGHTS = (0, 8)
_SMOOTHING_M = 10.0


def _segment_lengths(lengths: Array) -> list[tuple[float, float]]:
    r"""(arc length, curvature) of every layout segment; straights take ``lengths``."""
    out = []
    for (kind, size, angle), length in zip(_HANDLING_LAYOUT, lengths):
        if kind == "straight":
            out.append((float(length), 0.0))
        else:
            out.append((abs(math.radians(angle)) * size, math.copysign(1.0 / size, angle)))
    return out


def _closing_directions() -> Array:
    headings = []
    heading = 0.0
    for index, (_, _, angle) in enumerate(_HANDLING_LAYOUT):
        if index in _CLOSING_STRAIGHTS:
            headings.append(heading)
        heading += math.radians(angle)
    return np.array([[math.cos(h) for h in headings], [math.sin(h) for h in headings]])


def _integrate_layout(lengths: Array, step_m: float) -> tuple[Array, Array, Array, Array]:
    segments = _segment_lengths(lengths)
    total = sum(length for length, _ in segments)
    n = int(round(total / step_m))
    step = total / n
    # Cell averages of the piecewise-constant curvature: continuous in the segment
    # lengths (so the closing solve converges) and summing to exactly 2 pi.
    edges = np.cumsum([0.0] + [length for length, _ in segments])
    turning = np.cumsum([0.0] + [length * k for length, k in segments])
    kappa = np.diff(np.interp(np.arange(n + 1) * step, edges, turning)) / step
    kappa = periodic_gaussian_smooth(kappa, _SMOOTHING_M / step)
    psi = np.concatenate([[0.0], np.cumsum(kappa) * step])
    psi_mid = 0.5 * (psi[:-1] + psi[1:])
    x = np.concatenate([[0.0], np.cumsum(np.cos(psi_mid)) * step])
    y = np.concatenate([[0.0], np.cumsum(np.sin(psi_mid)) * step])
    s_all = np.arange(n + 1) * step
    return tuple(np.asarray(a, dtype=np.float64) for a in (x, y, np.append(kappa, kappa[0]), s_all))  # type: ignore[return-value]
