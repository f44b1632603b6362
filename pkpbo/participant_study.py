r"""A study of many passengers: one folder, one prior, a durable session per passenger.

``pkpbo study new STUDY --prior PRIOR`` writes the folder: ``study.json`` (the method,
seed, planner and the prior's checksum) and a copy of the prior, ``prior.npz``, so the
study holds everything its sessions read. ``pkpbo study add STUDY`` adds a passenger
under an anonymous id (``P001``, ``P002``, ...): a session file
``passengers/<id>.pkpbo`` with every guarantee a session has (an acknowledged answer is
never lost, undo, one pending pair), its seed the study's plus the passenger's number.
``pkpbo study status STUDY`` gives one line per passenger and ``pkpbo study export STUDY``
one tidy table of every answer (CSV and Parquet).

``pkpbo serve STUDY`` serves every passenger's page and the engineer's overview from one
server (:mod:`pkpbo.web.study_app`); each passenger has their own token
(``tokens.json``, readable by its owner only), so one passenger's page can neither read
nor answer another's.

A study created with ``--earlier-passengers`` (``earlier_passengers`` in ``study.json``)
gives each new passenger's model, beside the virtual DM, the answers of every passenger
added before: :func:`add_passenger` stores them in the new session as named sources
(:class:`~botorch_pkpbo.comparisons.ComparisonSet`), and the rank-weighted method
weighs each by the new passenger's own held-out answers
(:meth:`~botorch_pkpbo.fitting.ModelBuilder.rank_weighted`), so a passenger unlike
everyone before is not pulled toward them. The snapshot is taken when the passenger is
added: answers given later by others do not change a session already under way.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from botorch_pkpbo.comparisons import ComparisonSet
from botorch_pkpbo.session import cache
from botorch_pkpbo.session.recorder import SessionError, check_prior_file, file_sha256, open_session_store

#: The study's configuration file, beside the copy of its prior and the page tokens.
CONFIG_FILE, PRIOR_FILE, PASSENGERS, TOKENS_FILE = "study.json", "prior.npz", "passengers", "tokens.json"
#: The overview's entry in ``tokens.json`` (passengers are under their ids).
ENGINEER = "engineer"
#: Passenger ids: ``P`` and a number, the next after the highest in the study.
ID_PREFIX, ID_DIGITS = "P", 3


class StudyError(ValueError):
    r"""A study folder that is missing, not a study, or refuses what was asked."""


def create_study(
    folder: Path, prior: Path, method: str, seed: int, planner: dict[str, Any], earlier_passengers: bool = False
) -> dict[str, Any]:
    r"""Create the study folder with its configuration and a copy of ``prior``.

    Args:
        folder: A folder that must not exist yet.
        prior: The prior file (``pkpbo prior build``).
        method: The method of every passenger's session.
        seed: The study's seed; passenger ``k`` gets ``seed + k``.
        planner: The planner's settings the rides are planned with (``PlannerSpec.asdict()``).
        earlier_passengers: Give each new passenger the earlier passengers' answers as
            sources beside the DM (``method`` must weigh sources: ``model_selection="rank"``).

    Returns:
        The configuration written to ``study.json``.
    """
    if earlier_passengers:
        _check_weighs_sources(method)
    if folder.exists():
        raise StudyError(f"{folder} exists already: a new study needs a new folder.")
    if not prior.is_file():
        raise StudyError(f"prior {prior} is not a file (build one with `pkpbo prior build`).")
    (folder / PASSENGERS).mkdir(parents=True)
    shutil.copyfile(prior, folder / PRIOR_FILE)
    config = {
        "method": method,
        "seed": seed,
        "planner": planner,
        "prior_source": str(prior),
        "prior_sha256": file_sha256(folder / PRIOR_FILE),
        "earlier_passengers": earlier_passengers,
    }
    (folder / CONFIG_FILE).write_text(json.dumps(config, indent=2) + "\n")
    return config


def study_config(folder: Path) -> dict[str, Any]:
    r"""The study's configuration, after checking that ``folder`` is a study."""
    path = folder / CONFIG_FILE
    if not path.is_file():
        raise StudyError(f"{folder} is no study (no {CONFIG_FILE}); create one with `pkpbo study new`.")
    return json.loads(path.read_text())


def passenger_files(folder: Path) -> list[Path]:
    r"""Every passenger's session file, by id."""
    study_config(folder)
    return sorted((folder / PASSENGERS).glob(f"{ID_PREFIX}*.pkpbo"))


def add_passenger(folder: Path) -> tuple[str, Path]:
    r"""A new passenger's session: the next id after the highest, created exclusively (two
    engineers adding at once get two ids).

    Returns:
        The passenger's id and session file.
    """
    from botorch_pkpbo.session import PreferenceSession
    from botorch_pkpbo.session.store import StoreError
    from botorch_pkpbo.settings import PBOSettings
    from planner import DEFAULT_THETA_BOUNDS

    config = study_config(folder)
    taken = [
        int(path.stem[len(ID_PREFIX) :]) for path in passenger_files(folder) if path.stem[len(ID_PREFIX) :].isdigit()
    ]
    number = max(taken, default=0) + 1  # after the highest, so no id below a passenger's is handed out again
    while True:
        passenger = f"{ID_PREFIX}{number:0{ID_DIGITS}d}"
        path = folder / PASSENGERS / f"{passenger}.pkpbo"
        settings = PBOSettings.for_method(config["method"], DEFAULT_THETA_BOUNDS, seed=config["seed"] + number)
        metadata = {"planner": config["planner"], "method": config["method"], "study_passenger": passenger}
        try:
            prior = folder / PRIOR_FILE if settings.uses_prior() else None  # a baseline study keeps the prior unread
            sources = earlier_sources(folder) if config.get("earlier_passengers") else None
            PreferenceSession.create(path, prior=prior, settings=settings, metadata=metadata, sources=sources).close()
        except (StoreError, SessionError) as exc:
            if path.exists():  # another engineer took this id first
                number += 1
                continue
            raise StudyError(f"cannot add a passenger to {folder}: {exc}") from exc
        study_tokens(folder)  # their page's token
        return passenger, path


def earlier_sources(folder: Path) -> dict[str, ComparisonSet]:
    r"""Every passenger's decided answers so far, by id, as comparisons (winner first;
    ties and undone answers left out; passengers without one left out), for a new
    passenger's model (:func:`add_passenger`)."""
    sources = {}
    for path in passenger_files(folder):
        store, _ = open_session_store(path)
        try:
            decided = [(a, b, winner) for _, _, a, b, winner, _, _ in _answered(store.all_rows()) if winner != "none"]
        finally:
            store.close()
        if decided:
            winners = [a if winner == "a" else b for a, b, winner in decided]
            losers = [b if winner == "a" else a for a, b, winner in decided]
            sources[path.stem] = ComparisonSet.from_rides(winners, losers, d=len(winners[0]))
    return sources


def _check_weighs_sources(method: str) -> None:
    from botorch_pkpbo.settings import PBOSettings
    from planner import DEFAULT_THETA_BOUNDS

    if PBOSettings.for_method(method, DEFAULT_THETA_BOUNDS).model_selection != "rank":
        raise StudyError(
            "earlier passengers are weighed beside the DM by a rank-weighted method "
            f"(pk_pbo_population_handover, pk_pbo_population, pk_pbo_rank, pk_pbo_trust); "
            f"{method} does not weigh sources."
        )


def study_tokens(folder: Path) -> dict[str, str]:
    r"""Every page's token: the engineer's overview and each passenger's, created where
    missing (``tokens.json``, mode 0600, rewritten atomically).

    Returns:
        ``{"engineer": token, "<passenger id>": token, ...}``.
    """
    path = folder / TOKENS_FILE
    tokens = json.loads(path.read_text()) if path.is_file() else {}
    wanted = [ENGINEER, *(p.stem for p in passenger_files(folder))]
    missing = [name for name in wanted if name not in tokens]
    if missing:
        tokens.update({name: secrets.token_urlsafe(16) for name in missing})
        partial = path.with_suffix(".json.part")
        descriptor = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(descriptor, "w") as out:
            out.write(json.dumps(tokens, indent=2) + "\n")
        os.replace(partial, path)
    return tokens


def passenger_page(folder: Path, passenger: str) -> str:
    r"""The passenger page's path and token on ``pkpbo serve`` of the study: ``/p/<id>/?token=...``."""
    return f"/p/{passenger}/?token={study_tokens(folder)[passenger]}"


def _answered(rows: list[tuple]) -> list[tuple]:
    return [row for row in rows if row[4] is not None and not row[6]]


def _recommendation(path: Path, compute: bool = True) -> tuple[list[float] | None, dict[str, float] | None]:
    r"""The passenger's recommended theta and the weights of the model behind it
    (:func:`~botorch_pkpbo.session.cache.cached_weights`): from the session's cache (one
    read of the file), else computed (and kept) if ``compute``; ``(None, None)`` where none
    is known."""
    store, config = open_session_store(path)
    try:
        fingerprint = cache.answers_fingerprint(store.active_rows(answered=True), config)
        cached = cache.cached_recommendation(store, config, fingerprint)
        if cached is not None:
            return list(cached[0]), cache.cached_weights(store, config, fingerprint)
    except SessionError:
        return None, None
    finally:
        store.close()
    if not compute:
        return None, None
    from botorch_pkpbo.session import PreferenceSession

    try:
        with PreferenceSession.open(path) as session:
            theta, _ = session.best()  # kept in the file with its weights
    except SessionError:
        return None, None
    return [float(v) for v in theta], _recommendation(path, compute=False)[1]


def overview_rows(folder: Path, compute: bool = False) -> list[dict[str, Any]]:
    r"""One dict per passenger: ``passenger``, ``answers``, ``pending``, ``recommended``
    (the theta, or ``None`` where none is known yet; computed only if ``compute``) and
    ``weights``, the weights of the model behind it by name (``"prior"``, an earlier
    passenger's id, ``"answers"``; ``{}`` where it weighs no sources, ``None`` where not
    known; :func:`weights_text`).

    Raises:
        PriorMismatchError: The study's copy of the prior is missing or changed.
    """
    rows = []
    for path in passenger_files(folder):
        store, session_config = open_session_store(path)
        try:
            check_prior_file(path, session_config)  # the study's copy of the prior, unchanged
            answers = store.all_rows()
        finally:
            store.close()
        pending = any(row[4] is None and not row[6] for row in answers)
        recommended, weights = _recommendation(path, compute=compute)
        rows.append(
            {
                "passenger": path.stem,
                "answers": len(_answered(answers)),
                "pending": pending,
                "recommended": recommended,
                "weights": weights,
            }
        )
    return rows


#: How :func:`weights_text` names the models that are no earlier passenger.
WEIGHT_LABELS = {"prior": "DM", "answers": "own answers"}


def weights_text(weights: dict[str, float] | None, answers: int) -> str:
    r"""Whom a passenger's model follows: ``"DM 0.52, P001 0.31, own answers 0.17"`` (the
    weights of at least 0.005, largest first); ``""`` before the first answer or where not known;
    ``"no sources"`` where the model weighs none (a method without sources, or one that
    handed over to such a method)."""
    if weights is None or answers == 0:
        return ""
    shown = sorted(((w, name) for name, w in weights.items() if w >= 0.005), reverse=True)
    if not shown:
        return "no sources"
    return ", ".join(f"{WEIGHT_LABELS.get(name, name)} {w:.2f}" for w, name in shown)


def status_lines(folder: Path) -> list[str]:
    r"""One line per passenger: answers, pending pair, recommended theta and, in a study
    with earlier passengers as sources, whom the model behind it weighs (:func:`weights_text`).

    Raises:
        PriorMismatchError: The study's copy of the prior is missing or changed.
    """
    config = study_config(folder)
    rows = overview_rows(folder, compute=True)
    lines = [f"{folder}: {len(rows)} passenger(s), method {config['method']}"]
    for row in rows:
        theta = row["recommended"]
        recommended = "none yet" if theta is None else str([round(v, 3) for v in theta])
        weighs = weights_text(row["weights"], row["answers"]) if config.get("earlier_passengers") else ""
        lines.append(
            f"  {row['passenger']}: {row['answers']} answer(s), "
            f"{'a pair pending' if row['pending'] else 'no pair pending'}, recommended theta {recommended}"
            + (f"; weighs {weighs}" if weighs else "")
        )
    return lines


def answers_table(folder: Path) -> pd.DataFrame:
    r"""Every answer of every passenger, one row each: ``passenger``, ``answer`` (1, 2, ...),
    ``theta_a_<i>``, ``theta_b_<i>``, ``winner`` (``a``, ``b`` or ``none``), ``asked_at``,
    ``answered_at`` and ``recommended_<i>``, the passenger's recommended theta after that
    answer: as the session kept it when it computed it (each ask does), the last answer's
    computed now if it was not; empty where a session never computed one (answers given
    without an ask after them)."""
    records = []
    for path in passenger_files(folder):
        store, config = open_session_store(path)
        try:
            rows = _answered(store.all_rows())
            after = cache.learning_curve(store, config)
        finally:
            store.close()
        if rows and after[-1] is None:
            after[-1] = _recommendation(path)[0]
        for number, ((_, asked, a, b, winner, answered_at, _), recommended) in enumerate(zip(rows, after), start=1):
            record: dict[str, Any] = {"passenger": path.stem, "answer": number}
            record.update({f"theta_a_{i}": float(v) for i, v in enumerate(a)})
            record.update({f"theta_b_{i}": float(v) for i, v in enumerate(b)})
            record.update({"winner": winner, "asked_at": asked, "answered_at": answered_at})
            dims = len(a)
            record.update({f"recommended_{i}": float(recommended[i]) if recommended else np.nan for i in range(dims)})
            records.append(record)
    return pd.DataFrame.from_records(records)


def export_study(folder: Path, out: Path) -> tuple[Path, Path]:
    r"""Write :func:`answers_table` as ``<out>.csv`` and ``<out>.parquet``.

    Returns:
        Both paths.
    """
    table = answers_table(folder)
    out.parent.mkdir(parents=True, exist_ok=True)
    csv, parquet = out.with_suffix(".csv"), out.with_suffix(".parquet")
    table.to_csv(csv, index=False)
    table.to_parquet(parquet, index=False)
    return csv, parquet
