r"""Recorded demonstration laps: loading, validation and resampling onto a grid.

A laps table has one row per lap and path position, with columns ``lap, style, s, v``
and optionally ``a_x, a_y, d`` (SI units). Step 1 of [Theiner2025prior]_ fits the
driver model to such laps, sampled at common path positions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd

REQUIRED = ("lap", "style", "s", "v")
OPTIONAL = ("a_x", "a_y", "d")
#: Highest plausible speed of a recorded lap (m/s, 360 km/h): above it the unit is wrong.
V_PLAUSIBLE_MAX = 100.0
#: Share of the track a lap must cover, and points it must have, to describe a lap.
MIN_COVERAGE, MIN_POINTS = 0.8, 10


class LapDataError(ValueError):
    r"""A laps table that cannot be used, with the reason."""


def validate_laps(laps: pd.DataFrame) -> pd.DataFrame:
    r"""Raise :class:`LapDataError` unless ``laps`` is a usable laps table.

    Checks: the required columns, numeric finite values, positive speeds and strictly
    increasing ``s`` within every lap.

    Args:
        laps: The table.

    Returns:
        The table, sorted by ``lap`` and ``s``.
    """
    missing = [c for c in REQUIRED if c not in laps.columns]
    if missing:
        raise LapDataError(f"laps table lacks column(s) {missing}; it needs {list(REQUIRED)}.")
    if laps.empty:
        raise LapDataError("laps table has no rows.")
    if laps["lap"].isna().any():
        raise LapDataError(f"laps table has rows without a lap id (row {int(np.flatnonzero(laps['lap'].isna())[0])}).")
    numeric = [c for c in ("s", "v", *OPTIONAL) if c in laps.columns]
    values = laps[numeric].apply(pd.to_numeric, errors="coerce")
    bad = values.isna().any(axis=1) | ~np.isfinite(values.to_numpy(dtype=float)).all(axis=1)
    if bad.any():
        rows = np.flatnonzero(bad.to_numpy())[:10].tolist()  # plain ints: NumPy 2 prints np.int64(6)
        raise LapDataError(f"laps table has NaN, inf or non-numeric values in row(s) {rows}.")
    if (values.v <= 0).any():
        row = int(np.flatnonzero((values.v <= 0).to_numpy())[0])
        raise LapDataError(f"speeds must be positive; row {row} has v = {values.v.iloc[row]}.")
    if (values.v > V_PLAUSIBLE_MAX).any():
        row = int(np.flatnonzero((values.v > V_PLAUSIBLE_MAX).to_numpy())[0])
        raise LapDataError(
            f"row {row} has v = {values.v.iloc[row]:g} m/s (> {V_PLAUSIBLE_MAX:g} m/s); speeds must be in m/s."
        )
    for lap, group in laps.assign(**values).groupby("lap", sort=False):
        if len(group) < 2 or not np.all(np.diff(group.s.to_numpy()) > 0):
            raise LapDataError(f"lap {lap}: s must increase strictly within a lap.")
        if group["style"].nunique() != 1:
            raise LapDataError(f"lap {lap} mixes styles {sorted(group['style'].unique())}.")
    out = laps.assign(**values).sort_values(["lap", "s"], kind="stable").reset_index(drop=True)
    out.attrs.update(laps.attrs)
    return out


def load_laps(path: str | Path, s_grid: npt.ArrayLike | None = None, length_m: float | None = None) -> pd.DataFrame:
    r"""Read a CSV or Parquet laps file, validate it and optionally resample it.

    Args:
        path: A ``.csv`` or ``.parquet`` file.
        s_grid: Path positions to resample every lap onto (e.g. the track's grid).
        length_m: Length of the closed loop; with ``s_grid``, laps are interpolated
            periodically (a lap's end joins its start).

    Returns:
        The validated (and resampled) table; ``attrs["length_m"]`` is set if given.
    """
    path = Path(path)
    if not path.is_file():
        raise LapDataError(f"laps file not found: {path}")
    if path.suffix.lower() == ".parquet":
        laps = pd.read_parquet(path)
    elif path.suffix.lower() == ".csv":
        laps = pd.read_csv(path)
    else:
        raise LapDataError(f"{path}: laps files must be .csv or .parquet.")
    laps = validate_laps(laps)
    if length_m is not None:
        check_laps_on_track(laps, length_m)
        laps.attrs["length_m"] = float(length_m)
    return laps if s_grid is None else resample_laps(laps, s_grid, length_m)


def check_laps_on_track(laps: pd.DataFrame, length_m: float) -> None:
    r"""Raise :class:`LapDataError` unless every lap lies on a track of ``length_m``.

    Every lap's ``s`` must lie in ``[0, length_m]`` (metres along the track), cover at
    least :data:`MIN_COVERAGE` of it, and have at least :data:`MIN_POINTS` points.

    Args:
        laps: A validated laps table.
        length_m: The track's length (m).
    """
    for lap, group in laps.groupby("lap", sort=False):
        s = group.s.to_numpy()
        if len(s) < MIN_POINTS:
            raise LapDataError(f"lap {lap} has {len(s)} points; a lap needs at least {MIN_POINTS}.")
        if s.min() < 0 or s.max() > length_m * (1 + 1e-6):
            raise LapDataError(
                f"lap {lap}: s runs from {s.min():g} to {s.max():g} m but the track is "
                f"{length_m:.1f} m long (s must be metres along the track, from 0)."
            )
        if s.max() - s.min() < MIN_COVERAGE * length_m:
            raise LapDataError(
                f"lap {lap} covers {s.max() - s.min():.1f} m of the {length_m:.1f} m track "
                f"(< {MIN_COVERAGE:.0%}): not a whole lap, or s is not in metres."
            )


def resample_laps(laps: pd.DataFrame, s_grid: npt.ArrayLike, length_m: float | None = None) -> pd.DataFrame:
    r"""Interpolate every lap's numeric columns onto ``s_grid``.

    Args:
        laps: A validated laps table.
        s_grid: Target path positions.
        length_m: Loop length for periodic interpolation; ``None`` interpolates
            linearly within each lap's own range (values are held at the ends).

    Returns:
        A laps table on ``s_grid`` (every lap has ``len(s_grid)`` rows).
    """
    s_grid = np.asarray(s_grid, dtype=np.float64)
    columns = [c for c in ("v", *OPTIONAL) if c in laps.columns]
    frames = []
    for lap, group in laps.groupby("lap", sort=False):
        s = group.s.to_numpy()
        row = {"lap": lap, "style": group["style"].iloc[0], "s": s_grid}
        for column in columns:
            values = group[column].to_numpy()
            if length_m is None:
                row[column] = np.interp(s_grid, s, values)
            else:
                row[column] = np.interp(np.mod(s_grid, length_m), s, values, period=length_m)
        frames.append(pd.DataFrame(row))
    out = pd.concat(frames, ignore_index=True)
    out.attrs.update(laps.attrs)
    if length_m is not None:
        out.attrs["length_m"] = float(length_m)
    return out
