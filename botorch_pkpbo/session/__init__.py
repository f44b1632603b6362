r"""Durable preference sessions on top of the loop: store, answer recorder, session.

* :mod:`~botorch_pkpbo.session.store`: the SQLite session file (schema, upgrades,
  transactions; standard library only);
* :mod:`~botorch_pkpbo.session.recorder`: recording an answer without the model, and the
  session's errors (standard library only);
* :mod:`~botorch_pkpbo.session.session`: :class:`PreferenceSession`, a
  :class:`~botorch_pkpbo.loop.PBOLoop` whose every pair and answer is committed first.

The loop imports nothing from here. The names import on first use (PEP 562), so
recording an answer (``pkpbo session answer``) never pays for torch.
"""

from __future__ import annotations

from botorch_pkpbo.lazy_exports import lazy_exports

#: name -> the module that defines it
_EXPORTS = {
    "AnswerError": "botorch_pkpbo.session.recorder",
    "AnswerRecorder": "botorch_pkpbo.session.recorder",
    "ConcurrentAnswerError": "botorch_pkpbo.session.recorder",
    "PriorMismatchError": "botorch_pkpbo.session.recorder",
    "SessionError": "botorch_pkpbo.session.recorder",
    "SessionFileError": "botorch_pkpbo.session.recorder",
    "check_winner": "botorch_pkpbo.session.recorder",
    "PreferenceSession": "botorch_pkpbo.session.session",
    "SessionStore": "botorch_pkpbo.session.store",
}
__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)
