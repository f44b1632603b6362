r"""An in-memory ask/tell PBO loop, standard or prior-informed [Theiner2025prior]_.

Each :meth:`PBOLoop.ask` fits a fresh model to all answers so far (a deterministic
function of the data: the same answers give the same next pair) and asks the pair
policy of :attr:`PBOSettings.acquisition <botorch_pkpbo.settings.PBOSettings>` for the
next pair. The loop's jobs live in their own modules: the models and the evidence
selection in :mod:`botorch_pkpbo.fitting`, the pair policies in
:mod:`botorch_pkpbo.policies`, the recommendation rules in
:mod:`botorch_pkpbo.recommendation`. Without prior data the model is BoTorch's
:class:`~botorch.models.PairwiseGP` and the first pair is drawn at random, as in
standard PBO. :class:`botorch_pkpbo.session.session.PreferenceSession` adds durable storage.

Randomness is local to the loop: every fit and acquisition runs inside
:func:`~botorch_pkpbo.rng.isolated_rng`, which seeds torch's and NumPy's generators from the loop's seed
and the step, and restores the caller's generator states afterwards (BoTorch's
``PairwiseGP`` and ``optimize_acqf`` draw from the global generators).
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any, cast

import numpy as np
import numpy.typing as npt
import torch
from botorch.acquisition import PosteriorMean
from botorch.models import PairwiseGP
from botorch.models.model import Model

from botorch_pkpbo.acquisition import ThetaPrior, pair_eubo
from botorch_pkpbo.comparisons import ComparisonSet
from botorch_pkpbo.discrepancy import PassengerUtility
from botorch_pkpbo.fitting import ModelBuilder
from botorch_pkpbo.loop_phases import LoopPhases
from botorch_pkpbo.model_average import PairwiseModelAverage
from botorch_pkpbo.models import PriorInformedPairwiseGP
from botorch_pkpbo.names import WINNERS
from botorch_pkpbo.policies import PairContext, PairPolicy
from botorch_pkpbo.prior_agreement import prior_agrees
from botorch_pkpbo.prior_data import PriorData
from botorch_pkpbo.recommendation import RECOMMENDATION_RULES, RecommendationContext
from botorch_pkpbo.rng import isolated_rng
from botorch_pkpbo.settings import PBOSettings

Array = npt.NDArray[np.float64]
#: One answer: ``(theta_a, theta_b, winner)`` with winner ``"a"``, ``"b"`` or ``"none"``.
Answer = tuple[npt.ArrayLike, npt.ArrayLike, str]
logger = logging.getLogger(__name__)

# Offsets that give the fit, the acquisition and the recommendation of step n their
# own seeds (fixed, so that recorded sessions and runs are reproduced exactly).
_FIT, _ASK, _BEST, _SEED_STRIDE = 0, 1000, 2000, 7919
_SPECULATED_KEPT = 9  # speculated next pairs remembered (three per answer are made: a, b, none)


class LoopError(ValueError):
    r"""A call that does not fit the loop's state (nothing is changed)."""


class PBOLoop:
    r"""Ask for a pair, tell which ride won, repeat.

    Args:
        settings: The loop's settings (bounds, beta, seed, ...).
        prior: The virtual decision maker's comparisons; ``None`` for standard PBO.
        sources: Further comparisons by name (e.g. a study's earlier passengers'
            answers), each weighed beside the DM by the passenger's held-out answers;
            they need ``model_selection="rank"`` (:class:`~botorch_pkpbo.fitting.ModelBuilder`).
            A ``handover_method`` changes method later (:mod:`botorch_pkpbo.loop_phases`).

    Example:
        >>> loop = PBOLoop(PBOSettings(bounds=((0.0, 0.0), (1.0, 1.0))))
        >>> theta_a, theta_b = loop.ask()
        >>> loop.tell("b")
    """

    def __init__(
        self, settings: PBOSettings, prior: PriorData | None = None, sources: Mapping[str, ComparisonSet] | None = None
    ) -> None:
        if not isinstance(settings, PBOSettings):
            raise LoopError(f"settings must be a PBOSettings, got {type(settings).__name__}.")
        self.settings = settings
        self.bounds = torch.as_tensor(settings.bounds_array)
        self.d = settings.dim
        if prior is not None and prior.datapoints.shape[-1] != self.d:
            raise LoopError(f"prior has d={prior.datapoints.shape[-1]} but bounds have d={self.d}.")
        if prior is not None and not settings.uses_prior():
            raise LoopError(
                "the settings use neither the prior mean nor the simulated comparisons; "
                "pass prior=None for standard PBO."
            )
        self.prior = prior
        try:
            self._phases = LoopPhases.of(settings, prior, sources)
        except ValueError as exc:
            raise LoopError(str(exc)) from exc
        self.sources = self._phases.first.builder.sources
        self.X = torch.empty(0, self.d, dtype=torch.float64)
        self.C = torch.empty(0, 2, dtype=torch.long)
        self.pending: tuple[Array, Array] | None = None
        self.n_answers = 0
        self._ties: list[tuple[Array, Array]] = []  # pairs answered "none"
        #: Which model the last fit used: ``"prior"``, ``"plain"`` or ``"weakened"`` (evidence or agreement selection).
        self.selected_model: str | None = None
        self._speculated: dict[bytes, tuple[Array, Array]] = {}  # state_key -> next pair
        self._invalidate()

    def _invalidate(self) -> None:
        r"""Forget everything fitted to the data: the one place the caches are reset."""
        self._model: Model | None = None
        self._answers_model: PairwiseGP | None = None
        self._prior_model: PriorInformedPairwiseGP | PassengerUtility | None = None
        self._log_evidence_gain: float | None = None
        #: Each model's rank weight at the last fit (``model_selection="rank"``), by name.
        self.rank_weights: dict[str, float] = {}
        self._agrees: bool | None = None
        self._recommended: dict[str, tuple[Array, float]] = {}  # rule -> (theta, value)

    @property
    def _now(self) -> PBOSettings:
        r"""The settings of the method that runs now (the handover method's after ``handover_after`` answers)."""
        return self._phases.at(self.n_answers).settings

    @property
    def _builder(self) -> ModelBuilder:
        return self._phases.at(self.n_answers).builder

    @property
    def _policy(self) -> PairPolicy:
        return self._phases.at(self.n_answers).policy

    def _step_seed(self, offset: int) -> int:
        return self.settings.seed * _SEED_STRIDE + offset + self.n_answers

    def ask(self) -> tuple[Array, Array]:
        r"""The pending pair, or the next one (EUBO, or random for a first standard pair)."""
        if self.pending is None and (speculated := self._speculated.get(self.state_key())) is not None:
            self.pending = (speculated[0].copy(), speculated[1].copy())
        if self.pending is None:
            if self.prior is None and len(self.C) == 0:
                u = torch.rand(
                    2, self.d, generator=torch.Generator().manual_seed(self.settings.seed), dtype=torch.float64
                )
                pair = self.bounds[0] + u * (self.bounds[1] - self.bounds[0])
            elif not self._now.model_uses_prior() and len(self.C) == 0:
                pair = self._first_pair_from_belief()
            else:
                pair = self._acquire()
            pair = self._away_from_ties(pair)
            self.pending = (pair[0].numpy().copy(), pair[1].numpy().copy())
        return self.pending

    def speculate(self, winner: str) -> tuple[Array, Array]:
        r"""The pair :meth:`ask` will return once the pending pair is answered ``winner``.

        Computed now, on a copy of the loop (nothing of this loop's state changes but a
        memo), so that a caller can fit, acquire and plan the rides while the
        passenger is still riding. The next pair is a deterministic function of the
        answers and the seed, so the memo is used only when the answers are then
        exactly these (:meth:`state_key`); any other answer is computed as usual.

        Args:
            winner: ``"a"``, ``"b"`` or ``"none"``.

        Returns:
            ``(theta_a, theta_b)`` of the pair that would follow.
        """
        if self.pending is None:
            raise LoopError("no pending pair to speculate on: call ask() first.")
        clone = copy.copy(self)
        clone.X, clone.C, clone._ties = self.X.clone(), self.C.clone(), list(self._ties)
        # refit as a loop restored from these answers would (after "none" too: the fit's
        # seed depends on the answer count), so the pair is exactly the one it asks
        clone._speculated = {}
        clone._invalidate()  # a fresh cache: the clone's dicts must not be this loop's
        clone.tell(winner)
        key = clone.state_key()
        if key not in self._speculated:  # asked again (e.g. after an interruption): the memo answers
            if len(self._speculated) >= _SPECULATED_KEPT:
                self._speculated.pop(next(iter(self._speculated)))
            theta_a, theta_b = clone.ask()
            self._speculated[key] = (theta_a.copy(), theta_b.copy())
        theta_a, theta_b = self._speculated[key]
        return theta_a.copy(), theta_b.copy()

    def state_key(self) -> bytes:
        r"""A fingerprint of everything the next pair depends on besides the settings:
        the comparisons, the pairs answered "none" and the answer count."""
        ties = np.asarray(self._ties, dtype=np.float64).tobytes()
        return b"|".join([self.X.numpy().tobytes(), self.C.numpy().tobytes(), ties, str(self.n_answers).encode()])

    def _away_from_ties(self, pair: torch.Tensor) -> torch.Tensor:
        r"""A pair answered "none" before is not asked again: its second ride is redrawn.

        A tie adds no comparison, so the model, and with it the next pair, would not
        change; a passenger without a preference would stall the session.
        """
        generator = torch.Generator().manual_seed(self.settings.seed * 100_019 + self.n_answers)
        for _ in range(100):
            if not any(_same_pair(pair, tie) for tie in self._ties):
                return pair
            u = torch.rand(self.d, generator=generator, dtype=torch.float64)
            pair = torch.stack([pair[0], self.bounds[0] + u * (self.bounds[1] - self.bounds[0])])
        return pair

    def _known_prior(self) -> PriorData:
        r"""The prior data, for the steps that only run with one."""
        if self.prior is None:
            raise LoopError("this step needs prior data; the loop has none.")
        return self.prior

    def _first_pair_from_belief(self) -> torch.Tensor:
        r"""piBO's first design from the belief alone (no model yet): the virtual DM's best
        grid point and a grid point drawn with probability ``pi(x)``."""
        prior = self._known_prior()
        grid = torch.as_tensor(prior.grid)
        best = int(np.argmax(prior.utilities))
        weights = self.theta_prior().log_prob(grid.unsqueeze(-2)).squeeze(-1).softmax(-1)
        weights[best] = 0.0
        generator = torch.Generator().manual_seed(self.settings.seed * 100_003)
        other = int(torch.multinomial(weights, 1, generator=generator))
        return torch.stack([grid[best], grid[other]])

    def prior_interpolation(self) -> dict | None:
        r"""The virtual DM's interpolated utilities as solved so far (``lengthscale``,
        ``weights``; ``None`` before they are needed): answer-independent, so a session
        keeps them between calls (:meth:`use_prior_interpolation`)."""
        return None if self.prior is None else self._phases.interpolation()

    def use_prior_interpolation(self, state: dict) -> None:
        r"""Take the interpolation :meth:`prior_interpolation` gave for the same prior data."""
        if self.prior is None:
            raise LoopError("a loop without prior data has no interpolation to take.")
        self._phases.use_interpolation(state)

    def theta_prior(self) -> ThetaPrior:
        r"""piBO's belief over ``theta`` from the virtual DM's utilities (see :class:`ThetaPrior`)."""
        if self.prior is None:
            raise LoopError("a prior-guided acquisition needs prior data.")
        return ThetaPrior(self._builder.utility_prior_template(), self.bounds)

    def _pair_context(self) -> PairContext:
        s = self._now
        return PairContext(
            bounds=self.bounds,
            n_comparisons=len(self.C),
            n_answers=self.n_answers,
            has_prior=self.prior is not None,
            model=self.model,
            answers_model=self.answers_model,
            incumbent=lambda: torch.as_tensor(self.best()[0]),
            theta_prior=self.theta_prior,
            seeded=lambda: isolated_rng(self._step_seed(_ASK)),
            generator=torch.Generator().manual_seed(s.seed * 100_003 + self.n_answers),
            num_restarts=s.num_restarts,
            raw_samples=s.raw_samples,
            prior_agrees=self.prior_agrees,
            recommended=lambda rule: torch.as_tensor(self.recommend(rule)[0]),
            seed=s.seed,
            comparisons=self.C,
            rides=self.X,
            source_bests=self._builder.source_best_rides,
        )

    def _acquire(self) -> torch.Tensor:
        return self._policy.next_pair(self._pair_context())

    def tell(self, winner: str) -> None:
        r"""Record the answer to the pending pair: ``"a"``, ``"b"`` or ``"none"``.

        ``"none"`` (no preference) is consumed without adding a comparison (a tie
        carries no information the probit likelihood can use), and that pair is not
        asked again: the next pair's second ride is redrawn if it would repeat it.
        """
        if winner not in WINNERS:
            raise LoopError(f"winner must be one of {WINNERS}, got {winner!r}.")
        if self.pending is None:
            raise LoopError("no pending pair: call ask() first.")
        theta_a, theta_b = self.pending
        if winner == "none":
            self._ties.append((theta_a, theta_b))
        else:
            self.add_comparison(theta_a, theta_b, winner)
        self.pending = None
        phase = self._phases.at(self.n_answers)
        self.n_answers += 1
        if self._phases.at(self.n_answers) is not phase:  # a tie can end the first method's phase too
            self._invalidate()

    def add_comparison(self, theta_a: npt.ArrayLike, theta_b: npt.ArrayLike, winner: str) -> None:
        r"""Append one primary comparison of ``theta_a`` and ``theta_b`` (``winner`` ``"a"`` or ``"b"``)."""
        if winner not in ("a", "b"):
            raise LoopError(f"a comparison's winner must be 'a' or 'b', got {winner!r}.")
        pair = torch.as_tensor(np.stack([np.asarray(theta_a), np.asarray(theta_b)]), dtype=torch.float64)
        order = [0, 1] if winner == "a" else [1, 0]
        self.C = torch.cat([self.C, torch.tensor([order]) + len(self.X)])
        self.X = torch.cat([self.X, pair])
        self._invalidate()

    def restore(self, answers: Sequence[Answer], pending: tuple[npt.ArrayLike, npt.ArrayLike] | None = None) -> None:
        r"""Replace the loop's state by recorded answers and an optional pending pair.

        Args:
            answers: Every answer so far, in order (``"none"`` answers count but add
                no comparison).
            pending: The pair awaiting an answer, if any.
        """
        self.X = torch.empty(0, self.d, dtype=torch.float64)
        self.C = torch.empty(0, 2, dtype=torch.long)
        self._ties = []
        self._invalidate()
        for theta_a, theta_b, winner in answers:
            if winner not in WINNERS:
                raise LoopError(f"winner must be one of {WINNERS}, got {winner!r}.")
            if winner == "none":
                self._ties.append((np.asarray(theta_a, dtype=np.float64), np.asarray(theta_b, dtype=np.float64)))
            else:
                self.add_comparison(theta_a, theta_b, winner)
        self.n_answers = len(answers)
        self.pending = None
        if pending is not None:
            self.pending = (np.asarray(pending[0], dtype=np.float64), np.asarray(pending[1], dtype=np.float64))

    def model(self) -> Model:
        r"""The model fitted to the prior and all comparisons so far (cached): a
        ``PairwiseGP`` (or subclass), or a
        :class:`~botorch_pkpbo.model_average.PairwiseModelAverage` with
        ``model_selection="average"``."""
        if self._model is None:
            if self.prior is None and len(self.C) == 0:
                raise LoopError("standard PBO has no model before the first answer.")
            with isolated_rng(self._step_seed(_FIT)):
                fitted = self._builder.select(self.X, self.C, self.beta, self._agreement_for_selection())
            self._model, self.selected_model = fitted.model, fitted.name
            self._prior_model, self._log_evidence_gain = fitted.prior_model, fitted.log_evidence_gain
            self.rank_weights = dict(fitted.weights)
            if fitted.answers_model is not None:
                self._answers_model = fitted.answers_model
        return self._model

    def prior_weight(self) -> float:
        r"""The posterior probability of the prior-informed model against the answers model,
        ``sigmoid(log p(D | prior) - log p(D))`` (0 without a prior model; cached)."""
        if self.prior is None or not self._now.model_uses_prior() or len(self.C) == 0:
            return 0.0
        self.model()
        if self._log_evidence_gain is None:
            assert self._prior_model is not None  # a prior-informed loop fits one
            self._log_evidence_gain = self._builder.log_evidence_gain(self._prior_model, self.answers_model())
        return 1.0 / (1.0 + math.exp(-self._log_evidence_gain))

    def prior_agrees(self) -> bool:
        r"""Whether the passenger's answers so far agree with the virtual DM
        (:func:`~botorch_pkpbo.prior_agreement.prior_agrees`; ``g`` is the log of piBO's
        belief at temperature 1); ``False`` without a prior, ``True`` before any comparison (cached)."""
        if self.prior is None:
            return False
        if self._agrees is None:
            lapse = self._now.agreement_lapse
            self._agrees = len(self.C) == 0 or prior_agrees(self.theta_prior().log_prob, self.X, self.C, lapse=lapse)
        return self._agrees

    def _agreement_for_selection(self) -> bool:
        r"""The check ``model_selection="agreement"`` gates the evidence selection by (not computed otherwise)."""
        return self._now.model_selection != "agreement" or self.prior_agrees()

    def _prior_informed_model(self) -> Model:
        self.model()
        if self._prior_model is None:
            raise LoopError("this loop has no prior-informed model.")
        return self._prior_model

    @property
    def beta(self) -> float:
        r"""The simulated comparisons' ``beta`` for the current number of comparisons."""
        s = self._now
        growth = 1.0 + len(self.C) / s.beta_doubling_answers if s.beta_doubling_answers > 0 else 1.0
        return s.beta * growth

    def answers_model(self) -> PairwiseGP:
        r"""A model of the passenger's comparisons alone (the kernel of :meth:`model`, no prior; cached).

        The prior-informed model's posterior carries the virtual DM's comparisons; this
        one says what the passenger's answers alone support (the evidence selection's
        alternative and the ``recommendation="answers"`` ranking).
        """
        if len(self.C) == 0:
            raise LoopError("no comparisons yet: the answers model needs at least one answer.")
        if self._answers_model is None:
            if self.prior is None or not self._now.model_uses_prior():
                self._answers_model = cast(PairwiseGP, self.model())  # BoTorch's, without a prior
            else:
                self.model()  # with evidence selection, its fit makes the answers model too
                if self._answers_model is None:
                    with isolated_rng(self._step_seed(_FIT)):
                        self._answers_model = self._builder.answers_model(self.X, self.C)
        return self._answers_model

    def best(self) -> tuple[Array, float]:
        r"""The recommended ``theta`` and its posterior mean utility by the settings' rule
        (``settings.recommendation``, see :meth:`recommend`; cached)."""
        return self.recommend(self._now.recommendation)

    def recommend(self, rule: str) -> tuple[Array, float]:
        r"""The ``theta`` a recommendation rule gives now, and its posterior mean utility.

        Before the passenger's first comparison, a prior-informed loop recommends the
        virtual DM's best grid point under every rule: a utility the DM computed, not an
        interpolation of it (its value is NaN where the model holds no prior).
        Afterwards the rule of :data:`~botorch_pkpbo.recommendation.RECOMMENDATION_RULES`
        decides. A rule never changes which pairs are asked, so several can be logged
        side by side.

        Args:
            rule: A key of :data:`~botorch_pkpbo.recommendation.RECOMMENDATION_RULES`.

        Returns:
            ``(theta, value)``: ``d`` and a float (cached per rule until the next answer).
        """
        if rule not in RECOMMENDATION_RULES:
            raise LoopError(f"unknown recommendation rule {rule!r}; choose one of {sorted(RECOMMENDATION_RULES)}.")
        if rule not in self._recommended:
            if len(self.C) == 0 and self.prior is not None:
                theta = torch.as_tensor(self.prior.grid[int(np.argmax(self.prior.utilities))]).reshape(1, -1)
                value = float("nan")
                if self._now.model_uses_prior():
                    model = self.model()  # fitted outside no_grad: the fit needs gradients
                    with torch.no_grad():
                        value = float(PosteriorMean(model)(theta.unsqueeze(0)))
                self._recommended[rule] = (theta[0].numpy().copy(), value)
            else:
                self._recommended[rule] = RECOMMENDATION_RULES[rule](self._recommendation_context())
        best, value = self._recommended[rule]
        return best.copy(), value

    def _recommendation_context(self) -> RecommendationContext:
        return RecommendationContext(
            rides=self.X,
            comparisons=self.C,
            bounds=self.bounds,
            model=self.model,
            answers_model=self.answers_model,
            prior_weight=self.prior_weight,
            prior_model=self._prior_informed_model,
            seeded=lambda: isolated_rng(self._step_seed(_BEST)),
            num_restarts=self.settings.num_restarts,
            raw_samples=self.settings.raw_samples,
            prior_agrees=self.prior_agrees,
            recommend=self.recommend,
        )

    def diagnostics(self) -> dict[str, float | str | None]:
        r"""What the pending pair was chosen with: the fitted kernel, beta, the model, EUBO.

        Returns:
            ``outputscale``, ``lengthscale_0..d-1`` (unit cube), ``beta`` (NaN for a
            plain model; for a ``beta`` average its most probable ``beta``, ``inf``
            for no prior), ``selected_model``, ``acquisition_value`` (analytic EUBO
            of the pending pair under the selected model) and ``pair_model``
            (``"answers"`` if the answers model chose the pair, else ``"selected"``);
            NaN / ``None`` where no model chose the pair (the random or belief-drawn
            first pair).
        """
        out: dict[str, float | str | None] = {
            "outputscale": math.nan,
            "beta": math.nan,
            "selected_model": None,
            "acquisition_value": math.nan,
            "pair_model": None,
        }
        out.update({f"lengthscale_{i}": math.nan for i in range(self.d)})
        model = self._model
        if model is None or self.pending is None:
            return out
        covar = cast(Any, model).covar_module
        out["outputscale"] = float(covar.outputscale.detach()) if hasattr(covar, "outputscale") else math.nan
        base = covar.base_kernel if hasattr(covar, "base_kernel") else covar
        out.update({f"lengthscale_{i}": float(v) for i, v in enumerate(base.lengthscale.detach().reshape(-1))})
        if isinstance(model, PairwiseModelAverage):
            out["beta"] = model.most_probable_label
        else:
            beta = getattr(model.likelihood, "beta", None)
            out["beta"] = (
                math.nan if beta is None or self.selected_model == "plain" else float(torch.as_tensor(beta).detach())
            )
        out["selected_model"] = self.selected_model
        out["pair_model"] = "answers" if self._policy.uses_answers_model(self._pair_context()) else "selected"
        out["acquisition_value"] = pair_eubo(model, torch.as_tensor(np.stack(self.pending)))
        return out


def _same_pair(pair: torch.Tensor, tie: tuple[Array, Array], atol: float = 1e-3) -> bool:
    a, b = (torch.as_tensor(t, dtype=pair.dtype) for t in tie)
    close = lambda x, y: bool((x - y).abs().max() < atol)  # noqa: E731
    return (close(pair[0], a) and close(pair[1], b)) or (close(pair[0], b) and close(pair[1], a))
