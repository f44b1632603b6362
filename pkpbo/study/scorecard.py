r"""The scorecard: every leave-one-out passenger and the misleading prior, noise-free and noisy.

Cases (each with ``noise`` ``none`` and ``noisy``, see
:func:`planner.drivers.decision_makers.calibrated_noise_std`):

* ``loo``: each of the five synthetic styles as the passenger, the virtual DM's driver
  model from the other four;
* ``misleading``: the ``racing`` passenger with a virtual DM of the comfortable styles
  ``relaxed, smooth, brisk``.

Methods: the library's named methods (:data:`botorch_pkpbo.methods.METHODS`; the default
:data:`~botorch_pkpbo.methods.DEFAULT_METHOD`; ``pk_pbo_paper``: beta 10,
largest-difference pairs, EUBO), ``standard_pbo`` and ``glisp``, every method meeting
the same passenger (same answer-noise stream per trial). Jobs (case x method x trial)
run in a process pool (``--workers``, both cores by default) or on a
``dask.distributed`` cluster (``--scheduler``), through
:class:`~pkpbo.study.executor.StudyExecutor` (a job whose worker is lost runs again),
each written as it finishes to ``runs/<case>/<method>-trial<k>.csv``, so an
interrupted scorecard resumes where it stopped; trial 0 of every case runs first.
``scorecard.json`` / ``scorecard.md`` and ``scorecard.png`` are written from the data at
the end (``--summarize-only`` rewrites them from whatever runs exist). The commit that
produced each method's runs is kept in ``runs_commits.json``; ``--rerun METHODS``
deletes those methods' runs and runs them again with the current code (the other
methods' runs are kept, and keep their commits).

Run: ``pkpbo scorecard`` (``--trials``, ``--iterations``, ``--track FILE`` for any
TUMFTM-format centreline, ``--cases`` for a subset of the cases, ``--output``,
``--cache``).
"""

from __future__ import annotations

import functools
import json
import math
import operator
import shlex
import sys
import time
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import torch
from tqdm.auto import tqdm

from botorch_pkpbo.methods import DEFAULT_METHOD
from botorch_pkpbo.methods import METHODS as PBO_SETTINGS
from pkpbo.pipeline import grid_bank
from pkpbo.study import report
from pkpbo.study import scorecard_summary as summary
from pkpbo.study.executor import StudyExecutor
from pkpbo.study.experiment import QUICK, cached_setup, git_commit, run_named_job, write_atomically
from pkpbo.study.options import KNOWN_METHODS, scorecard_parser
from pkpbo.study.runs import PBO_METHODS, RULE_KIND
from pkpbo.study.scorecard_report import (  # noqa: F401 (goals: part of this API)
    BASELINES,
    JUDGED_BEFORE_THE_KEY,
    REPORTED,
    figure,
    goals,
    markdown,
    track_name,
)
from pkpbo.study.setup import NOISE_LEVELS, StudyConfig, passenger_fingerprint
from planner.drivers.demonstrations import STYLES as SYNTHETIC_STYLES

if TYPE_CHECKING:
    from pkpbo.study.setup import StudySetup

#: The passengers, in the order the tables report them.
STYLES = tuple(SYNTHETIC_STYLES)
METHODS = KNOWN_METHODS
#: The file of a case folder that names the passenger its runs met (:func:`check_passenger`).
PASSENGER_FILE = "passenger.json"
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
        The passenger's :func:`~pkpbo.study.setup.passenger_fingerprint`.
    """
    torch.set_num_threads(1)
    return passenger_fingerprint(cached_setup(config, cache))


def check_passenger(folder: Path, fingerprint: dict[str, object]) -> None:
    r"""Refuse to add runs to a case folder whose runs met another passenger.

    The first runs of a case write ``passenger.json`` (the
    :func:`~pkpbo.study.setup.passenger_fingerprint`); later runs must match it.

    Args:
        folder: A case's runs folder.
        fingerprint: The passenger this cache's runs would meet.

    Raises:
        SystemExit: If the folder's runs met another passenger (e.g. a cache built on
            another machine), naming what differs.
    """
    path = folder / PASSENGER_FILE
    if not path.exists():
        folder.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(fingerprint, indent=2) + "\n")
        return
    stored = json.loads(path.read_text())
    detail = _differences(stored, fingerprint, ("runs", "this cache"), _same_field)
    if detail:
        raise SystemExit(
            f"the runs in {folder} met another passenger than this cache's ({detail}); their regrets would not "
            "be comparable. Run with the cache those runs were made with, or move the runs away."
        )


#: The relative tolerance of a fingerprint's searched best utility: two searches of
#: one passenger on one machine ended 4e-16 apart, where another machine's was 5 off.
BEST_UTILITY_RTOL = 1e-9


def _differences(
    stored: dict[str, object],
    current: dict[str, object],
    labels: tuple[str, str],
    same: Callable[[object, object], bool] = operator.eq,
) -> str:
    r"""``"key: <label> stored, <label> current; ..."`` for every key whose values are not
    ``same``; empty where none differs."""
    keys = sorted(k for k in set(stored) | set(current) if not same(stored.get(k), current.get(k)))
    return "; ".join(f"{k}: {labels[0]} {stored.get(k)!r}, {labels[1]} {current.get(k)!r}" for k in keys)


def _same_field(stored: object, current: object) -> bool:
    if isinstance(stored, float) and isinstance(current, float):
        return math.isclose(stored, current, rel_tol=BEST_UTILITY_RTOL)
    return stored == current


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


def summarize_case(
    case: Case, config: StudyConfig, folder: Path, cache: Path, judged: str = DEFAULT_METHOD
) -> dict | None:
    r"""The case's entry of ``scorecard.json`` from its runs (``None`` without runs)."""
    paths = sorted((folder / "runs" / case.name).glob("*.csv"))
    if not paths:
        return None
    setup = cached_setup(config, cache)
    runs = pd.concat([pd.read_csv(p) for p in paths], ignore_index=True)
    runs, best = report.add_regret(runs, setup.best_utility)
    curves = report.simple_regret(runs, config.iterations)
    theta_columns = [c for c in runs.columns if c.startswith("theta_")]
    methods = {}
    for method in [m for m in METHODS if m in set(runs.method)]:
        mine = runs[runs.method == method]
        queries, recs = mine[mine.kind == "query"], mine[mine.kind == "recommendation"]
        mine_curves = curves[curves.method == method]
        simple = mine_curves.groupby("iteration").simple_regret.median()
        final = recs[recs.iteration == recs.iteration.max()]
        metrics = np.array([final_recommendation_metrics(setup, row) for row in final[theta_columns].to_numpy()])
        rec_per_trial = recs.groupby(["trial", "iteration"]).regret.first().reset_index()
        methods[method] = {
            "trials": int(mine.trial.nunique()),
            "simple_regret_median": _median_list(simple, config.iterations),
            "simple_regret_ci90": _intervals(mine_curves, "simple_regret", config.iterations),
            "recommendation_regret_median": _median_list(recs.groupby("iteration").regret.median(), config.iterations),
            "recommendation_regret_ci90": _intervals(rec_per_trial, "regret", config.iterations),
            "rms_speed_error_kmh": float(np.nanmedian(metrics[:, 0])) if len(metrics) else None,
            "within_2sigma_share": float(np.nanmedian(metrics[:, 1])) if len(metrics) else None,
            "uncomfortable_share": float((queries.regret > setup.uncomfortable_threshold).mean()),
            "wall_time_per_trial_median_s": float(mine.groupby("trial").wall_time_s.first().median()),
            "diagnostics": summary.diagnostics_summary(queries),
            "recommendation_rules": _rule_medians(mine, config.iterations),
        }
    compared = curves[curves.method.isin([m for m in methods if m in (judged, *BASELINES)])]
    wins = {str(i): summary.win_shares(compared, i) for i in (10, 20) if i <= config.iterations}
    dm_best = setup.prior.grid[int(np.argmax(setup.prior.utilities))]
    first_pair = runs[(runs.method == judged) & (runs.kind == "query") & (runs.iteration == 1)]
    first_ride = first_pair.groupby("trial").regret.min().median() if len(first_pair) else float("nan")
    return {
        "study": case.study,
        "track": track_name(config.track),
        "passenger": case.passenger,
        "dm_styles": list(case.dm_styles),
        "noise": case.noise,
        "noise_std": float(setup.passenger.noise_std),
        "best_utility": best,
        "uncomfortable_regret_threshold": float(setup.uncomfortable_threshold),
        "dm_best_grid_regret": float(best - setup.passenger.utility(dm_best)),
        "pk_pbo_first_pair_better_ride_regret": None if not np.isfinite(first_ride) else float(first_ride),
        "win_share": wins,
        "passenger_consistency": summary.one_passenger(runs[runs.kind == "query"], theta_columns),
        "methods": methods,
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
    )
    if args.quick:
        base = replace(base, **{k: v for k, v in QUICK.items() if k not in ("trials", "iterations")})
    folder = args.output
    folder.mkdir(parents=True, exist_ok=True)
    check_base_config(folder, base)
    judged = judged_method(folder, args.judge)
    start = time.perf_counter()
    if not args.summarize_only:
        delete_runs(folder, rerun)
        record_runs_commit(folder, methods)
        with StudyExecutor(workers=args.workers, scheduler=args.scheduler) as study:
            _run_all(base, methods, [c for c in cases() if c.name in chosen], folder, args.cache, study)
    commits = runs_commits(folder)
    entries = [
        summarize_case(case, case.config(base), folder, args.cache, judged) for case in tqdm(cases(), desc="summary")
    ]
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


def check_base_config(folder: Path, base: StudyConfig) -> None:
    r"""Refuse a scorecard folder whose runs were made with another configuration, then
    record ``base`` as the folder's (``base_config.json``).

    Only the number of trials may differ: trial ``k`` is the same run whatever the
    count, so a folder of 2 trials grows to 4 by running it with ``--trials 4``; the
    folder records the most trials it was run with.

    Raises:
        SystemExit: If ``base`` differs from the folder's configuration in anything but
            ``trials``, naming what differs.
    """
    path = folder / "base_config.json"
    wanted = asdict(base)
    if path.exists():
        stored = json.loads(path.read_text())
        detail = _differences(
            {k: v for k, v in stored.items() if k != "trials"},
            {k: v for k, v in wanted.items() if k != "trials"},
            ("folder", "requested"),
        )
        if detail:
            raise SystemExit(
                f"{folder} holds a scorecard of another configuration ({detail}); delete it or choose --output."
            )
        wanted["trials"] = max(wanted["trials"], stored.get("trials", 0))  # fewer trials run fewer, delete none
    path.write_text(json.dumps(wanted, indent=2))


def judged_method(folder: Path, requested: str | None) -> str:
    r"""The method the goals table judges: ``requested``, else the one the scorecard in
    ``folder`` judged (so a rewritten summary judges as before), else :data:`DEFAULT_METHOD`.

    A ``scorecard.json`` written before it named the judged method judged
    :data:`~pkpbo.study.scorecard_report.JUDGED_BEFORE_THE_KEY`.
    """
    if requested is not None:
        return requested
    path = folder / "scorecard.json"
    return json.loads(path.read_text()).get("judged_method", JUDGED_BEFORE_THE_KEY) if path.exists() else DEFAULT_METHOD


def runs_commits(folder: Path) -> dict[str, str | None]:
    r"""``{method: commit}`` of the code that produced each method's runs in ``folder``.

    A folder written before ``runs_commits.json`` existed has one ``runs_commit.txt``
    for every method.
    """
    path = folder / "runs_commits.json"
    if path.exists():
        stored = json.loads(path.read_text())
        return {m: stored[m] for m in METHODS if m in stored}
    legacy = folder / "runs_commit.txt"
    return {m: legacy.read_text().strip() for m in METHODS} if legacy.exists() else {}


def record_runs_commit(folder: Path, methods: list[str]) -> None:
    r"""Record the current commit for each of ``methods`` that has no runs' commit yet."""
    commits = runs_commits(folder)
    commits.update({m: git_commit() for m in methods if m not in commits})
    _write_runs_commits(folder, commits)


def delete_runs(folder: Path, methods: list[str]) -> None:
    r"""Delete every run of ``methods`` and their recorded commit (``--rerun``)."""
    if not methods:
        return
    for method in methods:
        for path in (folder / "runs").glob(f"*/{method}-trial*.csv"):
            path.unlink()
    _write_runs_commits(folder, {m: c for m, c in runs_commits(folder).items() if m not in methods})


def _write_runs_commits(folder: Path, commits: dict[str, str | None]) -> None:
    (folder / "runs_commits.json").write_text(json.dumps(commits, indent=2) + "\n")
    (folder / "runs_commit.txt").unlink(missing_ok=True)  # the single-commit file it replaces


def _solve_bank(config: StudyConfig, cache: Path, executor: Executor) -> None:
    grid_bank(config.planner_spec, config.space, config.points_per_dim, cache, executor=executor)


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
        return folder / "runs" / case.name / f"{method}-trial{trial}.csv"

    todo = [(c, m, t) for c, m, t in jobs if not path_of(c, m, t).exists()]
    if not todo:
        return
    done = {_twin_key(c, m, t): path_of(c, m, t) for c, m, t in jobs if path_of(c, m, t).exists()}
    for config in _one_config_per_bank([c.config(base) for c, _, _ in todo]):
        # on all workers, before the setups: setups running side by side would each solve the same bank
        study.call(functools.partial(_solve_bank, config, cache))
    needed = {c.config(base).passenger_style + "|" + ",".join(c.dm_styles): c for c, _, _ in todo}
    # one setup per passenger first: it searches the passenger's optimum, which the
    # passenger's other setups then read from the cache instead of searching again
    first = {c.passenger: c for c in needed.values()}
    fingerprints: dict[str, dict[str, object]] = {}
    for wave in (list(first.values()), [c for c in needed.values() if c not in first.values()]):
        jobs_of_wave = [(c.config(base), cache) for c in wave]
        for index, fingerprint in study.map_jobs(prepare_case, jobs_of_wave, desc="scorecard: setups"):
            fingerprints[wave[index].passenger] = fingerprint
    for case in {c for c, _, _ in todo}:
        check_passenger(folder / "runs" / case.name, fingerprints[case.passenger])
    twins: dict[tuple, list[Path]] = {}
    runs: list[tuple] = []
    for c, m, t in todo:
        key = _twin_key(c, m, t)
        if key in done:
            _copy_atomically(done[key], path_of(c, m, t))
        elif key in twins:
            twins[key].append(path_of(c, m, t))
        else:
            twins[key] = []
            runs.append((key, (c.config(base), m, t, path_of(c, m, t), cache)))
    for index, written in study.map_jobs(run_job, [job for _, job in runs], desc="scorecard: runs"):
        for twin in twins[runs[index][0]]:
            _copy_atomically(written, twin)


def _copy_atomically(source: Path, target: Path) -> None:
    r"""A twin's run under the target's method name (``<method>-trial<k>.csv``)."""
    method = target.stem.rsplit("-trial", 1)[0]
    write_atomically(pd.read_csv(source).assign(method=method), target)
