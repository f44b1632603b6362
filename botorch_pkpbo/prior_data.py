r"""Grid design and pair selection for the virtual decision maker's comparisons.

Step 3 of prior-knowledge-informed PBO [Theiner2025prior]_: the parameter box is
sampled on a grid, the virtual decision maker's utility is computed at every grid
point, and a small set of comparisons is carried over to the PBO data set. The paper
takes the ``3**n_p`` pairs with the largest utility difference.
"""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt

PAIR_STRATEGIES = ("largest_difference", "spread")


def grid(bounds: npt.ArrayLike, points_per_dim: int = 5) -> npt.NDArray[np.float64]:
    r"""Full factorial grid over a box.

    Args:
        bounds: A ``2 x d`` array, lower bounds in the first row, upper in the second.
        points_per_dim: Points per dimension (``>= 2``), evenly spaced, ends included.

    Returns:
        A ``points_per_dim**d x d`` array; the last dimension varies fastest.
    """
    bounds = np.asarray(bounds, dtype=np.float64)
    if bounds.ndim != 2 or bounds.shape[0] != 2:
        raise ValueError(f"bounds must be a 2 x d array, got shape {bounds.shape}.")
    if not np.all(np.isfinite(bounds)) or np.any(bounds[0] >= bounds[1]):
        raise ValueError("bounds must be finite with lower < upper in every dimension.")
    if points_per_dim < 2:
        raise ValueError(f"points_per_dim must be at least 2, got {points_per_dim}.")
    axes = [np.linspace(lo, hi, points_per_dim) for lo, hi in bounds.T]
    return np.array(list(itertools.product(*axes)), dtype=np.float64)


def select_pairs(
    utilities: npt.ArrayLike, n_pairs: int, strategy: str = "largest_difference"
) -> npt.NDArray[np.int64]:
    r"""Choose comparisons among grid points from their utilities.

    Strategies:

    * ``"largest_difference"`` (the paper's): the ``n_pairs`` distinct pairs with the
      largest utility difference. Only the ``n_pairs`` best points can be winners and
      only the ``n_pairs`` worst can be losers of such pairs, so the search runs over
      that ``n_pairs x n_pairs`` block instead of all ``N (N - 1) / 2`` pairs.
    * ``"spread"``: pairs whose winners are spread evenly over the utility ranks, each
      against the point a quarter of the ranks below it, so the comparisons inform the
      whole utility range rather than only its extremes.

    Args:
        utilities: ``N`` utilities of the grid points (finite; the worst utility may
            be ``-inf`` for failed planner solves).
        n_pairs: Number of pairs to return.
        strategy: One of ``PAIR_STRATEGIES``.

    Returns:
        An ``n_pairs x 2`` int64 array of indices into ``utilities``, winner first.
    """
    u = np.asarray(utilities, dtype=np.float64)
    if u.ndim != 1:
        raise ValueError(f"utilities must be one-dimensional, got shape {u.shape}.")
    if np.isnan(u).any() or np.isposinf(u).any():
        raise ValueError("utilities contain NaN or +inf.")
    n_max = u.size * (u.size - 1) // 2
    if not 1 <= n_pairs <= n_max:
        raise ValueError(f"n_pairs must lie in [1, {n_max}] for {u.size} points, got {n_pairs}.")
    if strategy == "largest_difference":
        return _largest_difference_pairs(u, n_pairs)
    if strategy == "spread":
        return _spread_pairs(u, n_pairs)
    raise ValueError(f"unknown strategy {strategy!r}; choose one of {PAIR_STRATEGIES}.")


def _largest_difference_pairs(u: npt.NDArray[np.float64], n_pairs: int) -> npt.NDArray[np.int64]:
    order = np.argsort(-u, kind="stable")
    k = min(n_pairs, u.size)
    winners, losers = order[:k], order[::-1][:k]
    w, lo = np.meshgrid(winners, losers, indexing="ij")
    w, lo = w.ravel(), lo.ravel()
    keep = u[w] > u[lo]
    if keep.sum() < n_pairs:
        # Not enough strict differences in the block (many ties): fall back to all pairs.
        w, lo = np.triu_indices(u.size, k=1)
        swap = u[w] < u[lo]
        w, lo = np.where(swap, lo, w), np.where(swap, w, lo)
        keep = np.ones(w.size, dtype=bool)
    w, lo = w[keep], lo[keep]
    diff = u[w] - u[lo]
    best = np.lexsort((lo, w, -diff))[:n_pairs]
    return np.stack([w[best], lo[best]], axis=1).astype(np.int64)


def _spread_pairs(u: npt.NDArray[np.float64], n_pairs: int) -> npt.NDArray[np.int64]:
    ranks = np.argsort(u, kind="stable")  # ascending
    gap = max(1, u.size // 4)
    if n_pairs > u.size - gap:
        raise ValueError(
            f"the spread strategy yields at most {u.size - gap} pairs for {u.size} points."
        )
    winner_ranks = np.unique(np.linspace(gap, u.size - 1, n_pairs).round().astype(int))
    pairs = np.stack([ranks[winner_ranks], ranks[winner_ranks - gap]], axis=1)
    return pairs.astype(np.int64)
