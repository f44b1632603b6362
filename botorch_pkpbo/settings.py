r"""Settings of a PBO loop, one dataclass shared by the loop, sessions and studies.

:class:`PBOSettings` is what :class:`~botorch_pkpbo.loop.PBOLoop` is built from, what a
:class:`~botorch_pkpbo.session.session.PreferenceSession` stores (``asdict``) and what a study
configuration embeds, so that the loop's options are declared once.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from botorch_pkpbo.methods import BASELINE_METHODS, LOOP_FREE, METHODS, canonical_method
from botorch_pkpbo.names import (
    ACQUISITIONS,
    LINKS,
    MODEL_SELECTIONS,
    PIBO_ACQUISITIONS,
    RECOMMENDATIONS,
    Acquisition,
    Link,
    ModelSelection,
    Recommendation,
)

__all__ = ["METHODS", "PBOSettings", "SettingsError"]


class SettingsError(ValueError):
    r"""A setting that is out of range or unknown."""


@dataclass(frozen=True)
class PBOSettings:
    r"""Everything that determines a PBO loop besides its data.

    Attributes:
        bounds: ``2 x d`` box of ``theta`` (lower row, upper row), as nested tuples.
        beta: ``sigma_sim / sigma`` of the prior comparisons (the initial value if
            learned).
        learn_beta: Fit ``beta`` by the conditional evidence of the passenger's
            answers given the simulated comparisons, after the kernel
            (:func:`~botorch_pkpbo.model_fit.fit_beta_by_answers`).
        seed: Seeds the random first pair, the model fit and the acquisition
            optimization; the pair after ``n`` answers depends only on the answers
            and the seed.
        num_restarts: ``optimize_acqf`` restarts.
        raw_samples: ``optimize_acqf`` raw samples.
        acquisition: ``"eubo"``: both rides by EUBO (``q = 2``, the paper's);
            ``"eubo_incumbent"``: every pair is the incumbent against EUBO's best
            challenger; ``"incumbent_first"``: only the first pair is, later pairs
            are EUBO's; ``"eubo_refine"``: like ``"incumbent_first"``, but every
            second pair after the first is the incumbent against EUBO's best
            challenger in a region around it
            (:func:`~botorch_pkpbo.acquisition.refine_half_width`), so the winner
            keeps being challenged nearby while EUBO's pairs keep exploring;
            ``"answers_challenger"``: like ``"incumbent_first"``, but every later pair
            is the incumbent against the challenger that maximizes EUBO under the
            model of the passenger's answers alone
            (:meth:`~botorch_pkpbo.loop.PBOLoop.answers_model`), so the prior picks
            the ride to beat and the answers pick where to look;
            ``"eubo_hedge"``: like ``"incumbent_first"``, but every second pair is
            EUBO's pair under the answers model, so a prior that misleads cannot keep
            every pair inside its own favourite region; ``"eubo_keep"``: like
            ``"incumbent_first"`` until ``keep_from`` answers, then every pair is the
            incumbent against EUBO's challenger; ``"eubo_keep_hedge"``: like
            ``"eubo_hedge"``, but every pair that is not hedged is the incumbent against
            EUBO's challenger; ``"eubo_keep_agree"``: like ``"eubo_incumbent"`` while the
            answers agree with the virtual DM
            (:func:`~botorch_pkpbo.prior_agreement.prior_agrees`), like ``"eubo_hedge"``
            once they do not; ``"eubo_keep_agree_pibo"``: like ``"eubo_keep_agree"``, but
            while the answers agree the challenger is piBO's (EUBO under the answers
            model weighted by the belief, ``prior_exponent``); ``"eubo_keep_agree_mix"``:
            like ``"eubo_keep_agree_pibo"``, but while the answers agree only every second
            challenger is piBO's; ``"eubo_keep_agree_exploit"``: like
            ``"eubo_keep_agree"``, but while the answers agree every second challenger is
            the selected model's box maximizer; ``"eubo_keep_agree_sobol"``: like
            ``"eubo_keep_agree"``, but the first ``opening_rides`` challengers are a
            scrambled Sobol sequence over the box; ``"eubo_keep_agree_answers"``: like
            ``"eubo_keep_agree"``, but the challengers after 1 to ``opening_rides``
            answers are EUBO's under the answers model. The
            incumbent is the recommendation (:meth:`~botorch_pkpbo.loop.PBOLoop.best`),
            and before any answer the virtual DM's best grid point, so the first
            ride already uses what the prior knows.
        prior_mean: Use the virtual DM's utilities as the GP's prior mean
            (:class:`~botorch_pkpbo.utility_prior.UtilityPrior`, its scale fitted).
        simulated_comparisons: Use the virtual DM's comparisons (split probit
            likelihood, noise ``beta``), as in the paper.
        beta_doubling_answers: If positive, the simulated comparisons' ``beta``
            grows as ``beta (1 + n / beta_doubling_answers)`` with the number ``n``
            of the passenger's comparisons, so the prior fades with evidence;
            ``0``: fixed.
        beta_prior_scale: Standard deviation in log space of the log-normal prior
            on a learned ``beta`` (median ``beta``); larger lets the evidence
            down-weight the simulation more.
        model_selection: ``"evidence"``: after each answer, use the prior-informed
            model only while the Laplace evidence of the passenger's answers given
            the prior, ``log p(D | prior)``, beats that of the plain model,
            ``log p(D)``; ``"average"``: the Bayesian model average over the
            simulated comparisons' ``beta`` (:mod:`botorch_pkpbo.model_average`), each
            ``beta`` and "no prior" weighted by the passenger's answers;
            ``"agreement"``: ``"evidence"`` while the passenger's answers agree with
            the virtual DM (:func:`~botorch_pkpbo.prior_agreement.prior_agrees`, with
            ``agreement_lapse``), the plain model once they speak against it;
            ``"rank"``: the prior-informed and the plain model combined, each weighted
            by how often it predicts the passenger's held-out answers best
            (:mod:`botorch_pkpbo.rank_weights`);
            ``"discrepancy"``: the DM as a low-fidelity source, the passenger's utility
            ``rho g + delta`` with the DM's comparisons observing ``g`` alone
            (:mod:`botorch_pkpbo.discrepancy`);
            ``"none"``: always the prior-informed model.
        outputscale_prior: The kernel's outputscale prior, a key of
            :data:`~botorch_pkpbo.kernels.OUTPUTSCALE_PRIORS` (``"moderate"``, the
            default, or ``"wide"``, ``pk_pbo_paper``'s).
        prior_exponent: piBO's ``gamma`` [Hvarfner2022pibo]_: if positive, the
            challenger of ``"eubo_incumbent"`` (and piBO's challengers of
            ``"eubo_keep_agree_pibo"`` and ``"eubo_keep_agree_mix"``) maximizes its expected improvement
            over the incumbent times ``pi(x)^(gamma / (n + 1))``, ``pi`` the virtual
            DM's belief (:class:`~botorch_pkpbo.acquisition.ThetaPrior`), ``n`` the
            passenger's comparisons: the prior steers early and fades by
            construction. ``0``: off.
        refine_from: With ``"eubo_refine"``, the number of answers from which on every
            second pair is a refinement pair (before it, EUBO's pairs explore).
        hedge_from: With ``"eubo_hedge"``, ``"eubo_keep_hedge"`` or ``"eubo_keep_agree"``
            (and its ``_pibo``, ``_mix`` and ``_exploit`` variants), the number of
            answers from which on every second pair comes from the answers model
            (before it, every pair is the model's own, as with ``"incumbent_first"``).
        keep_from: With ``"eubo_keep"``, the number of answers from which on every pair
            is the incumbent (the recommended ride) against EUBO's challenger (before
            it, both rides by EUBO, as with ``"incumbent_first"``).
        opening_rides: With ``"eubo_keep_agree_sobol"`` or ``"eubo_keep_agree_answers"``,
            how many of the first challengers the opening chooses. With
            ``"eubo_trust_region"`` every pair is the incumbent against EUBO's challenger
            within a region around it that grows on the challenger's wins and shrinks on
            its losses (:func:`~botorch_pkpbo.acquisition.challenger_half_width`);
            ``"eubo_population"``: ``"eubo_incumbent"``, but the first challengers are
            the sources' best rides (:class:`~botorch_pkpbo.policies.PopulationPair`).
        recommendation: ``"box"``: the posterior-mean argmax over the box (the
            paper's); ``"asked"``: the posterior-mean argmax among the rides the
            passenger has judged, so the recommendation is a ride they know and moves
            only when an answer moves the posterior; ``"answers"``: the same under a
            model of the passenger's comparisons alone
            (:meth:`~botorch_pkpbo.loop.PBOLoop.answers_model`), so the prior chooses
            rides to ask but never outvotes what the passenger said.
        agreement_lapse: With ``"eubo_keep_agree"`` (and its variants),
            ``recommendation="agreement"`` or
            ``model_selection="agreement"``,
            the share ``epsilon`` of answers that may go against the virtual DM whatever
            it says (:func:`~botorch_pkpbo.prior_agreement.agreement_log_ratios`), so
            a noisy passenger's wrong answers cannot outvote a prior that holds.
        disagreement_beta: With ``model_selection="agreement"``, what the model is once
            the answers speak against the virtual DM: ``0`` (the default) the answers
            model; ``> 0`` the prior-informed model with this ``beta`` for the simulated
            comparisons (``selected_model="weakened"``), a prior that still shapes the
            model but weighs less than before.
        link: The link of every comparison's likelihood: ``"probit"`` (the paper's,
            :class:`~botorch_pkpbo.likelihoods.SplitProbitLikelihood`) or ``"logit"``
            (Bradley-Terry, :class:`~botorch_pkpbo.likelihoods.SplitLogitLikelihood`;
            heavier tails, so an answer against the model costs less). Standard PBO
            uses BoTorch's likelihood of the same link.
        handover_method: A method of :data:`METHODS` that takes the loop over once it
            holds more than ``handover_after`` answers: its model, pairs and
            recommendation (:mod:`botorch_pkpbo.loop_phases`; its entry's fields replace
            these settings', the others such as bounds and seed stay); ``None``: one
            method throughout.
        handover_after: With ``handover_method``, the number of answers after which it
            takes over (``0`` without one).
    """

    bounds: tuple[tuple[float, ...], tuple[float, ...]]
    beta: float = 10.0
    learn_beta: bool = False
    seed: int = 0
    num_restarts: int = 8
    raw_samples: int = 256
    acquisition: Acquisition = "incumbent_first"
    prior_mean: bool = False
    simulated_comparisons: bool = True
    beta_doubling_answers: float = 0.0
    beta_prior_scale: float = 1.0
    model_selection: ModelSelection = "evidence"
    outputscale_prior: str = "moderate"
    prior_exponent: float = 0.0
    recommendation: Recommendation = "box"
    refine_from: int = 2
    hedge_from: int = 1
    keep_from: int = 5
    opening_rides: int = 2
    link: Link = "probit"
    agreement_lapse: float = 0.0
    disagreement_beta: float = 0.0
    handover_method: str | None = None
    handover_after: int = 0

    def __post_init__(self) -> None:
        bounds = np.asarray(self.bounds, dtype=np.float64)
        if bounds.ndim != 2 or bounds.shape[0] != 2 or bounds.shape[1] < 1:
            raise SettingsError(f"bounds must be 2 x d, got shape {bounds.shape}.")
        if not np.all(np.isfinite(bounds)) or not np.all(bounds[0] < bounds[1]):
            raise SettingsError(f"bounds must be finite with lower < upper, got {bounds.tolist()}.")
        object.__setattr__(self, "bounds", tuple(tuple(float(v) for v in row) for row in bounds))
        if not (isinstance(self.beta, (int, float)) and math.isfinite(self.beta) and self.beta > 0):
            raise SettingsError(f"beta must be a positive finite number, got {self.beta!r}.")
        for name in ("refine_from", "hedge_from", "keep_from", "opening_rides"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise SettingsError(f"{name} must be a positive integer, got {value!r}.")
        for name in ("num_restarts", "raw_samples"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise SettingsError(f"{name} must be a positive integer, got {value!r}.")
        if not (isinstance(self.agreement_lapse, (int, float)) and 0.0 <= self.agreement_lapse < 1.0):
            raise SettingsError(f"agreement_lapse must be in [0, 1), got {self.agreement_lapse!r}.")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SettingsError(f"seed must be a non-negative integer, got {self.seed!r}.")
        if self.acquisition not in ACQUISITIONS:
            raise SettingsError(f"acquisition must be one of {ACQUISITIONS}, got {self.acquisition!r}.")
        if self.model_selection not in MODEL_SELECTIONS:
            raise SettingsError(f"model_selection must be one of {MODEL_SELECTIONS}, got {self.model_selection!r}.")
        from botorch_pkpbo.kernels import OUTPUTSCALE_PRIORS  # torch: only when settings are checked

        if self.outputscale_prior not in OUTPUTSCALE_PRIORS:
            raise SettingsError(
                f"outputscale_prior must be one of {sorted(OUTPUTSCALE_PRIORS)}, got {self.outputscale_prior!r}."
            )
        if self.link not in LINKS:
            raise SettingsError(f"link must be one of {LINKS}, got {self.link!r}.")
        if self.recommendation not in RECOMMENDATIONS:
            raise SettingsError(f"recommendation must be one of {RECOMMENDATIONS}, got {self.recommendation!r}.")
        if self.prior_exponent and self.acquisition not in PIBO_ACQUISITIONS:
            raise SettingsError(
                "prior_exponent (piBO) weights a single challenger: it needs "
                f"acquisition in {PIBO_ACQUISITIONS}, got {self.acquisition!r}."
            )
        for name in ("beta_doubling_answers", "beta_prior_scale", "prior_exponent", "disagreement_beta"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise SettingsError(f"{name} must be a finite number >= 0, got {value!r}.")
        if self.model_selection == "discrepancy" and self.prior_mean:
            raise SettingsError(
                "model_selection='discrepancy' carries the DM over through rho g, not a prior mean: "
                "set prior_mean=False."
            )
        if self.model_selection in ("average", "rank", "discrepancy") and not self.simulated_comparisons:
            raise SettingsError(
                f"model_selection={self.model_selection!r} weighs the simulated comparisons: it needs "
                "simulated_comparisons=True."
            )
        if self.beta_prior_scale == 0:
            raise SettingsError("beta_prior_scale must be positive.")
        if self.learn_beta and self.beta <= 1.0:
            raise SettingsError(f"a learned beta is constrained to beta > 1; start it above 1, got {self.beta}.")
        self._check_handover()

    def _check_handover(self) -> None:
        after = self.handover_after
        if isinstance(after, bool) or not isinstance(after, int) or after < 0:
            raise SettingsError(f"handover_after must be a non-negative integer, got {after!r}.")
        if self.handover_method is None:
            if after:
                raise SettingsError(f"handover_after={after} needs a handover_method (a key of METHODS).")
            return
        name = canonical_method(self.handover_method) if isinstance(self.handover_method, str) else None
        if name not in METHODS or METHODS[name].get("handover_method") is not None:
            plain = sorted(k for k, v in METHODS.items() if v.get("handover_method") is None)
            raise SettingsError(
                f"handover_method must name a method of METHODS without a handover of its own, "
                f"got {self.handover_method!r}; choose one of {plain}."
            )
        if after < 1:
            raise SettingsError(f"handover_method={name!r} needs handover_after >= 1, got {after}.")

    def handover_settings(self) -> PBOSettings | None:
        r"""The settings once ``handover_method`` has taken over: its entry of
        :data:`METHODS` over these settings (``None`` without a handover)."""
        if self.handover_method is None:
            return None
        entry = METHODS[canonical_method(self.handover_method)]
        return replace(self, **entry, handover_method=None, handover_after=0)

    @classmethod
    def for_method(cls, method: str, bounds: npt.ArrayLike, **overrides: Any) -> PBOSettings:
        r"""Settings of a named method (see :data:`METHODS`) over ``bounds``.

        Args:
            method: A key of :data:`METHODS`, of
                :data:`~botorch_pkpbo.methods.METHOD_ALIASES`, or ``"standard_pbo"``
                (:data:`~botorch_pkpbo.methods.BASELINE_METHODS`: run the loop with
                ``prior=None``).
            bounds: ``2 x d`` box of ``theta``.
            **overrides: Further fields (``seed``, ``num_restarts``, ...).

        Returns:
            The settings.

        Raises:
            SettingsError: For an unknown name, or ``"glisp"`` (named with where it runs).
        """
        name = canonical_method(method)
        if name in LOOP_FREE:
            raise SettingsError(f"{name!r} is no PBOLoop method: {LOOP_FREE[name]}.")
        named = {**METHODS, **BASELINE_METHODS}
        if name not in named:
            raise SettingsError(f"unknown method {method!r}; choose one of {sorted(named)}.")
        values = {**named[name], **overrides}
        return cls(bounds=np.asarray(bounds, dtype=np.float64).tolist(), **values)

    def uses_prior(self) -> bool:
        r"""Whether the settings use the prior data at all."""
        return self.model_uses_prior() or self.prior_exponent > 0

    def model_uses_prior(self) -> bool:
        r"""Whether the preference model itself holds prior knowledge (else BoTorch's ``PairwiseGP``)."""
        return self.prior_mean or self.simulated_comparisons

    @property
    def bounds_array(self) -> npt.NDArray[np.float64]:
        r"""The ``2 x d`` bounds as a float64 array."""
        return np.array(self.bounds, dtype=np.float64)

    @property
    def dim(self) -> int:
        r"""The dimension ``d`` of ``theta``."""
        return len(self.bounds[0])

    def asdict(self) -> dict[str, Any]:
        r"""A JSON-serializable dict (bounds as nested lists)."""
        out = asdict(self)
        out["bounds"] = [list(row) for row in self.bounds]
        return out

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> PBOSettings:
        r"""The inverse of :meth:`asdict`; unknown keys raise :class:`SettingsError`."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise SettingsError(f"unknown PBO setting(s) {unknown}; known: {sorted(known)}.")
        if "bounds" not in values:
            raise SettingsError("PBO settings need 'bounds'.")
        return cls(**values)
