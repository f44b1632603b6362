r"""Everything a simulation study needs before the first query (cached on disk).

Track, synthetic demonstration laps, the passenger's and the virtual DM's driver
models, the trajectory bank over the grid, the prior comparisons, the best achievable
utility of the passenger and the "uncomfortable" threshold.
"""

from __future__ import annotations

import hashlib
import json
import os
from concurrent.futures import Executor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd
from scipy.optimize import minimize

from botorch_pkpbo.prior_data import PriorData, select_pairs
from botorch_pkpbo.settings import PBOSettings
from pkpbo.pipeline import DEFAULT_CACHE, PlannerSpec, ThetaSpace, check_styles, grid_bank, virtual_decision_maker
from planner import PlannerSettings, Track
from planner.bank import TrajectoryBank, temporary_beside
from planner.drivers.decision_makers import SimulatedPassenger, VirtualDecisionMaker, calibrated_noise_std
from planner.drivers.demonstrations import synthetic_laps
from planner.drivers.driver_model import DriverModel

Array = npt.NDArray[np.float64]
NOISE_LEVELS = ("none", "noisy")


@dataclass
class StudyConfig:
    r"""One passenger, one virtual DM and the loop settings (JSON-serializable)."""

    passenger_style: str = "brisk"
    dm_styles: list[str] = field(default_factory=lambda: ["relaxed", "smooth", "sporty", "racing"])
    track: str | None = None  # centreline CSV; None = built-in handling course
    step_m: float = 5.0
    points_per_dim: int = 5
    free_dims: list[int] = field(default_factory=lambda: [0, 1, 2, 3, 4])
    fixed_theta: float = -1.5  # value of the dimensions that are not free
    iterations: int = 50
    trials: int = 5
    pair_strategy: str = "largest_difference"
    noise: str = "none"  # "none" or "noisy" (calibrated_noise_std with wrong_answer_rate)
    wrong_answer_rate: float = 0.2
    refine_starts: int = 8
    refine_evaluations: int = 300
    num_restarts: int = 8
    raw_samples: int = 256
    seed: int = 0

    def key(self, *fields: str) -> str:
        values = asdict(self) if not fields else {f: getattr(self, f) for f in fields}
        return hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()[:12]

    @property
    def planner_spec(self) -> PlannerSpec:
        r"""The planner configuration of the study."""
        return PlannerSpec(self.track, PlannerSettings(step_m=self.step_m))

    def pbo_settings(self, trial: int, preset: str, **overrides: object) -> PBOSettings:
        r"""The loop settings of one trial of a named method (``overrides``: PBOSettings fields)."""
        return PBOSettings.for_method(
            preset,
            self.space.bounds,
            seed=1000 * self.seed + trial,
            num_restarts=self.num_restarts,
            raw_samples=self.raw_samples,
            **overrides,
        )

    @property
    def space(self) -> ThetaSpace:
        r"""The PBO space."""
        return ThetaSpace(self.free_dims, self.fixed_theta)


@dataclass
class StudySetup:
    r"""Everything a study's runs need (see :func:`build_setup`)."""

    config: StudyConfig
    track: Track
    space: ThetaSpace
    bank: TrajectoryBank
    laps: pd.DataFrame
    passenger_model: DriverModel
    dm_model: DriverModel
    passenger: SimulatedPassenger
    virtual_dm: VirtualDecisionMaker
    prior: PriorData
    grid_utilities: Array  # the passenger's utilities of the grid points
    best_utility: float
    uncomfortable_threshold: float

    def trajectory(self, theta: Array):
        r"""The bank's lap of a point of the PBO space."""
        return self.bank.trajectory(self.space.full(theta))

    def regret(self, utility: Array) -> Array:
        r"""Regret of utilities against the best achievable one (never negative)."""
        return np.maximum(self.best_utility - np.asarray(utility), 0.0)


def build_setup(
    config: StudyConfig, workers: int | None = None, cache: Path = DEFAULT_CACHE, executor: Executor | None = None
) -> StudySetup:
    r"""Build (or load from ``cache``) everything but the PBO runs.

    The trajectory bank is built on ``executor`` (e.g. a Dask cluster's), or else on a
    local pool of ``workers`` processes.
    """
    check_styles([config.passenger_style, *config.dm_styles])
    spec, space = config.planner_spec, config.space
    track = spec.load_track()
    laps = synthetic_laps(track, seed=config.seed)
    passenger_model = DriverModel.fit(laps, styles=[config.passenger_style])
    dm_model = DriverModel.fit(laps, styles=config.dm_styles)
    bank, points = grid_bank(spec, space, config.points_per_dim, cache, workers=workers, executor=executor, track=track)
    probe = virtual_decision_maker(passenger_model, bank, space)
    fn = probe.trajectory_fn
    # the bank's key too: utilities of laps solved with other planner choices are kept apart
    grid_key = config.key("track", "step_m", "points_per_dim", "free_dims", "fixed_theta", "seed") + "-" + bank.key
    grid_u = cached_utilities(probe, points, cache / f"grid_u-{config.passenger_style}-{grid_key}.npy")
    worst = float(np.min(grid_u[np.isfinite(grid_u)]))
    if config.noise not in NOISE_LEVELS:
        raise ValueError(f"noise must be one of {NOISE_LEVELS}, got {config.noise!r}.")
    noise_std = (
        0.0
        if config.noise == "none"
        else calibrated_noise_std(
            np.where(np.isfinite(grid_u), grid_u, worst), config.points_per_dim, config.wrong_answer_rate
        )
    )
    passenger = SimulatedPassenger(passenger_model, fn, noise_std=noise_std, seed=config.seed, failed_utility=worst)
    dm = virtual_decision_maker(dm_model, bank, space)
    dm_u = cached_utilities(dm, points, cache / f"grid_u-{'+'.join(sorted(config.dm_styles))}-{grid_key}.npy")
    dm.failed_utility = float(np.min(dm_u[np.isfinite(dm_u)]))
    dm_u = np.where(np.isfinite(dm_u), dm_u, dm.failed_utility)
    n_pairs = 3 ** len(space.free)
    prior = PriorData.from_pairs(points, dm_u, select_pairs(dm_u, n_pairs, config.pair_strategy))
    best = best_achievable_utility(
        config, space, points, np.where(np.isfinite(grid_u), grid_u, worst), passenger, cache, bank.key
    )
    threshold = best - float(np.median(grid_u))  # regret of the median grid (random-like) theta
    return StudySetup(
        config, track, space, bank, laps, passenger_model, dm_model, passenger, dm, prior, grid_u, best, threshold
    )


def passenger_fingerprint(setup: StudySetup) -> dict[str, object]:
    r"""What identifies the passenger a study's runs meet, whatever the noise.

    Two caches built on different machines gave one ride two utilities (every shared
    ride of three passengers differed; whether the driver model or the laps moved was
    not established): their runs are not comparable. The fingerprint holds the
    passenger's style, the track, its best achievable utility and a hash of its grid
    utilities, so it catches either.

    Args:
        setup: A study setup.

    Returns:
        A JSON-serializable dict; equal dicts mean the same passenger.
    """
    grid = np.nan_to_num(np.asarray(setup.grid_utilities, dtype=np.float64), nan=0.0, posinf=1e300, neginf=-1e300)
    return {
        "passenger": setup.config.passenger_style,
        "track": setup.config.track,
        "best_utility": float(setup.best_utility),
        "grid_utilities_sha256": hashlib.sha256(np.round(grid, 6).tobytes()).hexdigest()[:16],
    }


def cached_utilities(decision_maker: VirtualDecisionMaker, points: Array, path: Path) -> Array:
    r"""A decision maker's utilities of the grid points, cached as ``.npy``."""
    if path.exists():
        return np.load(path)
    utilities = np.asarray(decision_maker.utility(points), dtype=np.float64)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_beside(path)
    with open(tmp, "wb") as stream:
        np.save(stream, utilities)
    os.replace(tmp, path)  # studies may run in parallel on one cache
    return utilities


def best_achievable_utility(
    config: StudyConfig,
    space: ThetaSpace,
    points: Array,
    utilities: Array,
    passenger: VirtualDecisionMaker,
    cache: Path,
    lap_key: str,
) -> float:
    r"""Max of the passenger's utility over the box, searched once per passenger and track.

    The search: the grid, then bounded Nelder-Mead from the ``refine_starts`` best grid
    points (``refine_evaluations`` planner solves each), then a second Nelder-Mead from
    the best point found with a small simplex (a restart, so a simplex that collapsed
    early does not end the search). It depends on the passenger, the track, the planner
    and the grid only, never on the noise, the virtual DM or any run, so every case of
    a study measures regret on the same scale. Cached as JSON (value and ``theta``), under the
    bank's ``lap_key`` too.
    A run that finds a better ride makes the study fail (:func:`report.add_regret`).
    """
    key = config.key(
        "passenger_style",
        "track",
        "step_m",
        "points_per_dim",
        "free_dims",
        "fixed_theta",
        "refine_starts",
        "refine_evaluations",
        "seed",
    )
    path = cache / f"best_utility-{OPTIMUM_SEARCH}-{key}-{lap_key}.json"
    if path.exists():
        return float(json.loads(path.read_text())["best_utility"])
    theta, best = search_optimum(passenger, space, points, utilities, config.refine_starts, config.refine_evaluations)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_beside(path)
    tmp.write_text(
        json.dumps(
            {
                "best_utility": best,
                "theta": theta.tolist(),
                "grid_best": float(utilities.max()),
                "search": OPTIMUM_SEARCH,
                "config": asdict(config),
            }
        )
    )
    os.replace(tmp, path)
    return best


#: Name of the optimum search (part of its cache key: a new search never reads an old result).
OPTIMUM_SEARCH = "nm-restart-v2"


def search_optimum(
    passenger: VirtualDecisionMaker, space: ThetaSpace, points: Array, utilities: Array, starts: int, evaluations: int
) -> tuple[Array, float]:
    r"""``(theta, utility)`` of the best point found by :func:`best_achievable_utility`'s search."""
    lower, upper = space.bounds
    box = list(zip(lower, upper))

    def negative(theta: Array) -> float:
        return -float(passenger.utility(np.clip(theta, lower, upper)))

    order = np.argsort(-utilities)
    best_theta, best = points[order[0]].copy(), float(utilities[order[0]])
    for start in points[order[:starts]]:
        result = minimize(
            negative,
            start,
            method="Nelder-Mead",
            bounds=box,
            options={"maxfev": evaluations, "xatol": 1e-4, "fatol": 1e-6},
        )
        if -result.fun > best:
            best_theta, best = np.clip(result.x, lower, upper), -float(result.fun)
    step = 0.05 * (upper - lower)
    simplex = np.vstack([best_theta] + [np.clip(best_theta + step * e, lower, upper) for e in np.eye(len(lower))])
    result = minimize(
        negative,
        best_theta,
        method="Nelder-Mead",
        bounds=box,
        options={"maxfev": evaluations, "xatol": 1e-5, "fatol": 1e-7, "initial_simplex": simplex},
    )
    if -result.fun > best:
        best_theta, best = np.clip(result.x, lower, upper), -float(result.fun)
    return best_theta, best
