r"""The application: the ``pkpbo`` command line, the pipeline composer and the study.

It composes the driving side (:mod:`planner`: ``theta -> trajectory -> utility``) with
the BoTorch plugin (:mod:`botorch_pkpbo`: comparisons -> model -> next pair).
"""

from pkpbo.pipeline import (
    DEFAULT_CACHE,
    MissingExtraError,
    PlannerSpec,
    ThetaSpace,
    demonstration_laps,
    grid_bank,
    load_track,
    prior_from_laps,
    require_extra,
    virtual_decision_maker,
)

__all__ = [
    "DEFAULT_CACHE", "MissingExtraError", "PlannerSpec", "ThetaSpace", "demonstration_laps", "grid_bank",
    "load_track", "prior_from_laps", "require_extra", "virtual_decision_maker",
]
