r"""The SQLite storage of a preference session: tables, transactions, schema upgrades.

One file per session (stdlib ``sqlite3``, WAL journal, ``synchronous=FULL``). Tables:
``meta`` (``schema_version`` and the JSON ``config``) and ``queries`` (one row per
asked pair: both thetas, time asked, the answer ``a``/``b``/``none``, time answered,
an ``undone`` flag; nothing is ever deleted). Every write runs in one
:meth:`SessionStore.transaction` (``BEGIN IMMEDIATE`` ... ``COMMIT``), so a crash
leaves a write whole or absent. Files of an older schema are upgraded in place by the
functions in :data:`UPGRADES`, inside one transaction, when they are opened.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
from collections.abc import Callable, Iterator
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

SCHEMA_VERSION = 2
SQLITE_HEADER = b"SQLite format 3\x00"
_TABLES = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE queries (
    id INTEGER PRIMARY KEY, asked_at TEXT NOT NULL, theta_a TEXT NOT NULL,
    theta_b TEXT NOT NULL, answer TEXT CHECK (answer IN ('a', 'b', 'none')),
    answered_at TEXT, undone INTEGER NOT NULL DEFAULT 0);
"""
_LOOP_KEYS_V1 = ("bounds", "beta", "learn_beta", "seed", "num_restarts", "raw_samples")


class StoreError(Exception):
    r"""The file is not a session store, is corrupted, is of a newer schema, or cannot
    be read or written (read-only, full disk, missing folder)."""


class StoreBusyError(StoreError):
    r"""Another process holds the file's write lock beyond the timeout."""


#: SQLite result code name (``sqlite3.Error.sqlite_errorname``, without its extended
#: suffix) -> what it means for a session file.
_SQLITE_CAUSES = {
    "SQLITE_READONLY": "the file (or its folder) is read-only: check the permissions",
    "SQLITE_PERM": "permission denied: check the file's and its folder's permissions",
    "SQLITE_CANTOPEN": "cannot open or create files beside it: its folder is missing or read-only",
    "SQLITE_FULL": "the disk is full: free some space",
    "SQLITE_IOERR": "an input/output error (disk full, removed or read-only?)",
    "SQLITE_CORRUPT": "the file is corrupted",
    "SQLITE_NOTADB": "the file is not a session file",
}


#: Errors of access to a sound file, not of its content.
_ACCESS_ERRORS = (
    "SQLITE_BUSY",
    "SQLITE_LOCKED",
    "SQLITE_READONLY",
    "SQLITE_PERM",
    "SQLITE_CANTOPEN",
    "SQLITE_FULL",
    "SQLITE_IOERR",
)


def store_error(path: Path, exc: sqlite3.Error, doing: str) -> StoreError:
    r"""A :class:`StoreError` that names the cause of an SQLite error.

    Args:
        path: The session file.
        exc: The error SQLite raised.
        doing: What was being done, e.g. ``"record the answer"``.

    Returns:
        A :class:`StoreBusyError` for a lock held too long, else a :class:`StoreError`.
    """
    name = getattr(exc, "sqlite_errorname", "") or ""
    if name.startswith(("SQLITE_BUSY", "SQLITE_LOCKED")):
        return StoreBusyError(
            f"cannot {doing}: {path} is busy (another process is writing to it); nothing was recorded."
        )
    base = next((key for key in _SQLITE_CAUSES if name == key or name.startswith(key + "_")), None)
    cause = _SQLITE_CAUSES[base] if base else f"SQLite error: {exc}"
    return StoreError(f"cannot {doing} in {path}: {cause} ({exc}); nothing was recorded.")


def now() -> str:
    r"""The current UTC time as ISO 8601 with milliseconds."""
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def _upgrade_1_to_2(config: dict[str, Any]) -> dict[str, Any]:
    r"""Version 1 kept the loop's options as flat keys; version 2 nests them in ``settings``."""
    config = dict(config)
    config["settings"] = {key: config.pop(key) for key in _LOOP_KEYS_V1 if key in config}
    return config


#: ``version -> function`` upgrading a config of that version to the next one.
UPGRADES: dict[int, Callable[[dict[str, Any]], dict[str, Any]]] = {1: _upgrade_1_to_2}


class SessionStore:
    r"""An open session file.

    Args:
        path: The file.
        connection: An open connection in autocommit mode (explicit transactions).
    """

    def __init__(self, path: Path, connection: sqlite3.Connection) -> None:
        self.path, self.db = path, connection

    # ------------------------------------------------------------ lifecycle
    @staticmethod
    def _connect(path: Path) -> sqlite3.Connection:
        db = sqlite3.connect(path, timeout=5.0, isolation_level=None)
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA synchronous=FULL")
        return db

    @classmethod
    def attach(cls, path: Path) -> SessionStore:
        r"""A second connection to a store another object of this process opened (and
        checked) already."""
        return cls(path, cls._connect(path))

    @classmethod
    def create(cls, path: Path, config: dict[str, Any]) -> SessionStore:
        r"""Create the file with its tables and ``config`` in one transaction.

        Args:
            path: A file that must not exist.
            config: The session's JSON-serializable configuration.

        Returns:
            The open store.
        """
        if not path.parent.is_dir():
            raise StoreError(f"cannot create {path}: the folder {path.parent} does not exist.")
        # Built under a temporary name and linked into place when complete, so a failure
        # (full disk, a bad prior) never leaves a half-made session under the real name.
        tmp = path.with_name(f".{path.name}.{os.getpid()}.creating")
        try:
            db = sqlite3.connect(tmp, isolation_level=None)
            try:
                db.execute("BEGIN IMMEDIATE")
                for statement in _TABLES.strip().split(";"):
                    if statement.strip():
                        db.execute(statement)
                db.executemany(
                    "INSERT INTO meta VALUES (?, ?)",
                    [("schema_version", str(SCHEMA_VERSION)), ("config", json.dumps(config))],
                )
                db.execute("COMMIT")
            finally:
                db.close()
            os.link(tmp, path)  # fails if path exists: never overwrites a session
        except FileExistsError as exc:
            raise StoreError(f"{path} already exists.") from exc
        except sqlite3.Error as exc:
            raise store_error(path, exc, "create the session") from exc
        except OSError as exc:
            raise StoreError(f"cannot create {path} ({exc}); nothing was written.") from exc
        finally:
            tmp.unlink(missing_ok=True)
        return cls(path, cls._connect(path))

    @classmethod
    def open(cls, path: Path, library_version: str) -> tuple[SessionStore, dict[str, Any]]:
        r"""Open an existing file, upgrading an older schema.

        Args:
            path: The session file.
            library_version: Named in the error for a newer schema.

        Returns:
            ``(store, config)``.
        """
        with open(path, "rb") as f:
            if f.read(16) != SQLITE_HEADER:
                raise StoreError(f"{path} is not a session file (not SQLite).")
        try:
            store = cls(path, cls._connect(path))
            rows = dict(store.db.execute("SELECT key, value FROM meta").fetchall())
            store.db.execute("SELECT id, theta_a, theta_b, answer, undone FROM queries LIMIT 1").fetchall()
        except sqlite3.DatabaseError as exc:
            name = getattr(exc, "sqlite_errorname", "") or ""
            if name.startswith(_ACCESS_ERRORS):
                raise store_error(path, exc, "open the session") from exc
            raise StoreError(f"{path} is corrupted or not a session file ({exc}).") from exc
        if "schema_version" not in rows or "config" not in rows:
            raise StoreError(f"{path} is not a session file (no session metadata).")
        version = int(rows["schema_version"])
        if version > SCHEMA_VERSION:
            raise StoreError(
                f"{path} has schema version {version}; this library (version {library_version}) reads up to "
                f"{SCHEMA_VERSION}. Upgrade botorch-pkpbo."
            )
        config = json.loads(rows["config"])
        if version < SCHEMA_VERSION:
            config = store._upgrade(version, config)
        return store, config

    def _upgrade(self, version: int, config: dict[str, Any]) -> dict[str, Any]:
        for step in range(version, SCHEMA_VERSION):
            config = UPGRADES[step](config)
        with self.transaction():
            self.db.execute("UPDATE meta SET value = ? WHERE key = 'config'", (json.dumps(config),))
            self.db.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION),))
        return config

    def checkpoint(self) -> None:
        r"""Copy the write-ahead log into the main file, so the ``.pkpbo`` file alone holds
        every committed answer (the ``-wal`` / ``-shm`` files beside it are SQLite's)."""
        with contextlib.suppress(sqlite3.OperationalError):  # another reader: the next checkpoint catches up
            self.db.execute("PRAGMA wal_checkpoint(TRUNCATE)")

    def close(self) -> None:
        r"""Checkpoint and close the connection."""
        self.checkpoint()
        self.db.close()

    # ---------------------------------------------------------- transactions
    @contextlib.contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        r"""``BEGIN IMMEDIATE`` ... ``COMMIT``; any exception rolls back and propagates,
        SQLite's as a :class:`StoreError` that names the cause (read-only, full disk, busy)."""
        try:
            self.db.execute("BEGIN IMMEDIATE")
            try:
                yield self.db
            except BaseException:
                if self.db.in_transaction:
                    self.db.execute("ROLLBACK")
                raise
            if self.db.in_transaction:
                self.db.execute("COMMIT")
        except sqlite3.Error as exc:
            if self.db.in_transaction:  # a failed COMMIT can leave it open; the next write must start clean
                with contextlib.suppress(sqlite3.Error):
                    self.db.execute("ROLLBACK")
            raise store_error(self.path, exc, "write") from exc

    # ------------------------------------------------------------------ meta
    def read_meta(self, key: str) -> str | None:
        r"""The ``meta`` value of ``key`` (``None`` if absent)."""
        try:
            row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        except sqlite3.Error as exc:
            raise store_error(self.path, exc, "read") from exc
        return None if row is None else str(row[0])

    def write_meta(self, key: str, value: str) -> None:
        r"""Set the ``meta`` value of ``key`` in one transaction (``config`` and
        ``schema_version`` are the store's own and refused)."""
        if key in ("config", "schema_version"):
            raise ValueError(f"meta key {key!r} belongs to the store; choose another.")
        with self.transaction() as db:
            db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))

    # --------------------------------------------------------------- queries
    def active_rows(self, answered: bool | None = None) -> list[tuple[int, list[float], list[float], str | None]]:
        r"""Rows not undone, oldest first: ``(id, theta_a, theta_b, answer)``.

        Args:
            answered: Only answered rows (True), only pending ones (False) or all (None).
        """
        where = {None: "1", True: "answer IS NOT NULL", False: "answer IS NULL"}[answered]
        rows = self.db.execute(
            f"SELECT id, theta_a, theta_b, answer FROM queries WHERE undone = 0 AND {where} ORDER BY id"
        ).fetchall()
        return [(i, json.loads(a), json.loads(b), answer) for i, a, b, answer in rows]

    def answer_counts(self) -> tuple[int, int | None]:
        r"""``(answers, id of the last answer)`` among the rows not undone (``None``: none)."""
        count, last = self.db.execute(
            "SELECT COUNT(*), MAX(id) FROM queries WHERE undone = 0 AND answer IS NOT NULL"
        ).fetchone()
        return count, last

    def all_rows(self) -> list[tuple]:
        r"""Every row: ``(id, asked_at, theta_a, theta_b, answer, answered_at, undone)``."""
        rows = self.db.execute(
            "SELECT id, asked_at, theta_a, theta_b, answer, answered_at, undone FROM queries ORDER BY id"
        ).fetchall()
        return [(i, asked, json.loads(a), json.loads(b), ans, at, bool(u)) for i, asked, a, b, ans, at, u in rows]

    def answer_basis(self) -> tuple[int, int]:
        r"""``(count, last id)`` of the active answered rows: what a next pair is computed from."""
        count, last = self.db.execute(
            "SELECT COUNT(*), COALESCE(MAX(id), 0) FROM queries WHERE undone = 0 AND answer IS NOT NULL"
        ).fetchone()
        return int(count), int(last)

    def insert_pending(self, theta_a: list[float], theta_b: list[float], basis: tuple[int, int]) -> int | None:
        r"""Insert a pending pair computed from the answers ``basis`` (:meth:`answer_basis`).

        Returns its id, or ``None`` (nothing written) if a pair is pending already or the
        answers changed meanwhile (another process answered or undid one).
        """
        with self.transaction() as db:
            if db.execute("SELECT COUNT(*) FROM queries WHERE undone = 0 AND answer IS NULL").fetchone()[0]:
                return None
            if self.answer_basis() != tuple(basis):
                return None
            cursor = db.execute(
                "INSERT INTO queries (asked_at, theta_a, theta_b) VALUES (?, ?, ?)",
                (now(), json.dumps(theta_a), json.dumps(theta_b)),
            )
            return cursor.lastrowid

    def answer(self, query_id: int, winner: str) -> bool:
        r"""Answer a pending row; False if it was answered or undone meanwhile."""
        with self.transaction() as db:
            updated = (
                db.execute(
                    "UPDATE queries SET answer = ?, answered_at = ? WHERE id = ? AND answer IS NULL AND undone = 0",
                    (winner, now(), query_id),
                ).rowcount
                == 1
            )
        self.checkpoint()
        return updated

    def insert_answered(self, theta_a: list[float], theta_b: list[float], winner: str) -> None:
        r"""Insert a comparison chosen by hand, already answered."""
        with self.transaction() as db:
            stamp = now()
            db.execute(
                "INSERT INTO queries (asked_at, theta_a, theta_b, answer, answered_at) VALUES (?, ?, ?, ?, ?)",
                (stamp, json.dumps(theta_a), json.dumps(theta_b), winner, stamp),
            )
        self.checkpoint()

    def undo_last(self, query_id: int | None = None) -> bool:
        r"""Flag the last answer and any pending pair ``undone``; False if nothing to undo,
        or if ``query_id`` is given and the last answer is not that row's."""
        with self.transaction() as db:
            last = db.execute(
                "SELECT id FROM queries WHERE undone = 0 AND answer IS NOT NULL ORDER BY id DESC LIMIT 1"
            ).fetchone()
            if last is None or (query_id is not None and last[0] != query_id):
                return False
            db.execute("UPDATE queries SET undone = 1 WHERE undone = 0 AND (id >= ? OR answer IS NULL)", (last[0],))
        self.checkpoint()
        return True
