r"""The vocabularies of the plugin's options, declared once (stdlib only).

The command line answers ``--help`` from here without importing torch; the settings,
the loop, the prior data and the session check against the same tuples. The names of
the pair policies and recommendation rules are ``Literal`` types whose values are the
keys of their registries (:data:`botorch_pkpbo.policies.PAIR_POLICIES`,
:data:`botorch_pkpbo.recommendation.RECOMMENDATION_RULES`); a test keeps them equal.
"""

from __future__ import annotations

from typing import Literal, get_args

#: An answer to a pair: ride A, ride B, or no preference.
Winner = Literal["a", "b", "none"]
WINNERS: tuple[str, ...] = get_args(Winner)

#: The link of every comparison's likelihood (``PBOSettings.link``).
Link = Literal["probit", "logit"]
LINKS: tuple[str, ...] = get_args(Link)

#: How the virtual decision maker's comparisons are chosen among the grid's pairs.
PairStrategy = Literal["largest_difference", "spread"]
PAIR_STRATEGIES: tuple[str, ...] = get_args(PairStrategy)

#: How the next pair is chosen (``PBOSettings.acquisition``).
Acquisition = Literal[
    "eubo",
    "eubo_incumbent",
    "incumbent_first",
    "eubo_refine",
    "answers_challenger",
    "eubo_hedge",
    "eubo_keep",
    "eubo_keep_hedge",
    "eubo_keep_agree",
    "eubo_keep_agree_pibo",
    "eubo_keep_agree_mix",
    "eubo_keep_agree_exploit",
    "eubo_keep_agree_sobol",
    "eubo_keep_agree_answers",
    "eubo_trust_region",
    "eubo_population",
]
ACQUISITIONS: tuple[str, ...] = get_args(Acquisition)
#: The acquisitions whose challenger piBO's ``prior_exponent`` may weight.
PIBO_ACQUISITIONS: tuple[str, ...] = ("eubo_incumbent", "eubo_keep_agree_pibo", "eubo_keep_agree_mix")

#: Whether the prior-informed model is checked against the plain one after each answer.
ModelSelection = Literal["none", "evidence", "average", "agreement", "rank", "discrepancy"]
MODEL_SELECTIONS: tuple[str, ...] = get_args(ModelSelection)

#: How the recommended ``theta`` is chosen (``PBOSettings.recommendation``).
Recommendation = Literal["box", "asked", "answers", "average", "latest_winner", "hysteresis", "agreement"]
RECOMMENDATIONS: tuple[str, ...] = get_args(Recommendation)
