r"""Plots of planned laps: velocity over ``s``, g-g diagram, track map coloured by speed."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")  # plots are written to files; no display is needed
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from planner.ocp.limits import Limits  # noqa: E402
from planner.ocp.trajectory import Trajectory  # noqa: E402
from planner.track import Track  # noqa: E402


def velocity_profile(ax: Axes, laps: Sequence[Trajectory], labels: Sequence[str] | None = None, **style) -> Axes:
    r"""Speed over path position for each lap."""
    for i, lap in enumerate(laps):
        label = labels[i] if labels is not None else None
        ax.plot(lap.df.s, lap.df.v * 3.6, label=label, **style)
    ax.set_xlabel("path position s [m]")
    ax.set_ylabel("speed v [km/h]")
    if labels is not None:
        ax.legend(fontsize="small")
    return ax


def gg_diagram(ax: Axes, laps: Sequence[Trajectory], limits: Limits = Limits(), **style) -> Axes:
    r"""Normalized ``a_y / a_y,max`` vs ``a_x / a_x,max`` with the friction ellipse."""
    for lap in laps:
        ax.scatter(lap.df.a_y / limits.a_y_max, lap.df.a_x / limits.a_x_max, s=style.pop("s", 4), **style)
    angle = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(angle), np.sin(angle), color="0.5", linewidth=0.8)
    ax.set_xlabel(r"$a_y / a_{y,\max}$")
    ax.set_ylabel(r"$a_x / a_{x,\max}$")
    ax.set_aspect("equal")
    return ax


def track_map(ax: Axes, track: Track, lap: Trajectory | None = None) -> Axes:
    r"""The road (edges in grey) and, if given, the lap's line coloured by speed."""
    s = np.append(track.s, track.length_m)
    right, left = track.widths(s)
    for edge in (-right, left):
        ax.plot(*track.xy(s, edge), color="0.6", linewidth=0.8)
    if lap is not None:
        x, y = track.xy(lap.df.s.to_numpy(), lap.df.d.to_numpy())
        points = np.stack([x, y], axis=1)
        segments = np.stack([points, np.roll(points, -1, axis=0)], axis=1)
        lines = LineCollection(list(segments), array=lap.df.v.to_numpy() * 3.6, cmap="viridis", linewidth=2)
        ax.add_collection(lines)
        plt.colorbar(lines, ax=ax, label="speed [km/h]")
    else:
        ax.plot(track.x, track.y, color="k", linewidth=0.8, linestyle="--")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return ax
