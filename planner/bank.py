r"""The trajectory bank: many thetas solved in parallel, cached on disk, resumable.

Every ``theta`` is solved in a worker process through any
:class:`concurrent.futures.Executor` (a local process pool by default, or a
``dask.distributed`` cluster through ``Client.get_executor()``). Each result is
written as its own Parquet file (a failure as a small JSON record) under a folder
keyed by the track and every planner setting that changes a lap
(:meth:`~planner.settings.PlannerSettings.lap_key`: step, limits, the derivatives and
factorization "auto" resolved to on this machine, warm starts),
named by a hash of ``theta``. A build that is interrupted resumes without recomputing
finished thetas; a failed solve is recorded, never fatal. With warm starts, a grid's
lines along the last weight are solved as chains, each lap warm-started from the one
before it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import multiprocessing
import os
import pickle
import sys
import uuid
from concurrent.futures import BrokenExecutor, CancelledError, Executor, Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm.auto import tqdm

from planner.ocp.lap_planner import LapPlanner
from planner.ocp.trajectory import Trajectory
from planner.settings import PlannerSettings
from planner.track import Track

Array = npt.NDArray[np.float64]
_PLANNERS: dict[str, LapPlanner] = {}
#: Exceptions that say the worker or the pool failed, not the theta: never cached
#: (with :func:`lost_worker_errors`).
INFRASTRUCTURE_ERRORS: tuple[type[BaseException], ...] = (
    BrokenExecutor,
    CancelledError,
    pickle.PicklingError,
    EOFError,
    MemoryError,
    OSError,
)


def lost_worker_errors() -> tuple[type[BaseException], ...]:
    r"""The errors that say a task's worker was lost, not that the task failed: a broken
    local pool, and, where ``dask.distributed`` is in use, a worker the scheduler gave up
    on (``KilledWorker``) or a closed connection to it."""
    errors: list[type[BaseException]] = [BrokenExecutor, CancelledError, EOFError]
    if "distributed" in sys.modules:  # only a cluster's futures raise its errors
        from distributed.comm.core import CommClosedError
        from distributed.scheduler import KilledWorker

        errors += [KilledWorker, CommClosedError]
    return tuple(errors)


class BankInfrastructureError(RuntimeError):
    r"""A worker or the pool failed (not a planner failure); nothing was recorded for the
    thetas it concerned, so a re-run solves them again."""


@dataclass(frozen=True)
class LapSpec:
    r"""What a worker needs to build its own :class:`LapPlanner` (picklable): a track and
    the planner settings resolved on the machine that keys the bank."""

    track: Track
    settings: PlannerSettings
    #: :meth:`PlannerSettings.lap_key` of the two, computed once here rather than per lap
    key: str = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "key", self.settings.lap_key(self.track))

    def planner(self) -> LapPlanner:
        return LapPlanner(self.track, self.settings)


def theta_key(theta: Array) -> str:
    r"""File stem of a ``theta`` (hash of its values rounded to 1e-12)."""
    rounded = np.round(np.asarray(theta, dtype=np.float64), 12) + 0.0  # no -0.0
    return hashlib.sha1(rounded.tobytes()).hexdigest()[:20]


def worker_context() -> multiprocessing.context.BaseContext:
    r"""How the bank starts its worker processes: forked from a fork server that has
    imported :mod:`planner.bank`, where the platform has one, else spawned.

    A spawned worker starts a fresh interpreter and imports the planner (CasADi, pandas,
    pyarrow). A worker forked from the fork server has those imported already, and it is
    never forked from a parent with threads (torch's), which plain ``fork`` would risk.
    Either way it re-runs the parent's main script, as multiprocessing does for every
    start method but ``fork``. Measured with a main script that imports torch, like the
    command line's: starting 2 workers and solving one lap in each took 2.7 s (1.7 s once
    the fork server runs) against 3.2-3.4 s spawned.
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["planner.bank"])
    return context


def _worker_planner(spec: LapSpec) -> LapPlanner:
    if spec.key not in _PLANNERS:
        _PLANNERS[spec.key] = spec.planner()
    return _PLANNERS[spec.key]


def solve_in_worker(spec: LapSpec, theta: Array) -> Trajectory:
    r"""Solve one ``theta`` with the worker process's planner (built once per process)."""
    return _worker_planner(spec).solve(theta, allow_failure=True)


def warm_chains(thetas: Array) -> list[Array]:
    r"""The thetas grouped into lines along the last weight, each ordered along it.

    Thetas that agree in all other weights (to 1e-12) form one line: on a grid, a line
    of grid neighbours, each one grid step from the one before it.

    Args:
        thetas: ``n x 5`` weight exponents.

    Returns:
        ``m_i x 5`` chains, in the order of their first theta in ``thetas``.
    """
    lines: dict[bytes, list[Array]] = {}
    for theta in thetas:
        lines.setdefault((np.round(theta[:-1], 12) + 0.0).tobytes(), []).append(theta)
    return [np.array(sorted(line, key=lambda theta: theta[-1])) for line in lines.values()]


def solve_chain_in_worker(spec: LapSpec, chain: Array) -> list[Trajectory | Exception]:
    r"""Solve a chain of thetas, each warm-started from the lap before it (the first, and
    any after a failure, cold), with the worker process's planner.

    Returns:
        Per theta its lap (without its solver solution) or the exception its solve raised.
    """
    planner, previous = _worker_planner(spec), None
    outcomes: list[Trajectory | Exception] = []
    for theta in chain:
        try:
            lap = planner.solve(theta, allow_failure=True, warm_start=previous)
        except Exception as exc:  # recorded as this theta's failure, like solve_in_worker's
            outcomes.append(exc)
            previous = None
            continue
        previous = lap if lap.success else None
        outcomes.append(dataclasses.replace(lap, solution=None))  # the duals are not stored
    return outcomes


class TrajectoryBank:
    r"""Solved laps of one track and planner settings, stored under ``cache_dir``.

    The settings are resolved on this machine (:meth:`PlannerSettings.resolved`): laps
    solved with other derivatives or another factorization get another folder, never
    one folder of mixed laps.

    Args:
        track: The track.
        settings: The planner settings (``"auto"`` choices resolved here).
        cache_dir: Root folder of the cache.

    Example:
        >>> bank = TrajectoryBank(Track.handling_course(), PlannerSettings(), "cache/bank")
        >>> summary = bank.build(thetas, workers=2)  # doctest: +SKIP
    """

    def __init__(self, track: Track, settings: PlannerSettings, cache_dir: str | Path) -> None:
        self.track, self.settings = track, settings.resolved(track)
        self.spec = LapSpec(track, self.settings)
        self.key = self.spec.key
        self.folder = Path(cache_dir) / self.key
        self.folder.mkdir(parents=True, exist_ok=True)

    def _paths(self, theta: Array) -> tuple[Path, Path]:
        stem = theta_key(theta)
        return self.folder / f"{stem}.parquet", self.folder / f"{stem}.failed.json"

    def is_done(self, theta: Array) -> bool:
        r"""Whether ``theta`` has a stored result (success or recorded failure)."""
        ok, failed = self._paths(theta)
        return ok.exists() or failed.exists()

    def build(
        self,
        thetas: npt.ArrayLike,
        executor: Executor | None = None,
        workers: int | None = None,
        progress: bool = True,
    ) -> pd.DataFrame:
        r"""Solve every ``theta`` not yet stored and return the summary of all.

        Each theta is solved cold, or with :attr:`PlannerSettings.warm_start` the thetas
        are solved as :func:`warm_chains`, one chain per task.

        Args:
            thetas: ``n x 5`` weight exponents.
            executor: Any ``concurrent.futures.Executor``; by default a process pool
                of ``workers`` (default: all cores) processes (:func:`worker_context`).
            workers: Size of the default pool.
            progress: Show a tqdm progress bar.

        Returns:
            :meth:`summary` of ``thetas``.
        """
        thetas = np.atleast_2d(np.asarray(thetas, dtype=np.float64))
        unique = _unique_rows(thetas)
        stored = [self.is_done(theta) for theta in unique]
        tasks = self._tasks(unique, stored)
        if tasks:
            own = executor is None
            pool = (
                executor
                if executor is not None
                else ProcessPoolExecutor(max_workers=workers or os.cpu_count(), mp_context=worker_context())
            )
            try:
                futures = {pool.submit(function, self.spec, argument): argument for function, argument in tasks}
                bar = tqdm(
                    total=len(unique), initial=sum(stored), disable=not progress, desc="trajectory bank", unit="theta"
                )
                for future in as_completed(futures):
                    bar.update(self._store_task(futures[future], future))
                bar.close()
            finally:
                if own:
                    pool.shutdown(cancel_futures=True)
        return self.summary(thetas)

    def _tasks(self, thetas: list[Array], stored: list[bool]) -> list[tuple]:
        r"""``(function, argument)`` for the workers: each theta not yet stored, or with
        :attr:`PlannerSettings.warm_start` each chain with a theta not yet stored, solved
        whole (the stored ones again too), so that its laps do not depend on where an
        earlier build was interrupted."""
        if not self.settings.warm_start:
            return [(solve_in_worker, theta) for theta, done in zip(thetas, stored) if not done]
        pending = {theta_key(theta) for theta, done in zip(thetas, stored) if not done}
        return [
            (solve_chain_in_worker, chain)
            for chain in warm_chains(np.array(thetas))
            if any(theta_key(theta) in pending for theta in chain)
        ]

    def _store_task(self, argument: Array, future: Future) -> int:
        r"""Store a finished task's results; returns how many thetas it newly stored."""
        if argument.ndim == 1:
            self._store(argument, future)
            return 1
        error = future.exception()
        outcomes = future.result() if error is None else [error] * len(argument)
        stored = 0
        for theta, outcome in zip(argument, outcomes):
            if self.is_done(theta):
                continue
            single: Future = Future()
            if isinstance(outcome, BaseException):
                single.set_exception(outcome)
            else:
                single.set_result(outcome)
            self._store(theta, single)
            stored += 1
        return stored

    def _store(self, theta: Array, future: Future) -> None:
        ok, failed = self._paths(theta)
        try:
            trajectory = future.result()
        except (*INFRASTRUCTURE_ERRORS, *lost_worker_errors()) as exc:
            raise BankInfrastructureError(
                f"the worker solving theta {np.round(theta, 4).tolist()} failed ({exc!r}); nothing was recorded "
                "for it. A process pool cannot start from a script read from standard input; re-run to resume."
            ) from exc
        except Exception as exc:  # the solve itself raised: a failure of this theta
            _atomic_write_text(failed, json.dumps({"theta": theta.tolist(), "status": f"error: {exc!r}"}))
            return
        if trajectory.success:
            _write_trajectory(ok, trajectory)
        else:
            record = {"theta": theta.tolist(), "status": trajectory.status}
            _atomic_write_text(failed, json.dumps(record))

    def trajectory(self, theta: npt.ArrayLike) -> Trajectory | None:
        r"""The stored trajectory of ``theta``, solving (in this process, cold) and storing
        it first if it is not in the bank; ``None`` if the solve failed."""
        theta = np.asarray(theta, dtype=np.float64)
        if not self.is_done(theta):
            future: Future = Future()
            try:
                future.set_result(solve_in_worker(self.spec, theta))
            except Exception as exc:  # stored as a failure, like a crashed worker
                future.set_exception(exc)
            self._store(theta, future)
        return self.load(theta)

    def load(self, theta: npt.ArrayLike) -> Trajectory | None:
        r"""The stored trajectory of ``theta``, ``None`` for a recorded failure.

        Raises:
            KeyError: If ``theta`` was never solved.
        """
        theta = np.asarray(theta, dtype=np.float64)
        ok, failed = self._paths(theta)
        if ok.exists():
            return _read_trajectory(ok)
        if failed.exists():
            return None
        raise KeyError(f"theta {theta.tolist()} is not in the bank at {self.folder}.")

    def summary(self, thetas: npt.ArrayLike) -> pd.DataFrame:
        r"""One row per ``theta``: ``theta_0..4``, ``success``, ``status``, ``lap_time_s``."""
        rows = []
        for theta in np.atleast_2d(np.asarray(thetas, dtype=np.float64)):
            ok, failed = self._paths(theta)
            row = {f"theta_{i}": value for i, value in enumerate(theta)}
            if ok.exists():
                meta = _read_meta(ok)
                row.update(success=True, status=meta["status"], lap_time_s=meta["lap_time_s"])
            elif failed.exists():
                row.update(success=False, status=json.loads(failed.read_text())["status"], lap_time_s=np.nan)
            else:
                row.update(success=False, status="not solved", lap_time_s=np.nan)
            rows.append(row)
        return pd.DataFrame(rows)


def _unique_rows(thetas: Array) -> list[Array]:
    seen, out = set(), []
    for theta in thetas:
        key = theta_key(theta)
        if key not in seen:
            seen.add(key)
            out.append(theta)
    return out


_META_FIELDS = ("lap_time_s", "status", "success", "iterations", "solve_time_s", "step_m", "fallback_windows")


def _write_trajectory(path: Path, trajectory: Trajectory) -> None:
    table = pa.Table.from_pandas(trajectory.df.assign(kappa_ref=trajectory.kappa_ref), preserve_index=False)
    meta = {field: getattr(trajectory, field) for field in _META_FIELDS}
    meta["theta"] = trajectory.theta.tolist()
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), b"pkpbo": json.dumps(meta).encode()})
    tmp = temporary_beside(path)
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def temporary_beside(path: Path) -> Path:
    r"""A temporary name next to ``path`` that no other process writes: two workers
    solving the same theta at once (a shared cache) each rename a whole file of their own
    over ``path``, and the last rename wins with an equal lap."""
    return path.with_name(f"{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")


def _read_meta(path: Path) -> dict:
    return json.loads(pq.read_schema(path).metadata[b"pkpbo"])


def _read_trajectory(path: Path) -> Trajectory:
    table = pq.read_table(path)
    meta = json.loads(table.schema.metadata[b"pkpbo"])
    df = table.to_pandas()
    kappa_ref = df.pop("kappa_ref").to_numpy()
    theta = np.asarray(meta.pop("theta"))
    return Trajectory(df=df, theta=theta, kappa_ref=kappa_ref, **meta)


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = temporary_beside(path)
    tmp.write_text(text)
    os.replace(tmp, path)
