r"""Grid design and pair selection for the virtual decision maker's comparisons.

Step 3 of prior-knowledge-informed PBO [Theiner2025prior]_: the parameter box is
sampled on a grid, the virtual decision maker's utility is computed at every grid
point, and a small set of comparisons is carried over to the PBO data set. The paper
takes the ``3**n_p`` pairs with the largest utility difference.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import uuid
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from botorch_pkpbo.names import PAIR_STRATEGIES


class UtilityModel(Protocol):
    r"""Anything that scores thetas: ``utility(n x d array) -> n utilities``."""

    def utility(self, theta: npt.ArrayLike) -> float | npt.NDArray[np.float64]: ...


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


def select_pairs(utilities: npt.ArrayLike, n_pairs: int, strategy: str = "largest_difference") -> npt.NDArray[np.int64]:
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
    w_grid, lo_grid = np.meshgrid(winners, losers, indexing="ij")
    w, lo = w_grid.ravel(), lo_grid.ravel()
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
        raise ValueError(f"the spread strategy yields at most {u.size - gap} pairs for {u.size} points.")
    winner_ranks = np.unique(np.linspace(gap, u.size - 1, n_pairs).round().astype(int))
    pairs = np.stack([ranks[winner_ranks], ranks[winner_ranks - gap]], axis=1)
    return pairs.astype(np.int64)


class PriorDataWarning(UserWarning):
    r"""Prior data that is accepted but probably not what was meant."""


def _warn_about_utilities(utilities: np.ndarray, pairs: np.ndarray) -> None:
    r"""Warn where the pairs contradict the utilities given with them, or the utilities say nothing."""
    u = utilities.astype(float)
    against = np.flatnonzero(u[pairs[:, 0]] < u[pairs[:, 1]])
    if against.size:
        row = int(against[0])
        warnings.warn(
            f"{against.size} of {len(pairs)} prior pairs contradict the utilities given with them (pair {row}: "
            f"winner {int(pairs[row, 0])} has utility {u[pairs[row, 0]]:.6g}, loser {int(pairs[row, 1])} "
            f"{u[pairs[row, 1]]:.6g}); the comparisons are used as given, the utilities by the DM's best ride, "
            "piBO's belief and the utility prior.",
            PriorDataWarning,
            stacklevel=3,
        )
    finite = u[np.isfinite(u)]
    if finite.size == u.size and np.all(finite == finite[0]):
        warnings.warn(
            f"the prior utilities are all {finite[0]:.6g}: the DM's best ride, piBO's belief and the utility prior "
            "read them and learn nothing; give the utilities the comparisons came from.",
            PriorDataWarning,
            stacklevel=3,
        )


@dataclass
class PriorData:
    r"""The virtual decision maker's comparisons, ready for ``PriorInformedPairwiseGP``.

    Attributes:
        datapoints: ``n x d`` float64 tensor of the grid points used by a pair.
        comparisons: ``m x 2`` long tensor into ``datapoints``, winner first.
        grid: ``N x d`` array of all grid points.
        utilities: ``N`` virtual-DM utilities of the grid points.
        pairs: ``m x 2`` indices into ``grid``, winner first.
        utilities_estimated: True where the user gave comparisons alone and
            ``utilities`` were estimated from them (:meth:`from_comparisons`).
    """

    datapoints: Tensor
    comparisons: Tensor
    grid: npt.NDArray[np.float64]
    utilities: npt.NDArray[np.float64]
    pairs: npt.NDArray[np.int64]
    utilities_estimated: bool = False

    @property
    def simulated(self) -> Tensor:
        r"""An all-True mask over the comparisons."""
        return torch.ones(len(self.comparisons), dtype=torch.bool)

    def save(self, path: str | Path) -> None:
        r"""Write the grid, utilities and pairs to an ``.npz`` file, through a temporary
        file in the same folder, so a killed writer leaves the whole file or none."""
        path = Path(path)
        tmp = path.with_name(f"{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")
        with open(tmp, "wb") as stream:
            np.savez(
                stream,
                grid=self.grid,
                utilities=self.utilities,
                pairs=self.pairs,
                utilities_estimated=np.array(self.utilities_estimated),
            )
        os.replace(tmp, path)

    @classmethod
    def from_comparisons(cls, grid_points: npt.NDArray, pairs: npt.NDArray) -> PriorData:
        r"""The DM's comparisons without utilities: the grid's utilities are estimated
        from the comparisons, as the posterior mean of a preference GP of them alone
        (:func:`utilities_from_comparisons`), and ``utilities_estimated`` says so.
        Where a method reads the DM's utilities (its best ride, piBO's belief, the
        utility prior, the agreement check), it reads these.

        Raises:
            ValueError: As :meth:`from_pairs` for the grid and the pairs.
        """
        grid_points, pairs = np.asarray(grid_points), np.asarray(pairs)
        _check_prior_arrays(grid_points, np.zeros(len(grid_points)), pairs)
        utilities = utilities_from_comparisons(grid_points, pairs)
        with warnings.catch_warnings():  # a pair against the estimate is the fit's doing, not the user's
            warnings.simplefilter("ignore", PriorDataWarning)
            data = cls.from_pairs(grid_points, utilities, pairs)
        data.utilities_estimated = True
        return data

    @classmethod
    def from_pairs(cls, grid_points: npt.NDArray, utilities: npt.NDArray, pairs: npt.NDArray) -> PriorData:
        r"""Keep only the grid points used by a pair and re-index the comparisons.

        Warns:
            PriorDataWarning: If pairs put the lower utility first, or the utilities are
                all equal.

        Raises:
            ValueError: If the grid has NaN/inf points or is not ``N x d``, the
                utilities are not ``N`` values without NaN, or the pairs are empty,
                not integer ``m x 2`` indices into the grid, or compare a point with itself.
        """
        grid_points, utilities, pairs = (np.asarray(a) for a in (grid_points, utilities, pairs))
        _check_prior_arrays(grid_points, utilities, pairs)
        _warn_about_utilities(utilities, pairs)
        used, inverse = np.unique(pairs, return_inverse=True)
        return cls(
            datapoints=torch.as_tensor(grid_points[used], dtype=torch.float64),
            comparisons=torch.as_tensor(inverse.reshape(pairs.shape), dtype=torch.long),
            grid=np.asarray(grid_points),
            utilities=np.asarray(utilities),
            pairs=np.asarray(pairs),
        )

    @classmethod
    def load(cls, path: str | Path) -> PriorData:
        r"""Read what :meth:`save` wrote (no pickled objects are loaded).

        Raises:
            ValueError: If the file is not such an ``.npz`` file or its arrays are unusable.
        """
        try:
            data = np.load(path, allow_pickle=False)
        except (OSError, EOFError, ValueError) as exc:
            raise ValueError(f"{path} is not a prior data file (.npz written by PriorData.save).") from exc
        with data:
            missing = [k for k in ("grid", "utilities", "pairs") if k not in data.files]
            if missing:
                raise ValueError(f"{path} lacks the array(s) {missing} of a prior data file.")
            estimated = "utilities_estimated" in data.files and bool(data["utilities_estimated"])
            with warnings.catch_warnings():
                if estimated:  # estimated from the pairs: a pair against them is the fit's, not the user's
                    warnings.simplefilter("ignore", PriorDataWarning)
                loaded = cls.from_pairs(data["grid"], data["utilities"], data["pairs"])
            loaded.utilities_estimated = estimated
            return loaded


def utilities_from_comparisons(grid_points: npt.NDArray, pairs: npt.NDArray) -> npt.NDArray[np.float64]:
    r"""The posterior mean at every grid point of a preference GP of the comparisons
    alone (BoTorch's ``PairwiseGP`` model and fit, inputs normalized to the grid's box).

    Args:
        grid_points: ``N x d`` grid.
        pairs: ``m x 2`` indices into the grid, winner first.

    Returns:
        ``N`` utilities, higher for the points the comparisons prefer.
    """
    from botorch.fit import fit_gpytorch_mll
    from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood
    from botorch.models.transforms.input import Normalize

    from botorch_pkpbo.models import PriorInformedPairwiseGP
    from botorch_pkpbo.rng import isolated_rng

    points = torch.as_tensor(np.asarray(grid_points), dtype=torch.float64)
    used, inverse = np.unique(pairs, return_inverse=True)
    bounds = torch.stack([points.min(0).values, points.max(0).values])
    with isolated_rng(0):  # PairwiseGP's search draws from NumPy's generator: the same pairs, the same utilities
        model = PriorInformedPairwiseGP(
            points[used],
            torch.as_tensor(inverse.reshape(np.shape(pairs)), dtype=torch.long),
            input_transform=Normalize(points.shape[-1], bounds=bounds),
        )
        fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
    with torch.no_grad():
        mean = model.posterior(points).mean  # type: ignore[attr-defined]
        return mean.squeeze(-1).numpy().astype(np.float64)


def _check_prior_arrays(grid_points: np.ndarray, utilities: np.ndarray, pairs: np.ndarray) -> None:
    if grid_points.ndim != 2 or grid_points.shape[0] < 2:
        raise ValueError(f"prior grid must be N x d with N >= 2, got shape {grid_points.shape}.")
    if not np.issubdtype(grid_points.dtype, np.number) or not np.all(np.isfinite(grid_points)):
        raise ValueError("prior grid has NaN, inf or non-numeric points.")
    if utilities.shape != (grid_points.shape[0],) or np.isnan(utilities.astype(float)).any():
        raise ValueError(
            f"prior utilities must be {grid_points.shape[0]} numbers without NaN, got shape {utilities.shape}."
        )
    if pairs.ndim != 2 or pairs.shape[1] != 2 or pairs.shape[0] == 0:
        raise ValueError(f"prior pairs must be a non-empty m x 2 array, got shape {pairs.shape}.")
    if not np.issubdtype(pairs.dtype, np.integer):
        raise ValueError(f"prior pairs must be integer indices, got dtype {pairs.dtype}.")
    bad = (pairs < 0) | (pairs >= grid_points.shape[0])
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        raise ValueError(
            f"prior pair {row} = {pairs[row].tolist()} indexes outside the {grid_points.shape[0]} grid points."
        )
    same = pairs[:, 0] == pairs[:, 1]
    if same.any():
        row = int(np.flatnonzero(same)[0])
        raise ValueError(f"prior pair {row} compares grid point {int(pairs[row, 0])} with itself.")


def build_prior(
    decision_maker: UtilityModel,
    bounds: npt.ArrayLike,
    points_per_dim: int = 5,
    n_pairs: int | None = None,
    strategy: str = "largest_difference",
    cache_dir: str | Path | None = None,
    cache_key: str | None = None,
    progress: Callable[[Iterable[np.ndarray]], Iterable[np.ndarray]] | None = None,
) -> PriorData:
    r"""Grid, utilities and selected comparisons of a virtual decision maker.

    Args:
        decision_maker: Scores thetas (e.g. ``planner.drivers.decision_makers.VirtualDecisionMaker``,
            whose trajectories typically come from a bank built over the same grid).
        bounds: ``2 x d`` box of theta.
        points_per_dim: Grid points per dimension.
        n_pairs: Number of comparisons; ``3**d`` by default, as in the paper.
        strategy: Pair selection strategy (:func:`select_pairs`).
        cache_dir: If given, the result is cached there as ``.npz``.
        cache_key: Identifies the decision maker (its driver model and trajectory
            source) in the cache; required with ``cache_dir``.
        progress: Wraps the grid points as they are scored one by one (e.g.
            ``tqdm.tqdm``); ``None``: all at once.

    Returns:
        The prior data.
    """
    points = grid(bounds, points_per_dim)
    n_pairs = 3 ** points.shape[1] if n_pairs is None else n_pairs
    path = None
    if cache_dir is not None:
        if not cache_key:
            raise ValueError("cache_key is required with cache_dir: it identifies the decision maker.")
        spec = json.dumps([cache_key, np.asarray(bounds).tolist(), points_per_dim, n_pairs, strategy])
        path = Path(cache_dir) / f"prior-{hashlib.sha256(spec.encode()).hexdigest()[:16]}.npz"
        if path.exists():
            return PriorData.load(path)
    if progress is None:
        utilities = np.asarray(decision_maker.utility(points), dtype=np.float64)
    else:
        utilities = np.array([decision_maker.utility(point) for point in progress(points)], dtype=np.float64)
    data = PriorData.from_pairs(points, utilities, select_pairs(utilities, n_pairs, strategy))
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        data.save(path)
    return data
