r"""The application: the ``pkpbo`` command line, the pipeline composer and the study.

It composes the driving side (:mod:`planner`: ``theta -> trajectory -> utility``) with
the BoTorch plugin (:mod:`botorch_pkpbo`: comparisons -> model -> next pair). Its names
import on first use (PEP 562), so ``pkpbo --help`` starts without torch and CasADi.
"""

from __future__ import annotations

import importlib
from typing import Any

_PIPELINE = (
    "DEFAULT_CACHE",
    "MissingExtraError",
    "PlannerSpec",
    "ThetaSpace",
    "demonstration_laps",
    "grid_bank",
    "load_track",
    "prior_from_laps",
    "require_extra",
    "virtual_decision_maker",
)
__all__ = list(_PIPELINE)


def __getattr__(name: str) -> Any:
    if name not in _PIPELINE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module("pkpbo.pipeline"), name)
    globals()[name] = value  # imported once
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_PIPELINE})
