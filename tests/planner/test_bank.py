import json
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
import pandas as pd
import pytest

from planner import Limits, PlannerSettings, Track
from planner.bank import LapSpec, TrajectoryBank, solve_chain_in_worker, solve_in_worker, theta_key, warm_chains

THETAS = np.array([[-2.0, -2.0, -1.0, -2.0, -2.0], [-1.0, -1.0, 0.0, -1.0, -1.0], [0.0, 0.0, 0.0, 0.0, 0.0]])


@pytest.fixture(scope="module")
def config():
    return LapSpec(Track.handling_course(), PlannerSettings(step_m=10.0))


def bank_of(spec: LapSpec, folder) -> TrajectoryBank:
    return TrajectoryBank(spec.track, spec.settings, folder)


class CountingExecutor(ThreadPoolExecutor):
    """A thread pool that counts what it is asked to compute."""

    def __init__(self):
        super().__init__(max_workers=1)
        self.submitted = []

    def submit(self, fn, *args, **kwargs):
        self.submitted.append(args[1])
        return super().submit(fn, *args, **kwargs)


def test_build_stores_and_resumes(config, tmp_path):
    bank = bank_of(config, tmp_path)
    first = CountingExecutor()
    summary = bank.build(THETAS[:2], executor=first, progress=False)
    assert summary.success.all() and len(first.submitted) == 2
    second = CountingExecutor()
    summary = bank.build(THETAS, executor=second, progress=False)  # "interrupted" after two
    assert len(second.submitted) == 1 and summary.success.all()
    stored = bank.load(THETAS[1])
    direct = solve_in_worker(config, THETAS[1])
    pd.testing.assert_frame_equal(stored.df, direct.df)
    assert stored.lap_time_s == pytest.approx(direct.lap_time_s)
    assert stored.trapezoidal_lap_time() == pytest.approx(direct.trapezoidal_lap_time())


def test_failures_are_recorded_not_fatal(tmp_path):
    bank = TrajectoryBank(
        Track.handling_course(), PlannerSettings(step_m=10.0, limits=Limits(kappa_max=0.01)), tmp_path
    )
    summary = bank.build(THETAS[:1], executor=ThreadPoolExecutor(1), progress=False)
    assert not summary.success.any() and summary.status.iloc[0] != "not solved"
    assert bank.load(THETAS[0]) is None
    record = json.loads((bank.folder / f"{theta_key(THETAS[0])}.failed.json").read_text())
    assert record["theta"] == THETAS[0].tolist()


def test_worker_exception_is_recorded(config, tmp_path):
    bank = bank_of(config, tmp_path)
    future = Future()
    future.set_exception(RuntimeError("worker died"))
    bank._store(THETAS[2], future)
    assert bank.load(THETAS[2]) is None
    assert "worker died" in bank.summary(THETAS[2:]).status.iloc[0]


def test_unknown_theta_raises(config, tmp_path):
    with pytest.raises(KeyError, match="not in the bank"):
        bank_of(config, tmp_path).load(THETAS[0])


def test_cache_key_depends_on_what_changes_a_lap(config, tmp_path):
    track, settings = config.track, config.settings
    assert settings.lap_key(track) != settings.replace(step_m=5.0).lap_key(track)
    assert settings.lap_key(track) != settings.replace(limits=Limits(v_max=20.0)).lap_key(track)
    assert theta_key(np.zeros(5)) == theta_key(-np.zeros(5))


def test_the_key_records_what_auto_resolved_to(config, tmp_path):
    track, settings = config.track, config.settings
    auto = bank_of(config, tmp_path)
    assert "auto" not in (auto.settings.derivatives, auto.settings.linear_solver)
    resolved = settings.replace(derivatives=auto.settings.derivatives, linear_solver=auto.settings.linear_solver)
    assert TrajectoryBank(track, resolved, tmp_path).folder == auto.folder  # "auto" is what it resolved to
    symbolic = TrajectoryBank(track, settings.replace(derivatives="symbolic"), tmp_path)
    mumps = TrajectoryBank(track, settings.replace(linear_solver="mumps"), tmp_path)
    assert len({auto.folder, symbolic.folder, mumps.folder}) == 3  # laps of other choices kept apart


def test_the_horizon_solver_is_not_in_the_key(config):
    track, settings = config.track, config.settings
    assert settings.replace(solver="ipopt").lap_key(track) == settings.replace(solver="fatrop").lap_key(track)


def test_default_process_pool(config, tmp_path):
    summary = bank_of(config, tmp_path).build(THETAS[:2], workers=2, progress=False)
    assert summary.success.all()


def test_dask_local_cluster(config, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            summary = bank_of(config, tmp_path).build(THETAS, executor=client.get_executor(), progress=False)
    assert summary.success.all()
    assert summary.lap_time_s.notna().all()


def test_trajectory_solves_missing_thetas_once(config, tmp_path):
    bank = bank_of(config, tmp_path)
    first = bank.trajectory(THETAS[0])
    assert bank.is_done(THETAS[0]) and first.success
    second = bank.trajectory(THETAS[0])
    pd.testing.assert_frame_equal(first.df, second.df)


def test_a_broken_pool_is_raised_and_never_cached(config, tmp_path):
    from concurrent.futures.process import BrokenProcessPool

    from planner.bank import BankInfrastructureError

    class BrokenPool(ThreadPoolExecutor):
        def submit(self, fn, *args, **kwargs):
            future = Future()
            future.set_exception(BrokenProcessPool("a worker was killed"))
            return future

    bank = bank_of(config, tmp_path)
    with pytest.raises(BankInfrastructureError, match="nothing was recorded"):
        bank.build(THETAS[:2], executor=BrokenPool(1), progress=False)
    assert not any(bank.is_done(theta) for theta in THETAS[:2])  # a re-run retries them
    summary = bank.build(THETAS[:1], executor=ThreadPoolExecutor(1), progress=False)
    assert summary.success.all()


#: A line of three grid neighbours along the last weight, and a theta of its own.
LINE = np.array([[-1.0, -2.0, -1.0, -2.0, w] for w in (-1.0, -3.0, -2.0)])
LONE = np.array([[-2.0, -1.0, -1.0, -2.0, -2.0]])


def test_warm_chains_are_lines_along_the_last_weight():
    chains = warm_chains(np.vstack([LINE[:1], LONE, LINE[1:]]))
    assert len(chains) == 2
    np.testing.assert_array_equal(chains[0], LINE[[1, 2, 0]])  # ordered along the last weight
    np.testing.assert_array_equal(chains[1], LONE)


def test_a_warm_bank_has_the_cold_laps_and_its_own_folder(config, tmp_path):
    warm_config = LapSpec(config.track, config.settings.replace(warm_start=True))
    assert warm_config.settings.lap_key(config.track) != config.settings.lap_key(config.track)
    cold_bank, warm_bank = bank_of(config, tmp_path), bank_of(warm_config, tmp_path)
    thetas = np.vstack([LINE, LONE])
    cold_bank.build(thetas, executor=ThreadPoolExecutor(1), progress=False)
    executor = CountingExecutor()
    summary = warm_bank.build(thetas, executor=executor, progress=False)
    assert summary.success.all() and len(executor.submitted) == 2  # the line and the lone theta
    for theta in thetas:
        warm, cold = warm_bank.load(theta), cold_bank.load(theta)
        assert warm.lap_time_s == pytest.approx(cold.lap_time_s, rel=1e-5)
    chain = warm_chains(LINE)[0]
    first, second = warm_bank.load(chain[0]), warm_bank.load(chain[1])
    assert first.iterations == cold_bank.load(chain[0]).iterations  # the chain starts cold
    assert second.iterations < cold_bank.load(chain[1]).iterations  # and goes on warm


def test_a_warm_bank_resumes_a_chain_with_the_same_laps(config, tmp_path):
    bank = bank_of(LapSpec(config.track, config.settings.replace(warm_start=True)), tmp_path)
    bank.build(LINE, executor=ThreadPoolExecutor(1), progress=False)
    middle = warm_chains(LINE)[0][1]
    before = bank.load(middle)
    (bank.folder / f"{theta_key(middle)}.parquet").unlink()  # as if interrupted before storing it
    executor = CountingExecutor()
    bank.build(LINE, executor=executor, progress=False)
    assert len(executor.submitted) == 1 and len(executor.submitted[0]) == 3  # the whole chain again
    pd.testing.assert_frame_equal(bank.load(middle).df, before.df, check_exact=True)
    again = CountingExecutor()
    bank.build(LINE, executor=again, progress=False)
    assert again.submitted == []


def test_a_chain_goes_on_cold_after_a_theta_that_raises(config):
    chain = np.array([[-1.0, -2.0, -1.0, -2.0, w] for w in (-5.0, -2.0, -1.0)])  # -5 is out of bounds
    outcomes = solve_chain_in_worker(config, chain)
    assert isinstance(outcomes[0], ValueError)
    assert not outcomes[1].warm_started and outcomes[2].warm_started
    assert outcomes[2].solution is None  # the duals stay in the worker
