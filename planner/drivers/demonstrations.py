r"""Synthetic human demonstration laps (for when no recordings exist).

**These laps are synthetic.** The paper's driver models are fitted to 22 recorded laps
of five driving styles on a 2.4 km handling track [Theiner2025prior]_; those
recordings are not public. This module generates laps from published descriptions
of human speed choice instead, so the whole pipeline can run:

* **Line.** Humans do not drive the centreline. Each style drives a smoothed
  minimum-curvature line within a style-dependent share of the usable road width
  (a bounded linear least-squares problem on the offset ``d(s)``).
* **Cornering speed.** The lateral acceleration a driver accepts falls with speed,
  roughly linearly (Reymond et al., 2001, *Role of lateral acceleration in curve
  driving*, Human Factors 43(3)): ``a_y,lim(v) = a_lat0 - a_lat_slope * v``; the
  quasi-steady cornering speed solves ``v^2 |kappa_line| = a_y,lim(v)``.
* **Combined accelerations.** Normal drivers keep their combined accelerations in a
  diamond-shaped region of the g-g plane, quicker drivers closer to an ellipse
  (Bosetti, Da Lio and Saroldi, 2014, *On the human control of vehicles: an
  experimental study of acceleration*, Eur. Transp. Res. Rev. 6): the available
  longitudinal acceleration is ``a_lim (1 - (|a_y| / a_y,lim)^p)^(1/p)`` with
  ``p = 1`` (diamond) to ``p = 2`` (ellipse).
* **Longitudinal limits.** Style-dependent acceleration and braking limits and a
  preferred top speed; forward-backward integration around the closed loop.
* **Variation.** Laps differ smoothly (correlation length about 40 m), more in
  braking and turn-in zones, where the speed changes fastest.

The parameter values of :data:`STYLES` are of the magnitudes those studies report for
comfortable and for quick driving; they are not fitted to any recording.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
import numpy.typing as npt
import pandas as pd
from scipy import sparse

from planner.drivers.laps import OPTIONAL, REQUIRED, validate_laps
from planner.geometry import periodic_gaussian_smooth
from planner.track import Track

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class DrivingStyle:
    r"""Parameters of one synthetic driving style.

    Attributes:
        name: Style name.
        kind: ``"comfortable"`` or ``"quick"``.
        a_lat0: Accepted lateral acceleration extrapolated to standstill (m/s^2).
        a_lat_slope: Its decrease per m/s of speed (1/s).
        a_accel: Longitudinal acceleration limit (m/s^2).
        a_brake: Braking limit (m/s^2).
        v_top: Preferred top speed (m/s).
        envelope_exponent: ``p`` of the combined-acceleration envelope (1 diamond, 2 ellipse).
        line_share: Share of the usable half-widths the driver's line may use.
        variation: Lap-to-lap relative speed variation (standard deviation).
        laps: Number of laps of this style in the default data set.
    """

    name: str
    kind: str
    a_lat0: float
    a_lat_slope: float
    a_accel: float
    a_brake: float
    v_top: float
    envelope_exponent: float
    line_share: float
    variation: float
    laps: int


#: Five styles, three comfortable and two quick; 22 laps in all, as in the paper.
STYLES: dict[str, DrivingStyle] = {
    style.name: style
    for style in (
        DrivingStyle("relaxed", "comfortable", 3.8, 0.07, 1.3, 1.8, 22.0, 1.0, 0.30, 0.030, 5),
        DrivingStyle("smooth", "comfortable", 4.4, 0.08, 1.7, 2.4, 25.0, 1.15, 0.45, 0.025, 4),
        DrivingStyle("brisk", "comfortable", 5.2, 0.09, 2.1, 3.0, 28.0, 1.3, 0.55, 0.025, 5),
        DrivingStyle("sporty", "quick", 6.2, 0.08, 2.8, 3.8, 32.0, 1.6, 0.75, 0.020, 4),
        DrivingStyle("racing", "quick", 7.2, 0.07, 3.4, 4.6, 35.0, 1.9, 0.90, 0.020, 4),
    )
}


#: Relative standard deviation of each parameter between two people of one style
#: (:func:`individual_style`): about a third of the step between neighbouring styles in
#: :data:`STYLES`' accelerations, so an individual stays nearer its own style than the next.
INDIVIDUAL_SPREAD: dict[str, float] = {
    "a_lat0": 0.05,
    "a_lat_slope": 0.10,
    "a_accel": 0.06,
    "a_brake": 0.06,
    "v_top": 0.04,
    "envelope_exponent": 0.04,
    "line_share": 0.08,
}


def individual_style(name: str, individual: int, seed: int = 0) -> DrivingStyle:
    r"""One person of a driving style: the style's parameters, each jittered.

    Each parameter of :data:`INDIVIDUAL_SPREAD` is multiplied by a log-normal factor
    of that relative spread (clipped to two spreads); the envelope exponent stays in
    ``[1, 2]`` and the line share in ``(0, 1]``. The person is a function of
    ``(name, individual, seed)`` alone.

    Args:
        name: A style of :data:`STYLES`.
        individual: Which person of the style (``>= 0``).
        seed: Seed of the population.

    Returns:
        The person's style; its ``name`` is the style's, so laps of it fit a driver
        model of that style.
    """
    if name not in STYLES:
        raise ValueError(f"unknown style {name!r}; choose from {list(STYLES)}.")
    if individual < 0:
        raise ValueError(f"individual must be >= 0, got {individual}.")
    rng = np.random.default_rng([seed, list(STYLES).index(name), individual, 0x5EED])
    style = STYLES[name]
    factors = {
        field: float(np.exp(spread * np.clip(rng.standard_normal(), -2.0, 2.0)))
        for field, spread in INDIVIDUAL_SPREAD.items()
    }
    values = {field: getattr(style, field) * factor for field, factor in factors.items()}
    values["envelope_exponent"] = float(np.clip(values["envelope_exponent"], 1.0, 2.0))
    values["line_share"] = float(np.clip(values["line_share"], 0.05, 1.0))
    return replace(style, **values)


def driving_line(track: Track, share: float, s: Array) -> tuple[Array, Array]:
    r"""A smoothed minimum-curvature line within ``share`` of the usable width.

    Minimizes ``sum (kappa_ref + d'')^2`` (the linearized curvature of the offset
    line) over the lateral offsets ``d`` at the equally spaced, periodic ``s``.

    Args:
        track: The track.
        share: Share of the usable half-widths the line may use (0 to 1).
        s: Equally spaced positions over one lap.

    Returns:
        ``(d, kappa_line)`` at ``s``.
    """
    n, h = s.size, track.length_m / s.size
    kappa_ref = track.kappa_ref(s)
    d_min, d_max = track.d_bounds(s)
    second_diff = sparse.diags([1.0, -2.0, 1.0], [-1, 0, 1], shape=(n, n), format="lil")
    second_diff[0, n - 1] = second_diff[n - 1, 0] = 1.0
    A = second_diff.tocsr() / h**2
    d = periodic_gaussian_smooth(_bounded_least_squares(A, -kappa_ref, share * d_min, share * d_max), 10.0 / h)
    kappa_line = kappa_ref + A @ d
    return d, periodic_gaussian_smooth(kappa_line, 5.0 / h)


def _bounded_least_squares(A: sparse.csr_matrix, b: Array, lower: Array, upper: Array) -> Array:
    r"""``argmin ||A x - b||^2`` s.t. ``lower <= x <= upper``, as a sparse QP (CasADi's qrqp)."""
    H = (A.T @ A).tocsc()
    H.sort_indices()
    hessian = ca.DM(ca.Sparsity(H.shape[0], H.shape[1], H.indptr.tolist(), H.indices.tolist()), H.data.tolist())
    qp = ca.conic("line", "qrqp", {"h": hessian.sparsity()}, {"print_iter": False, "print_header": False})
    result = qp(h=hessian, g=-(A.T @ b), lbx=lower, ubx=upper)
    if not qp.stats()["success"]:
        raise RuntimeError(f"driving-line QP failed: {qp.stats()['return_status']}")
    return np.asarray(result["x"]).ravel()


def speed_profile(style: DrivingStyle, kappa: Array, ds: Array) -> Array:
    r"""Quasi-steady speed over one closed lap (forward-backward integration).

    Args:
        style: The driving style.
        kappa: Curvature of the driven line at each point.
        ds: Distance driven from each point to the next (m).

    Returns:
        Speeds (m/s).
    """
    k = np.maximum(np.abs(kappa), 1e-9)
    bend = (-style.a_lat_slope + np.sqrt(style.a_lat_slope**2 + 4 * k * style.a_lat0)) / (2 * k)
    v = np.minimum(bend, style.v_top)
    n = v.size

    def available(limit: float, speed: float, i: int) -> float:
        lateral = np.clip(speed**2 * k[i] / max(style.a_lat0 - style.a_lat_slope * speed, 0.3), 0, 1)
        p = style.envelope_exponent
        return limit * (1 - lateral**p) ** (1 / p)

    for i in range(2 * n):  # accelerating
        prev = (i - 1) % n
        reach = np.sqrt(v[prev] ** 2 + 2 * available(style.a_accel, v[prev], prev) * ds[prev])
        v[i % n] = min(v[i % n], reach)
    for i in range(2 * n - 1, -1, -1):  # braking
        nxt = (i + 1) % n
        reach = np.sqrt(v[nxt] ** 2 + 2 * available(style.a_brake, v[nxt], nxt) * ds[i % n])
        v[i % n] = min(v[i % n], reach)
    return v


def synthetic_laps(
    track: Track,
    styles: list[str | DrivingStyle] | None = None,
    laps_per_style: int | None = None,
    seed: int | Sequence[int] = 0,
    step_m: float = 5.0,
) -> pd.DataFrame:
    r"""Generate synthetic demonstration laps (see the module docstring).

    Args:
        track: The track.
        styles: Style names (keys of :data:`STYLES`) or styles (e.g. an
            :func:`individual_style`); all five of :data:`STYLES` by default.
        laps_per_style: Laps per style; by default each style's ``laps`` (22 in all).
        seed: Seed of the lap-to-lap variation (an int or a sequence of ints, as NumPy's).
        step_m: Spacing of the shared ``s`` grid (m).

    Returns:
        A tidy table with columns ``lap, style, s, v, a_x, a_y, d``, one row per lap
        and grid point; ``attrs`` holds ``length_m`` and ``synthetic=True``.
    """
    chosen = list(STYLES) if styles is None else list(styles)
    unknown = [name for name in chosen if isinstance(name, str) and name not in STYLES]
    if unknown:
        raise ValueError(f"unknown style(s) {unknown}; choose from {list(STYLES)}.")
    rng = np.random.default_rng(seed)
    n = int(round(track.length_m / step_m))
    h = track.length_m / n
    s = np.asarray(np.arange(n) * h, dtype=np.float64)
    frames, lap_id = [], 0
    for choice in chosen:
        style = STYLES[choice] if isinstance(choice, str) else choice
        d, kappa = driving_line(track, style.line_share, s)
        ds = h * (1 - track.kappa_ref(s) * d)
        v_nominal = speed_profile(style, kappa, ds)
        zone = np.abs(np.gradient(v_nominal, h))
        zone = periodic_gaussian_smooth(zone / zone.max(), 15.0 / h)
        sigma = style.variation * (0.5 + 1.5 * zone / zone.max())
        for _ in range(style.laps if laps_per_style is None else laps_per_style):
            field = periodic_gaussian_smooth(rng.standard_normal(n), 40.0 / h)
            field /= field.std()
            v = v_nominal * np.exp(sigma * field + 0.01 * rng.standard_normal())
            d_lap = d + 0.15 * periodic_gaussian_smooth(rng.standard_normal(n), 60.0 / h) * np.sqrt(60.0 / h)
            columns = {
                "lap": lap_id,
                "style": style.name,
                "s": s,
                "v": v,
                "a_x": v * np.gradient(v, h, edge_order=2),
                "a_y": v**2 * kappa,
                "d": d_lap,
            }
            frames.append(pd.DataFrame({c: columns[c] for c in (*REQUIRED, *OPTIONAL)}))  # the laps table
            lap_id += 1
    laps = validate_laps(pd.concat(frames, ignore_index=True))
    laps.attrs.update(length_m=track.length_m, synthetic=True)
    return laps
