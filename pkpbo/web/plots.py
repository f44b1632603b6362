r"""The engineer page's plots, drawn by matplotlib and served as SVG by ``pkpbo serve``.

Each plot takes the profiles the owner publishes (:func:`pkpbo.rides.ride_profile`:
``s_m``, ``v_kmh``, ``a_x_g``, ``a_y_g``) and returns SVG bytes with axes, units and a
legend. The g-g diagram has an equal scale and rings every 0.1 g.
"""

from __future__ import annotations

import io
import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.backends.backend_svg import FigureCanvasSVG
from matplotlib.figure import Figure
from matplotlib.patches import Circle

RING_STEP_G = 0.1
_DRAWING = threading.Lock()  # matplotlib's text layout caches are not thread-safe


@dataclass(frozen=True)
class Series:
    r"""One lap's profile to plot, with its legend label and line style."""

    label: str
    profile: dict[str, list[float]]
    color: str
    dashed: bool = False


def _svg(figure: Figure, tight: bool = True) -> bytes:
    FigureCanvasSVG(figure)
    stream = io.BytesIO()
    with rc_context({"svg.fonttype": "none"}):  # text as text: smaller, and readable by tests and screen readers
        figure.savefig(stream, format="svg", bbox_inches="tight" if tight else None)
    return stream.getvalue()


def _plot(
    size: tuple[float, float], series: Sequence[object], draw: Callable[[Axes], None], empty: str = "no ride yet"
) -> bytes:
    r"""``draw`` on the axes of a new figure as SVG, or ``empty`` without series."""
    with _DRAWING:
        figure = Figure(figsize=size)
        if not series:
            figure.text(0.5, 0.5, empty, ha="center", va="center", color="#666")
            return _svg(figure, tight=False)
        draw(figure.add_subplot())
        return _svg(figure)


def speed_plot(series: Sequence[Series], title: str) -> bytes:
    r"""Speed over the distance along the lap, one line per series."""

    def draw(axes: Axes) -> None:
        for s in series:
            axes.plot(
                s.profile["s_m"], s.profile["v_kmh"], color=s.color, lw=1.4, ls="--" if s.dashed else "-", label=s.label
            )
        axes.set(xlabel="distance along the lap s [m]", ylabel="speed [km/h]", title=title)
        axes.grid(alpha=0.3)
        axes.legend(loc="lower right", fontsize=8)

    return _plot((7.2, 3.0), series, draw)


def gg_plot(series: Sequence[Series], title: str) -> bytes:
    r"""Longitudinal against lateral acceleration in g, equal scale, rings every 0.1 g."""

    def draw(axes: Axes) -> None:
        reach = max([abs(v) for s in series for key in ("a_x_g", "a_y_g") for v in s.profile[key]] + [RING_STEP_G])
        rings = math.ceil(reach / RING_STEP_G)
        for k in range(1, rings + 1):
            radius = k * RING_STEP_G
            axes.add_patch(Circle((0.0, 0.0), radius, fill=False, color="#bbb", lw=0.6))
            axes.annotate(f"{radius:.1f} g", (radius * 0.707, radius * 0.707), fontsize=6, color="#888")
        for s in series:
            axes.scatter(s.profile["a_y_g"][::2], s.profile["a_x_g"][::2], s=3, color=s.color, label=s.label)
        limit = rings * RING_STEP_G * 1.05
        axes.set(
            xlim=(-limit, limit),
            ylim=(-limit, limit),
            aspect="equal",
            title=title,
            xlabel="lateral a_y [g]",
            ylabel="longitudinal a_x [g]",
        )
        axes.axhline(0, color="#ccc", lw=0.6)
        axes.axvline(0, color="#ccc", lw=0.6)
        axes.legend(loc="upper right", fontsize=7, markerscale=3)

    return _plot((3.6, 3.6), series, draw)


def recommendations_plot(
    recommended: Sequence[tuple[str, Sequence[float]]], bounds: Sequence[Sequence[float]]
) -> bytes:
    r"""Every passenger's recommended ``theta`` at a glance: one line per passenger across
    the cost weights' exponents (``w_i = 10^theta_i``), on the box ``bounds``.

    Args:
        recommended: ``(passenger, theta)`` of each passenger with a recommendation.
        bounds: ``2 x d`` lower and upper bounds of ``theta``.

    Returns:
        SVG bytes ("no recommendation yet" without passengers).
    """

    def draw(axes: Axes) -> None:
        dims = range(1, len(bounds[0]) + 1)
        for k, (passenger, theta) in enumerate(recommended):
            axes.plot(dims, theta, marker="o", ms=3, lw=1.2, color=f"C{k % 10}", label=passenger)
        axes.set(
            xticks=list(dims),
            xticklabels=[f"theta_{i}" for i in dims],
            ylim=(min(bounds[0]), max(bounds[1])),
            ylabel="recommended theta (w = 10^theta)",
            title="recommended style of each passenger",
        )
        axes.grid(alpha=0.3)
        axes.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)

    return _plot((7.2, 3.0), recommended, draw, empty="no recommendation yet")
