r"""What a session keeps between calls: results that are expensive and unchanged until an answer.

A session file is reopened by every command (``pkpbo session ask``, ``status``, the
browser's server after a restart); without this, each would recompute from nothing
what the previous one already knew:

* the virtual DM's interpolated utilities (:class:`~botorch_pkpbo.utility_prior.UtilityPrior`:
  the leave-one-out choice of its lengthscale on the prior's whole grid and its weights),
  which depend on the prior file alone, keyed by its SHA-256 (:func:`prior_key`);
* the recommended ``theta``, its value and the weights of the model it came from
  (:attr:`~botorch_pkpbo.loop.PBOLoop.rank_weights`, empty where the model weighs no
  sources), keyed by :func:`answers_fingerprint`: the answers that are active (not
  undone), the settings and the prior's SHA-256.

Entries live in the store's ``meta`` table under ``cache:<name>`` as JSON, beside the
answers but never mixed with them: a cache entry is only read when its key matches, and
failing to write one (a read-only file, a busy lock) loses nothing but time, so a
command that only reads never fails for it. This module imports the standard library
only, so that ``pkpbo session status`` can answer from the cache without torch.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

from botorch_pkpbo.session.recorder import SessionError
from botorch_pkpbo.session.store import SessionStore, StoreError
from botorch_pkpbo.version import __version__

#: Cache entry names (``cache:<name>`` keys of the ``meta`` table).
RECOMMENDATION, UTILITY_PRIOR = "recommendation", "utility_prior"


def prior_key(config: dict[str, Any]) -> str:
    r"""The key of what depends on the prior file alone: its SHA-256 and this library's version."""
    return f"{config.get('prior_sha256')}:{__version__}"


def answers_fingerprint(
    answered: list[tuple[int, list[float], list[float], str | None]], config: dict[str, Any]
) -> str:
    r"""The SHA-256 of everything a recommendation depends on: the active answers in
    order (``SessionStore.active_rows(answered=True)``: both thetas and the answer), the
    loop's settings, the prior file's hash and this library's version."""
    basis = {
        "answers": [(a, b, answer) for _, a, b, answer in answered],
        "settings": config["settings"],
        "prior": prior_key(config),
    }
    return hashlib.sha256(json.dumps(basis, sort_keys=True).encode()).hexdigest()


def after_answers(answers: int) -> str:
    r"""The entry name of the recommendation kept for the first ``answers`` answers (the
    current one is also kept under :data:`RECOMMENDATION`): a study's learning curve."""
    return f"{RECOMMENDATION}@{answers}"


def recommendation_after(store: SessionStore, config: dict[str, Any], answers: int) -> list[float] | None:
    r"""The recommended theta the session computed after its first ``answers`` active
    answers (as they are now: an undone answer's entry no longer matches), or ``None``."""
    rows = store.active_rows(answered=True)
    return _kept_after(store, config, rows[:answers]) if len(rows) >= answers else None


def learning_curve(store: SessionStore, config: dict[str, Any]) -> list[list[float] | None]:
    r""":func:`recommendation_after` for 1, 2, ... answers up to the session's last, its
    answers read once."""
    rows = store.active_rows(answered=True)
    return [_kept_after(store, config, rows[:answers]) for answers in range(1, len(rows) + 1)]


def _kept_after(store: SessionStore, config: dict[str, Any], rows: list) -> list[float] | None:
    value = read_entry(store, after_answers(len(rows)), answers_fingerprint(rows, config))
    return None if value is None or value.get("theta") is None else list(value["theta"])


def read_entry(store: SessionStore, name: str, key: str) -> Any | None:
    r"""The value cached under ``name`` if it was stored for ``key``, else ``None``."""
    try:
        raw = store.read_meta(f"cache:{name}")
    except StoreError:
        return None
    if raw is None:
        return None
    entry = json.loads(raw)
    return entry["value"] if entry.get("key") == key else None


def write_entry(store: SessionStore, name: str, key: str, value: Any) -> bool:
    r"""Cache ``value`` under ``name`` for ``key`` (replacing an entry for another key).

    Returns:
        Whether it was written (``False``: the file could not be written now; nothing
        else changes).
    """
    try:
        store.write_meta(f"cache:{name}", json.dumps({"key": key, "value": value}))
    except StoreError:
        return False
    return True


def cached_recommendation(
    store: SessionStore, config: dict[str, Any], fingerprint: str | None = None
) -> tuple[list[float], float] | None:
    r"""The recommendation cached for the session's current answers (or for the answers
    of ``fingerprint``, :func:`answers_fingerprint`), or ``None``.

    Raises:
        SessionError: The loop said there is none yet for these answers (standard PBO
            before its first answer), with its reason.
    """
    key = fingerprint or answers_fingerprint(store.active_rows(answered=True), config)
    value = read_entry(store, RECOMMENDATION, key)
    if value is None:
        return None
    if value.get("theta") is None:
        raise SessionError(str(value["reason"]))
    return list(value["theta"]), float(value["value"])


def cached_weights(
    store: SessionStore, config: dict[str, Any], fingerprint: str | None = None
) -> dict[str, float] | None:
    r"""The weights of the model behind the recommendation cached for the session's
    current answers (or for the answers of ``fingerprint``, :func:`answers_fingerprint`):
    by name, ``"prior"`` (the virtual DM), each source (a study's earlier passenger) and
    ``"answers"``; ``{}`` where that model weighs no sources; ``None`` where no
    recommendation is cached for these answers (or it was cached before weights were
    kept)."""
    key = fingerprint or answers_fingerprint(store.active_rows(answered=True), config)
    value = read_entry(store, RECOMMENDATION, key)
    if value is None or value.get("theta") is None or "weights" not in value:
        return None
    return {str(name): float(weight) for name, weight in value["weights"].items()}
