r"""What the test engineer sees of a pair of rides: numbers, a PNG and CSV files."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from planner import Limits, Track, Trajectory  # noqa: E402
from planner.plotting import gg_diagram, track_map, velocity_profile  # noqa: E402


def ride_report(name: str, theta: np.ndarray, lap: Trajectory) -> str:
    r"""One ride's theta, lap time and peak/RMS accelerations and jerks, as text."""
    s = lap.summary()
    return (
        f"ride {name}: theta = [{', '.join(f'{t:+.3f}' for t in theta)}]\n"
        f"  lap time {s['lap_time_s']:.1f} s | a_x peak {s['peak_abs_a_x']:.2f} rms {s['rms_a_x']:.2f} m/s^2 | "
        f"a_y peak {s['peak_abs_a_y']:.2f} rms {s['rms_a_y']:.2f} m/s^2 | "
        f"j_x peak {s['peak_abs_j_x']:.2f} rms {s['rms_j_x']:.2f} | j_y peak {s['peak_abs_j_y']:.2f} rms {s['rms_j_y']:.2f} m/s^3"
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
