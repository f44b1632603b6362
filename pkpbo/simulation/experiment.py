r"""The paper's simulation study: PK-PBO vs standard PBO vs GLISp, and beyond.

Studies (``--study``):

* ``paper`` (default): the passenger is one synthetic style, the virtual DM is built
  from the other four; the public methods (the library's default, the paper's method
  with 243 prior comparisons by ``largest_difference``, piBO-PBO, standard PBO with
  BoTorch's ``PairwiseGP`` and GLISp; ``--quick`` leaves out the paper's method),
  ``--trials`` trials of ``--iterations`` answers (GLISp gets the same planner
  evaluations).
* ``misleading``: the quickest passenger with a virtual DM of the comfortable styles,
  PK-PBO with fixed and with learned beta vs standard PBO.
* ``loo``: every style as the passenger, the virtual DM from the other four.
* ``ablation``: beta in {1, 3, 10, 30, learned} x pair selection {largest_difference,
  spread}.

Tidy data first (``runs/*.csv``, one file per method and trial, so an interrupted
study resumes with the finished ones), then ``queries.csv`` with regret,
``summary.json``, ``summary.md`` and the figures. ``torch.set_num_threads(1)``: more
threads made PairwiseGP fits far slower on a 2-core machine.

Run: ``pkpbo experiment --quick`` (about 1-5 minutes) or without ``--quick`` for the
full study. Results go to ``--results`` (default ``./results``), the trajectory bank
and utilities to ``--cache`` (default ``./pkpbo-cache``), both in the working
directory; ``benchmarks/paper_experiment.py`` runs this with the repository's
``benchmarks/results`` as the results folder.
"""

from __future__ import annotations

import functools
import gzip
import json
import os
import shlex
import subprocess
import sys
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import pandas as pd
import torch
from tqdm.auto import tqdm

from botorch_pkpbo.methods import PUBLIC_METHODS
from botorch_pkpbo.prior_data import PriorData, select_pairs
from pkpbo.pipeline import DEFAULT_CACHE
from pkpbo.simulation import report
from pkpbo.simulation.executor import StudyExecutor
from pkpbo.simulation.options import experiment_parser
from pkpbo.simulation.runs import PBO_METHODS, run_glisp, run_pbo
from pkpbo.simulation.setup import Array, StudyConfig, StudySetup, build_setup, grid_hash
from planner.bank import temporary_beside

DEFAULT_RESULTS = Path("results")
#: Quick mode (the demo): coarse planner and grid, enough trials for an interval, the
#: library's acquisition budget (8 x 256) and an optimum search strong enough for them.
QUICK: dict[str, Any] = {
    "trials": 5,
    "iterations": 15,
    "step_m": 10.0,
    "points_per_dim": 3,
    "refine_starts": 4,
    "refine_evaluations": 150,
    "num_restarts": 8,
    "raw_samples": 256,
}


def method_runner(name: str, preset: str | None = None, **overrides):
    r"""``(setup, trial) -> rows`` of a method: ``glisp``, a :data:`PBO_METHODS` name, or any
    name with an explicit settings ``preset`` and :class:`PBOSettings` ``overrides``."""
    if name == "glisp":
        return lambda setup, trial: run_glisp(setup, trial)
    if preset is None and name not in PBO_METHODS:
        raise ValueError(f"unknown method {name!r}; give a preset or choose one of {sorted(PBO_METHODS)}.")
    chosen = preset if preset is not None else PBO_METHODS[name]
    return lambda setup, trial: run_pbo(setup, name, trial, chosen, **overrides)


def run_study(
    config: StudyConfig,
    methods: dict,
    folder: Path,
    command: str,
    workers: int | None,
    cache: Path = DEFAULT_CACHE,
    figures: bool = True,
    scheduler: str | None = None,
) -> dict:
    r"""Run (or resume) every method x trial, then write the summary and figures.

    The bank is built, and with ``workers > 1`` or a ``scheduler`` and only named
    methods (:data:`PBO_METHODS` or ``glisp``) the runs go, through one
    :class:`~pkpbo.simulation.executor.StudyExecutor`: a local pool or a Dask cluster. Each
    run depends only on its method and trial seed, so the rows are the same either way
    (wall times aside).
    """
    folder.mkdir(parents=True, exist_ok=True)
    # workers write and read these: as absolute paths, as a worker's folder is not the driver's
    folder, cache = folder.resolve(), Path(cache).resolve()
    stored = folder / "config.json"
    if stored.exists() and json.loads(stored.read_text()) != asdict(config):
        raise SystemExit(f"{folder} holds runs of another configuration; delete it or choose --output.")
    stored.write_text(json.dumps(asdict(config), indent=2))
    jobs = [(name, trial) for name in methods for trial in range(config.trials)]
    paths = {job: folder / "runs" / f"{job[0]}-trial{job[1]}.csv" for job in jobs}
    todo = [job for job in jobs if not paths[job].exists()]
    named = all(name in PBO_METHODS or name == "glisp" for name, _ in todo)
    with StudyExecutor(workers=workers, scheduler=scheduler) as study:
        setup = study.call(lambda executor: build_setup(config, cache=cache, executor=executor))
        if todo and named and (scheduler is not None or (workers or 1) > 1):
            arguments = [(config, name, trial, paths[(name, trial)], cache) for name, trial in todo]
            for _ in study.map_jobs(run_named_job, arguments, desc=f"{folder.name}: runs"):
                pass
        else:
            for name, trial in tqdm(todo, desc=f"{folder.name}: runs"):
                write_atomically(methods[name](setup, trial).assign(method=name), paths[(name, trial)])
    runs = pd.concat([pd.read_csv(paths[job]) for job in jobs], ignore_index=True)
    with_regret, _ = report.add_regret(runs, setup.best_utility)
    with_regret.to_csv(folder / "queries.csv", index=False)
    summary = report.summarize(runs, setup.best_utility, setup.uncomfortable_threshold, config.iterations, command)
    summary["config"] = asdict(config)
    summary["git_commit"] = git_commit()
    report.write_summary(summary, list(methods), folder)
    if figures:
        write_figures(with_regret, setup, config, folder)
    return summary


def write_atomically(table: pd.DataFrame, path: Path) -> Path:
    r"""Write ``table`` as CSV (gzip-compressed where ``path`` ends in ``.gz``) through a
    temporary file, so a killed writer leaves all or nothing."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_beside(path)
    if path.name.endswith(".gz"):  # no name, no time in the header: the same table, the same bytes
        tmp.write_bytes(gzip.compress(table.to_csv(index=False).encode(), mtime=0))
    else:
        table.to_csv(tmp, index=False)
    tmp.replace(path)
    return path


_SETUPS: dict[str, StudySetup] = {}
#: Setups a process keeps (the most recently used): a scorecard of distinct passengers
#: meets a hundred and more, and runs arrive trial by trial.
SETUPS_KEPT = 32


def cached_setup(
    config: StudyConfig, cache: Path, best_utility: float | None = None, grid_utilities: Array | None = None
) -> StudySetup:
    r"""The study setup of ``config``, built once per process (a worker's runs share it);
    ``best_utility`` and ``grid_utilities`` as in :func:`~pkpbo.simulation.setup.build_setup`."""
    known = None if grid_utilities is None else grid_hash(grid_utilities)
    key = json.dumps({**asdict(config), "known_best_utility": best_utility, "known_grid": known}, sort_keys=True)
    setup = _SETUPS.pop(key, None) or build_setup(
        config, workers=1, cache=cache, best_utility=best_utility, grid_utilities=grid_utilities
    )
    _SETUPS[key] = setup  # the most recently used last
    while len(_SETUPS) > SETUPS_KEPT:
        _SETUPS.pop(next(iter(_SETUPS)))
    return setup


def run_named_job(config: StudyConfig, method: str, trial: int, path: Path, cache: Path) -> Path:
    r"""Run one named method x trial in a worker and write its rows atomically to ``path``."""
    torch.set_num_threads(1)  # more threads made PairwiseGP fits far slower on 2 cores
    table = method_runner(method)(cached_setup(config.for_trial(trial), cache), trial).assign(method=method)
    return write_atomically(table, path)


#: Where the studies write their committed results: files there changing is not the code changing.
RESULTS_FOLDER = "benchmarks/results/"


def git_commit() -> str | None:
    r"""The checkout's ``HEAD`` commit, with ``-dirty`` where tracked files outside
    :data:`RESULTS_FOLDER` differ from it (the code that ran is then not that commit's;
    a study's own results, rewritten as it runs, do not count); ``None`` outside a git
    checkout."""
    try:
        head = _git("rev-parse", "HEAD")
        status = _git("status", "--porcelain", "--untracked-files=no")
    except OSError:
        return None
    if not head:
        return None
    changed = [line for line in status.splitlines() if not line[2:].strip().startswith(RESULTS_FOLDER)]
    return f"{head}-dirty" if changed else head


def _git(*args: str) -> str:
    out = subprocess.run(["git", *args], capture_output=True, text=True, cwd=Path(__file__).parent)
    return out.stdout.strip()


def write_figures(runs: pd.DataFrame, setup, config: StudyConfig, folder: Path) -> None:
    from planner import Limits

    def trajectory(theta):
        return setup.bank.trajectory(theta)

    curves = report.simple_regret(runs, config.iterations)
    curves.to_csv(folder / "simple_regret.csv", index=False)
    report.fig3_regret_one_run(runs).savefig(folder / "fig3_regret_one_run.png", dpi=110)
    report.fig4_simple_regret(curves, runs).savefig(folder / "fig4_simple_regret.png", dpi=110)
    report.fig5_queried_styles(runs, trajectory, Limits()).savefig(folder / "fig5_queried_styles.png", dpi=110)
    report.fig6_final_laps(runs, trajectory, setup.passenger_model, setup.dm_model).savefig(
        folder / "fig6_final_laps.png", dpi=110
    )


def main(
    argv: list[str] | None = None,
    results: Path = DEFAULT_RESULTS,
    prog: str = "pkpbo experiment",
    command: str | None = None,
) -> dict:
    r"""``pkpbo experiment``: parse ``argv``, run the study, write its summary and figures.

    Args:
        argv: The options (default: ``sys.argv[1:]``).
        results: The default parent of the results folders.
        prog: The program name of the usage line.
        command: The command the summary names to reproduce the study (default:
            ``prog`` and ``argv``).

    Returns:
        The summary.
    """
    parser = experiment_parser(prog, results)
    args = parser.parse_args(argv)
    args.workers = args.workers or os.cpu_count() or 1
    torch.set_num_threads(1)
    if command is None:
        command = f"{prog} " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    config = StudyConfig(track=args.track)
    if args.quick:
        config = replace(config, **QUICK)
    overrides = {k: v for k, v in (("trials", args.trials), ("iterations", args.iterations)) if v is not None}
    config = replace(config, **overrides)
    if args.passenger:
        config = replace(
            config,
            passenger_style=args.passenger,
            dm_styles=[s for s in ("relaxed", "smooth", "brisk", "sporty", "racing") if s != args.passenger],
        )
    suffix = "-quick" if args.quick else ""
    figures = not args.no_figures
    run = functools.partial(
        run_study, command=command, workers=args.workers, cache=args.cache, scheduler=args.scheduler
    )
    if args.study == "paper":
        folder = args.output or args.results / f"paper_experiment{suffix}"
        # quick mode (the demo) leaves out the paper's method, the slowest to fit, to stay near 10 minutes
        names = tuple(m for m in PUBLIC_METHODS if not (args.quick and m == "pk_pbo_paper"))
        methods = {name: method_runner(name) for name in names}
        summary = run(config, methods, folder, figures=figures)
        print(report.markdown_table(summary, list(methods)))
        return summary
    if args.study == "misleading":
        config = replace(config, passenger_style="racing", dm_styles=["relaxed", "smooth", "brisk"])
        folder = args.output or args.results / f"misleading_prior{suffix}"
        methods = {
            "pk_pbo": method_runner("pk_pbo"),
            "pk_pbo_fixed_beta": method_runner("pk_pbo_fixed_beta", "pk_pbo_paper"),
            "pk_pbo_learned_beta": method_runner("pk_pbo_learned_beta", "pk_pbo_paper", learn_beta=True),
            "standard_pbo": method_runner("standard_pbo"),
        }
        summary = run(config, methods, folder, figures=False)
        print(report.markdown_table(summary, list(methods)))
        return summary
    if args.study == "loo":
        styles = ("relaxed", "smooth", "brisk", "sporty", "racing")
        out = {}
        for style in styles:
            cfg = replace(config, passenger_style=style, dm_styles=[s for s in styles if s != style])
            folder = (args.output or args.results / f"loo{suffix}") / style
            methods = {name: method_runner(name) for name in ("pk_pbo", "pk_pbo_paper", "standard_pbo")}
            out[style] = run(cfg, methods, folder, figures=False)
            print(style, "\n", report.markdown_table(out[style], list(methods)))
        return out
    folder = args.output or args.results / f"ablation{suffix}"
    methods = {}
    for strategy in ("largest_difference", "spread"):
        for beta in (1.0, 3.0, 10.0, 30.0, "learned"):
            name = f"beta_{beta if beta == 'learned' else int(beta)}-{strategy}"
            kwargs = {"learn_beta": True} if beta == "learned" else {"beta": beta, "learn_beta": False}
            methods[name] = _ablation_runner(name, strategy, **kwargs)
    summary = run(config, methods, folder, figures=False)
    print(report.markdown_table(summary, list(methods)))
    return summary


def _ablation_runner(name: str, strategy: str, **kwargs):
    def run(setup, trial):
        if strategy != setup.config.pair_strategy:
            prior = setup.prior  # its utilities are the virtual DM's of the whole grid
            pairs = select_pairs(prior.utilities, len(prior.pairs), strategy)
            setup = replace(setup, prior=PriorData.from_pairs(prior.grid, prior.utilities, pairs))
        return run_pbo(setup, name, trial, "pk_pbo_paper", **kwargs)

    return run
