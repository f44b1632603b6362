r"""Durable preference sessions: a passenger's answers are never lost.

A :class:`PreferenceSession` is a :class:`~botorch_pkpbo.loop.PBOLoop` whose every asked
pair and every answer is committed to an SQLite file
(:class:`~botorch_pkpbo.session.store.SessionStore`) before the call returns. Reopening
the file replays the committed answers (:meth:`PBOLoop.restore`), which restores exactly
the same model state: the next pair is the same as if the session had never been
closed. A crash or a flat battery between ``ask`` and ``tell`` leaves the pair pending;
a crash during ``tell`` leaves either the whole answer or none of it.

The configuration stored with a session holds its :class:`~botorch_pkpbo.settings.PBOSettings`
(``asdict``), the prior file and its SHA-256, the library version and free-form metadata.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
import torch

from botorch_pkpbo.comparisons import ComparisonSet
from botorch_pkpbo.loop import LoopError, PBOLoop
from botorch_pkpbo.prior_data import PriorData
from botorch_pkpbo.session import cache
from botorch_pkpbo.session.recorder import (  # noqa: F401 (the errors are part of this module's API)
    AnswerError,
    AnswerRecorder,
    ConcurrentAnswerError,
    PriorMismatchError,
    SessionError,
    SessionFileError,
    check_prior_file,
    check_winner,
    file_errors,
    file_sha256,
    open_session_store,
)
from botorch_pkpbo.session.store import SessionStore, StoreError, now
from botorch_pkpbo.settings import PBOSettings, SettingsError
from botorch_pkpbo.version import __version__

Array = npt.NDArray[np.float64]


class PreferenceSession:
    r"""An ask/tell preference session stored in an SQLite file.

    Create with :meth:`create`, reopen with :meth:`open`.

    Example:
        >>> session = PreferenceSession.create("alice.pkpbo", bounds)    # doctest: +SKIP
        >>> theta_a, theta_b = session.ask()                             # doctest: +SKIP
        >>> session.tell("b")                                            # doctest: +SKIP
    """

    def __init__(self, store: SessionStore, config: dict[str, Any], prior: PriorData | None) -> None:
        self.path, self._store, self.config, self.prior = store.path, store, config, prior
        self.settings = PBOSettings.from_dict(config["settings"])
        self.bounds = self.settings.bounds_array
        self._loop = PBOLoop(self.settings, prior, sources=stored_sources(config))
        self._take_cached_interpolation()
        self._replay()

    # ------------------------------------------------------------ lifecycle
    @classmethod
    def create(
        cls,
        path: str | Path,
        bounds: npt.ArrayLike | None = None,
        prior: str | Path | None = None,
        settings: PBOSettings | None = None,
        metadata: dict[str, Any] | None = None,
        sources: Mapping[str, ComparisonSet] | None = None,
        **options: Any,
    ) -> PreferenceSession:
        r"""Create a new session file.

        Args:
            path: The session file to create (must not exist).
            bounds: ``2 x d`` box of theta (or give ``settings``).
            prior: An ``.npz`` file written by :meth:`PriorData.save`
                (``pkpbo prior build``); ``None`` for standard PBO.
            settings: The loop's settings; built from ``bounds`` and ``options`` if
                not given.
            metadata: Free-form JSON-serializable data (e.g. the planner's settings).
            sources: Comparisons by name weighed beside the prior (e.g. a study's
                earlier passengers' answers, :class:`~botorch_pkpbo.loop.PBOLoop`),
                stored in the session's configuration.
            **options: :class:`~botorch_pkpbo.settings.PBOSettings` fields (``beta``,
                ``seed``, ``learn_beta``, ``num_restarts``, ``raw_samples``, ...).

        Returns:
            The open session.
        """
        path = Path(path)
        if path.exists():
            raise SessionFileError(
                f"{path} already exists; open it with PreferenceSession.open (or `pkpbo session status`)."
            )
        try:
            if settings is None:
                if bounds is None:
                    raise SessionError("give the bounds of theta or PBO settings.")
                settings = PBOSettings(bounds=np.asarray(bounds, dtype=np.float64).tolist(), **options)
            elif bounds is not None or options:
                raise SessionError("give either settings or bounds and options, not both.")
        except (SettingsError, TypeError) as exc:
            raise SessionError(str(exc)) from exc
        prior_data, prior_ref, prior_hash = None, None, None
        if prior is not None:
            prior_ref = str(Path(prior).resolve())
            prior_data = _load_prior(Path(prior_ref))
            prior_hash = file_sha256(prior_ref)
            _check_inside(prior_data.grid, settings.bounds_array, "prior grid point")
        config = {
            "settings": settings.asdict(),
            "prior_ref": prior_ref,
            "prior_sha256": prior_hash,
            "library_version": __version__,
            "created_at": now(),
            "metadata": metadata or {},
            "sources": {
                name: {"datapoints": source.datapoints.tolist(), "comparisons": source.comparisons.tolist()}
                for name, source in (sources or {}).items()
            },
        }
        try:
            PBOLoop(settings, prior=prior_data, sources=stored_sources(config))  # validates before anything is written
        except LoopError as exc:
            raise SessionError(str(exc)) from exc
        try:
            store = SessionStore.create(path, config)
        except StoreError as exc:
            raise SessionFileError(str(exc)) from exc
        return cls(store, config, prior_data)

    @classmethod
    def open(cls, path: str | Path) -> PreferenceSession:
        r"""Reopen a session file and restore its state from the committed answers."""
        path = Path(path)
        store, config = open_session_store(path)
        try:
            PBOSettings.from_dict(config["settings"])
        except (SettingsError, TypeError) as exc:
            store.close()
            raise SessionFileError(f"{path} has invalid PBO settings ({exc}).") from exc
        try:
            ref = check_prior_file(path, config)
        except PriorMismatchError:
            store.close()
            raise
        return cls(store, config, None if ref is None else _load_prior(ref))

    def close(self) -> None:
        r"""Close the database connection."""
        self._store.close()

    def __enter__(self) -> PreferenceSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --------------------------------------------------------------- replay
    def _replay(self) -> None:
        rows = self._store.active_rows(answered=True)
        self._hold(rows)
        answered = [(np.array(a), np.array(b), str(answer)) for _, a, b, answer in rows]
        pending = self._store.active_rows(answered=False)
        self._pending_id = pending[-1][0] if pending else None
        self._loop.restore(answered, None if not pending else (pending[-1][1], pending[-1][2]))

    # ------------------------------------------------------------- ask/tell
    @property
    def n_answers(self) -> int:
        r"""Answers recorded (``none`` included, undone ones excluded)."""
        return self._loop.n_answers

    def refresh(self) -> None:
        r"""Take in what another connection (an :class:`AnswerRecorder`, another process)
        committed to the file: answers, undos, a pending pair."""
        self._replay()

    @property
    def last_answer_id(self) -> int | None:
        r"""The pair id of the last answer not undone (what :meth:`undo` withdraws), or ``None``."""
        return self._store.answer_counts()[1]

    def ask(self) -> tuple[Array, Array]:
        r"""The pending pair, or the next one (committed before it is returned).

        The pair is committed only if the answers it was computed from are still the
        session's; if another process answered or undid one meanwhile, it is
        recomputed from the new answers.
        """
        while True:
            self._replay()  # another process may have asked or answered
            if self._loop.pending is not None:
                return self._loop.pending
            basis = self._store.answer_basis()
            theta_a, theta_b = self._loop.ask()
            with file_errors():
                query_id = self._store.insert_pending(theta_a.tolist(), theta_b.tolist(), basis)
            if query_id is not None:
                self._pending_id = query_id
                self._keep_between_calls()
                return theta_a, theta_b
            # another process asked (its pair stands) or changed the answers (recompute)

    def tell(self, winner: str) -> None:
        r"""Record the answer to the pending pair: ``"a"``, ``"b"`` or ``"none"``.

        ``"none"`` (no preference) is recorded in the file and counted as an answer
        but adds no comparison to the model. Returns only after the answer is
        committed.
        """
        check_winner(winner)
        if self._pending_id is None:
            raise AnswerError("no pending pair to answer; ask for one first.")
        with file_errors():
            updated = self._store.answer(self._pending_id, winner)
        if not updated:
            self._replay()
            raise ConcurrentAnswerError(
                "this pair was already answered (or undone) by another process; nothing was recorded. Ask again."
            )
        pending = self._loop.pending
        assert pending is not None  # the replay restores the pending pair with its id
        self._loop.tell(winner)
        self._hold(
            [*self._held, (self._pending_id, [float(v) for v in pending[0]], [float(v) for v in pending[1]], winner)]
        )
        self._pending_id = None

    def _hold(self, rows: list[tuple[int, list[float], list[float], str | None]]) -> None:
        r"""The answered rows the loop holds, and their fingerprint: what its
        recommendation is kept and read under (:mod:`~botorch_pkpbo.session.cache`)."""
        self._held, self._fingerprint = rows, cache.answers_fingerprint(rows, self.config)

    def speculate(self, winner: str) -> tuple[Array, Array]:
        r"""The pair that :meth:`ask` will return after the pending pair is answered
        ``winner``, computed now (:meth:`PBOLoop.speculate
        <botorch_pkpbo.loop.PBOLoop.speculate>`); nothing is written to the file.

        ``pkpbo serve`` calls it while the passenger rides, so that after the answer
        the next pair needs no fit: :meth:`ask` then finds it, if the answers are
        exactly the speculated ones.
        """
        check_winner(winner)
        if self._loop.pending is None:
            raise AnswerError("no pending pair to speculate on; ask for one first.")
        return self._loop.speculate(winner)

    def record(self, theta_a: npt.ArrayLike, theta_b: npt.ArrayLike, winner: str) -> None:
        r"""Record a comparison of two rides chosen by hand (not asked by the loop).

        Raises unless both thetas lie in the bounds and no pair is pending.
        """
        theta_a, theta_b = (np.asarray(t, dtype=np.float64) for t in (theta_a, theta_b))
        for theta in (theta_a, theta_b):
            if theta.shape != (self.bounds.shape[1],) or not np.all(np.isfinite(theta)):
                raise AnswerError(f"theta must be {self.bounds.shape[1]} finite numbers, got {theta.tolist()}.")
        _check_inside(np.stack([theta_a, theta_b]), self.bounds, "theta")
        check_winner(winner)
        self._replay()
        if self._loop.pending is not None:
            raise AnswerError("a pair is pending; answer it (or undo) before recording another comparison.")
        with file_errors():
            self._store.insert_answered(theta_a.tolist(), theta_b.tolist(), winner)
        self._replay()

    def undo(self) -> None:
        r"""Withdraw the last answer (kept in the file, flagged ``undone``); a pending
        pair is withdrawn with it, since the next pair depends on the answers."""
        with file_errors():
            undone = self._store.undo_last()
        if not undone:
            raise AnswerError("nothing to undo: no answer has been recorded.")
        self._replay()

    # -------------------------------------------------------------- results
    def best(self) -> tuple[Array, float]:
        r"""The recommended ``theta`` (by the settings' rule) and its posterior mean
        utility; kept in the file for these answers (:mod:`~botorch_pkpbo.session.cache`),
        so that the next call, in any process, reads it instead of fitting again."""
        cached = cache.cached_recommendation(self._store, self.config, self._fingerprint)
        if cached is not None:
            return np.asarray(cached[0], dtype=np.float64), cached[1]
        try:
            theta, value = self._loop.best()
        except LoopError as exc:
            raise SessionError(str(exc)) from exc
        self._keep_between_calls(theta, value)
        return theta, value

    # ---------------------------------------------------------------- cache
    def _take_cached_interpolation(self) -> None:
        if self.prior is not None:
            state = cache.read_entry(self._store, cache.UTILITY_PRIOR, cache.prior_key(self.config))
            if state is not None:
                self._loop.use_prior_interpolation(state)

    def _keep_between_calls(self, theta: Array | None = None, value: float | None = None) -> None:
        r"""Write what this process computed and the next call would compute again: the
        prior's interpolation once, and the recommendation for the current answers
        (computed now if not given, only where the model is fitted already)."""
        state = self._loop.prior_interpolation()
        key = cache.prior_key(self.config)
        if state is not None and cache.read_entry(self._store, cache.UTILITY_PRIOR, key) is None:
            cache.write_entry(self._store, cache.UTILITY_PRIOR, key, state)
        fingerprint = self._fingerprint
        if theta is None:
            try:
                theta, value = self._loop.best()
            except LoopError as exc:  # standard PBO before its first answer: kept as the reason
                cache.write_entry(self._store, cache.RECOMMENDATION, fingerprint, {"theta": None, "reason": str(exc)})
                return
        kept = {"theta": np.asarray(theta).tolist(), "value": value, "weights": dict(self._loop.rank_weights)}
        cache.write_entry(self._store, cache.RECOMMENDATION, fingerprint, kept)
        cache.write_entry(self._store, cache.after_answers(len(self._held)), fingerprint, kept)

    def history(self) -> pd.DataFrame:
        r"""Every asked pair: ``id, asked_at, theta_a_*, theta_b_*, answer, answered_at, undone``."""
        d = self.bounds.shape[1]
        records = []
        for id_, asked, a, b, answer, answered, undone in self._store.all_rows():
            record = {"id": id_, "asked_at": asked}
            record.update({f"theta_a_{i}": v for i, v in enumerate(a)})
            record.update({f"theta_b_{i}": v for i, v in enumerate(b)})
            record.update(answer=answer, answered_at=answered, undone=undone)
            records.append(record)
        columns = [
            "id",
            "asked_at",
            *[f"theta_a_{i}" for i in range(d)],
            *[f"theta_b_{i}" for i in range(d)],
            "answer",
            "answered_at",
            "undone",
        ]
        return pd.DataFrame(records, columns=columns)

    @property
    def pending(self) -> tuple[Array, Array] | None:
        r"""The pair awaiting an answer, if any."""
        return self._loop.pending

    @property
    def pending_id(self) -> int | None:
        r"""The file's row id of the pending pair (stable across reopening), if any."""
        return self._pending_id


def stored_sources(config: dict[str, Any]) -> dict[str, ComparisonSet]:
    r"""The sources a session's configuration stores (none in a session without them)."""
    stored = config.get("sources") or {}
    d = len(config["settings"]["bounds"][0])
    return {
        name: ComparisonSet(
            torch.tensor(source["datapoints"], dtype=torch.float64).reshape(-1, d),
            torch.tensor(source["comparisons"], dtype=torch.long).reshape(-1, 2),
        )
        for name, source in stored.items()
    }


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
