r"""The scorecard: every leave-one-out passenger and the misleading prior, noise-free and noisy.

Cases (each with ``noise`` ``none`` and ``noisy``, see
:func:`planner.drivers.decision_makers.calibrated_noise_std`):

* ``loo``: each of the five synthetic styles as the passenger, the virtual DM's driver
  model from the other four;
* ``misleading``: the ``racing`` passenger with a virtual DM of the comfortable styles
  ``relaxed, smooth, brisk``.

Methods: the public ones by default (:data:`botorch_pkpbo.methods.PUBLIC_METHODS`: the
default :data:`~botorch_pkpbo.methods.DEFAULT_METHOD`, ``pk_pbo_paper``, ``pibo_pbo``,
``standard_pbo`` and ``glisp``), any named method with ``--methods``, every method
meeting the same passenger (same answer-noise stream per trial). Jobs (case x method x trial)
run in a process pool (``--workers``, both cores by default) or on a
``dask.distributed`` cluster (``--scheduler``), through
:class:`~pkpbo.simulation.executor.StudyExecutor` (a job whose worker is lost runs again),
each written as it finishes to ``runs/<case>/<method>-trial<k>.csv.gz``, so an
interrupted scorecard resumes where it stopped; trial 0 of every case runs first.
``scorecard.json`` / ``scorecard.md`` and ``scorecard.png`` are written from the data at
the end (``--summarize-only`` rewrites them from the runs of trials ``0..--trials - 1``). The commit that
produced each method's runs is kept in ``runs_commits.json``; ``--rerun METHODS``
deletes those methods' runs and runs them again with the current code (the other
methods' runs are kept, and keep their commits).

Run: ``pkpbo scorecard`` (``--trials``, ``--iterations``, ``--track FILE`` for any
TUMFTM-format centreline, ``--cases`` for a subset of the cases, ``--output``, ``--cache``).
"""

from __future__ import annotations

import functools
import json
import math
import os
import shlex
import sys
import time
from concurrent.futures import Executor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import torch

from botorch_pkpbo.methods import DEFAULT_METHOD
from botorch_pkpbo.methods import METHODS as PBO_SETTINGS
from pkpbo.pipeline import grid_bank
from pkpbo.simulation import report, run_cost
from pkpbo.simulation import scorecard_summary as summary
from pkpbo.simulation.executor import StudyExecutor
from pkpbo.simulation.experiment import QUICK, cached_setup, git_commit, run_named_job, write_atomically
from pkpbo.simulation.options import KNOWN_METHODS, scorecard_parser
from pkpbo.simulation.runs import PBO_METHODS, RULE_KIND
from pkpbo.simulation.scorecard_folder import (  # noqa: F401 (check_base_config, PASSENGER_FILE: part of this API)
    PASSENGER_FILE,
    best_rides_asked,
    check_base_config,
    check_passenger,
    compact_runs,
    delete_runs,
    existing_run,
    judged_method,
    keep_passengers,
    record_runs_commit,
    recorded_grid,
    recorded_optimum,
    recorded_passenger,
    restore_passengers,
    run_file,
    run_files,
    runs_commits,
)
from pkpbo.simulation.scorecard_report import (  # noqa: F401 (goals: part of this API)
    BASELINES,
    JUDGED_BEFORE_THE_KEY,
    REPORTED,
    figure,
    goals,
    markdown,
    track_name,
)
from pkpbo.simulation.setup import NOISE_LEVELS, StudyConfig, passenger_fingerprint
from planner.drivers.demonstrations import STYLES as SYNTHETIC_STYLES

if TYPE_CHECKING:
    from pkpbo.simulation.setup import StudySetup

#: The passengers, in the order the tables report them.
STYLES = tuple(SYNTHETIC_STYLES)
METHODS = KNOWN_METHODS
#: Methods that ignore the virtual DM: their runs depend on the passenger, noise and
#: trial only, so a case that shares those with another reuses its runs.
PRIOR_FREE = ("standard_pbo", "glisp")
NOISES = NOISE_LEVELS
MISLEADING_DM = ("relaxed", "smooth", "brisk")


@dataclass(frozen=True)
class Case:
    r"""One passenger, one virtual DM, one noise level."""

    study: str
    passenger: str
    dm_styles: tuple[str, ...]
    noise: str

    @property
    def name(self) -> str:
        r"""Folder name of the case."""
        return f"{self.study}-{self.passenger}-{self.noise}"

    def config(self, base: StudyConfig) -> StudyConfig:
        r"""The study configuration of the case."""
        return replace(base, passenger_style=self.passenger, dm_styles=list(self.dm_styles), noise=self.noise)


def cases() -> list[Case]:
    r"""The scorecard's cases, in the order they are reported."""
    out = []
    for noise in NOISES:
        out += [Case("loo", s, tuple(o for o in STYLES if o != s), noise) for s in STYLES]
        out.append(Case("misleading", "racing", MISLEADING_DM, noise))
    return out


def prepare_case(config: StudyConfig, cache: Path) -> dict[str, object]:
    r"""Build a case's cached setup (grid utilities, best utility) in a worker.

    Returns:
        The passenger's :func:`~pkpbo.simulation.setup.passenger_fingerprint`.
    """
    torch.set_num_threads(1)
    return passenger_fingerprint(cached_setup(config, cache))


def run_job(config: StudyConfig, method: str, trial: int, path: Path, cache: Path) -> Path:
    r"""Run one method x trial of a case and write its rows atomically to ``path``."""
    return run_named_job(config, method, trial, path, cache)


def final_recommendation_metrics(setup: StudySetup, theta: np.ndarray) -> tuple[float, float]:
    r"""RMS speed difference (km/h) to the passenger's mean profile and the share of the lap
    inside the passenger's 2-sigma band, for one recommended ``theta`` (full, 5-D)."""
    lap = setup.bank.trajectory(theta)
    if lap is None:
        return float("nan"), float("nan")
    s, v = lap.df.s.to_numpy(), lap.df.v.to_numpy()
    mean, variance = setup.passenger_model.predict(s)
    error = v - mean
    return float(np.sqrt(np.mean(error**2)) * 3.6), float(np.mean(np.abs(error) <= 2 * np.sqrt(variance)))


def _median_list(values: pd.Series, iterations: int) -> list[float | None]:
    return [None if not np.isfinite(v) else float(v) for v in values.reindex(range(iterations + 1))]


def _intervals(per_trial: pd.DataFrame, column: str, iterations: int) -> dict[str, list[float] | None]:
    return {
        str(i): (lambda ci: None if ci is None else list(ci))(
            summary.median_interval(per_trial[per_trial.iteration == i][column].to_numpy())
        )
        for i in REPORTED
        if i <= iterations
    }


def _rule_medians(runs: pd.DataFrame, iterations: int) -> dict[str, dict[str, object]]:
    r"""Per recommendation rule logged in ``runs`` (one method's): the median regret per
    answer and its 90% intervals."""
    out: dict[str, dict[str, object]] = {}
    for kind in sorted(k for k in runs.kind.unique() if k.startswith(RULE_KIND)):
        rows = runs[runs.kind == kind]
        per_trial = rows.groupby(["trial", "iteration"]).regret.first().reset_index()
        out[kind.removeprefix(RULE_KIND)] = {
            "regret_median": _median_list(rows.groupby("iteration").regret.median(), iterations),
            "regret_ci90": _intervals(per_trial, "regret", iterations),
        }
    return out


def with_yardstick(setup: StudySetup, best_asked: dict[str, float]) -> StudySetup:
    r"""``setup`` measured against the best ride known for its passenger: the searched
    optimum, or a ride a run of the folder asked that beats it (``best_asked``, by
    passenger). The uncomfortable threshold moves with it (it is a regret)."""
    seen = best_asked.get(setup.config.passenger_name, -math.inf)
    if seen <= setup.best_utility:
        return setup
    gain = seen - setup.best_utility
    return replace(setup, best_utility=seen, uncomfortable_threshold=setup.uncomfortable_threshold + gain)


def summarize_case(
    case: Case,
    config: StudyConfig,
    folder: Path,
    cache: Path,
    judged: str = DEFAULT_METHOD,
    best_asked: dict[str, float] | None = None,
) -> dict | None:
    r"""The case's entry of ``scorecard.json`` from its runs (``None`` without runs).

    Each trial's regret is measured against the optimum of the passenger it met (with
    distinct passengers, :attr:`StudyConfig.individual_passengers`, each trial's own):
    the one the runs were made against (:func:`recorded_passenger`; searched where the
    folder recorded none), or the best ride any run of the folder asked of that passenger
    where it is better (:func:`with_yardstick`; the entry's ``optimum_beaten`` names them).
    Thresholds come from the runs' machine's grid utilities (:func:`recorded_grid`);
    ``grid_differs_from_runs`` names the trials whose fingerprint here is not the runs'.
    """
    case_runs = folder / "runs" / case.name
    if not (paths := run_files(case_runs)):
        return None
    raw = pd.concat([pd.read_csv(p) for p in paths], ignore_index=True)
    raw = raw[raw.trial < config.trials]  # trials 0..trials-1, as the runs: a folder may hold more
    if raw.empty:
        return None
    asked, each = best_rides_asked(folder) if best_asked is None else best_asked, config.individual_passengers
    met = {t: recorded_passenger(case_runs, t if each else None) for t in map(int, sorted(raw.trial.unique()))}
    grids = {t: recorded_grid(folder, config.for_trial(t).passenger_name, m) for t, m in met.items()}
    searched = {t: cached_setup(config.for_trial(t), cache, recorded_optimum(m), grids[t]) for t, m in met.items()}
    fingerprints = {t: passenger_fingerprint(setup) for t, setup in searched.items()}
    setups = {t: with_yardstick(setup, asked) for t, setup in searched.items()}
    runs = pd.concat(
        [report.add_regret(raw[raw.trial == t], setup.best_utility)[0] for t, setup in setups.items()],
        ignore_index=True,
    )
    threshold = runs.trial.map({t: setup.uncomfortable_threshold for t, setup in setups.items()})
    runs = runs.assign(uncomfortable=runs.regret > threshold)
    curves = report.simple_regret(runs, config.iterations)
    theta_columns = [c for c in runs.columns if c.startswith("theta_")]
    methods = {}
    for method in [m for m in METHODS if m in set(runs.method)]:
        mine = runs[runs.method == method]
        queries, recs = mine[mine.kind == "query"], mine[mine.kind == "recommendation"]
        mine_curves = curves[curves.method == method]
        simple = mine_curves.groupby("iteration").simple_regret.median()
        final = recs[recs.iteration == recs.iteration.max()]
        metrics = np.array(
            [
                final_recommendation_metrics(setups[int(trial)], row)
                for trial, row in zip(final.trial, final[theta_columns].to_numpy())
            ]
        )
        rec_per_trial = recs.groupby(["trial", "iteration"]).regret.first().reset_index()
        methods[method] = {
            "trials": int(mine.trial.nunique()),
            "simple_regret_median": _median_list(simple, config.iterations),
            "simple_regret_ci90": _intervals(mine_curves, "simple_regret", config.iterations),
            "recommendation_regret_median": _median_list(recs.groupby("iteration").regret.median(), config.iterations),
            "recommendation_regret_ci90": _intervals(rec_per_trial, "regret", config.iterations),
            "recommendation_regret_per_trial": _per_trial(rec_per_trial, "regret", config.iterations),
            "simple_regret_per_trial": _per_trial(mine_curves, "simple_regret", config.iterations),
            "rms_speed_error_kmh": float(np.nanmedian(metrics[:, 0])) if len(metrics) else None,
            "within_2sigma_share": float(np.nanmedian(metrics[:, 1])) if len(metrics) else None,
            "uncomfortable_share": float(queries.uncomfortable.mean()),
            "wall_time_per_trial_median_s": float(mine.groupby("trial").wall_time_s.first().median()),
            "diagnostics": summary.diagnostics_summary(queries),
            "recommendation_rules": _rule_medians(mine, config.iterations),
        }
    compared = curves[curves.method.isin([m for m in methods if m in (judged, *BASELINES)])]
    wins = {str(i): summary.win_shares(compared, i) for i in (10, 20) if i <= config.iterations}
    first_pair = runs[(runs.method == judged) & (runs.kind == "query") & (runs.iteration == 1)]
    first_ride = first_pair.groupby("trial").regret.min().median() if len(first_pair) else float("nan")
    queries = runs[runs.kind == "query"]
    return {
        "study": case.study,
        "track": track_name(config.track),
        "passenger": case.passenger,
        "dm_styles": list(case.dm_styles),
        "noise": case.noise,
        "distinct_passengers": bool(config.individual_passengers),
        "passengers": {str(t): fingerprint for t, fingerprint in fingerprints.items()},
        "grid_differs_from_runs": [t for t, m in met.items() if m and m != fingerprints[t]],
        "noise_std": float(np.median([setup.passenger.noise_std for setup in setups.values()])),
        "best_utility": float(np.median([setup.best_utility for setup in setups.values()])),
        "best_utilities": [float(setup.best_utility) for setup in setups.values()],
        "optimum_beaten": {
            setup.config.passenger_name: {"searched": searched[t].best_utility, "best_ride_asked": setup.best_utility}
            for t, setup in setups.items()
            if setup.best_utility > searched[t].best_utility
        },
        "uncomfortable_regret_threshold": float(np.median([s.uncomfortable_threshold for s in setups.values()])),
        "dm_best_grid_regret": float(np.median([_dm_best_grid_regret(setup) for setup in setups.values()])),
        "pk_pbo_first_pair_better_ride_regret": None if not np.isfinite(first_ride) else float(first_ride),
        "win_share": wins,
        "passenger_consistency": _one_passenger_per_trial(queries, theta_columns),
        "methods": methods,
    }


def summary_job(
    case: Case, config: StudyConfig, folder: Path, cache: Path, judged: str, best_asked: dict[str, float]
) -> dict | None:
    r""":func:`summarize_case` in a worker (one thread: PairwiseGP fits were far slower with more)."""
    torch.set_num_threads(1)
    return summarize_case(case, config, folder, cache, judged, best_asked)


def _summaries(base: StudyConfig, folder: Path, cache: Path, judged: str, study: StudyExecutor) -> list[dict | None]:
    r"""Every case's summary, in :func:`cases`' order, the cases spread over the workers
    (each builds the setups of its case's passengers)."""
    best_asked = best_rides_asked(folder)  # once: every case of a passenger reads the same
    jobs = [(case, case.config(base), folder, cache, judged, best_asked) for case in cases()]
    entries: list[dict | None] = [None] * len(jobs)
    for index, entry in study.map_jobs(summary_job, jobs, desc="summary"):
        entries[index] = entry
    return entries


def _dm_best_grid_regret(setup: StudySetup) -> float:
    r"""The passenger's regret of the virtual DM's best grid point."""
    dm_best = setup.prior.grid[int(np.argmax(setup.prior.utilities))]
    return float(setup.best_utility - setup.passenger.utility(dm_best))


def _per_trial(per_trial: pd.DataFrame, column: str, iterations: int) -> dict[str, dict[str, float]]:
    r"""``{answers: {trial: value}}`` at the reported answers (what intervals over
    passengers and ratios between methods are computed from)."""
    out: dict[str, dict[str, float]] = {}
    for i in (i for i in REPORTED if i <= iterations):
        at = per_trial[per_trial.iteration == i].groupby("trial")[column].first()
        out[str(i)] = {str(int(t)): float(v) for t, v in at.items() if np.isfinite(v)}
    return out


def _one_passenger_per_trial(queries: pd.DataFrame, theta_columns: list[str]) -> dict[str, float]:
    r""":func:`~pkpbo.simulation.scorecard_summary.one_passenger` within each passenger (two
    people may give one ride two utilities), summed over them."""
    column = "passenger" if "passenger" in queries else None
    groups = [group for _, group in queries.groupby(column)] if column else [queries]
    parts = [summary.one_passenger(group, theta_columns) for group in groups]
    return {
        "rides": int(sum(p["rides"] for p in parts)),
        "rides_with_two_utilities": int(sum(p["rides_with_two_utilities"] for p in parts)),
        "largest_spread": float(max((p["largest_spread"] for p in parts), default=0.0)),
    }


def main(
    argv: list[str] | None = None, output: Path = Path("results") / "scorecard", prog: str = "pkpbo scorecard"
) -> dict:
    parser = scorecard_parser(prog, output)
    args = parser.parse_args(argv)
    methods = [m for m in args.methods.split(",") if m]
    rerun = [m for m in args.rerun.split(",") if m]
    unknown = [m for m in methods + rerun if m not in METHODS]
    if unknown:
        parser.error(f"unknown method(s) {unknown}; choose from {list(METHODS)}")
    names = [c.name for c in cases()]
    chosen = [c for c in args.cases.split(",") if c] or names
    unknown_cases = [c for c in chosen if c not in names]
    if unknown_cases:
        parser.error(f"unknown case(s) {unknown_cases}; choose from {names}")
    command = f"{prog} " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    base = StudyConfig(
        track=args.track,
        iterations=args.iterations,
        trials=args.trials,
        num_restarts=args.num_restarts,
        raw_samples=args.raw_samples,
        individual_passengers=args.passengers == "distinct",
    )
    if args.quick:
        base = replace(base, **{k: v for k, v in QUICK.items() if k not in ("trials", "iterations")})
    folder = args.output
    folder.mkdir(parents=True, exist_ok=True)
    check_base_config(folder, base)
    compact_runs(folder)  # runs written as plain CSV before runs were compressed
    judged = judged_method(folder, args.judge)
    start = time.perf_counter()
    with StudyExecutor(workers=args.workers, scheduler=args.scheduler) as study:
        if not args.summarize_only:
            delete_runs(folder, rerun)
            record_runs_commit(folder, methods)
            _run_all(base, methods, [c for c in cases() if c.name in chosen], folder, args.cache, study)
        entries = _summaries(base, folder.resolve(), args.cache.resolve(), judged, study)
    commits = runs_commits(folder)
    scorecard = {
        "command": command,
        "git_commit": commits.get(METHODS[0]),
        "runs_git_commits": commits,
        "summary_git_commit": git_commit(),
        "judged_method": judged,
        "iterations": args.iterations,
        "workers": args.workers,
        "cluster": args.scheduler is not None,
        "wall_time_s": time.perf_counter() - start,
        "cases": [e for e in entries if e is not None],
    }
    (folder / "scorecard.json").write_text(json.dumps(scorecard, indent=2) + "\n")
    (folder / "scorecard.md").write_text(markdown(scorecard))
    figure(scorecard).savefig(folder / "scorecard.png", dpi=100)
    print(f"wrote {folder / 'scorecard.json'}, scorecard.md and scorecard.png")
    return scorecard


def _solve_bank(config: StudyConfig, cache: Path, executor: Executor) -> str:
    r"""Build the bank of ``config``; returns its key."""
    return grid_bank(config.planner_spec, config.space, config.points_per_dim, cache, executor=executor)[0].key


def _one_config_per_bank(configs: list[StudyConfig]) -> list[StudyConfig]:
    r"""One of ``configs`` for each distinct trajectory bank (the cases share theirs)."""
    banks: dict[str, StudyConfig] = {}
    for config in configs:
        banks.setdefault(config.key("track", "step_m", "points_per_dim", "free_dims", "fixed_theta"), config)
    return list(banks.values())


def _twin_key(case: Case, method: str, trial: int) -> tuple:
    r"""Runs with equal keys are equal: a prior-free method ignores the virtual DM, and
    two named PBO methods with the same settings make the same run."""
    dm = () if method in PRIOR_FREE else case.dm_styles
    preset = PBO_METHODS.get(method, method)
    settings = json.dumps(PBO_SETTINGS.get(preset), sort_keys=True) if preset in PBO_SETTINGS else method
    return (case.passenger, case.noise, dm, settings, trial)


def _run_all(
    base: StudyConfig, methods: list[str], chosen: list[Case], folder: Path, cache: Path, study: StudyExecutor
) -> None:
    # workers write and read these: as absolute paths, as a worker's folder is not the driver's
    folder, cache = folder.resolve(), cache.resolve()
    jobs = [(case, method, trial) for trial in range(base.trials) for case in chosen for method in methods]

    def path_of(case: Case, method: str, trial: int) -> Path:
        return run_file(folder / "runs" / case.name, method, trial)

    finished = {(c, m, t): existing_run(folder / "runs" / c.name, m, t) for c, m, t in jobs}
    todo = [job for job, path in finished.items() if path is None]
    if not todo:
        return
    done = {_twin_key(*job): path for job, path in finished.items() if path is not None}
    to_make = {key: method for key, method in ((_twin_key(*job), job[1]) for job in todo) if key not in done}
    workers = study.workers or os.cpu_count() or 1
    hours = run_cost.estimated_hours(
        [(method, base.iterations) for method in to_make.values()], workers, run_cost.run_seconds(folder)
    )
    print(f"scorecard: {len(to_make)} runs to make, estimated {hours:.1f} h on {workers} worker(s)", flush=True)
    lap_keys = []
    for config in _one_config_per_bank([c.config(base) for c, _, _ in todo]):
        # on all workers, before the setups: setups running side by side would each solve the same bank
        lap_keys.append(study.call(functools.partial(_solve_bank, config, cache)))
        restore_passengers(folder, cache, lap_keys[-1])
    # trial by trial, so that an interrupted scorecard has whole trials of every case
    for trial in sorted({t for _, _, t in todo}):
        of_trial = [(c, m, t) for c, m, t in todo if t == trial]
        fingerprints = _prepare_passengers(base, of_trial, cache, study)
        for case in {c for c, _, _ in of_trial}:
            passenger = fingerprints[case.config(base).for_trial(trial).passenger_name]
            check_passenger(folder / "runs" / case.name, passenger, trial if base.individual_passengers else None)
        twins: dict[tuple, list[Path]] = {}
        runs: list[tuple] = []
        for c, m, t in of_trial:
            key = _twin_key(c, m, t)
            if key in done:
                _copy_atomically(done[key], path_of(c, m, t))
            elif key in twins:
                twins[key].append(path_of(c, m, t))
            else:
                twins[key] = []
                runs.append((key, (c.config(base), m, t, path_of(c, m, t), cache)))
        for lap_key in lap_keys:
            keep_passengers(folder, cache, lap_key)  # before the runs: the yardstick they are measured by
        for index, written in study.map_jobs(
            run_job, [job for _, job in runs], desc=f"scorecard: runs of trial {trial}"
        ):
            for twin in twins[runs[index][0]]:
                _copy_atomically(written, twin)


def _prepare_passengers(
    base: StudyConfig, todo: list[tuple[Case, str, int]], cache: Path, study: StudyExecutor
) -> dict[str, dict[str, object]]:
    r"""Build every setup the ``todo`` runs need; returns each passenger's fingerprint.

    One setup per passenger first: it searches the passenger's optimum, which that
    passenger's other setups (other virtual DMs) then read from the cache instead of
    searching again.
    """
    needed: dict[str, StudyConfig] = {}
    for case, _, trial in todo:
        config = case.config(base).for_trial(trial)
        needed.setdefault(config.passenger_name + "|" + ",".join(case.dm_styles), config)
    first = {config.passenger_name: config for config in needed.values()}
    rest = [config for config in needed.values() if config not in first.values()]
    fingerprints: dict[str, dict[str, object]] = {}
    for wave in (list(first.values()), rest):
        for index, fingerprint in study.map_jobs(prepare_case, [(c, cache) for c in wave], desc="scorecard: setups"):
            fingerprints[wave[index].passenger_name] = fingerprint
    return fingerprints


def _copy_atomically(source: Path, target: Path) -> None:
    r"""A twin's run under the target's method name (``<method>-trial<k>.csv.gz``)."""
    method = target.name.rsplit("-trial", 1)[0]
    write_atomically(pd.read_csv(source).assign(method=method), target)
