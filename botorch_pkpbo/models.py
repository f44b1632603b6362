r"""Prior-knowledge-informed preference GP [Theiner2025prior]_.

:class:`PriorInformedPairwiseGP` is BoTorch's :class:`~botorch.models.PairwiseGP`
with a :class:`~botorch_pkpbo.likelihoods.SplitProbitLikelihood`: comparisons of the
passenger (the primary decision maker) have probit noise ``sigma``, comparisons of
the virtual decision maker ``beta * sigma``. It is a drop-in replacement: fit it with
``PairwiseLaplaceMarginalLogLikelihood`` and ``fit_gpytorch_mll``, optimize EUBO on
it with ``optimize_acqf``.

Differences from ``PairwiseGP`` beyond the likelihood:

* bad data raise (shapes, out-of-range or self comparisons, NaN/inf points, a mask of
  the wrong length or dtype, and comparisons that duplicate consolidation would turn
  into ``(i, i)``); merging points that are close but not identical warns;
* a learned ``beta`` is fitted by the passenger's answers (:mod:`botorch_pkpbo.model_fit`);
* with prior knowledge the MAP utilities come from a deterministic damped Newton search
  (:func:`~botorch_pkpbo.laplace.find_map_utility`), warm-started from the previous
  MAP (also across ``condition_on_observations``), repeatable after ``torch.manual_seed``.

Without prior knowledge (:meth:`PriorInformedPairwiseGP.computes_as_pairwise_gp`) the
search, the fit and the posterior are ``PairwiseGP``'s own, bit for bit: its first start
draws from NumPy's global generator, and a fit that ends away from the MAP warns
(:func:`~botorch_pkpbo.model_fit.warn_if_away_from_map`).
"""

from __future__ import annotations

from typing import Any, cast

import torch
from botorch.exceptions.errors import UnsupportedError
from botorch.models.likelihoods.pairwise import PairwiseLikelihood
from botorch.models.pairwise_gp import PairwiseGP, _check_strict_input, _scaled_psd_safe_cholesky
from botorch.models.transforms.input import InputTransform
from botorch.utils.datasets import SupervisedDataset
from gpytorch import settings
from gpytorch.distributions import MultivariateNormal
from gpytorch.kernels import ScaleKernel
from gpytorch.priors import Prior
from linear_operator.operators import RootLinearOperator
from torch import Tensor

from botorch_pkpbo.clamp import map_objective
from botorch_pkpbo.comparisons import (  # noqa: F401 (merge_comparison_sets: part of this API)
    check_inside_input_box,
    merge_comparison_sets,
    resolved_mask,
    with_simulated,
)
from botorch_pkpbo.copying import GraphFreeCopy
from botorch_pkpbo.kernels import (  # noqa: F401 (OUTPUTSCALE_PRIORS, default_covar_module: part of this API)
    OUTPUTSCALE_PRIORS,
    default_covar_module,
    default_kernel,
    outputscale_bounds_error,
)
from botorch_pkpbo.laplace import (
    LaplaceCovarianceLinearOperator,
    LazyLaplaceCovarianceLinearOperator,
    attach_implicit_gradient,
    find_map_utility,
    pairwise_gp_map_utility,
    warm_start,
)
from botorch_pkpbo.likelihoods import SplitPairwiseLikelihood, split_likelihood
from botorch_pkpbo.utility_prior import UtilityPrior, utility_prior_state_error
from botorch_pkpbo.validation import (
    check_comparisons,
    check_consolidated_comparisons,
    check_datapoints,
    check_new_comparisons,
    check_simulated_mask,
    warn_about_merged_points,
)


class PriorInformedPairwiseGP(GraphFreeCopy, PairwiseGP):
    r"""Preference GP over primary and simulated comparisons [Theiner2025prior]_.

    Without prior knowledge (no simulated comparison, no ``utility_prior``) it is
    ``PairwiseGP``, BoTorch's clamp of ``|z| <= 3`` included; with it nothing saturates
    (``clamp`` of :class:`~botorch_pkpbo.likelihoods.SplitPairwiseLikelihood`).

    Example:
        >>> X = torch.rand(4, 2, dtype=torch.float64)
        >>> C = torch.tensor([[0, 1], [2, 3], [0, 3]])
        >>> sim = torch.tensor([False, True, True])
        >>> model = PriorInformedPairwiseGP(X, C, simulated=sim, beta=10.0)
    """

    # PairwiseGP assigns these None in its __init__, so a type checker infers "None";
    # declared here with the types they take once the model has data.
    utility: Tensor  # type: ignore[assignment]
    consolidated_datapoints: Tensor  # type: ignore[assignment]
    consolidated_indices: Tensor  # type: ignore[assignment]
    train_targets: Tensor  # type: ignore[assignment]
    likelihood: SplitPairwiseLikelihood
    _x0: Tensor  # type: ignore[assignment]

    def __init__(
        self,
        datapoints: Tensor | None,
        comparisons: Tensor | None,
        likelihood: PairwiseLikelihood | None = None,
        covar_module: ScaleKernel | None = None,
        input_transform: InputTransform | None = None,
        *,
        simulated: Tensor | None = None,
        beta: float = 10.0,
        learn_beta: bool = False,
        beta_prior: Prior | None = None,
        utility_prior: UtilityPrior | None = None,
        **kwargs: Any,
    ) -> None:
        r"""
        The first five arguments are ``PairwiseGP``'s, by position or keyword, so
        BoTorch code that builds a ``PairwiseGP`` builds this model unchanged; the
        prior-knowledge arguments are keyword-only.

        Args:
            datapoints: A ``batch_shape x n x d`` tensor of training inputs, or
                ``None`` for a prior-only model.
            comparisons: A ``batch_shape x m x 2`` long tensor, winner first, or
                ``None``.
            likelihood: The link, with the split of :func:`split_likelihood`:
                ``None`` or BoTorch's ``PairwiseProbitLikelihood()`` for a
                :class:`~botorch_pkpbo.likelihoods.SplitProbitLikelihood`, BoTorch's
                ``PairwiseLogitLikelihood()`` for a
                :class:`~botorch_pkpbo.likelihoods.SplitLogitLikelihood` (both built
                from ``beta``, ``learn_beta`` and ``beta_prior``), or one of our split
                likelihoods (then those three must be left at their defaults).
            simulated: A bool tensor with ``m`` entries (or ``batch_shape x m``),
                True where a comparison comes from the virtual decision maker.
                ``None`` means every comparison is primary.
            beta: Ratio ``sigma_sim / sigma`` (> 0). The initial value if learned.
            learn_beta: Fit ``beta``: ``fit_gpytorch_mll`` fits the kernel, then
                ``beta`` by the answers' conditional evidence
                (:mod:`botorch_pkpbo.model_fit`).
            beta_prior: Prior on ``beta`` when learned (see
                :class:`~botorch_pkpbo.likelihoods.SplitProbitLikelihood`).
            covar_module: A ``ScaleKernel``; defaults to
                :func:`~botorch_pkpbo.kernels.default_kernel`: ``PairwiseGP``'s kernel
                and priors without prior knowledge (no simulated comparisons, no
                ``utility_prior``), so the posterior is ``PairwiseGP``'s wherever its
                probit clamp is inactive; with prior knowledge
                :func:`~botorch_pkpbo.kernels.default_covar_module` (a log-normal
                outputscale prior, measured in ``docs/experiment.rst``).
            input_transform: An input transform, e.g. ``Normalize(d, bounds=...)``.
            utility_prior: A numeric prior mean ``m(x)`` of the utility (on
                transformed inputs), e.g. the virtual DM's utilities
                (:class:`~botorch_pkpbo.utility_prior.UtilityPrior`); its scale is
                fitted with the kernel. ``None``: zero mean, as ``PairwiseGP``.
            **kwargs: Passed to ``PairwiseGP`` (``jitter``, ``xtol``,
                ``consolidate_rtol``, ``consolidate_atol``, ``maxfev``; ``maxfev``
                caps the Newton steps of the MAP search).
        """
        # outside the module tree until Module.__init__ has run; installed before the first MAP search
        object.__setattr__(self, "_pending_utility_prior", (utility_prior,))
        likelihood = split_likelihood(likelihood, beta=beta, learn_beta=learn_beta, beta_prior=beta_prior)
        if comparisons is not None and torch.is_tensor(comparisons) and comparisons.ndim >= 2:
            likelihood.simulated = check_simulated_mask(simulated, comparisons.shape[-2], comparisons.shape[:-2])
            check_inside_input_box(datapoints, comparisons, likelihood.simulated, input_transform)
        elif simulated is not None:
            raise ValueError("simulated was given without comparisons.")
        self._kernel_by_data = covar_module is None  # chosen by default_kernel: it follows the data
        if covar_module is None:
            covar_module = default_kernel(datapoints, likelihood.simulated, utility_prior)
        super().__init__(
            datapoints,
            comparisons,
            likelihood=likelihood,
            covar_module=covar_module,
            input_transform=input_transform,
            **kwargs,
        )
        if datapoints is None:
            self._num_outputs = 1  # PairwiseGP sets it with the first data; BoTorch reads it earlier
            if utility_prior is not None:
                # acquisition functions take dtype and device from a prior-only model's datapoints
                self.consolidated_datapoints = torch.empty(0, utility_prior.points.shape[-1], dtype=torch.float64)
                self.to(torch.float64)  # PairwiseGP moves its modules to the data's dtype, here there is none

    def _load_from_state_dict(self, state_dict, prefix, *args: Any) -> None:
        error = outputscale_bounds_error(state_dict, prefix + "covar_module.", self.covar_module)
        error = error or utility_prior_state_error(state_dict, prefix + "utility_prior_module.", self.utility_prior)
        if error is not None:  # the state would mean another posterior here: refuse, never reinterpret
            args[-1].append(error)  # error_msgs
            return
        super()._load_from_state_dict(state_dict, prefix, *args)

    # ------------------------------------------------------------------ data
    @property
    def simulated(self) -> Tensor | None:
        r"""The ``m`` bool mask of simulated comparisons (``None`` without data)."""
        return self.likelihood.simulated

    def set_train_data(
        self,
        datapoints: Tensor | None = None,
        comparisons: Tensor | None = None,
        strict: bool = False,
        update_model: bool = True,
        *,
        simulated: Tensor | None = None,
    ) -> None:
        r"""Set and validate datapoints, comparisons and the simulated mask.

        Args:
            datapoints: A ``batch_shape x n x d`` tensor (untransformed).
            comparisons: A ``batch_shape x m x 2`` tensor, winner first.
            simulated: The mask over the ``m`` comparisons. If ``None``, the current
                mask is kept when ``m`` is unchanged and extended with ``False``
                (primary) when comparisons were appended, as
                ``condition_on_observations`` does.
            strict: As in ``PairwiseGP.set_train_data``.
            update_model: Recompute the MAP utilities.
        """
        if datapoints is None or comparisons is None:
            return
        if torch.is_tensor(datapoints) and datapoints.ndim == 1:
            datapoints = datapoints.unsqueeze(-1)
        if strict:  # BoTorch's RuntimeError before our checks, as fit_gpytorch_mll expects
            _check_strict_input([datapoints], self.train_inputs, "inputs")
            _check_strict_input([comparisons], [self.train_targets], "targets")
        if self._has_no_data() and torch.is_tensor(datapoints):
            check_datapoints(datapoints)  # before .to(): an integer dtype is named, not PyTorch's error
            # a prior-only model takes the dtype and device of its first data
            self.to(dtype=datapoints.dtype, device=datapoints.device)
        is_new_data = (
            datapoints is not self.unconsolidated_datapoints or comparisons is not self.unconsolidated_comparisons
        )
        if is_new_data:
            check_datapoints(datapoints)
            comparisons = check_comparisons(comparisons, datapoints.shape[-2], datapoints.shape[:-2])
            old = (self.unconsolidated_datapoints, self.unconsolidated_comparisons)
            self.likelihood.simulated = resolved_mask(
                self.likelihood.simulated, simulated, old, (datapoints, comparisons)
            )
            self._check_consolidation(datapoints, comparisons)
        elif simulated is not None:
            self.likelihood.simulated = check_simulated_mask(simulated, comparisons.shape[-2])
        super().set_train_data(datapoints, comparisons, strict=strict, update_model=update_model)

    def _check_consolidation(self, datapoints: Tensor, comparisons: Tensor) -> None:
        if datapoints.ndim > 2 or comparisons.ndim > 2:
            return  # PairwiseGP does not consolidate in batch mode
        self._consolidate_duplicates(datapoints, comparisons)
        check_consolidated_comparisons(datapoints, comparisons, self.consolidated_indices)
        warn_about_merged_points(datapoints, self.consolidated_datapoints[self.consolidated_indices], self)

    # ------------------------------------------------------------- MAP search
    def _update(self, datapoints: Tensor, **kwargs: Any) -> None:
        r"""Recompute the covariance and the MAP utilities (damped Newton; ``PairwiseGP``'s
        search where BoTorch's clamp applies, :func:`~botorch_pkpbo.laplace.pairwise_gp_map_utility`).

        Args:
            datapoints: Transformed, consolidated ``batch_shape x n x d`` datapoints.
        """
        self._update_covar(datapoints)
        prior_mean = self._prior_mean(datapoints).detach()
        prior_mean = prior_mean.expand(*self.batch_shape, self.n)
        offset = self._utility_offset(datapoints)
        self.likelihood.utility_offset = None if offset is None else offset.detach()
        max_iter = 100 if self._maxfev is None else self._maxfev
        if map_objective(self.likelihood) is not self.likelihood:  # BoTorch's clamp: PairwiseGP's search
            scale = getattr(self.covar_module, "outputscale", None)
            covar, chol, inverse = self.covar.detach(), self.covar_chol.detach(), self.covar_inv.detach()
            f = pairwise_gp_map_utility(
                self._x0, prior_mean, covar, chol, inverse, self.D, self.likelihood, scale, self._xtol, max_iter
            )
            factor = None
        else:
            covar, chol, x0 = self.covar.detach(), self.covar_chol.detach(), warm_start(self._x0, prior_mean)
            found = find_map_utility(x0, prior_mean, covar, chol, self.D, self.likelihood, self._xtol, max_iter, True)
            f, factor = cast(tuple[Tensor, Tensor], found)
        self._x0, self._map_factor = f.clone(), factor
        self.likelihood.utility_offset = offset  # with its gradient, for the evidence
        self.pred_cov_fac_need_update = True
        self.hlcov_eye = torch.empty(*f.shape[:-1], self.n, self.n)
        if factor is None:  # PairwiseGP's own gradient (two Newton steps), so that a fit walks PairwiseGP's path
            self.utility = self._util_newton_updates(dp=datapoints, x0=f.clone().requires_grad_(True), max_iter=2)
            return
        self.utility = attach_implicit_gradient(
            f, self._prior_mean(datapoints).expand_as(f), self.covar_chol, self.D, self.likelihood, factor
        )
        # W at the utilities carries log det(I + K W)'s dependence on the hyperparameters through f
        self.likelihood_hess = self.likelihood.negative_log_hessian_sum(utility=self.utility, D=self.D)

    def _apply(self, fn: Any, *args: Any, **kwargs: Any) -> PriorInformedPairwiseGP:
        # .to() moves parameters and buffers; the cached posterior factors are plain attributes: recompute
        out = super()._apply(fn, *args, **kwargs)
        self.pred_cov_fac_need_update = True
        return out

    def _update_utility_derived_values(self) -> None:
        r"""Also cache ``K^{-1} (f - mu)`` and ``(K + W^{-1})^{-1}`` for predictions.

        ``PairwiseGP.forward`` solves ``(W K + I) p = W k`` for every test batch (an
        ``n x n`` LU per batch element, e.g. 256 raw samples of ``optimize_acqf``);
        with the factor cached a prediction costs two matrix products. A model that
        computes as ``PairwiseGP`` predicts by ``PairwiseGP.forward`` and caches nothing more.
        """
        super()._update_utility_derived_values()
        if self.computes_as_pairwise_gp():
            return
        transformed = self.transform_inputs(self.datapoints)
        centred = (self.utility.detach() - self._prior_mean(transformed)).unsqueeze(-1)
        self._posterior_weights = torch.cholesky_solve(centred, self.covar_chol.detach())
        self._posterior_precision = torch.linalg.solve(self.hlcov_eye.detach(), self.likelihood_hess.detach())

    def forward(self, datapoints: Tensor) -> MultivariateNormal:
        r"""Prior, training or posterior distribution at ``datapoints``.

        Training and prior modes are ``PairwiseGP``'s. The posterior is the same
        Laplace predictive distribution, ``mu_* = k_*^T K^{-1} f`` and
        ``Sigma_* = k(x_*, x_*) - k_*^T (K + W^{-1})^{-1} k_*`` [Theiner2025prior]_,
        computed from factors cached once per fit.

        Args:
            datapoints: A ``batch_shape x q x d`` tensor.

        Returns:
            A ``MultivariateNormal`` over the ``q`` points.
        """
        if self.training:
            return self._training_posterior(datapoints)
        check_datapoints(datapoints, "the posterior's X")  # else a NotPSDError of the jittered covariance
        if self.computes_as_pairwise_gp():
            return super().forward(datapoints)
        if settings.prior_mode.on() or self._has_no_data():
            prior = super().forward(datapoints)
            if self.utility_prior is None:
                return prior
            mean = prior.mean + self.utility_prior(self.transform_inputs(datapoints))
            return MultivariateNormal(mean=mean, covariance_matrix=prior.lazy_covariance_matrix)
        transformed_dp = self.transform_inputs(self.datapoints)
        if self.utility is None:
            self._update(transformed_dp)
        if self.pred_cov_fac_need_update:
            self._update_utility_derived_values()
        X_new = self.transform_inputs(datapoints).to(transformed_dp)
        X, X_new = self._transform_batch_shape(transformed_dp, X_new)
        covar_new_train = self._calc_covar(X_new, X)
        mean = (covar_new_train @ self._posterior_weights).squeeze(-1) + self._prior_mean(X_new)
        if self.utility_prior is not None:
            mean = mean + self.utility_prior(X_new)
        reduction = covar_new_train @ self._posterior_precision @ covar_new_train.transpose(-1, -2)
        covar = self._calc_covar(X_new, X_new) - reduction
        scale = self.covar_module.outputscale.unsqueeze(-1).unsqueeze(-1).detach()
        root = _scaled_psd_safe_cholesky(matrix=covar, scale=scale, jitter=self._jitter)
        return MultivariateNormal(mean=mean, covariance_matrix=RootLinearOperator(root))

    def computes_as_pairwise_gp(self) -> bool:
        r"""Whether this model is ``PairwiseGP`` on its data: no utility prior, and a likelihood
        that is BoTorch's (:meth:`~botorch_pkpbo.likelihoods.SplitPairwiseLikelihood.is_botorchs`).
        Then the posterior is ``PairwiseGP``'s own computation, bit for bit."""
        likelihood, D = self.likelihood, getattr(self, "D", None)
        botorchs = isinstance(likelihood, SplitPairwiseLikelihood) and D is not None and likelihood.is_botorchs(D)
        return self.utility_prior is None and botorchs

    def _training_posterior(self, datapoints: Tensor) -> MultivariateNormal:
        r"""``PairwiseGP``'s training-mode output: the MAP utilities (with the gradient
        the evidence needs) and the Laplace covariance, which is not formed."""
        if self._has_no_data():
            raise RuntimeError(
                "datapoints and comparisons cannot be None in training mode. Call .eval() "
                "for prior predictions, or call .set_train_data() to add training data."
            )
        if datapoints is not self.unconsolidated_datapoints:
            raise RuntimeError("Must train on training data")
        self.set_train_data(datapoints=datapoints, comparisons=self.unconsolidated_comparisons, update_model=True)
        chol = self.covar_chol.detach()
        covariance = (
            LazyLaplaceCovarianceLinearOperator(chol, self.likelihood_hess.detach())
            if self._map_factor is None
            else LaplaceCovarianceLinearOperator(chol, self._map_factor)
        )
        return MultivariateNormal(mean=self.utility, covariance_matrix=covariance)

    def _set_transformed_inputs(self) -> None:
        # BoTorch indexes train_inputs[0], which a model without data does not have.
        if self.train_inputs:
            super()._set_transformed_inputs()

    @property
    def utility_prior(self) -> UtilityPrior | None:
        r"""The numeric prior mean ``m(x)``, if any (the MAP utilities are ``f - m``)."""
        pending = self.__dict__.pop("_pending_utility_prior", None)
        if pending is not None and pending[0] is not None:
            self.utility_prior_module = pending[0]
        return cast(UtilityPrior | None, self._modules.get("utility_prior_module"))

    def _utility_offset(self, datapoints: Tensor) -> Tensor | None:
        prior = self.utility_prior
        if prior is None:
            return None
        if datapoints.ndim > 2:
            raise UnsupportedError("a utility prior is supported for non-batched models only.")
        return prior(datapoints)

    # ------------------------------------------------------- BoTorch interface
    def custom_fit(self, mll: Any, **kwargs: Any) -> Any:
        r"""``fit_gpytorch_mll``'s hook: BoTorch's fit; a learned ``beta`` by the answers
        (:func:`~botorch_pkpbo.model_fit.custom_fit`)."""
        from botorch_pkpbo.model_fit import custom_fit

        return custom_fit(self, mll, **kwargs)

    def condition_on_observations(
        self, X: Tensor, Y: Tensor, simulated: Tensor | None = None, **kwargs: Any
    ) -> PriorInformedPairwiseGP:
        r"""Condition on new comparisons, keeping the simulated flags of the old ones.

        Args:
            X: A ``batch_shape x n' x d`` tensor of new datapoints.
            Y: A ``batch_shape x m' x 2`` tensor of comparisons into ``X``.
            simulated: Optional ``m'`` mask for the new comparisons; by default they
                are primary.

        Returns:
            A new model conditioned on the old and the new comparisons, its MAP
            search warm-started from this model's. Where they bring the first simulated
            comparisons to a model whose kernel was chosen by default, the new model's
            kernel is the one a model built with all of them gets (fresh).
        """
        check_new_comparisons(X, Y)
        new_model = cast(PriorInformedPairwiseGP, super().condition_on_observations(X, Y))
        if simulated is not None:
            old = self.simulated if self.simulated is not None else torch.zeros(0, dtype=torch.bool)
            mask = torch.cat([old.to(simulated.device), simulated], dim=-1)
            no_prior_before = not bool(old.any()) and self.utility_prior is None
            if getattr(self, "_kernel_by_data", False) and bool(mask.any()) and no_prior_before:
                # the first prior knowledge: the kernel a model built with these data gets
                new_model.covar_module = default_kernel(X, mask, None).to(X)
            new_model.set_train_data(
                new_model.unconsolidated_datapoints, new_model.unconsolidated_comparisons, simulated=mask
            )
        return new_model

    @classmethod
    def construct_inputs(
        cls,
        training_data: SupervisedDataset,
        simulated: Tensor | None = None,
        simulated_datapoints: Tensor | None = None,
        simulated_comparisons: Tensor | None = None,
        **model_options: Any,
    ) -> dict[str, Any]:
        r"""Model keyword arguments from a BoTorch ``RankingDataset``.

        This is how Ax's ``Surrogate`` builds the model: its ``ModelConfig``'s
        ``model_options`` arrive here. A dataset from Ax holds the passenger's
        comparisons only, so the virtual decision maker's are given as
        ``simulated_datapoints`` / ``simulated_comparisons`` and merged in (see
        :meth:`from_comparison_sets`); the mask is then built here.

        Args:
            training_data: A ``RankingDataset`` of datapoints and rankings.
            simulated: Optional bool mask over the dataset's comparisons (when the
                dataset holds both kinds already).
            simulated_datapoints: ``n_sim x d`` datapoints of the virtual DM, in the
                space the dataset's datapoints are in.
            simulated_comparisons: ``m_sim x 2`` comparisons into those, winner first.
            **model_options: Other constructor arguments (``beta``, ``learn_beta``,
                ``utility_prior``, ...), passed through.

        Returns:
            A dict with ``datapoints``, ``comparisons``, ``simulated`` and the options.
        """
        inputs = super().construct_inputs(training_data)
        return {**with_simulated(inputs, simulated, simulated_datapoints, simulated_comparisons), **model_options}

    @classmethod
    def from_comparison_sets(
        cls,
        datapoints: Tensor,
        comparisons: Tensor,
        simulated_datapoints: Tensor,
        simulated_comparisons: Tensor,
        **kwargs: Any,
    ) -> PriorInformedPairwiseGP:
        r"""Build the model from a primary and a simulated data set.

        Identical datapoints (exact equality) of the two sets are merged, so a
        passenger's ride at a grid point of the prior shares its latent utility
        (:func:`merge_comparison_sets`, whose arguments the first four are).

        Args:
            **kwargs: Passed to the constructor (``beta``, ``learn_beta``, ...).

        Returns:
            A ``PriorInformedPairwiseGP`` with the primary comparisons first.
        """
        X, C, mask = merge_comparison_sets(datapoints, comparisons, simulated_datapoints, simulated_comparisons)
        return cls(X, C, simulated=mask, **kwargs)
