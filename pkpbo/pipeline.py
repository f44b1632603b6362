r"""The pipeline composer: track, theta space, driver models, trajectory bank, prior.

The one place where the planner (``theta -> trajectory -> utility``) and the BoTorch
plugin (comparisons -> model -> next pair) are put together; the CLI, the study and
the examples call these functions instead of composing the steps themselves.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from tqdm.auto import tqdm

from botorch_pkpbo.prior_data import PriorData, build_prior, grid
from pkpbo.defaults import DEFAULT_CACHE, MissingExtraError, require_extra  # noqa: F401 (the first two re-exported)
from planner import DEFAULT_THETA_BOUNDS, LapPlanner, PlannerSettings, Track
from planner.bank import TrajectoryBank
from planner.drivers.decision_makers import VirtualDecisionMaker
from planner.drivers.demonstrations import STYLES, synthetic_laps
from planner.drivers.driver_model import DriverModel
from planner.drivers.laps import load_laps

Array = npt.NDArray[np.float64]
logger = logging.getLogger(__name__)


def load_track(path: str | Path | None) -> Track:
    r"""The built-in handling course (``None``) or a TUMFTM-style centreline CSV."""
    return Track.handling_course() if path is None else Track.from_csv(path)


@dataclass(frozen=True)
class PlannerSpec:
    r"""Where the track is and how laps are planned on it, as a person writes it down.

    Stored with sessions (:meth:`asdict`) and embedded in study configurations.

    Attributes:
        track: Centreline CSV (absolute path), ``None`` for the built-in course.
        settings: The planner's settings (:class:`~planner.settings.PlannerSettings`).
    """

    track: str | None = None
    settings: PlannerSettings = PlannerSettings()

    def __post_init__(self) -> None:
        if not isinstance(self.settings, PlannerSettings):
            raise TypeError(f"settings must be a PlannerSettings, got {type(self.settings).__name__}.")

    @classmethod
    def from_user(cls, track: str | Path | None, step_m: float) -> PlannerSpec:
        r"""Resolve the track path and check that the track loads."""
        spec = cls(None if track is None else str(Path(track).resolve()), PlannerSettings(step_m=float(step_m)))
        spec.load_track()
        return spec

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> PlannerSpec:
        r"""The inverse of :meth:`asdict`; also reads the ``{"track", "step_m"}`` of older sessions."""
        if "settings" in values:
            return cls(values.get("track"), PlannerSettings.from_dict(values["settings"]))
        return cls(values.get("track"), PlannerSettings(step_m=values.get("step_m", PlannerSettings.step_m)))

    @property
    def step_m(self) -> float:
        r"""The planner step (m)."""
        return self.settings.step_m

    def load_track(self) -> Track:
        r"""The track."""
        return load_track(self.track)

    def planner(self, track: Track | None = None) -> LapPlanner:
        r"""A :class:`~planner.LapPlanner` for this specification."""
        return LapPlanner(track or self.load_track(), self.settings)

    def asdict(self) -> dict[str, Any]:
        r"""JSON-serializable fields."""
        return {"track": self.track, "settings": self.settings.asdict()}


class ThetaSpace:
    r"""The free dimensions of ``theta`` (the PBO space) inside the planner's box.

    Args:
        free_dims: Indices of the dimensions PBO optimizes.
        fixed_value: Value of the other dimensions.
    """

    def __init__(self, free_dims: Sequence[int], fixed_value: float) -> None:
        self.free = list(free_dims)
        self.fixed_value = fixed_value
        self.bounds = DEFAULT_THETA_BOUNDS[:, self.free]

    def full(self, theta: Array) -> Array:
        r"""The planner's full ``theta`` of a point of the free dimensions."""
        out = np.full(DEFAULT_THETA_BOUNDS.shape[1], self.fixed_value)
        out[self.free] = theta
        return out


@contextlib.contextmanager
def dask_executor(scheduler: str | None) -> Iterator[Executor | None]:
    r"""``None`` (the bank's local pool) or a Dask cluster's executor, closed afterwards."""
    if scheduler is None:
        yield None
        return
    require_extra("distributed", "bench", "a Dask scheduler")
    from distributed import Client

    with Client(scheduler) as client:
        yield client.get_executor()


def demonstration_laps(track: Track, laps_file: str | Path | None = None, seed: int = 0) -> pd.DataFrame:
    r"""Recorded laps from ``laps_file`` (checked against the track), or synthetic ones."""
    if laps_file is None:
        return synthetic_laps(track, seed=seed)
    return load_laps(laps_file, length_m=track.length_m)


def check_styles(styles: Sequence[str], laps: pd.DataFrame | None = None) -> list[str]:
    r"""The styles, checked against the laps' styles (or the synthetic ones)."""
    known = list(STYLES) if laps is None else sorted(laps["style"].unique())
    unknown = [s for s in styles if s not in known]
    if unknown:
        raise ValueError(f"unknown style(s) {unknown}; the laps have {known}.")
    return list(styles)


def grid_bank(
    spec: PlannerSpec,
    space: ThetaSpace,
    points_per_dim: int,
    cache: Path,
    workers: int | None = None,
    executor: Executor | None = None,
    track: Track | None = None,
    warm_start: bool = False,
) -> tuple[TrajectoryBank, Array]:
    r"""Build (or resume) the trajectory bank over the grid of the free dimensions.

    ``warm_start`` solves the grid's lines as warm-start chains, into a bank of its own
    (:attr:`planner.settings.PlannerSettings.warm_start`).

    Returns:
        ``(bank, points)``: the bank and the ``N x d_free`` grid points.
    """
    settings = spec.settings.replace(warm_start=warm_start)
    bank = TrajectoryBank(track or spec.load_track(), settings, cache / "bank")
    points = grid(space.bounds, points_per_dim)
    bank.build(np.array([space.full(p) for p in points]), executor=executor, workers=workers)
    return bank, points


def virtual_decision_maker(model: DriverModel, bank: TrajectoryBank, space: ThetaSpace) -> VirtualDecisionMaker:
    r"""A decision maker scoring points of the free dimensions by the bank's laps."""
    return VirtualDecisionMaker(model, lambda theta: bank.trajectory(space.full(theta)))


def prior_from_laps(
    laps: pd.DataFrame,
    styles: Sequence[str] | None,
    bank: TrajectoryBank,
    space: ThetaSpace,
    points_per_dim: int,
    n_pairs: int | None = None,
    strategy: str = "largest_difference",
    progress: bool = True,
) -> tuple[PriorData, DriverModel]:
    r"""Driver model of ``styles`` -> virtual DM over the bank -> prior comparisons,
    each stage with a progress bar unless ``progress`` is False.

    Returns:
        ``(prior, driver_model)``.
    """
    rounds = 3  # DriverModel.fit's default
    with tqdm(total=rounds + 1, desc="driver model", unit="fit", disable=not progress) as bar:
        model = DriverModel.fit(
            laps, styles=None if styles is None else list(styles), iterations=rounds, on_round=bar.update
        )
    dm = virtual_decision_maker(model, bank, space)
    prior = build_prior(
        dm,
        space.bounds,
        points_per_dim,
        n_pairs,
        strategy,
        progress=(lambda points: tqdm(points, desc="virtual DM utilities", unit="theta")) if progress else None,
    )
    logger.info(
        "prior: %d comparisons among %d grid points (%s)", len(prior.comparisons), len(prior.datapoints), strategy
    )
    return prior, model
