r"""Building and fitting a PBO loop's models, and choosing between them by evidence.

:class:`ModelBuilder` turns a loop's settings, bounds and prior data into fitted
models: BoTorch's plain :class:`~botorch.models.PairwiseGP` (standard PBO), the
prior-informed :class:`~botorch_pkpbo.models.PriorInformedPairwiseGP`
[Theiner2025prior]_ and the *answers model* (the same kernel on the passenger's
comparisons alone). :meth:`ModelBuilder.select` returns the model a loop uses with
the answers model it fitted on the way, as a value: nothing is set behind the caller.

With ``model_selection="rank"`` a builder may hold further *sources* beside the virtual
DM, e.g. the answers of a study's earlier passengers
(:class:`~botorch_pkpbo.comparisons.ComparisonSet`): each enters a model of its own, its comparisons at the DM's
``beta`` with the passenger's answers, and every model is weighed by how well it
predicts the passenger's held-out answers (:mod:`botorch_pkpbo.rank_weights`).
"""

from __future__ import annotations

import copy
import logging
import math
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import torch
from botorch.exceptions.errors import ModelFittingError
from botorch.exceptions.warnings import OptimizationWarning
from botorch.fit import fit_gpytorch_mll
from botorch.models import PairwiseGP
from botorch.models.likelihoods.pairwise import PairwiseLikelihood, PairwiseLogitLikelihood, PairwiseProbitLikelihood
from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood
from botorch.models.transforms.input import Normalize
from gpytorch.kernels import ScaleKernel
from gpytorch.priors import LogNormalPrior

from botorch_pkpbo.comparisons import ComparisonSet
from botorch_pkpbo.discrepancy import PassengerUtility, discrepancy_model
from botorch_pkpbo.laplace import laplace_log_evidence
from botorch_pkpbo.likelihoods import SplitLogitLikelihood, SplitPairwiseLikelihood, SplitProbitLikelihood
from botorch_pkpbo.model_average import BETA_GRID, PairwiseModelAverage, beta_weights
from botorch_pkpbo.models import PriorInformedPairwiseGP, default_covar_module
from botorch_pkpbo.prior_data import PriorData
from botorch_pkpbo.rank_weights import held_out_rank_weights
from botorch_pkpbo.settings import PBOSettings
from botorch_pkpbo.utility_prior import UtilityPrior

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class FittedModels:
    r"""The model a loop uses and what it was chosen from.

    Attributes:
        model: The selected model.
        name: ``"prior"`` (prior-informed), ``"plain"``, ``"weakened"`` (prior-informed
            with ``disagreement_beta``), ``"average"`` (a
            :class:`~botorch_pkpbo.model_average.PairwiseModelAverage` over ``beta``) or
            ``"rank"`` (one of the prior-informed and the answers model, rank-weighted) or
            ``"discrepancy"`` (the passenger's utility of the DM as a low-fidelity source).
        answers_model: The answers model, if the selection fitted it (else ``None``).
        prior_model: The prior-informed model, if one was fitted (with ``"discrepancy"``
            the passenger's utility of the joint model; else ``None``).
        log_evidence_gain: ``log p(D | prior) - log p(D)``, if the selection computed it.
        weights: With ``"rank"``, each model's rank weight by name: ``"prior"`` (the
            virtual DM), every source's name, ``"answers"``.
    """

    model: PairwiseGP | PairwiseModelAverage | PassengerUtility
    name: str
    answers_model: PairwiseGP | None = None
    prior_model: PriorInformedPairwiseGP | PassengerUtility | None = None
    log_evidence_gain: float | None = None
    weights: dict[str, float] = field(default_factory=dict)


def checked_sources(
    sources: Mapping[str, ComparisonSet], settings: PBOSettings, prior: PriorData | None
) -> dict[str, ComparisonSet]:
    r"""``sources`` as a dict, after checking that a builder of ``settings`` and ``prior`` can weigh them.

    Raises:
        ValueError: Naming what is missing (a prior, ``model_selection="rank"``) or wrong
            (a source's type or dimension, a name of the DM's or the answers model's).
    """
    if not sources:
        return {}
    if prior is None or settings.model_selection != "rank":
        got = "no prior" if prior is None else f"model_selection={settings.model_selection!r}"
        raise ValueError(
            "sources are weighed beside the virtual DM by the answers: they need a prior and "
            f"model_selection='rank' (e.g. PBOSettings.for_method('pk_pbo_rank', ...)), got {got}."
        )
    taken = {"prior", "answers"} & set(sources)
    if taken:
        raise ValueError(f"source names {sorted(taken)} are the DM's and the answers model's; rename them.")
    for name, source in sources.items():
        if not isinstance(source, ComparisonSet):
            raise ValueError(f"source {name!r} must be a ComparisonSet, got {type(source).__name__}.")
        if source.dim != settings.dim:
            raise ValueError(f"source {name!r} has d={source.dim} but the bounds have d={settings.dim}.")
    return dict(sources)


def fit_model(model: PairwiseGP) -> PairwiseGP:
    r"""Fit the hyperparameters; a failed fit keeps the restored ones, with a warning.

    Args:
        model: A ``PairwiseGP`` (or subclass).

    Returns:
        ``model``, fitted in place.
    """
    try:
        fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
    except ModelFittingError as exc:
        # A passenger session must go on: keep the hyperparameters the fit restored
        # and say so, rather than stop the loop.
        logger.warning("hyperparameter fit failed (%s); using the model's current hyperparameters.", exc)
        warnings.warn(
            f"hyperparameter fit failed ({exc}); using the model's current hyperparameters for this iteration.",
            OptimizationWarning,
            stacklevel=3,
        )
    return model


class ModelBuilder:
    r"""The models of one loop's settings, bounds and prior data.

    Args:
        settings: The loop's settings.
        prior: The virtual decision maker's data; ``None`` for standard PBO.
        sources: Further comparisons by name (e.g. earlier passengers' answers,
            :class:`~botorch_pkpbo.comparisons.ComparisonSet`), each weighed beside the DM
            by ``model_selection="rank"`` (:func:`checked_sources`).
    """

    def __init__(
        self, settings: PBOSettings, prior: PriorData | None = None, sources: Mapping[str, ComparisonSet] | None = None
    ) -> None:
        self.settings, self.prior = settings, prior
        self.sources = checked_sources(sources or {}, settings, prior)
        self.bounds = torch.as_tensor(settings.bounds_array)
        self.d = settings.dim
        self._utility_prior_template: UtilityPrior | None = None
        self._interpolation: dict | None = None
        self._source_bests: torch.Tensor | None = None

    def utility_prior_template(self) -> UtilityPrior:
        r"""The virtual DM's interpolated utilities (solved once per builder, or given by
        :meth:`use_interpolation`)."""
        prior = self._known_prior()
        if self._utility_prior_template is None:
            solved = self._interpolation or {}
            self._utility_prior_template = UtilityPrior.from_grid(
                prior.grid,
                prior.utilities,
                self.settings.bounds_array,
                lengthscale=solved.get("lengthscale"),
                weights=None if "weights" not in solved else torch.as_tensor(solved["weights"], dtype=torch.float64),
            )
        return self._utility_prior_template

    def interpolation(self) -> dict | None:
        r"""The template's solved interpolation (:meth:`UtilityPrior.interpolation_state
        <botorch_pkpbo.utility_prior.UtilityPrior.interpolation_state>`), ``None`` until
        it is built."""
        template = self._utility_prior_template
        return None if template is None else template.interpolation_state()

    def use_interpolation(self, state: dict) -> None:
        r"""Build the template from an interpolation solved before for the same prior
        data (what a session keeps between calls), instead of solving it again."""
        prior = self._known_prior()
        if len(state.get("weights", ())) != len(prior.grid):
            raise ValueError(f"an interpolation of {len(state.get('weights', ()))} points for {len(prior.grid)}.")
        self._interpolation, self._utility_prior_template = dict(state), None

    def select(self, X: torch.Tensor, C: torch.Tensor, beta: float, prior_agrees: bool = True) -> FittedModels:
        r"""The fitted model the settings call for, with evidence or agreement selection if asked.

        Args:
            X: ``n x d`` rides the passenger judged.
            C: ``m x 2`` comparisons (winner first) into ``X``.
            beta: The simulated comparisons' ``beta`` for ``m`` comparisons.
            prior_agrees: Whether the answers agree with the virtual DM (read only by
                ``model_selection="agreement"``).

        Returns:
            The selected model, its name and the answers model if it was fitted.
        """
        if self.prior is None or not self.settings.model_uses_prior():
            return FittedModels(
                fit_model(PairwiseGP(X, C, likelihood=self.likelihood(), input_transform=self._transform())), "plain"
            )
        if self.settings.model_selection == "discrepancy":
            utility = self.discrepancy_model(X, C, beta)
            return FittedModels(utility, "discrepancy", prior_model=utility)
        model = self.prior_model(X, C, beta)
        if self.settings.model_selection == "none" or len(C) == 0:
            return FittedModels(model, "prior", prior_model=model)
        if self.settings.model_selection == "average":
            return self.beta_average(X, C, model)
        plain = self.answers_model(X, C)
        if self.settings.model_selection == "rank":
            return self.rank_weighted(X, C, model, plain)
        if self.settings.model_selection == "agreement" and not prior_agrees:
            if self.settings.disagreement_beta > 0:
                weakened = self.prior_model(X, C, self.settings.disagreement_beta)
                return FittedModels(weakened, "weakened", plain, prior_model=model)
            return FittedModels(plain, "plain", plain, prior_model=model)
        gain = self.log_evidence_gain(model, plain)
        logger.info("log p(D | prior) - log p(D) = %.3f after %d comparisons", gain, len(C))
        selected, name = (plain, "plain") if gain < 0 else (model, "prior")
        return FittedModels(selected, name, plain, prior_model=model, log_evidence_gain=gain)

    def beta_average(self, X: torch.Tensor, C: torch.Tensor, prior_model: PriorInformedPairwiseGP) -> FittedModels:
        r"""The models of :data:`~botorch_pkpbo.model_average.BETA_GRID` with ``prior_model``'s
        kernel, averaged by the passenger's answers (:mod:`botorch_pkpbo.model_average`).

        Args:
            X: ``n x d`` rides the passenger judged.
            C: ``m x 2`` comparisons (winner first) into ``X``, ``m >= 1``.
            prior_model: The fitted prior-informed model; its kernel is every model's.

        Returns:
            The average (``name="average"``), ``prior_model``, and the log odds of the
            prior against no prior as ``log_evidence_gain``.
        """
        betas = [b for b in BETA_GRID if math.isfinite(b)]
        models: list[PairwiseGP] = []
        log_evidences: list[float] = []
        own_beta = prior_model.likelihood.beta.item()
        for b in betas:
            model = prior_model if math.isclose(b, own_beta) else self._at_kernel(prior_model, X, C, beta=b)
            models.append(model)
            log_evidences.append(self.evidence_given_prior(model))
        no_prior = self._at_kernel(prior_model, X, C, beta=None)
        models.append(no_prior)
        log_evidences.append(float(laplace_log_evidence(no_prior)))
        weights = beta_weights(torch.tensor(log_evidences, dtype=torch.float64))
        kept = [i for i in range(len(models)) if weights[i] > 0]
        labels = [*betas, math.inf]
        average = PairwiseModelAverage(
            [models[i] for i in kept], weights[kept] / weights[kept].sum(), [labels[i] for i in kept]
        )
        w_none = min(max(float(weights[-1]), 1e-12), 1 - 1e-12)
        gain = math.log((1 - w_none) / w_none)
        logger.info("beta weights %s after %d comparisons", dict(zip(labels, weights.tolist(), strict=True)), len(C))
        return FittedModels(average, "average", prior_model=prior_model, log_evidence_gain=gain)

    def rank_weighted(
        self, X: torch.Tensor, C: torch.Tensor, prior_model: PriorInformedPairwiseGP, answers_model: PairwiseGP
    ) -> FittedModels:
        r"""The prior-informed model, one model per source (:attr:`sources`) and the
        answers model, combined by how well each predicts the passenger's held-out
        answers (:mod:`botorch_pkpbo.rank_weights`).

        Args:
            X: ``n x d`` rides the passenger judged.
            C: ``m x 2`` comparisons (winner first) into ``X``, ``m >= 1``.
            prior_model: The fitted prior-informed model (the source, listed first: it
                takes the ties).
            answers_model: The fitted model of the answers alone.

        Returns:
            The :class:`~botorch_pkpbo.model_average.PairwiseModelAverage` of the models
            (``name="rank"``; a weight 0 model left out), the log odds of the prior
            model's weight as ``log_evidence_gain`` and every model's ``weights``.
        """
        beta = prior_model.likelihood.beta.item()
        names = ["prior", *self.sources, "answers"]
        builders = [
            lambda others: self._at_kernel(prior_model, X, others, beta=beta),
            *(self._source_builder(prior_model, source, X, beta) for source in self.sources.values()),
            lambda others: self._at_kernel(answers_model, X, others, beta=None),
        ]
        weights = held_out_rank_weights(builders, X, C, seed=self.settings.seed)
        kept = [i for i in range(len(builders)) if weights[i] > 0]
        models = {
            i: prior_model if i == 0 else answers_model if i == len(builders) - 1 else builders[i](C) for i in kept
        }
        labels = [beta] * (len(builders) - 1) + [math.inf]
        average = PairwiseModelAverage([models[i] for i in kept], weights[kept], [labels[i] for i in kept])
        w_prior = min(max(float(weights[0]), 1e-12), 1 - 1e-12)
        logger.info("rank weights %s after %d comparisons", dict(zip(names, weights.tolist())), len(C))
        return FittedModels(
            average,
            "rank",
            answers_model,
            prior_model=prior_model,
            log_evidence_gain=math.log(w_prior / (1 - w_prior)),
            weights=dict(zip(names, weights.tolist(), strict=True)),
        )

    def _source_builder(
        self, template: PriorInformedPairwiseGP, source: ComparisonSet, X: torch.Tensor, beta: float
    ) -> Callable[[torch.Tensor], PriorInformedPairwiseGP]:
        r"""``comparisons -> model`` of a source: its comparisons at ``beta`` with the given
        answers, at ``template``'s kernel (not fitted), without the DM's utility prior."""

        def build(C: torch.Tensor) -> PriorInformedPairwiseGP:
            return PriorInformedPairwiseGP.from_comparison_sets(
                X,
                C,
                source.datapoints,
                source.comparisons,
                beta=beta,
                likelihood=self.likelihood(),
                input_transform=self._transform(),
                covar_module=copy.deepcopy(template.covar_module),
            )

        return build

    def _at_kernel(
        self, template: PriorInformedPairwiseGP, X: torch.Tensor, C: torch.Tensor, beta: float | None
    ) -> PriorInformedPairwiseGP:
        r"""A model with ``template``'s kernel and prior mean (not fitted): with the simulated
        comparisons at ``beta``, or the passenger's comparisons alone (``beta=None``)."""
        kwargs = {
            "likelihood": self.likelihood(),
            "input_transform": self._transform(),
            "covar_module": copy.deepcopy(template.covar_module),
        }
        if beta is None:
            kwargs["likelihood"] = self.unclamped_likelihood()
            # without comparisons the model is its prior: PairwiseGP needs at least one
            return PriorInformedPairwiseGP(X, C, **kwargs) if len(C) else PriorInformedPairwiseGP(None, None, **kwargs)
        kwargs["utility_prior"] = copy.deepcopy(template.utility_prior)
        prior = self._known_prior()
        return PriorInformedPairwiseGP.from_comparison_sets(
            X, C, prior.datapoints, prior.comparisons, beta=beta, **kwargs
        )

    def log_evidence_gain(
        self, prior_model: PriorInformedPairwiseGP | PassengerUtility, answers_model: PairwiseGP
    ) -> float:
        r"""``log p(D | prior) - log p(D)``: how much the prior explains the passenger's answers."""
        given = (
            self.evidence_given_dm(prior_model)
            if isinstance(prior_model, PassengerUtility)
            else self.evidence_given_prior(prior_model)
        )
        return given - float(laplace_log_evidence(answers_model))

    def discrepancy_model(self, X: torch.Tensor, C: torch.Tensor, beta: float) -> PassengerUtility:
        r"""The passenger's utility of the fitted joint model of the DM's comparisons
        (observing ``g``) and the answers (observing ``rho g + delta``), :mod:`botorch_pkpbo.discrepancy`."""
        prior = self._known_prior()
        joint = discrepancy_model(
            X,
            C,
            ComparisonSet(prior.datapoints, prior.comparisons),
            self.bounds,
            beta=beta,
            likelihood=self.likelihood(),
        )
        return PassengerUtility(fit_model(joint))

    def evidence_given_dm(self, utility: PassengerUtility) -> float:
        r"""``log p(D | D_sim)`` of a discrepancy model: ``log p(D, D_sim) - log p(D_sim)`` at
        the joint fit's hyperparameters (the DM's comparisons alone observe ``g`` alone)."""
        joint, prior = utility.joint, self._known_prior()
        dm_only = discrepancy_model(
            torch.empty(0, self.d, dtype=torch.float64),
            torch.empty(0, 2, dtype=torch.long),
            ComparisonSet(prior.datapoints, prior.comparisons),
            self.bounds,
            covar_module=copy.deepcopy(joint.covar_module),
            beta=joint.likelihood.beta.item(),
            likelihood=self.likelihood(),
        )
        return float(laplace_log_evidence(joint)) - float(laplace_log_evidence(dm_only))

    def source_best_rides(self) -> torch.Tensor:
        r"""Each source's best ride: the ride it judged of highest posterior mean under the
        model of its comparisons alone (:meth:`answers_model`'s), as the recommendation
        ``"asked"`` gives a passenger; computed once per builder.

        Returns:
            ``k x d`` rides, one per source in :attr:`sources`' order (``0 x d`` without).
        """
        if self._source_bests is None:
            bests = [torch.empty(0, self.d, dtype=torch.float64)]
            for source in self.sources.values():
                model = self.answers_model(source.datapoints, source.comparisons)
                with torch.no_grad():
                    mean = model.posterior(source.datapoints).mean.reshape(-1)  # type: ignore[attr-defined]
                bests.append(source.datapoints[mean.argmax()].reshape(1, -1))
            self._source_bests = torch.cat(bests)
        return self._source_bests

    def answers_model(self, X: torch.Tensor, C: torch.Tensor) -> PriorInformedPairwiseGP:
        r"""The passenger's comparisons alone, with the prior-informed model's kernel (fitted)."""
        return fit_model(
            PriorInformedPairwiseGP(
                X, C, self.unclamped_likelihood(), covar_module=self._covar_module(), input_transform=self._transform()
            )
        )

    def prior_model(self, X: torch.Tensor, C: torch.Tensor, beta: float) -> PriorInformedPairwiseGP:
        r"""The prior-informed model of the comparisons and the prior (fitted, unless
        it holds the prior mean alone before the first answer)."""
        s, prior = self.settings, self._known_prior()
        kwargs = {
            "likelihood": self.likelihood(),
            "input_transform": self._transform(),
            "utility_prior": self._utility_prior(),
            "covar_module": self._covar_module(),
        }
        if s.simulated_comparisons:
            beta_prior = LogNormalPrior(math.log(beta), s.beta_prior_scale) if s.learn_beta else None
            model = PriorInformedPairwiseGP.from_comparison_sets(
                X,
                C,
                prior.datapoints,
                prior.comparisons,
                beta=beta,
                learn_beta=s.learn_beta,
                beta_prior=beta_prior,
                **kwargs,
            )
        elif len(C) > 0:
            model = PriorInformedPairwiseGP(X, C, **{**kwargs, "likelihood": self.unclamped_likelihood()})
        else:  # the prior mean alone, before the first answer: nothing to fit
            return PriorInformedPairwiseGP(None, None, **{**kwargs, "likelihood": self.unclamped_likelihood()})
        return fit_model(model)

    def evidence_given_prior(self, model: PriorInformedPairwiseGP) -> float:
        r"""``log p(D | prior)``: with simulated comparisons ``log p(D, D_sim) - log p(D_sim)``
        at the joint fit's hyperparameters; with the prior mean alone ``log p(D)``."""
        evidence = float(laplace_log_evidence(model))
        if not self.settings.simulated_comparisons:
            return evidence
        prior = self._known_prior()
        simulation_only = PriorInformedPairwiseGP(
            prior.datapoints,
            prior.comparisons,
            likelihood=self.likelihood(),
            simulated=prior.simulated,
            beta=model.likelihood.beta.item(),
            covar_module=copy.deepcopy(model.covar_module),
            input_transform=self._transform(),
            utility_prior=copy.deepcopy(model.utility_prior),
        )
        return evidence - float(laplace_log_evidence(simulation_only))

    def likelihood(self) -> PairwiseLikelihood:
        r"""BoTorch's likelihood of the settings' link (the models make it split)."""
        return PairwiseLogitLikelihood() if self.settings.link == "logit" else PairwiseProbitLikelihood()

    def unclamped_likelihood(self) -> SplitPairwiseLikelihood:
        r"""The split likelihood of the settings' link without BoTorch's clamp: the loop's
        models of the answers alone were measured so (with prior knowledge the split
        likelihood never clamps)."""
        return (SplitLogitLikelihood if self.settings.link == "logit" else SplitProbitLikelihood)(clamp=False)

    def _transform(self) -> Normalize:
        return Normalize(self.d, bounds=self.bounds)

    def _covar_module(self) -> ScaleKernel:
        return default_covar_module(self.d, outputscale_prior=self.settings.outputscale_prior)

    def _utility_prior(self) -> UtilityPrior | None:
        if not self.settings.prior_mean or self.prior is None:
            return None
        return copy.deepcopy(self.utility_prior_template())  # a fresh scale each fit: results depend on data only

    def _known_prior(self) -> PriorData:
        if self.prior is None:
            raise ValueError("this step needs prior data; the loop has none.")
        return self.prior
