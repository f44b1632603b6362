r"""The scorecard on a dask.distributed cluster (loopback only): the same runs as the
local pool, also when a worker is killed while the study runs."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from pkpbo.simulation import scorecard
from pkpbo.simulation.executor import StudyExecutor
from pkpbo.simulation.setup import StudyConfig

distributed = pytest.importorskip("distributed")

TINY = StudyConfig(
    free_dims=[2, 3],
    points_per_dim=3,
    iterations=3,
    trials=2,
    step_m=10.0,
    refine_starts=3,
    refine_evaluations=40,
    num_restarts=2,
    raw_samples=32,
)
CASES = [c for c in scorecard.cases() if c.name == "loo-brisk-none"]
METHODS = ["pk_pbo", "glisp"]
DASK = str(Path(sys.executable).with_name("dask"))


def run_files(folder: Path) -> dict[str, pd.DataFrame]:
    return {
        p.name: pd.read_csv(p).drop(columns="wall_time_s") for p in sorted((folder / "runs").rglob("*-trial*.csv.gz"))
    }


def assert_same_runs(folder: Path, reference: Path) -> None:
    ours, theirs = run_files(folder), run_files(reference)
    assert sorted(ours) == sorted(theirs) and len(ours) == TINY.trials * len(METHODS)
    for name, table in ours.items():
        pd.testing.assert_frame_equal(table, theirs[name], obj=name)
    assert not list((folder / "runs").rglob("*.tmp"))


@pytest.fixture(scope="module")
def local_runs(tmp_path_factory):
    r"""The reference: the local pool; its cache (bank, setups) is the cluster's shared cache."""
    folder, cache = tmp_path_factory.mktemp("local"), tmp_path_factory.mktemp("cache")
    with StudyExecutor(workers=2) as study:
        scorecard._run_all(TINY, METHODS, CASES, folder, cache, study)
    return folder, cache


def test_a_local_cluster_gives_the_same_runs_as_the_local_pool(local_runs, tmp_path):
    reference, cache = local_runs
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with StudyExecutor(scheduler=cluster.scheduler_address) as study:
            scorecard._run_all(TINY, METHODS, CASES, tmp_path, cache, study)
    assert_same_runs(tmp_path, reference)


def start_worker(scheduler_file: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [DASK, "worker", "--scheduler-file", str(scheduler_file), "--nthreads", "1", "--no-nanny", "--no-dashboard"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def busy_worker_pid(client) -> int:
    r"""The pid of a worker that is running a task now."""

    def busy() -> list[str]:
        return [address for address, keys in client.processing().items() if keys]

    wait_for(lambda: bool(busy()), 120, "a busy worker")
    address = busy()[0]
    return client.run(os.getpid, workers=[address])[address]


def wait_for(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"waited {timeout} s for {what}")
        time.sleep(0.2)


def test_a_real_scheduler_finishes_the_study_when_a_worker_is_killed(local_runs, tmp_path):
    reference, cache = local_runs
    scheduler_file = tmp_path / "scheduler.json"
    processes = [
        subprocess.Popen(
            [DASK, "scheduler", "--scheduler-file", str(scheduler_file), "--port", "0", "--no-dashboard"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        wait_for(scheduler_file.exists, 120, "the scheduler")
        address = json.loads(scheduler_file.read_text())["address"]
        processes += [start_worker(scheduler_file), start_worker(scheduler_file)]
        monitor = distributed.Client(address)
        monitor.wait_for_workers(2, timeout=120)
        folder = tmp_path / "cluster"
        errors: list[BaseException] = []

        def study() -> None:
            try:
                with StudyExecutor(scheduler=address) as executor:
                    scorecard._run_all(TINY, METHODS, CASES, folder, cache, executor)
            except BaseException as error:  # re-raised in the test's thread
                errors.append(error)

        driver = threading.Thread(target=study, daemon=True)  # a failed test must not hang the run
        driver.start()
        wait_for(lambda: any((folder / "runs").rglob("*.csv.gz")) or not driver.is_alive(), 300, "a first run")
        busy = busy_worker_pid(monitor)
        victim = next(p for p in processes if p.pid == busy)
        os.kill(victim.pid, signal.SIGKILL)  # a worker lost in the middle of a run
        processes.append(start_worker(scheduler_file))
        driver.join(timeout=600)
        assert not driver.is_alive() and not errors, errors
        assert victim.wait(timeout=30) == -signal.SIGKILL
        assert_same_runs(folder, reference)
        monitor.close()
    finally:
        for process in processes:
            process.kill()
            process.wait(timeout=30)
