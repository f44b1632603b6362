r"""What a scorecard folder holds, and the runs it refuses.

A folder keeps its configuration (``base_config.json``), the passenger each case's runs
met (``runs/<case>/passenger.json``) and the commit that produced each method's runs
(``runs_commits.json``). Runs that would not be comparable with those already there (another
configuration, another passenger) are refused, naming what differs.
"""

from __future__ import annotations

import json
import math
import operator
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import cast

import numpy as np
import pandas as pd

from botorch_pkpbo.methods import DEFAULT_METHOD, canonical_method
from pkpbo.simulation.experiment import git_commit, write_atomically
from pkpbo.simulation.options import KNOWN_METHODS
from pkpbo.simulation.scorecard_report import JUDGED_BEFORE_THE_KEY
from pkpbo.simulation.setup import StudyConfig, grid_hash
from planner.bank import temporary_beside

METHODS = KNOWN_METHODS

#: The file of a case folder that names the passenger its runs met (:func:`check_passenger`).
PASSENGER_FILE = "passenger.json"


def check_passenger(folder: Path, fingerprint: dict[str, object], trial: int | None = None) -> None:
    r"""Refuse to add runs to a case folder whose runs met another passenger.

    The first runs of a case write ``passenger.json`` (the
    :func:`~pkpbo.simulation.setup.passenger_fingerprint`); later runs must match it. With
    distinct passengers (``trial`` given) the file holds one fingerprint per trial,
    ``{"trial <k>": fingerprint}``, and each trial is checked against its own. A
    fingerprint whose trial has no finished run yet (a scorecard stopped before its runs)
    is replaced, so another machine can make those runs.

    Args:
        folder: A case's runs folder.
        fingerprint: The passenger this cache's runs would meet.
        trial: The trial whose passenger ``fingerprint`` is, for a folder of distinct
            passengers; ``None`` for a folder whose trials all meet one passenger.

    Raises:
        SystemExit: If the folder's runs met another passenger (e.g. a cache built on
            another machine), naming what differs.
    """
    path = folder / PASSENGER_FILE
    stored_all = json.loads(path.read_text()) if path.exists() else {}
    key = None if trial is None else f"trial {trial}"
    per_trial = any(k.startswith("trial ") for k in stored_all)
    if stored_all and (key is not None) != per_trial:
        raise SystemExit(
            f"the runs in {folder} met {'one passenger per trial' if per_trial else 'one passenger in every trial'}, "
            "these runs would not; start a fresh --output rather than mixing them."
        )
    stored = stored_all.get(key, {}) if key is not None else stored_all
    if not stored or not _runs_of(folder, trial):  # a fingerprint no run was made with guards nothing
        folder.mkdir(parents=True, exist_ok=True)
        updated = fingerprint if key is None else {**stored_all, key: fingerprint}
        path.write_text(json.dumps(updated, indent=2, sort_keys=key is not None) + "\n")
        return
    detail = _differences(stored, fingerprint, ("runs", "this cache"), _same_field)
    if detail:
        where = "" if key is None else f" ({key})"
        raise SystemExit(
            f"the runs in {folder}{where} met another passenger than this cache's ({detail}); their regrets would "
            "not be comparable. Run with the cache those runs were made with, or move the runs away."
        )


def recorded_passenger(folder: Path, trial: int | None = None) -> dict[str, object] | None:
    r"""The fingerprint of the passenger a case's runs met (of ``trial``, for a folder of
    distinct passengers), as :func:`check_passenger` recorded it before those runs;
    ``None`` where no finished run met it.

    Its ``best_utility`` is the optimum the runs were made against: a summary on another
    machine measures them by it rather than searching the passenger's optimum again
    (minutes per passenger, landing up to 5e-7 (relative) away).
    """
    path = folder / PASSENGER_FILE
    if not path.exists() or not _runs_of(folder, trial):
        return None
    stored = json.loads(path.read_text())
    if trial is not None:
        return stored.get(f"trial {trial}")
    return None if any(k.startswith("trial ") for k in stored) else stored


def recorded_grid(folder: Path, passenger: str, fingerprint: dict[str, object] | None) -> np.ndarray | None:
    r"""The grid utilities of the runs' machine that match a recorded fingerprint, from
    the folder's kept passengers (``passengers/grid_u-<passenger>-*.npy``); ``None`` where
    none does. Another machine can fit another driver model from the same person's laps
    (grid utilities up to 69% apart, measured): the runs' thresholds come from theirs.

    Args:
        folder: A scorecard folder.
        passenger: The passenger's name (``brisk~3``).
        fingerprint: The trial's :func:`recorded_passenger` fingerprint.
    """
    if fingerprint is None:
        return None
    for path in sorted((folder / PASSENGERS_FOLDER).glob(f"grid_u-{passenger}-*.npy")):
        grid = np.load(path)
        if grid_hash(grid) == fingerprint.get("grid_utilities_sha256"):
            return grid
    return None


def recorded_optimum(fingerprint: dict[str, object] | None) -> float | None:
    r"""The ``best_utility`` of a :func:`recorded_passenger` fingerprint (``None`` without one)."""
    return None if fingerprint is None else float(cast(float, fingerprint["best_utility"]))


def _runs_of(folder: Path, trial: int | None) -> list[Path]:
    r"""The finished runs in a case's runs folder (of ``trial`` only, if given)."""
    runs = run_files(folder)
    return runs if trial is None else [p for p in runs if p.name.split(".")[0].endswith(f"-trial{trial}")]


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
        # a field the folder does not record was added since, at the value its runs had
        stored = {**asdict(StudyConfig()), **json.loads(path.read_text())}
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
    ``folder`` judged (so a rewritten summary judges as before; under its present name),
    else :data:`DEFAULT_METHOD`.

    A ``scorecard.json`` written before it named the judged method judged
    :data:`~pkpbo.simulation.scorecard_report.JUDGED_BEFORE_THE_KEY`.
    """
    if requested is not None:
        return requested
    path = folder / "scorecard.json"
    if not path.exists():
        return DEFAULT_METHOD
    return canonical_method(json.loads(path.read_text()).get("judged_method", JUDGED_BEFORE_THE_KEY))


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


#: A run's file: gzip-compressed CSV (runs written before are plain ``.csv``, read alike).
RUN_SUFFIX = ".csv.gz"


def run_file(case_folder: Path, method: str, trial: int) -> Path:
    r"""Where a run of ``method``, trial ``trial``, is written in a case's runs folder."""
    return case_folder / f"{method}-trial{trial}{RUN_SUFFIX}"


def existing_run(case_folder: Path, method: str, trial: int) -> Path | None:
    r"""The file of a finished run (compressed, or plain as written before), if any."""
    for path in (run_file(case_folder, method, trial), case_folder / f"{method}-trial{trial}.csv"):
        if path.exists():
            return path
    return None


def run_files(case_folder: Path, method: str = "*") -> list[Path]:
    r"""Every run file of a case (of ``method`` only, if given), sorted."""
    return sorted([*case_folder.glob(f"{method}-trial*.csv"), *case_folder.glob(f"{method}-trial*{RUN_SUFFIX}")])


def compact_runs(folder: Path) -> int:
    r"""Rewrite every plain ``.csv`` run of a scorecard folder gzip-compressed (the same
    table); returns how many. Not while another process runs the scorecard: its runs
    would look unfinished."""
    count = 0
    for path in sorted((folder / "runs").glob("*/*-trial*.csv")):
        method, trial = path.name.removesuffix(".csv").rsplit("-trial", 1)
        write_atomically(pd.read_csv(path), run_file(path.parent, method, int(trial)))
        path.unlink()
        count += 1
    return count


#: The folder's copy of its passengers' cached optima and grid utilities.
PASSENGERS_FOLDER = "passengers"
#: The cache files of a passenger's yardstick (and the virtual DMs' grid utilities).
_PASSENGER_FILES = ("grid_u-*-{lap}.npy", "best_utility-*-{lap}.json")


def restore_passengers(folder: Path, cache: Path, lap_key: str) -> int:
    r"""Copy the folder's kept optima and grid utilities of the bank ``lap_key`` into the
    cache where the cache lacks them, so runs made on another machine (whose laps may
    differ in the last bits, or in one lap) are measured against the same optimum and
    checked against the same passenger; returns how many files were copied."""
    kept, copied = folder / PASSENGERS_FOLDER, 0
    for pattern in _PASSENGER_FILES:
        for path in sorted(kept.glob(pattern.format(lap=lap_key))):
            target = cache / path.name
            if not target.exists():
                cache.mkdir(parents=True, exist_ok=True)
                _copy_file(path, target)
                copied += 1
    return copied


def keep_passengers(folder: Path, cache: Path, lap_key: str) -> int:
    r"""Copy the cache's optima and grid utilities of the bank ``lap_key`` that the folder
    does not keep yet into ``<folder>/passengers``; returns how many files were copied."""
    kept, copied = folder / PASSENGERS_FOLDER, 0
    for pattern in _PASSENGER_FILES:
        for path in sorted(cache.glob(pattern.format(lap=lap_key))):
            if not (kept / path.name).exists():
                kept.mkdir(parents=True, exist_ok=True)
                _copy_file(path, kept / path.name)
                copied += 1
    return copied


def _copy_file(source: Path, target: Path) -> None:
    tmp = temporary_beside(target)  # a whole file or none, whoever else copies it
    tmp.write_bytes(source.read_bytes())
    tmp.replace(target)


def delete_runs(folder: Path, methods: list[str]) -> None:
    r"""Delete every run of ``methods`` and their recorded commit (``--rerun``)."""
    if not methods:
        return
    for method in methods:
        for case_folder in (folder / "runs").glob("*"):
            for path in run_files(case_folder, method):
                path.unlink()
    _write_runs_commits(folder, {m: c for m, c in runs_commits(folder).items() if m not in methods})


def best_rides_asked(folder: Path) -> dict[str, float]:
    r"""Per passenger (``brisk~3``), the highest utility of any ride any run of ``folder``
    asked or recommended: where it beats the searched optimum, the summary measures
    that passenger against it (:func:`pkpbo.simulation.scorecard.with_yardstick`)."""
    best: dict[str, float] = {}
    for path in sorted((folder / "runs").glob("*/*-trial*.csv*")):
        table = pd.read_csv(path, usecols=lambda c: c in ("passenger", "utility"))
        if "passenger" not in table or table.utility.isna().all():
            continue
        for passenger, utility in table.groupby("passenger").utility.max().items():
            best[str(passenger)] = max(best.get(str(passenger), -math.inf), float(utility))
    return best


def rename_method_runs(folder: Path, old: str, new: str) -> int:
    r"""Rewrite every run of ``old`` as a run of ``new`` (file name and ``method`` column;
    the rows otherwise unchanged) and move its recorded commit: for a method renamed
    after its runs were made. Not while another process runs the scorecard.

    Returns:
        How many run files were renamed.

    Raises:
        ValueError: If ``folder`` holds runs of ``new`` already.
    """
    cases = sorted((folder / "runs").glob("*"))
    if any(run_files(case_folder, new) for case_folder in cases):
        raise ValueError(f"{folder} holds runs of {new} already: rename into a method without runs.")
    count = 0
    for case_folder in cases:
        for path in run_files(case_folder, old):
            trial = int(path.name.split(RUN_SUFFIX)[0].removesuffix(".csv").rsplit("-trial", 1)[1])
            write_atomically(pd.read_csv(path).assign(method=new), run_file(case_folder, new, trial))
            path.unlink()
            count += 1
    commits = runs_commits(folder)
    if old in commits:
        _write_runs_commits(folder, {(new if m == old else m): c for m, c in commits.items()})
    return count


def _write_runs_commits(folder: Path, commits: dict[str, str | None]) -> None:
    (folder / "runs_commits.json").write_text(json.dumps(commits, indent=2) + "\n")
    (folder / "runs_commit.txt").unlink(missing_ok=True)  # the single-commit file it replaces
