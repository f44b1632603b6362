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
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd

from botorch_pkpbo.prior_data import PriorData, select_pairs
from botorch_pkpbo.settings import PBOSettings
from pkpbo.pipeline import DEFAULT_CACHE, PlannerSpec, ThetaSpace, check_styles, grid_bank, virtual_decision_maker
from pkpbo.simulation.optimum_search import OPTIMUM_SEARCH, search_optimum
from planner import PlannerSettings, Track
from planner.bank import TrajectoryBank, temporary_beside
from planner.drivers.decision_makers import SimulatedPassenger, VirtualDecisionMaker, calibrated_noise_std
from planner.drivers.demonstrations import individual_style, synthetic_laps
from planner.drivers.driver_model import DriverModel

Array = npt.NDArray[np.float64]
NOISE_LEVELS = ("none", "noisy")


@dataclass
class StudyConfig:
    r"""One passenger, one virtual DM and the loop settings (JSON-serializable)."""

    passenger_style: str = "brisk"
    #: ``None``: the style itself; ``k``: the k-th person of the style
    #: (:func:`~planner.drivers.demonstrations.individual_style`, with laps of its own).
    passenger_individual: int | None = None
    #: Trial ``k`` meets person ``k`` of the passenger's style (:meth:`for_trial`), so
    #: no two trials share a passenger; else every trial meets ``passenger_individual``.
    individual_passengers: bool = False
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
    refine_starts: int = 3  # the grid's best local maxima the optimum search starts from
    refine_evaluations: int = 250  # planner solves of each start (half for each polish)
    num_restarts: int = 8
    raw_samples: int = 256
    seed: int = 0

    def key(self, *fields: str) -> str:
        values = asdict(self) if not fields else {f: getattr(self, f) for f in fields}
        return hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()[:12]

    @property
    def passenger_name(self) -> str:
        r"""``"brisk"`` for the style itself, ``"brisk~3"`` for its person 3."""
        individual = self.passenger_individual
        return self.passenger_style if individual is None else f"{self.passenger_style}~{individual}"

    def for_passenger(self, individual: int | None) -> StudyConfig:
        r"""The same study with another person of the passenger's style."""
        return replace(self, passenger_individual=individual)

    def for_trial(self, trial: int) -> StudyConfig:
        r"""The configuration whose setup trial ``trial`` meets: with
        ``individual_passengers`` person ``trial`` of the style, else this one."""
        return self.for_passenger(trial) if self.individual_passengers else self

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
    config: StudyConfig,
    workers: int | None = None,
    cache: Path = DEFAULT_CACHE,
    executor: Executor | None = None,
    best_utility: float | None = None,
    grid_utilities: Array | None = None,
) -> StudySetup:
    r"""Build (or load from ``cache``) everything but the PBO runs.

    The trajectory bank is built on ``executor`` (e.g. a Dask cluster's), or else on a
    local pool of ``workers`` processes.

    Args:
        config: The study.
        workers: Local processes that solve the bank (without ``executor``).
        cache: The cache folder.
        executor: Where the bank is solved (e.g. a Dask cluster).
        best_utility: The passenger's optimum where it is known (the one a folder's runs
            were measured with, :func:`~pkpbo.simulation.scorecard_folder.recorded_optimum`);
            ``None`` searches it (:func:`best_achievable_utility`).
        grid_utilities: The passenger's grid utilities where they are known (those of
            the machine a folder's runs were made on,
            :func:`~pkpbo.simulation.scorecard_folder.recorded_grid`); ``None`` computes them.
            They set the noise, the uncomfortable threshold and the fingerprint.

    Returns:
        The setup.
    """
    check_styles([config.passenger_style, *config.dm_styles])
    spec, space = config.planner_spec, config.space
    track = spec.load_track()
    laps = _demonstrations(track, config.track, config.seed)
    dm_model = _dm_model(track, config.track, config.seed, tuple(config.dm_styles))
    bank, points = grid_bank(spec, space, config.points_per_dim, cache, workers=workers, executor=executor, track=track)
    passenger_model, probe, grid_u = passenger_on_grid(config, laps, bank, points, cache)
    grid_u = grid_u if grid_utilities is None else np.asarray(grid_utilities, dtype=np.float64)
    fn = probe.trajectory_fn
    grid_key = _grid_key(config, bank)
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
    best = (
        best_achievable_utility(
            config, space, points, np.where(np.isfinite(grid_u), grid_u, worst), passenger, cache, bank.key
        )
        if best_utility is None
        else best_utility
    )
    threshold = best - float(np.median(grid_u))  # regret of the median grid (random-like) theta
    return StudySetup(
        config, track, space, bank, laps, passenger_model, dm_model, passenger, dm, prior, grid_u, best, threshold
    )


# a scorecard's setups of one course share the laps, and every case of a virtual DM its
# model: a process fits each once, not once per passenger (keyed by the track's file)
_LAPS: dict[tuple[str | None, int], pd.DataFrame] = {}
_DM_MODELS: dict[tuple[str | None, int, tuple[str, ...]], DriverModel] = {}


def _demonstrations(track: Track, track_path: str | None, seed: int) -> pd.DataFrame:
    if (track_path, seed) not in _LAPS:
        _LAPS[(track_path, seed)] = synthetic_laps(track, seed=seed)
    return _LAPS[(track_path, seed)]


def _dm_model(track: Track, track_path: str | None, seed: int, styles: tuple[str, ...]) -> DriverModel:
    key = (track_path, seed, styles)
    if key not in _DM_MODELS:
        _DM_MODELS[key] = DriverModel.fit(_demonstrations(track, track_path, seed), styles=list(styles))
    return _DM_MODELS[key]


def _grid_key(config: StudyConfig, bank: TrajectoryBank) -> str:
    # the bank's key too: utilities of laps solved with other planner choices are kept apart
    return config.key("track", "step_m", "points_per_dim", "free_dims", "fixed_theta", "seed") + "-" + bank.key


def passenger_on_grid(
    config: StudyConfig, laps: pd.DataFrame, bank: TrajectoryBank, points: Array, cache: Path
) -> tuple[DriverModel, VirtualDecisionMaker, Array]:
    r"""The study's passenger as a noise-free decision maker over the bank, and its
    utilities of the grid ``points`` (cached).

    Args:
        config: The study.
        laps: The study's demonstration laps (:func:`passenger_laps` picks the passenger's).
        bank: The trajectory bank.
        points: The ``N x d`` grid points.
        cache: The cache folder.

    Returns:
        ``(driver_model, decision_maker, grid_utilities)``.
    """
    model = DriverModel.fit(passenger_laps(config, bank.track, laps), styles=[config.passenger_style])
    probe = virtual_decision_maker(model, bank, config.space)
    path = cache / f"grid_u-{config.passenger_name}-{_grid_key(config, bank)}.npy"
    return model, probe, cached_utilities(probe, points, path)


def passenger_laps(config: StudyConfig, track: Track, laps: pd.DataFrame) -> pd.DataFrame:
    r"""The demonstration laps of the study's passenger: its style's in ``laps``, or for
    a person of the style (``passenger_individual``) laps of their own, seeded by the
    person."""
    individual = config.passenger_individual
    if individual is None:
        return laps
    person = individual_style(config.passenger_style, individual, config.seed)
    return synthetic_laps(track, styles=[person], seed=[config.seed, individual, 0x1A95])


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
    return {
        "passenger": setup.config.passenger_name,
        "track": setup.config.track,
        "best_utility": float(setup.best_utility),
        "grid_utilities_sha256": grid_hash(setup.grid_utilities),
    }


def grid_hash(grid_utilities: npt.ArrayLike) -> str:
    r"""The fingerprint's hash of a passenger's grid utilities (rounded to 6 decimals)."""
    grid = np.nan_to_num(np.asarray(grid_utilities, dtype=np.float64), nan=0.0, posinf=1e300, neginf=-1e300)
    return hashlib.sha256(np.round(grid, 6).tobytes()).hexdigest()[:16]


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

    The search (:func:`~pkpbo.simulation.optimum_search.search_optimum`): bounded
    Nelder-Mead from at most ``refine_starts`` of the grid's local maxima
    (``refine_evaluations`` planner solves each), then polishes of the best point found.
    It depends on the passenger, the track, the planner
    and the grid only, never on the noise, the virtual DM or any run, so every case of
    a study measures regret on the same scale. Cached as JSON (value and ``theta``), under the
    bank's ``lap_key`` too.
    A run that finds a better ride makes the study fail (:func:`report.add_regret`).
    """
    key = config.key(
        "passenger_style",
        "passenger_individual",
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
