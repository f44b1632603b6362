r"""Durable preference sessions: a passenger's answers are never lost.

A :class:`PreferenceSession` is a :class:`~botorch_pkpbo.loop.PBOLoop` whose every asked
pair and every answer is committed to an SQLite file (stdlib ``sqlite3``, WAL journal,
``synchronous=FULL``) before the call returns. Reopening the file replays the
committed answers, which restores exactly the same model state: the next pair is the
same as if the session had never been closed. A crash or a flat battery between
``ask`` and ``tell`` leaves the pair pending; a crash during ``tell`` leaves either
the whole answer or none of it.

Tables: ``meta`` (schema version and configuration: theta bounds, beta, seed, prior
file and its SHA-256, library version, free-form metadata) and ``queries`` (one row
per asked pair: both thetas, time asked, the answer ``a``/``b``/``none``, time
answered, and an ``undone`` flag; nothing is ever deleted).
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from botorch_pkpbo import __version__
from botorch_pkpbo.loop import WINNERS, LoopError, PBOLoop
from botorch_pkpbo.prior_data import PriorData

Array = npt.NDArray[np.float64]
SCHEMA_VERSION = 1
_SQLITE_HEADER = b"SQLite format 3\x00"


class SessionError(Exception):
    r"""Base class of the errors of a preference session; nothing was changed."""


class SessionFileError(SessionError):
    r"""The file is missing, not a session, corrupted, or from a newer schema."""


class PriorMismatchError(SessionError):
    r"""The prior data file is missing or no longer matches the hash recorded."""


class AnswerError(SessionError):
    r"""An answer that cannot be recorded (no pending pair, unknown winner, ...)."""


class ConcurrentAnswerError(AnswerError):
    r"""Another process answered or changed this session first."""


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def file_sha256(path: str | Path) -> str:
    r"""SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class PreferenceSession:
    r"""An ask/tell preference session stored in an SQLite file.

    Create with :meth:`create`, reopen with :meth:`open`.

    Example:
        >>> session = PreferenceSession.create("alice.pkpbo", bounds)    # doctest: +SKIP
        >>> theta_a, theta_b = session.ask()                             # doctest: +SKIP
        >>> session.tell("b")                                            # doctest: +SKIP
    """

    def __init__(self, path: Path, connection: sqlite3.Connection, config: dict[str, Any], prior: PriorData | None) -> None:
        self.path, self._db, self.config, self.prior = path, connection, config, prior
        self.bounds = np.asarray(config["bounds"], dtype=np.float64)
        self._replay()

    # ------------------------------------------------------------ lifecycle
    @classmethod
    def create(
        cls, path: str | Path, bounds: npt.ArrayLike, prior: str | Path | None = None, beta: float = 10.0,
        seed: int = 0, learn_beta: bool = False, num_restarts: int = 8, raw_samples: int = 256,
        metadata: dict[str, Any] | None = None,
    ) -> PreferenceSession:
        r"""Create a new session file.

        Args:
            path: The session file to create (must not exist).
            bounds: ``2 x d`` box of theta.
            prior: An ``.npz`` file written by :meth:`PriorData.save`
                (``pkpbo prior build``); ``None`` for standard PBO.
            beta: ``sigma_sim / sigma`` of the prior comparisons.
            seed: Seed of the loop (same answers + same seed = same pairs).
            learn_beta: Fit ``beta`` by evidence maximization.
            num_restarts: ``optimize_acqf`` restarts.
            raw_samples: ``optimize_acqf`` raw samples.
            metadata: Free-form JSON-serializable data (e.g. the planner's settings).

        Returns:
            The open session.
        """
        path = Path(path)
        if path.exists():
            raise SessionFileError(f"{path} already exists; open it with PreferenceSession.open (or `pkpbo session status`).")
        bounds = np.asarray(bounds, dtype=np.float64)
        if bounds.ndim != 2 or bounds.shape[0] != 2 or not np.all(bounds[0] < bounds[1]):
            raise SessionError(f"bounds must be 2 x d with lower < upper, got {bounds.tolist()}.")
        prior_data, prior_ref, prior_hash = None, None, None
        if prior is not None:
            prior_ref = str(Path(prior).resolve())
            prior_data = _load_prior(Path(prior_ref))
            prior_hash = file_sha256(prior_ref)
            _check_inside(prior_data.grid, bounds, "prior grid point")
        config = {
            "bounds": bounds.tolist(), "beta": float(beta), "learn_beta": bool(learn_beta), "seed": int(seed),
            "prior_ref": prior_ref, "prior_sha256": prior_hash, "library_version": __version__,
            "num_restarts": int(num_restarts), "raw_samples": int(raw_samples),
            "created_at": _now(), "metadata": metadata or {},
        }
        PBOLoop(bounds, prior=prior_data, beta=beta)  # validates before anything is written
        db = _connect(path)
        with db:
            db.executescript(
                """CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
                CREATE TABLE queries (
                    id INTEGER PRIMARY KEY, asked_at TEXT NOT NULL, theta_a TEXT NOT NULL,
                    theta_b TEXT NOT NULL, answer TEXT CHECK (answer IN ('a', 'b', 'none')),
                    answered_at TEXT, undone INTEGER NOT NULL DEFAULT 0);"""
            )
            db.executemany("INSERT INTO meta VALUES (?, ?)",
                           [("schema_version", str(SCHEMA_VERSION)), ("config", json.dumps(config))])
        return cls(path, db, config, prior_data)

    @classmethod
    def open(cls, path: str | Path) -> PreferenceSession:
        r"""Reopen a session file and restore its state from the committed answers."""
        path = Path(path)
        if not path.is_file():
            raise SessionFileError(f"session file not found: {path}")
        with open(path, "rb") as f:
            if f.read(16) != _SQLITE_HEADER:
                raise SessionFileError(f"{path} is not a session file (not SQLite).")
        try:
            db = _connect(path)
            rows = dict(db.execute("SELECT key, value FROM meta").fetchall())
            db.execute("SELECT id, theta_a, theta_b, answer, undone FROM queries LIMIT 1").fetchall()
        except sqlite3.DatabaseError as exc:
            raise SessionFileError(f"{path} is corrupted or not a session file ({exc}).") from exc
        if "schema_version" not in rows or "config" not in rows:
            raise SessionFileError(f"{path} is not a session file (no session metadata).")
        version = int(rows["schema_version"])
        if version > SCHEMA_VERSION:
            raise SessionFileError(
                f"{path} has schema version {version}; this library (version {__version__}) reads up to "
                f"{SCHEMA_VERSION}. Upgrade botorch-pkpbo."
            )
        config = json.loads(rows["config"])
        prior = None
        if config["prior_ref"] is not None:
            ref = Path(config["prior_ref"])
            if not ref.is_file():
                raise PriorMismatchError(f"prior data file {ref} of session {path} is missing.")
            if file_sha256(ref) != config["prior_sha256"]:
                raise PriorMismatchError(
                    f"prior data file {ref} changed since session {path} was created (SHA-256 differs); "
                    "restore the original file or start a new session."
                )
            prior = _load_prior(ref)
        return cls(path, db, config, prior)

    def close(self) -> None:
        r"""Close the database connection."""
        self._db.close()

    def __enter__(self) -> PreferenceSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --------------------------------------------------------------- replay
    def _rows(self, where: str = "1") -> list[tuple]:
        return self._db.execute(
            f"SELECT id, theta_a, theta_b, answer FROM queries WHERE undone = 0 AND {where} ORDER BY id"
        ).fetchall()

    def _replay(self) -> None:
        loop = PBOLoop(
            self.bounds, prior=self.prior, beta=self.config["beta"], learn_beta=self.config["learn_beta"],
            seed=self.config["seed"], num_restarts=self.config["num_restarts"],
            raw_samples=self.config["raw_samples"],
        )
        for _, theta_a, theta_b, answer in self._rows("answer IS NOT NULL"):
            if answer != "none":
                loop.add_comparison(np.array(json.loads(theta_a)), np.array(json.loads(theta_b)), answer)
            loop.n_answers += 1
        pending = self._rows("answer IS NULL")
        loop.pending = None if not pending else (np.array(json.loads(pending[-1][1])), np.array(json.loads(pending[-1][2])))
        self._pending_id = pending[-1][0] if pending else None
        self._loop = loop

    # ------------------------------------------------------------- ask/tell
    @property
    def n_answers(self) -> int:
        r"""Answers recorded (``none`` included, undone ones excluded)."""
        return self._loop.n_answers

    def ask(self) -> tuple[Array, Array]:
        r"""The pending pair, or the next one (committed before it is returned)."""
        self._replay()  # another process may have asked or answered
        if self._loop.pending is not None:
            return self._loop.pending
        theta_a, theta_b = self._loop.ask()
        db = self._db
        try:
            db.execute("BEGIN IMMEDIATE")
            if db.execute("SELECT COUNT(*) FROM queries WHERE undone = 0 AND answer IS NULL").fetchone()[0]:
                db.execute("ROLLBACK")
                self._replay()
                return self._loop.pending
            cursor = db.execute(
                "INSERT INTO queries (asked_at, theta_a, theta_b) VALUES (?, ?, ?)",
                (_now(), json.dumps(theta_a.tolist()), json.dumps(theta_b.tolist())),
            )
            db.execute("COMMIT")
        except BaseException:
            if db.in_transaction:
                db.execute("ROLLBACK")
            raise
        self._pending_id = cursor.lastrowid
        return theta_a, theta_b

    def tell(self, winner: str) -> None:
        r"""Record the answer to the pending pair: ``"a"``, ``"b"`` or ``"none"``.

        ``"none"`` (no preference) is recorded in the file and counted as an answer
        but adds no comparison to the model. Returns only after the answer is
        committed.
        """
        if winner not in WINNERS:
            raise AnswerError(f"unknown winner {winner!r}; answer 'a', 'b' or 'none'.")
        if self._pending_id is None:
            raise AnswerError("no pending pair to answer; ask for one first.")
        db = self._db
        try:
            db.execute("BEGIN IMMEDIATE")
            updated = db.execute(
                "UPDATE queries SET answer = ?, answered_at = ? WHERE id = ? AND answer IS NULL AND undone = 0",
                (winner, _now(), self._pending_id),
            ).rowcount
            if updated != 1:
                db.execute("ROLLBACK")
                self._replay()
                raise ConcurrentAnswerError("this pair was already answered (or undone) by another process; "
                                            "nothing was recorded. Ask again.")
            db.execute("COMMIT")
        except sqlite3.OperationalError as exc:
            if db.in_transaction:
                db.execute("ROLLBACK")
            raise ConcurrentAnswerError(f"the session file is busy ({exc}); nothing was recorded.") from exc
        self._loop.tell(winner)
        self._pending_id = None

    def record(self, theta_a: npt.ArrayLike, theta_b: npt.ArrayLike, winner: str) -> None:
        r"""Record a comparison of two rides chosen by hand (not asked by the loop).

        Raises unless both thetas lie in the bounds and no pair is pending.
        """
        theta_a, theta_b = (np.asarray(t, dtype=np.float64) for t in (theta_a, theta_b))
        for theta in (theta_a, theta_b):
            if theta.shape != (self.bounds.shape[1],) or not np.all(np.isfinite(theta)):
                raise AnswerError(f"theta must be {self.bounds.shape[1]} finite numbers, got {theta.tolist()}.")
        _check_inside(np.stack([theta_a, theta_b]), self.bounds, "theta")
        if winner not in WINNERS:
            raise AnswerError(f"unknown winner {winner!r}; answer 'a', 'b' or 'none'.")
        self._replay()
        if self._loop.pending is not None:
            raise AnswerError("a pair is pending; answer it (or undo) before recording another comparison.")
        with self._db:
            self._db.execute(
                "INSERT INTO queries (asked_at, theta_a, theta_b, answer, answered_at) VALUES (?, ?, ?, ?, ?)",
                (_now(), json.dumps(theta_a.tolist()), json.dumps(theta_b.tolist()), winner, _now()),
            )
        self._replay()

    def undo(self) -> None:
        r"""Withdraw the last answer (kept in the file, flagged ``undone``); a pending
        pair is withdrawn with it, since the next pair depends on the answers."""
        with self._db:
            last = self._db.execute(
                "SELECT id FROM queries WHERE undone = 0 AND answer IS NOT NULL ORDER BY id DESC LIMIT 1"
            ).fetchone()
            if last is None:
                raise AnswerError("nothing to undo: no answer has been recorded.")
            self._db.execute("UPDATE queries SET undone = 1 WHERE undone = 0 AND (id >= ? OR answer IS NULL)", (last[0],))
        self._replay()

    # -------------------------------------------------------------- results
    def best(self) -> tuple[Array, float]:
        r"""``theta`` maximizing the posterior mean utility, and that mean."""
        try:
            return self._loop.best()
        except LoopError as exc:
            raise SessionError(str(exc)) from exc

    def history(self) -> pd.DataFrame:
        r"""Every asked pair: ``id, asked_at, theta_a_*, theta_b_*, answer, answered_at, undone``."""
        rows = self._db.execute(
            "SELECT id, asked_at, theta_a, theta_b, answer, answered_at, undone FROM queries ORDER BY id"
        ).fetchall()
        d = self.bounds.shape[1]
        records = []
        for id_, asked, a, b, answer, answered, undone in rows:
            record = {"id": id_, "asked_at": asked}
            record.update({f"theta_a_{i}": v for i, v in enumerate(json.loads(a))})
            record.update({f"theta_b_{i}": v for i, v in enumerate(json.loads(b))})
            record.update(answer=answer, answered_at=answered, undone=bool(undone))
            records.append(record)
        columns = ["id", "asked_at", *[f"theta_a_{i}" for i in range(d)], *[f"theta_b_{i}" for i in range(d)],
                   "answer", "answered_at", "undone"]
        return pd.DataFrame(records, columns=columns)

    @property
    def pending(self) -> tuple[Array, Array] | None:
        r"""The pair awaiting an answer, if any."""
        return self._loop.pending


def _connect(path: Path) -> sqlite3.Connection:
    db = sqlite3.connect(path, timeout=5.0, isolation_level=None)  # explicit transactions
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=FULL")
    return db


def _load_prior(path: Path) -> PriorData:
    if not path.is_file():
        raise PriorMismatchError(f"prior data file not found: {path}")
    try:
        return PriorData.load(path)
    except (OSError, ValueError, KeyError) as exc:
        raise PriorMismatchError(f"{path} is not a prior data file ({exc}).") from exc


def _check_inside(points: Array, bounds: Array, what: str) -> None:
    outside = (points < bounds[0] - 1e-12) | (points > bounds[1] + 1e-12)
    if outside.any():
        row, col = map(int, np.argwhere(outside)[0])
        raise SessionError(
            f"{what} {np.round(points[row], 4).tolist()} lies outside the bounds in dimension {col} "
            f"([{bounds[0, col]:g}, {bounds[1, col]:g}])."
        )
