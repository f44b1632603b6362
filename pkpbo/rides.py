r"""What the passenger and the test engineer see of a ride: numbers, a PNG, CSV files,
and the planner of a session's rides."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from botorch_pkpbo.session import PreferenceSession, SessionError  # noqa: E402
from pkpbo.pipeline import PlannerSpec  # noqa: E402
from planner import LapPlanner, Limits, Track, Trajectory  # noqa: E402
from planner.ocp.plotting import gg_diagram, track_map, velocity_profile  # noqa: E402

G = 9.81  # m/s^2 per g
#: Typical (time-weighted RMS) total acceleration in g up to which a ride reads as
#: gentle, then moderate. On the built-in course the 5-D theta box spans about 0.03 g
#: (all weights 10) to 0.39 g (all weights 1e-3).
COMFORT_BANDS_G = (0.08, 0.18)


def session_planner(session: PreferenceSession) -> tuple[Track, LapPlanner]:
    r"""The track and the planner of a session's rides (its stored ``PlannerSpec``)."""
    meta = session.config["metadata"]
    # sessions made before the planner spec was nested stored its fields flat
    spec = PlannerSpec.from_dict(meta.get("planner", {k: meta[k] for k in ("track", "step_m") if k in meta}))
    track = spec.load_track()
    return track, spec.planner(track)


def comfort_hint(typical_g: float) -> str:
    r"""A passenger's word for a ride's typical acceleration (:data:`COMFORT_BANDS_G`)."""
    if typical_g <= COMFORT_BANDS_G[0]:
        return "gentle: you barely feel the car brake and turn"
    if typical_g <= COMFORT_BANDS_G[1]:
        return "moderate: noticeable braking and cornering"
    return "sporty: firm braking and cornering all lap"


def ride_summary(theta: np.ndarray, lap: Trajectory) -> dict[str, Any]:
    r"""A ride as a person reads it: theta, lap time, peak braking and cornering and the
    typical (RMS) total acceleration in g, and a comfort hint."""
    df, s = lap.df, lap.summary()
    typical = float(np.hypot(s["rms_a_x"], s["rms_a_y"]) / G)
    return {
        "theta": [float(t) for t in theta],
        "lap_time_s": round(lap.lap_time_s, 2),
        "peak_braking_g": round(float(max(0.0, -df.a_x.min()) / G), 3),
        "peak_cornering_g": round(float(np.abs(df.a_y).max() / G), 3),
        "typical_g": round(typical, 3),
        "comfort": comfort_hint(typical),
    }


def ride_profile(lap: Trajectory, points: int = 400) -> dict[str, list[float]]:
    r"""Speed (km/h) over ``s`` and the accelerations in g, thinned to about ``points`` rows."""
    df = lap.df.iloc[:: max(1, len(lap.df) // points)]
    return {
        "s_m": df.s.round(1).tolist(),
        "v_kmh": (df.v * 3.6).round(2).tolist(),
        "a_x_g": (df.a_x / G).round(3).tolist(),
        "a_y_g": (df.a_y / G).round(3).tolist(),
    }


def export_files(session: PreferenceSession) -> dict[str, bytes]:
    r"""``learned_theta.json`` and ``history.csv`` of a session (what ``session export`` writes)."""
    result: dict[str, Any] = {"answers": session.n_answers, "config": session.config}
    try:
        theta, value = session.best()
        result.update(theta=theta.tolist(), posterior_mean=value)
    except SessionError as exc:
        result.update(theta=None, note=str(exc))
    return {
        "learned_theta.json": json.dumps(result, indent=2).encode(),
        "history.csv": session.history().to_csv(index=False).encode(),
    }


def zip_files(files: dict[str, bytes]) -> bytes:
    r"""The files as one zip archive."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, content in files.items():
            archive.writestr(name, content)
    return buffer.getvalue()


def ride_report(name: str, theta: np.ndarray, lap: Trajectory) -> str:
    r"""One ride's theta, lap time and peak/RMS accelerations and jerks, as text."""
    s = lap.summary()
    return (
        f"ride {name}: theta = [{', '.join(f'{t:+.3f}' for t in theta)}]\n"
        f"  lap time {s['lap_time_s']:.1f} s | a_x peak {s['peak_abs_a_x']:.2f} rms {s['rms_a_x']:.2f} m/s^2 | "
        f"a_y peak {s['peak_abs_a_y']:.2f} rms {s['rms_a_y']:.2f} m/s^2 | "
        f"j_x peak {s['peak_abs_j_x']:.2f} rms {s['rms_j_x']:.2f} | "
        f"j_y peak {s['peak_abs_j_y']:.2f} rms {s['rms_j_y']:.2f} m/s^3"
    )


def write_pair(folder: Path, track: Track, laps: dict[str, Trajectory], limits: Limits = Limits()) -> Path:
    r"""``ride_a.csv``, ``ride_b.csv`` and ``pair.png`` (velocity, g-g, maps) in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, lap in laps.items():
        lap.to_csv(folder / f"ride_{name}.csv")
    fig, axes = plt.subplots(1, 4, figsize=(20, 4.5), gridspec_kw={"width_ratios": [2, 1, 1.3, 1.3]})
    names = list(laps)
    velocity_profile(axes[0], [laps[n] for n in names], labels=[f"ride {n}" for n in names])
    for n in names:
        gg_diagram(axes[1], [laps[n]], limits, label=f"ride {n}")
    axes[1].legend(fontsize="small")
    for ax, n in zip(axes[2:], names):
        track_map(ax, track, laps[n])
        ax.set_title(f"ride {n}: {laps[n].lap_time_s:.1f} s")
    fig.tight_layout()
    path = folder / "pair.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
