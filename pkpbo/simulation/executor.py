r"""Where a study's jobs run: a local process pool or a ``dask.distributed`` cluster.

:class:`StudyExecutor` is the one seam through which ``pkpbo scorecard`` and
``pkpbo experiment`` send their bank builds, case setups and runs: a local process
pool of ``workers`` processes, or with ``scheduler`` the cluster's
``Client.get_executor()``. Either is a :class:`concurrent.futures.Executor`.

A job whose worker is lost is submitted again, at most ``retries`` times: a local pool
broken by a killed process is replaced by a new one (its other pending jobs go to the
new pool too), and on a cluster the scheduler first re-runs the job on another worker
by itself (``distributed.scheduler.allowed-failures``) before it reports
``KilledWorker``, which is retried here as well. An error the job itself raised (a bug,
bad input) is not retried: it stops the study. A planner failure is a result, recorded
in the run's rows (:mod:`pkpbo.simulation.runs`), never an error here.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from typing import Any, TypeVar

from tqdm.auto import tqdm

from planner.bank import BankInfrastructureError, lost_worker_errors

logger = logging.getLogger(__name__)
T = TypeVar("T")

#: How often a job whose worker was lost is submitted again before the study stops.
DEFAULT_RETRIES = 3


class LostWorkerError(RuntimeError):
    r"""A job's worker was lost more often than :attr:`StudyExecutor.retries` allows."""


class StudyExecutor:
    r"""A study's executor, local or on a cluster, replacing a local pool a lost worker broke.

    Example:
        >>> with StudyExecutor(workers=2) as study:
        ...     for index, result in study.map_jobs(pow, [(2, 3), (3, 2)], desc="demo"):
        ...         print(index, result)
    """

    def __init__(
        self, workers: int | None = None, scheduler: str | None = None, retries: int = DEFAULT_RETRIES
    ) -> None:
        r"""
        Args:
            workers: Local worker processes (default: all cores); ignored with ``scheduler``.
            scheduler: A ``dask.distributed`` scheduler address, e.g. ``tcp://10.0.0.5:8786``.
            retries: How often a job whose worker was lost is submitted again.
        """
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}.")
        if workers is not None and workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}.")
        self.workers, self.scheduler, self.retries = workers, scheduler, retries
        self._client: Any = None  # a distributed.Client once used (distributed is optional)
        self._executor: Executor | None = None
        self.replaced_pools = 0
        self.resubmitted = 0

    @property
    def executor(self) -> Executor:
        r"""The current :class:`~concurrent.futures.Executor` (started on first use)."""
        if self._executor is None:
            self._executor = self._start()
        return self._executor

    @property
    def is_cluster(self) -> bool:
        r"""Whether the jobs go to a ``dask.distributed`` scheduler."""
        return self.scheduler is not None

    def _start(self) -> Executor:
        if self.is_cluster:
            from pkpbo.pipeline import require_extra

            require_extra("distributed", "bench", "a Dask scheduler")
            from distributed import Client

            if self._client is None:
                self._client = Client(self.scheduler)
            # pure=False: a job submitted again after a lost worker is a new task, not the lost one
            return self._client.get_executor(pure=False)
        from concurrent.futures import ProcessPoolExecutor

        from planner.bank import worker_context

        return ProcessPoolExecutor(max_workers=self.workers, mp_context=worker_context())

    def replace_broken_pool(self, broken: Executor) -> None:
        r"""Replace the local pool ``broken`` (once, however many of its jobs report it)."""
        if broken is not self._executor:
            return
        broken.shutdown(wait=False, cancel_futures=True)
        self._executor = None
        self.replaced_pools += 1
        logger.warning("a worker process was lost; the pool is replaced and its pending jobs submitted again")

    def call(self, task: Callable[[Executor], T]) -> T:
        r"""``task(executor)`` in this process (e.g. a bank build that fans out over the
        executor), started again on a new pool when a lost worker broke it.

        Raises:
            LostWorkerError: If the executor broke more than :attr:`retries` times.
        """
        for attempt in range(self.retries + 1):
            executor = self.executor
            lost: tuple[type[BaseException], ...] = (
                BankInfrastructureError,
                *lost_worker_errors(),
            )  # after the start: distributed's too
            try:
                return task(executor)
            except lost as error:
                if attempt == self.retries:
                    raise LostWorkerError(
                        f"the executor broke {attempt + 1} times ({error!r}); what finished "
                        "is kept: run the same command again to resume."
                    ) from error
                if not self.is_cluster:
                    self.replace_broken_pool(executor)
                self.resubmitted += 1
        raise AssertionError("unreachable")

    def map_jobs(
        self, function: Callable[..., Any], jobs: Sequence[tuple], desc: str, progress: bool = True
    ) -> Iterator[tuple[int, Any]]:
        r"""Run ``function(*job)`` for every job; yield ``(index, result)`` as each finishes.

        Args:
            function: A module-level function (it is pickled to the workers).
            jobs: The argument tuples.
            desc: The progress bar's label.
            progress: Show a tqdm progress bar.

        Raises:
            LostWorkerError: If a job's worker was lost more than :attr:`retries` times.
        """
        _ = self.executor  # started first, so that a cluster's errors are known as lost workers
        lost = lost_worker_errors()
        attempts = [0] * len(jobs)
        pending: dict[Future, tuple[int, Executor]] = {}

        def submit(index: int) -> None:
            executor = self.executor
            pending[executor.submit(function, *jobs[index])] = (index, executor)

        for index in range(len(jobs)):
            submit(index)
        bar = tqdm(total=len(jobs), desc=desc, disable=not progress)
        try:
            while pending:
                finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
                for future in finished:
                    index, executor = pending.pop(future)
                    error = None if future.cancelled() else future.exception()
                    if future.cancelled() or isinstance(error, lost):
                        self._resubmit_lost(index, executor, attempts, error, submit)
                        continue
                    if error is not None:
                        raise error
                    bar.update()
                    yield index, future.result()
        finally:
            bar.close()
            for future in pending:
                future.cancel()

    def _resubmit_lost(
        self,
        index: int,
        executor: Executor,
        attempts: list[int],
        error: BaseException | None,
        submit: Callable[[int], None],
    ) -> None:
        attempts[index] += 1
        if attempts[index] > self.retries:
            raise LostWorkerError(
                f"job {index} lost its worker {attempts[index]} times ({error!r}); "
                "what finished is kept: run the same command again to resume."
            ) from error
        if not self.is_cluster:
            self.replace_broken_pool(executor)
        self.resubmitted += 1
        submit(index)

    def close(self) -> None:
        r"""Shut the pool down (or leave the cluster: its workers keep running)."""
        if self._executor is not None:
            if self.is_cluster:  # a ClientExecutor's shutdown takes no cancel_futures
                self._executor.shutdown(wait=True)
            else:
                self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def __enter__(self) -> StudyExecutor:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
