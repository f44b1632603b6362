r"""What ``pkpbo session status`` prints, read from the session file.

The counts, every answer and the pending pair are rows of the file; the recommended
``theta`` is read from the session's cache (:mod:`botorch_pkpbo.session.cache`, written by
every ``ask`` and every recommendation computed) when it was kept for these answers, so
a status costs neither torch nor a fit. Only when it was not (answers recorded without
a later ask, a library of another version) is the session opened with its model and the
recommendation computed, and then kept for the next call.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from botorch_pkpbo.session import cache
from botorch_pkpbo.session.recorder import SessionError, check_prior_file, open_session_store
from botorch_pkpbo.session.store import SessionStore


def _rounded(theta: list[float]) -> list[float]:
    return [round(float(v), 3) for v in theta]


def _recommendation(store: SessionStore, config: dict[str, Any], file: Path) -> tuple[list[float], float]:
    cached = cache.cached_recommendation(store, config)
    if cached is not None:
        return cached
    from botorch_pkpbo.session.session import PreferenceSession  # torch, only when the cache cannot answer

    with PreferenceSession.open(file) as session:
        theta, value = session.best()
    return [float(v) for v in theta], value


def status_lines(file: Path) -> list[str]:
    r"""The counts, every answer, the pending pair and the recommended theta (or why there
    is none yet) of the session ``file``.

    Raises:
        SessionFileError: The file is missing or not a session.
        PriorMismatchError: The session's prior file is missing or changed.
    """
    store, config = open_session_store(file)
    try:
        check_prior_file(file, config)
        settings = config["settings"]
        method = config.get("metadata", {}).get("method")
        rows = store.all_rows()
        undone = sum(1 for row in rows if row[6])
        answered = [row for row in rows if row[4] is not None and not row[6]]
        pending = [row for row in rows if row[4] is None and not row[6]]
        lines = [
            f"{file}: {len(answered)} answer(s), {undone} undone, prior {config['prior_ref'] or 'none'}"
            + (f", method {method}" if method else "")
            + f", beta {settings['beta']}, seed {settings['seed']}"
        ]
        for number, (_, _, a, b, answer, _, _) in enumerate(answered, start=1):
            lines.append(f"  answer {number}: a = {_rounded(a)}, b = {_rounded(b)} -> {answer}")
        if pending:
            lines.append(f"pending pair: a = {_rounded(pending[-1][2])}, b = {_rounded(pending[-1][3])}")
        else:
            lines.append(f"no pending pair: `pkpbo session ask {file}` asks the next one")
        try:
            theta, value = _recommendation(store, config, file)
        except SessionError as exc:
            lines.append(f"no recommendation yet ({exc})")
        else:
            lines.append(f"recommended theta: {_rounded(theta)} (posterior mean utility {value:.3g})")
        return lines
    finally:
        store.close()
