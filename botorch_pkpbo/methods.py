r"""The named methods: :class:`~botorch_pkpbo.settings.PBOSettings` field values by name (stdlib only).

A user picks from :data:`PUBLIC_METHODS` (``docs/methods.rst`` says how each works and how
well it does): ``pk_pbo_checked``, the library's default (:data:`DEFAULT_METHOD`), trusts the
virtual DM while the passenger's answers agree with it and drops it when they do not;
``pk_pbo_paper`` is the paper's method [Theiner2025prior]_ unchanged (243 simulated
comparisons with fixed ``beta = 10``, both rides by EUBO, zero prior mean, a wide
outputscale prior); ``pibo_pbo`` is standard PBO (BoTorch's ``PairwiseGP``, no simulated
comparisons) whose challenger is chosen by piBO [Hvarfner2022pibo]_ with the virtual DM's
belief; ``standard_pbo`` and ``glisp`` use no prior. A method recommends by
``recommendation="box"`` (the posterior-mean argmax over the box) unless its entry names
another rule: ``pk_pbo_checked`` by ``"agreement"`` (the latest winner while the answers
agree with the DM, the posterior-mean argmax over the box once they do not); GLISp recommends
its latest winner.

The other entries of :data:`METHODS` are the candidates measured on the way
(``docs/research.rst``): they stay runnable by name so that committed results reproduce,
but no help text or table offers them. Earlier names stay as :data:`METHOD_ALIASES`.
"""

from __future__ import annotations

from typing import Any

#: The DM's best grid point against EUBO's challenger in the first pair, then both rides
#: by EUBO, with evidence-based model selection.
_INCUMBENT_FIRST: dict[str, Any] = {
    "acquisition": "incumbent_first",
    "model_selection": "evidence",
    "prior_exponent": 0.0,
    "recommendation": "box",
}

#: ``pk_pbo_checked``: the latest winner against EUBO's challenger while the
#: answers agree with the DM (a fifth may not), standard PBO's pairs once they do not;
#: its candidates change one field each.
_CHECKED: dict[str, Any] = {
    **_INCUMBENT_FIRST,
    "acquisition": "eubo_keep_agree",
    "hedge_from": 10,
    "model_selection": "agreement",
    "recommendation": "agreement",
    "agreement_lapse": 0.2,
}

#: ``pk_pbo_rank``: the prior-informed and the answers model weighted by how well each
#: predicts the passenger's held-out answers (:mod:`botorch_pkpbo.rank_weights`); every
#: pair the incumbent against EUBO's challenger; recommends the best ride asked.
_RANK: dict[str, Any] = {
    **_INCUMBENT_FIRST,
    "acquisition": "eubo_incumbent",
    "model_selection": "rank",
    "recommendation": "asked",
}

#: ``pk_pbo_discrepancy``: ``pk_pbo_rank``'s pairs and recommendation on the model of the
#: DM as a low-fidelity source (:mod:`botorch_pkpbo.discrepancy`), whose comparisons
#: observe the DM's utility itself (``beta`` 1).
_DISCREPANCY: dict[str, Any] = {**_RANK, "model_selection": "discrepancy", "prior_mean": False, "beta": 1.0}

#: The method the library, the CLI and the scorecard's goals use when none is named.
DEFAULT_METHOD = "pk_pbo_checked"

#: The method a study with earlier passengers as sources uses when none is named
#: (``pkpbo study new --earlier-passengers``).
POPULATION_METHOD = "pk_pbo_population_handover"

#: Named methods: field values over the settings' defaults.
METHODS: dict[str, dict[str, Any]] = {
    "pk_pbo": {**_INCUMBENT_FIRST, "acquisition": "eubo_hedge", "hedge_from": 10},
    "pk_pbo_average": {**_INCUMBENT_FIRST, "acquisition": "eubo_hedge", "hedge_from": 10, "recommendation": "average"},
    "pk_pbo_bma": {**_INCUMBENT_FIRST, "acquisition": "eubo_hedge", "hedge_from": 10, "model_selection": "average"},
    "pk_pbo_fade": {**_INCUMBENT_FIRST, "acquisition": "eubo_hedge", "hedge_from": 10, "beta_doubling_answers": 5.0},
    "pk_pbo_learned_beta": {
        **_INCUMBENT_FIRST,
        "acquisition": "eubo_hedge",
        "hedge_from": 10,
        "learn_beta": True,
        "beta_prior_scale": 1.0,
    },
    "pk_pbo_keep": {**_INCUMBENT_FIRST, "acquisition": "eubo_incumbent", "recommendation": "answers"},
    "pk_pbo_keep5": {**_INCUMBENT_FIRST, "acquisition": "eubo_keep", "keep_from": 5, "recommendation": "answers"},
    "pk_pbo_keep_latest": {**_INCUMBENT_FIRST, "acquisition": "eubo_incumbent", "recommendation": "latest_winner"},
    "pk_pbo_challenge_latest": {
        **_INCUMBENT_FIRST,
        "acquisition": "answers_challenger",
        "recommendation": "latest_winner",
    },
    "pk_pbo_keep_hedge": {
        **_INCUMBENT_FIRST,
        "acquisition": "eubo_keep_hedge",
        "hedge_from": 10,
        "recommendation": "answers",
    },
    "pk_pbo_agree": {
        **_INCUMBENT_FIRST,
        "acquisition": "eubo_keep_agree",
        "hedge_from": 10,
        "recommendation": "agreement",
    },
    "pk_pbo_agree_lapse": {
        **_INCUMBENT_FIRST,
        "acquisition": "eubo_keep_agree",
        "hedge_from": 10,
        "recommendation": "agreement",
        "agreement_lapse": 0.2,
    },
    "pk_pbo_agree_drop": {
        **_INCUMBENT_FIRST,
        "acquisition": "eubo_keep_agree",
        "hedge_from": 10,
        "model_selection": "agreement",
        "recommendation": "agreement",
    },
    "pk_pbo_checked": dict(_CHECKED),
    "pk_pbo_agree_pibo": {**_CHECKED, "acquisition": "eubo_keep_agree_pibo", "prior_exponent": 3.0},
    "pk_pbo_agree_mix": {**_CHECKED, "acquisition": "eubo_keep_agree_mix", "prior_exponent": 3.0},
    "pk_pbo_agree_soft": {**_CHECKED, "disagreement_beta": 100.0},
    "pk_pbo_agree_exploit": {**_CHECKED, "acquisition": "eubo_keep_agree_exploit"},
    "pk_pbo_agree_sobol": {**_CHECKED, "acquisition": "eubo_keep_agree_sobol"},
    "pk_pbo_agree_sobol1": {**_CHECKED, "acquisition": "eubo_keep_agree_sobol", "opening_rides": 1},
    "pk_pbo_agree_open_answers": {**_CHECKED, "acquisition": "eubo_keep_agree_answers"},
    "pk_pbo_rank": dict(_RANK),
    "pk_pbo_trust": {**_RANK, "acquisition": "eubo_trust_region"},
    "pk_pbo_population": {**_RANK, "acquisition": "eubo_population"},
    "pk_pbo_population_handover": {
        **_RANK,
        "acquisition": "eubo_population",
        "handover_method": DEFAULT_METHOD,
        "handover_after": 5,
    },
    "pk_pbo_discrepancy": dict(_DISCREPANCY),
    "pk_pbo_incumbent_first": dict(_INCUMBENT_FIRST),
    "pk_pbo_refine": {**_INCUMBENT_FIRST, "acquisition": "eubo_refine", "recommendation": "asked"},
    "pk_pbo_refine10": {**_INCUMBENT_FIRST, "acquisition": "eubo_refine", "recommendation": "asked", "refine_from": 10},
    "pk_pbo_challenge": {**_INCUMBENT_FIRST, "acquisition": "answers_challenger"},
    "pk_pbo_hedge": {**_INCUMBENT_FIRST, "acquisition": "eubo_hedge"},
    "pk_pbo_paper": {
        "beta": 10.0,
        "learn_beta": False,
        "acquisition": "eubo",
        "prior_mean": False,
        "simulated_comparisons": True,
        "beta_doubling_answers": 0.0,
        "model_selection": "none",
        "outputscale_prior": "wide",
    },
    "pibo_pbo": {
        "acquisition": "eubo_incumbent",
        "prior_mean": False,
        "simulated_comparisons": False,
        "model_selection": "none",
        "prior_exponent": 3.0,
        "recommendation": "box",
    },
}

#: The baselines by name: standard PBO runs through the loop (BoTorch's ``PairwiseGP``
#: with EUBO pairs and a random first pair; a loop given a prior refuses it), GLISp
#: does not (:data:`LOOP_FREE`).
BASELINE_METHODS: dict[str, dict[str, Any]] = {
    "standard_pbo": {**METHODS["pk_pbo_paper"], "simulated_comparisons": False, "prior_mean": False},
}
#: Baselines that are no :class:`~botorch_pkpbo.loop.PBOLoop` method, and where they run.
LOOP_FREE: dict[str, str] = {
    "glisp": "GLISp (the glis package) asks its own pairs: it runs in pkpbo.simulation.runs.run_glisp, "
    "e.g. `pkpbo scorecard --methods glisp`",
}

#: Earlier names of methods in :data:`METHODS` (the same settings).
METHOD_ALIASES: dict[str, str] = {
    "pk_pbo_r2": "pk_pbo_incumbent_first",
    "pk_pbo_hedge10": "pk_pbo",
    "pk_pbo_agree_drop_lapse": "pk_pbo_checked",
}

#: The methods a user picks from, in the order tables report them: the default, the
#: paper's method and the three baselines.
PUBLIC_METHODS: tuple[str, ...] = (DEFAULT_METHOD, "pk_pbo_paper", "pibo_pbo", "standard_pbo", "glisp")

#: One line per method, for help texts and tables.
METHOD_SUMMARIES: dict[str, str] = {
    "pk_pbo": "the earlier default: the DM's best ride first; from answer 10 every 2nd pair by the answers alone",
    "pk_pbo_average": "pk_pbo's rides, recommending the asked ride the model average ranks highest",
    "pk_pbo_bma": "pk_pbo's pairs under a model average over beta (3 to 100, and no prior), weighted by the answers",
    "pk_pbo_fade": "pk_pbo with the simulated comparisons' beta growing as 10 (1 + n / 5)",
    "pk_pbo_learned_beta": "pk_pbo with beta fitted by the answers' conditional evidence (LogNormal(log 10, 1) prior)",
    "pk_pbo_keep": "every pair the asked ride the answers rank best against EUBO's challenger; recommends it",
    "pk_pbo_keep5": "EUBO's pairs for 5 answers, then pk_pbo_keep's (the incumbent against EUBO's challenger)",
    "pk_pbo_keep_latest": "every pair the latest winner against EUBO's challenger (GLISp's incumbent); recommends it",
    "pk_pbo_challenge_latest": "the latest winner against the answers model's EUBO challenger; recommends it",
    "pk_pbo_keep_hedge": "pk_pbo_keep's pairs, but from answer 10 every 2nd pair by the answers alone (pk_pbo's hedge)",
    "pk_pbo_agree": "pk_pbo_keep_latest's pairs while the answers agree with the DM, else pk_pbo's pairs and rule",
    "pk_pbo_agree_lapse": "pk_pbo_agree, 20% of the answers allowed against the DM (a noisy passenger's)",
    "pk_pbo_agree_drop": "pk_pbo_keep_latest's pairs while the answers agree with the DM, else standard PBO's",
    "pk_pbo_checked": "the default: the DM's prior while the answers agree with it (1 in 5 may not), else none",
    "pk_pbo_agree_pibo": "pk_pbo_checked, but while the answers agree the challenger is piBO's (pibo_pbo's)",
    "pk_pbo_agree_mix": "pk_pbo_agree_pibo, but every 2nd challenger pk_pbo_checked's",
    "pk_pbo_agree_soft": "pk_pbo_checked, but once the answers disagree the prior stays with beta 100",
    "pk_pbo_agree_exploit": "pk_pbo_checked, but while the answers agree every 2nd challenger the box argmax",
    "pk_pbo_agree_sobol": "pk_pbo_checked, but its first 2 challengers a scrambled Sobol sequence",
    "pk_pbo_agree_sobol1": "pk_pbo_agree_sobol with 1 Sobol challenger (the first pair's)",
    "pk_pbo_agree_open_answers": "pk_pbo_checked, its challengers after answers 1 and 2 by the answers model",
    "pk_pbo_rank": "prior and answers models weighted by how well each predicts the held-out answers (RGPE)",
    "pk_pbo_trust": "pk_pbo_rank, its challengers in a trust region around the kept ride (TuRBO's rule)",
    "pk_pbo_population": "pk_pbo_rank, its first challengers the earlier passengers' best rides (sources)",
    "pk_pbo_population_handover": "pk_pbo_population for 5 answers, then the default's model, pairs and rule",
    "pk_pbo_discrepancy": "the DM as a low-fidelity source: the passenger's utility rho g + delta (Kennedy-O'Hagan)",
    "pk_pbo_incumbent_first": "the DM's best ride against EUBO's challenger first, then EUBO pairs",
    "pk_pbo_refine": "every 2nd pair a challenger near the incumbent; recommends a ride asked",
    "pk_pbo_refine10": "pk_pbo_refine with its refinement pairs from answer 10",
    "pk_pbo_challenge": "the incumbent against the answers model's EUBO challenger",
    "pk_pbo_hedge": "like pk_pbo, but every 2nd pair by the answers from answer 1",
    "pk_pbo_paper": "the paper's method: 243 simulated comparisons, beta 10, both rides by EUBO",
    "pibo_pbo": "standard PBO, its challenger weighted by the DM's belief (piBO)",
    "standard_pbo": "BoTorch's PairwiseGP with EUBO pairs, no prior",
    "glisp": "GLISp (the glis package), no prior",
}


def canonical_method(name: str) -> str:
    r"""The name in :data:`METHODS` of ``name`` or of its alias (unknown names unchanged)."""
    return METHOD_ALIASES.get(name, name)
