r"""Plane-curve helpers for closed centrelines: resampling, periodic smoothing, crossings."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


def cumulative_length(x: Array, y: Array, closed: bool = True) -> Array:
    r"""Arc length at every vertex (and, if ``closed``, at the return to the first).

    Args:
        x: ``n`` x coordinates.
        y: ``n`` y coordinates.
        closed: Append the closing segment.

    Returns:
        ``n + 1`` (closed) or ``n`` arc lengths starting at 0.
    """
    if closed:
        x, y = np.append(x, x[0]), np.append(y, y[0])
    return np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])


def resample_closed(values: list[Array], s: Array, length: float, n: int) -> list[Array]:
    r"""Periodic linear interpolation of vertex values onto ``n`` equal arc steps.

    Args:
        values: Arrays of ``len(s) - 1`` vertex values each.
        s: ``n_vertices + 1`` arc lengths from :func:`cumulative_length`.
        length: Loop length (``s[-1]``).
        n: Number of output points.

    Returns:
        The resampled arrays, each of length ``n``.
    """
    grid = np.arange(n) * (length / n)
    return [np.interp(grid, s, np.append(v, v[0])) for v in values]


def periodic_gaussian_smooth(values: Array, sigma_samples: float) -> Array:
    r"""Circular convolution with a Gaussian of ``sigma_samples`` (done in Fourier space)."""
    freqs = np.fft.rfftfreq(values.size)
    kernel = np.exp(-2.0 * (np.pi * freqs * sigma_samples) ** 2)
    return np.fft.irfft(np.fft.rfft(values) * kernel, n=values.size)


def periodic_derivative(values: Array, step: float) -> Array:
    r"""Spectral derivative of a periodic signal sampled at equal ``step``."""
    n = values.size
    wavenumbers = 2j * np.pi * np.fft.rfftfreq(n, d=step)
    if n % 2 == 0:
        wavenumbers[-1] = 0.0  # the Nyquist mode has no well-defined derivative
    return np.fft.irfft(np.fft.rfft(values) * wavenumbers, n=n)


def first_self_crossing(x: Array, y: Array) -> tuple[int, int] | None:
    r"""Indices of two non-adjacent segments of the closed polyline that cross.

    Args:
        x: ``n`` vertex x coordinates of a closed polyline.
        y: ``n`` vertex y coordinates.

    Returns:
        ``(i, j)`` with segment ``i`` (from vertex ``i`` to ``i + 1``) crossing segment
        ``j``, or ``None`` for a simple curve.
    """
    p = np.stack([x, y], axis=1)
    q = np.roll(p, -1, axis=0)
    n = len(p)
    for i in range(n):
        j = np.arange(i + 2, n)
        if i == 0:
            j = j[j != n - 1]  # the last segment is adjacent to the first
        if j.size == 0:
            continue
        hit = _segments_cross(p[i], q[i], p[j], q[j])
        if hit.any():
            return i, int(j[hit][0])
    return None


def _segments_cross(a: Array, b: Array, c: Array, d: Array) -> npt.NDArray[np.bool_]:
    def orient(p, q, r):
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])

    o1, o2 = orient(a, b, c), orient(a, b, d)
    o3, o4 = orient(c, d, a), orient(c, d, b)
    return (o1 * o2 < 0) & (o3 * o4 < 0)
