r"""The one owner of a session file while it is served: a worker thread that does every
session call, plans the rides in the background, and publishes a snapshot to read.

SQLite connections belong to the thread that opened them, and a fit must not run twice
at once, so every call on the :class:`~botorch_pkpbo.session.session.PreferenceSession` runs on
one worker thread, in the order it was submitted. Reading the state never waits for it:
requests read the last published snapshot. An answer is committed to the file by the
worker before the request that carried it is answered.

While the passenger rides, the worker precomputes the next pair for either answer
(:meth:`PreferenceSession.speculate <botorch_pkpbo.session.session.PreferenceSession.speculate>`)
and plans its rides, a step at a time and only while no request waits: after the
answer, the next pair is then presented without a fit or a solve. The pair is the one
an ask after the answer computes (a deterministic function of the answers), so
precomputing changes when it is computed, never what.
"""

from __future__ import annotations

import fcntl
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from botorch_pkpbo.names import WINNERS
from botorch_pkpbo.session import AnswerError, AnswerRecorder, PreferenceSession, SessionError, check_winner
from pkpbo.rides import export_files, ride_profile, ride_summary, session_planner, zip_files
from pkpbo.web.compute_slots import ComputeSlots
from planner import PlannerError
from planner.ocp.limits import FEATURE_NAMES

T = TypeVar("T")
RIDES = ("a", "b")
_RIDES_KEPT = 8  # planned rides remembered: the pending pair and the three precomputed pairs


class ConflictError(SessionError):
    r"""The request does not fit the session's state (stale pair, nothing to undo, busy file)."""


class OwnedElsewhereError(SessionError):
    r"""Another ``pkpbo serve`` owns the session file."""


class SessionOwner:
    r"""Owns a session file: one worker thread for every session call and the planning.

    Args:
        path: The session file (created by ``pkpbo session new``).
        planner_factory: ``session -> (track, planner)``; the session's stored planner
            by default.
        precompute: Precompute the next pair (and its rides) for an answer ``a`` and
            for ``b`` while the passenger rides.
        compute_slots: Shared by the owners of one server (a study's): their fits and
            ride plans hold one of its slots, the pending pair's before precomputed
            ones (:class:`~pkpbo.web.compute_slots.ComputeSlots`), so that the threads
            answering requests keep their share of the interpreter.
    """

    def __init__(
        self,
        path: str | Path,
        planner_factory: Callable[[PreferenceSession], tuple[Any, Any]] = session_planner,
        precompute: bool = True,
        compute_slots: ComputeSlots | None = None,
    ) -> None:
        self.path = Path(path)
        self.precompute = precompute
        self._compute_slots = compute_slots
        self._lock_fd: int | None = _lock_exclusively(self.path)
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pkpbo-session")
        self._queued = 0  # submitted calls not yet started: precomputing yields to them
        self._queue_lock = threading.Lock()
        self._rides: dict[bytes, tuple[dict[str, Any], Any]] = {}  # theta -> (summary, lap), recent ones
        self._guard = threading.Lock()  # guards the published snapshot
        self._snapshot: dict[str, Any] = {
            "answers": 0,
            "last_answer_id": None,
            "planning": True,
            "pending": None,
            "driving": None,
            "progress": {"stage": "opening the session", "step": 0, "steps": 3},
            "error": None,
        }
        self._profiles: dict[str, dict[str, list[float]]] = {}  # of the presented rides
        self._best: list[dict[str, Any]] = []  # current and previous best, newest last
        try:
            self._session, (self._track, self._planner) = self._run(lambda: _open(self.path, planner_factory)).result()
        except BaseException:
            self._release()
            raise
        self._run(self._publish_answers).result()  # the file is read on the worker's thread only
        # answers and undos are committed through a connection of their own, on a thread of
        # their own: a tap is saved at once, even while the worker fits or plans a ride
        self._recorder_thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pkpbo-recorder")
        self._recorder = self._recorder_thread.submit(AnswerRecorder, self.path).result()
        self._plan_next()

    # ----------------------------------------------------------- lifecycle
    def close(self) -> None:
        r"""Finish queued work, close the session and release the file."""
        self._recorder_thread.submit(self._recorder.close).result()
        self._recorder_thread.shutdown(wait=True)
        self._worker.submit(self._session.close).result()
        self._worker.shutdown(wait=True)
        self._release()

    def _release(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # closing the descriptor drops the flock
            self._lock_fd = None

    def _run(self, fn: Callable[[], T]) -> Future[T]:
        with self._queue_lock:
            self._queued += 1

        def started() -> T:
            with self._queue_lock:
                self._queued -= 1
            return fn()

        return self._worker.submit(started)

    def _request_waiting(self) -> bool:
        with self._queue_lock:
            return self._queued > 0

    # --------------------------------------------------------------- reads
    def state(self) -> dict[str, Any]:
        r"""``{"answers", "last_answer_id", "planning", "pending", "driving", "progress", "error"}``
        (never waits)."""
        with self._guard:
            return dict(self._snapshot)

    def engineer(self) -> dict[str, Any]:
        r"""The state plus the pending rides' profiles, the best theta (and the previous
        one) with their profiles, the prior and the method."""
        with self._guard:
            out = dict(self._snapshot)
            out["profiles"] = dict(self._profiles)
            out["best"] = [dict(b) for b in self._best]
        config = self._session.config
        out["prior"] = {"file": config.get("prior_ref"), "sha256": config.get("prior_sha256")}
        out["settings"] = config["settings"]
        out["theta_names"] = list(FEATURE_NAMES)
        return out

    def history(self) -> list[dict[str, Any]]:
        r"""Every asked pair, as ``session export``'s ``history.csv`` rows."""
        frame = self._run(self._session.history).result()
        return frame.astype(object).where(frame.notna(), None).to_dict(orient="records")

    def export(self) -> bytes:
        r"""A zip of ``learned_theta.json`` and ``history.csv``."""
        return self._run(lambda: zip_files(export_files(self._session))).result()

    # -------------------------------------------------------------- writes
    def answer(self, pair_id: int, winner: str) -> dict[str, Any]:
        r"""Commit ``winner`` for pair ``pair_id``, then plan the next pair in the background.

        Raises:
            AnswerError: ``winner`` is not ``a``, ``b`` or ``none``.
            ConflictError: ``pair_id`` is not the pending, presented pair (a second tap,
                a stale page, another device or process answered first); nothing recorded.
        """
        check_winner(winner)
        with self._guard:  # a stale page or a late second tap gets its 409 now, not behind planning
            self._check_presented(pair_id)
        recorded, answers, last = self._recorder_thread.submit(self._recorder.answer, pair_id, winner).result()
        if not recorded:
            with self._guard:  # answered elsewhere (not by a tap here, whose reply plans already)
                shown = self._snapshot["pending"]
                elsewhere = shown is not None and shown["pair_id"] == pair_id
            if elsewhere:
                self._publish(pending=None, driving=None)
                self._run(self._take_in_and_plan)
            raise ConflictError(f"pair {pair_id} was already answered (or withdrawn) elsewhere; nothing was recorded.")
        self._publish_planning(answers=answers, last_answer_id=last, pending=None, driving=None)
        self._run(self._take_in_and_plan)  # record first, plan after
        return {"recorded": winner, "pair_id": pair_id, "answers": answers}

    def undo(self, pair_id: int) -> dict[str, Any]:
        r"""Withdraw the last answer, which must be pair ``pair_id``'s (and the pending
        pair), then plan again.

        Raises:
            ConflictError: The last answer is not ``pair_id``'s (a stale page, a second
                tap, nothing to undo); nothing withdrawn.
        """
        with self._guard:  # a stale page gets its 409 now, not behind planning
            last = self._snapshot["last_answer_id"]
        if last != pair_id:
            raise ConflictError(self._not_last_answer(pair_id, last))
        withdrawn, answers, last = self._recorder_thread.submit(self._recorder.undo, pair_id).result()
        if not withdrawn:
            raise ConflictError(self._not_last_answer(pair_id, last))
        self._publish_planning(answers=answers, last_answer_id=last, pending=None, driving=None)
        self._run(self._take_in_and_plan)
        return {"withdrawn": pair_id, "answers": answers}

    def set_driving(self, pair_id: int, ride: str | None) -> dict[str, Any]:
        r"""Mark which ride of the pending pair is being driven (``a``, ``b`` or ``None``)."""
        if ride is not None and ride not in RIDES:
            raise AnswerError(f"unknown ride {ride!r}; use 'a', 'b' or null.")
        with self._guard:
            self._check_presented(pair_id)
            self._snapshot["driving"] = ride
            return dict(self._snapshot)

    # --------------------------------------------------- on the worker only
    def _check_presented(self, pair_id: int) -> None:
        pending = self._snapshot["pending"]
        if pending is None or pending["pair_id"] != pair_id:
            shown = "none (the next pair is being planned)" if pending is None else pending["pair_id"]
            raise ConflictError(f"pair {pair_id} is not the pending pair (pending: {shown}); nothing was recorded.")

    def _take_in_and_plan(self) -> None:
        r"""Take in the answers the recorder committed, then plan the next pair."""
        self._session.refresh()
        self._publish_answers(pending=None, driving=None)
        self._plan()

    @staticmethod
    def _not_last_answer(pair_id: int, last: int | None) -> str:
        shown = "there is no answer to withdraw" if last is None else f"the last answer is pair {last}"
        return f"pair {pair_id} is not the last answer ({shown}); nothing was withdrawn."

    def _publish_answers(self, **changes: Any) -> None:
        self._publish(answers=self._session.n_answers, last_answer_id=self._session.last_answer_id, **changes)

    def _plan_next(self) -> None:
        self._publish_planning()
        self._run(self._plan)

    def _publish_planning(self, **changes: Any) -> None:
        self._publish(planning=True, error=None, progress={"stage": "queued", "step": 0, "steps": 3}, **changes)

    def _plan(self) -> None:
        r"""Fit, choose (and commit) the next pair, plan both rides, publish; then the best."""
        if self._snapshot["pending"] is not None:
            return  # an earlier planning already presented it
        try:
            self._progress("fitting the model and choosing the next pair", 0)
            with self._compute_slot(urgent=True):
                theta_a, theta_b = self._session.ask()
            rides, laps = {}, {}
            for step, (name, theta) in enumerate(zip(RIDES, (theta_a, theta_b)), start=1):
                self._progress(f"planning ride {name.upper()}", step)
                rides[name], laps[name] = self._plan_ride(theta, urgent=True)
            with self._guard:
                self._profiles = {k: ride_profile(lap) for k, lap in laps.items() if lap is not None}
            self._publish_answers(planning=False, progress=None, pending={"pair_id": self._session.pending_id, **rides})
        except Exception as exc:  # shown on the pages; the next answer or undo plans again
            self._publish(planning=False, progress=None, error=f"planning the next pair failed: {exc}")
            return
        self._update_best()
        if self.precompute:
            self._run(self._precompute_next)

    def _precompute_next(self) -> None:
        r"""The next pair after an answer ``a``, ``b`` and ``none``, and their rides; a step at
        a time. When a request waits, it goes first and the precomputing resumes after it
        (finished steps are memoized by the loop and the ride cache), unless that request
        changed the pending pair."""
        for winner in WINNERS:  # "none" too: a passenger who cannot tell waits no longer
            if self._session.pending is None or self._yield_to_request():
                return
            try:
                with self._compute_slot(urgent=False):
                    pair = self._session.speculate(winner)
            except Exception:  # noqa: BLE001 - only a head start: the ask after the answer reports errors
                return
            for theta in pair:
                if self._yield_to_request():
                    return
                self._plan_ride(theta, urgent=False)

    def _yield_to_request(self) -> bool:
        r"""If a request waits, queue the precomputing again behind it and say so."""
        if not self._request_waiting():
            return False
        self._run(self._precompute_next)
        return True

    def _plan_ride(self, theta: np.ndarray, urgent: bool) -> tuple[dict[str, Any], Any]:
        key = np.asarray(theta, dtype=np.float64).tobytes()
        if key not in self._rides:
            if len(self._rides) >= _RIDES_KEPT:
                self._rides.pop(next(iter(self._rides)))
            with self._compute_slot(urgent):
                self._rides[key] = self._solve_ride(theta)
        return self._rides[key]

    def _compute_slot(self, urgent: bool) -> AbstractContextManager[Any]:
        return nullcontext() if self._compute_slots is None else self._compute_slots.slot(urgent)

    def _solve_ride(self, theta: np.ndarray) -> tuple[dict[str, Any], Any]:
        try:
            lap = self._planner.solve(theta)
        except PlannerError as exc:
            return {
                "theta": [float(t) for t in theta],
                "error": f"{exc}. Answer 'No preference' to skip this pair.",
            }, None
        return ride_summary(theta, lap), lap

    def _update_best(self) -> None:
        if self._session.n_answers == 0 and self._session.prior is None:
            return
        try:
            with self._compute_slot(urgent=False):  # for the engineer page: no passenger waits on it
                theta, value = self._session.best()
                lap = self._planner.solve(theta)
        except (SessionError, PlannerError):
            return  # the engineer page keeps the last best; the passenger is not affected
        entry = {
            "theta": [float(t) for t in theta],
            "posterior_mean": float(value),
            "answers": self._session.n_answers,
            "profile": ride_profile(lap),
            **ride_summary(theta, lap),
        }
        with self._guard:
            if self._best and self._best[-1]["answers"] == entry["answers"]:
                self._best[-1] = entry
            else:
                self._best = [*self._best[-1:], entry]

    def _progress(self, stage: str, step: int) -> None:
        self._publish(progress={"stage": stage, "step": step, "steps": 3, "since": time.time()})

    def _publish(self, **fields: Any) -> None:
        with self._guard:
            self._snapshot.update(fields)


def _open(path: Path, planner_factory: Callable[[PreferenceSession], tuple[Any, Any]]):
    session = PreferenceSession.open(path)
    try:
        return session, planner_factory(session)
    except BaseException:
        session.close()
        raise


def _lock_exclusively(path: Path) -> int:
    r"""An exclusive ``flock`` on the session file (SQLite's own locks are ``fcntl``
    locks, which ``flock`` does not touch), so that one server owns it."""
    if path.is_dir():
        raise SessionError(f"{path} is a folder, not a session file.")
    if not path.is_file():
        raise SessionError(f"session file not found: {path}")
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError as exc:
        os.close(fd)
        raise OwnedElsewhereError(f"{path} is served by another process (pkpbo serve); stop it first.") from exc
    return fd
