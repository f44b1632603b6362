r"""Prior-knowledge-informed preferential Bayesian optimization [Theiner2025prior]_.

A BoTorch plugin that knows nothing about driving: a preference GP whose simulated
comparisons have their own probit noise, the Laplace MAP search, EUBO pair selection,
the virtual decision maker's data (grid, pair selection), an ask/tell loop and durable
sessions. The world enters only as comparison data and ``theta -> utility`` callables.
"""

from botorch_pkpbo.acquisition import next_pair
from botorch_pkpbo.laplace import find_map_utility
from botorch_pkpbo.likelihoods import SplitProbitLikelihood
from botorch_pkpbo.loop import LoopError, PBOLoop, isolated_rng
from botorch_pkpbo.models import PriorInformedPairwiseGP, default_covar_module
from botorch_pkpbo.prior_data import PAIR_STRATEGIES, PriorData, build_prior, grid, select_pairs
from botorch_pkpbo.session import (
    AnswerError,
    ConcurrentAnswerError,
    PreferenceSession,
    PriorMismatchError,
    SessionError,
    SessionFileError,
)
from botorch_pkpbo.settings import PBOSettings, SettingsError
from botorch_pkpbo.version import __version__

__all__ = [
    "PAIR_STRATEGIES",
    "AnswerError",
    "ConcurrentAnswerError",
    "LoopError",
    "PBOLoop",
    "PBOSettings",
    "PreferenceSession",
    "PriorData",
    "PriorInformedPairwiseGP",
    "PriorMismatchError",
    "SessionError",
    "SessionFileError",
    "SettingsError",
    "SplitProbitLikelihood",
    "__version__",
    "build_prior",
    "default_covar_module",
    "find_map_utility",
    "grid",
    "isolated_rng",
    "next_pair",
    "select_pairs",
]
