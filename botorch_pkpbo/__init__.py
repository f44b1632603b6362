r"""Prior-knowledge-informed preferential Bayesian optimization [Theiner2025prior]_.

A BoTorch plugin that knows nothing about driving: a preference GP whose simulated
comparisons have their own probit noise, the Laplace MAP search, EUBO pair selection,
the virtual decision maker's data (grid, pair selection), an ask/tell loop and durable
sessions. The world enters only as comparison data and ``theta -> utility`` callables.

Its names import on first use (PEP 562), so a program that needs one of them (the
command line's ``--help``, a session file's settings) does not pay for torch and
BoTorch until it uses the model.
"""

from __future__ import annotations

from botorch_pkpbo.lazy_exports import lazy_exports

#: name -> the module that defines it
_EXPORTS = {
    "next_pair": "botorch_pkpbo.acquisition",
    "next_pair_against_incumbent": "botorch_pkpbo.acquisition",
    "find_map_utility": "botorch_pkpbo.laplace",
    "laplace_log_evidence": "botorch_pkpbo.laplace",
    "SplitLogitLikelihood": "botorch_pkpbo.likelihoods",
    "SplitPairwiseLikelihood": "botorch_pkpbo.likelihoods",
    "SplitProbitLikelihood": "botorch_pkpbo.likelihoods",
    "split_likelihood": "botorch_pkpbo.likelihoods",
    "LoopError": "botorch_pkpbo.loop",
    "PBOLoop": "botorch_pkpbo.loop",
    "isolated_rng": "botorch_pkpbo.loop",
    "OUTPUTSCALE_PRIORS": "botorch_pkpbo.kernels",
    "PriorInformedPairwiseGP": "botorch_pkpbo.models",
    "BETA_GRID": "botorch_pkpbo.model_average",
    "PairwiseModelAverage": "botorch_pkpbo.model_average",
    "beta_weights": "botorch_pkpbo.model_average",
    "default_covar_module": "botorch_pkpbo.kernels",
    "PAIR_STRATEGIES": "botorch_pkpbo.names",
    "WINNERS": "botorch_pkpbo.names",
    "METHOD_ALIASES": "botorch_pkpbo.methods",
    "FittedModels": "botorch_pkpbo.fitting",
    "ModelBuilder": "botorch_pkpbo.fitting",
    "PAIR_POLICIES": "botorch_pkpbo.policies",
    "PairPolicy": "botorch_pkpbo.policies",
    "RECOMMENDATION_RULES": "botorch_pkpbo.recommendation",
    "ComparisonSet": "botorch_pkpbo.comparisons",
    "DiscrepancyKernel": "botorch_pkpbo.discrepancy",
    "PassengerUtility": "botorch_pkpbo.discrepancy",
    "discrepancy_model": "botorch_pkpbo.discrepancy",
    "PriorData": "botorch_pkpbo.prior_data",
    "build_prior": "botorch_pkpbo.prior_data",
    "grid": "botorch_pkpbo.prior_data",
    "select_pairs": "botorch_pkpbo.prior_data",
    "AnswerError": "botorch_pkpbo.session.recorder",
    "AnswerRecorder": "botorch_pkpbo.session.recorder",
    "ConcurrentAnswerError": "botorch_pkpbo.session.recorder",
    "PreferenceSession": "botorch_pkpbo.session.session",
    "PriorMismatchError": "botorch_pkpbo.session.recorder",
    "SessionError": "botorch_pkpbo.session.recorder",
    "SessionFileError": "botorch_pkpbo.session.recorder",
    "METHODS": "botorch_pkpbo.methods",
    "PUBLIC_METHODS": "botorch_pkpbo.methods",
    "DEFAULT_METHOD": "botorch_pkpbo.methods",
    "PBOSettings": "botorch_pkpbo.settings",
    "SettingsError": "botorch_pkpbo.settings",
    "UtilityPrior": "botorch_pkpbo.utility_prior",
    "rank_normal_scores": "botorch_pkpbo.utility_prior",
    "__version__": "botorch_pkpbo.version",
}
__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)
