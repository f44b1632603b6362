r"""Prior-knowledge-informed preferential Bayesian optimization [Theiner2025prior]_.

A BoTorch plugin that knows nothing about driving: a preference GP whose simulated
comparisons have their own probit noise, the Laplace MAP search, EUBO pair selection,
the virtual decision maker's data (grid, pair selection), an ask/tell loop and durable
sessions. The world enters only as comparison data and ``theta -> utility`` callables.
"""

from botorch_pkpbo.acquisition import next_pair, next_pair_against_incumbent
from botorch_pkpbo.laplace import find_map_utility, laplace_log_evidence
from botorch_pkpbo.likelihoods import SplitProbitLikelihood
from botorch_pkpbo.loop import LoopError, PBOLoop, isolated_rng
from botorch_pkpbo.models import OUTPUTSCALE_PRIORS, PriorInformedPairwiseGP, default_covar_module
from botorch_pkpbo.prior_data import PAIR_STRATEGIES, PriorData, build_prior, grid, select_pairs
from botorch_pkpbo.session import (
    AnswerError,
    ConcurrentAnswerError,
    PreferenceSession,
    PriorMismatchError,
    SessionError,
    SessionFileError,
)
from botorch_pkpbo.settings import METHODS, PBOSettings, SettingsError
from botorch_pkpbo.utility_prior import UtilityPrior, rank_normal_scores
from botorch_pkpbo.version import __version__

__all__ = [
    "METHODS",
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
    "UtilityPrior",
    "__version__",
    "build_prior",
    "default_covar_module",
    "OUTPUTSCALE_PRIORS",
    "find_map_utility",
    "grid",
    "isolated_rng",
    "laplace_log_evidence",
    "next_pair",
    "next_pair_against_incumbent",
    "rank_normal_scores",
    "select_pairs",
]
