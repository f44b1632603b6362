r"""Recording a passenger's answers without the model.

An answer is the one thing a session must never lose, so recording it needs neither
torch nor the prior: :class:`AnswerRecorder` commits it to the session file
(:class:`~botorch_pkpbo.session.store.SessionStore`) through a connection of its own,
and :class:`~botorch_pkpbo.session.session.PreferenceSession` takes it in on its next replay.
This module imports the standard library only (``pkpbo session answer`` and the
tablet page's taps record through it). The errors of a session live here too, so
that both sides raise the same ones.
"""

from __future__ import annotations

import contextlib
import hashlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from botorch_pkpbo.names import WINNERS
from botorch_pkpbo.session.store import SessionStore, StoreBusyError, StoreError
from botorch_pkpbo.version import __version__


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


@contextlib.contextmanager
def file_errors() -> Iterator[None]:
    r"""A write the file refused (read-only, full disk, busy) as a :class:`SessionFileError`
    (a busy file as :class:`ConcurrentAnswerError`), naming the cause."""
    try:
        yield
    except StoreBusyError as exc:
        raise ConcurrentAnswerError(str(exc)) from exc
    except StoreError as exc:
        raise SessionFileError(str(exc)) from exc


def file_sha256(path: str | Path) -> str:
    r"""SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def check_prior_file(path: Path, config: dict[str, Any]) -> Path | None:
    r"""The session's prior file, if it has one, checked to be the file it was created with.

    Raises:
        PriorMismatchError: The file is missing or its SHA-256 differs.
    """
    if config["prior_ref"] is None:
        return None
    ref = Path(config["prior_ref"])
    if not ref.is_file():
        raise PriorMismatchError(f"prior data file {ref} of session {path} is missing.")
    if file_sha256(ref) != config["prior_sha256"]:
        raise PriorMismatchError(
            f"prior data file {ref} changed since session {path} was created (SHA-256 differs); "
            "restore the original file or start a new session."
        )
    return ref


def open_session_store(path: Path) -> tuple[SessionStore, dict[str, Any]]:
    r"""Open a session file (any schema this library reads) and its configuration.

    Args:
        path: The session file.

    Returns:
        ``(store, config)``; the configuration has its ``settings``, ``prior_ref``
        and ``prior_sha256`` (not yet checked against the prior file).

    Raises:
        SessionFileError: The file is missing, a folder, not a session or incomplete.
    """
    if path.is_dir():
        raise SessionFileError(f"{path} is a folder, not a session file.")
    if not path.is_file():
        raise SessionFileError(f"session file not found: {path}")
    try:
        store, config = SessionStore.open(path, __version__)
    except StoreError as exc:
        raise SessionFileError(str(exc)) from exc
    missing = [k for k in ("settings", "prior_ref", "prior_sha256") if not isinstance(config, dict) or k not in config]
    if missing:
        store.close()
        raise SessionFileError(f"{path} has an incomplete session configuration (missing {missing}).")
    return store, config


def check_winner(winner: str) -> None:
    r"""Raise :class:`AnswerError` unless ``winner`` is one of :data:`WINNERS`."""
    if winner not in WINNERS:
        raise AnswerError(f"unknown winner {winner!r}; answer 'a', 'b' or 'none'.")


class AnswerRecorder:
    r"""Records an answer to a pending pair, or withdraws the last answer, through a
    connection of its own, without the model: ``pkpbo serve`` saves a tap this way
    while the session's thread is busy fitting, and ``pkpbo session answer`` before it
    imports torch; the session then takes the change in with
    :meth:`PreferenceSession.refresh <botorch_pkpbo.session.session.PreferenceSession.refresh>`.
    Use it in one thread only (SQLite).

    Args:
        path: A session file that another object of this process opened (and checked)
            already; :meth:`open` checks the file itself.
    """

    def __init__(self, path: str | Path) -> None:
        with file_errors():
            self._store = SessionStore.attach(Path(path))

    @classmethod
    def open(cls, path: str | Path) -> AnswerRecorder:
        r"""A recorder of a session file no other object has opened: the file is checked
        as :meth:`PreferenceSession.open <botorch_pkpbo.session.session.PreferenceSession.open>`
        checks it, except for the prior, which recording an answer does not need."""
        recorder = cls.__new__(cls)
        recorder._store, _ = open_session_store(Path(path))
        return recorder

    def answer(self, pair_id: int, winner: str) -> tuple[bool, int, int | None]:
        r"""Commit ``winner`` for the pending pair ``pair_id``.

        Returns:
            ``(recorded, answers, last answer's pair id)``: ``recorded`` is False if
            ``pair_id`` is not pending; the counts are the file's after the call.
        """
        check_winner(winner)
        with file_errors():
            return (self._store.answer(pair_id, winner), *self._store.answer_counts())

    def pending_id(self) -> int | None:
        r"""The file's row id of the pending pair, if any."""
        with file_errors():
            pending = self._store.active_rows(answered=False)
        return pending[-1][0] if pending else None

    def undo(self, pair_id: int) -> tuple[bool, int, int | None]:
        r"""Withdraw the last answer if it is pair ``pair_id``'s.

        Returns:
            ``(withdrawn, answers, last answer's pair id)`` after the call.
        """
        with file_errors():
            return (self._store.undo_last(pair_id), *self._store.answer_counts())

    def close(self) -> None:
        self._store.close()

    def __enter__(self) -> AnswerRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
