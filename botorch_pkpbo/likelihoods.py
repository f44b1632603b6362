r"""Split probit likelihood for preference GPs with primary and simulated comparisons.

The prior-knowledge-informed likelihood of [Theiner2025prior]_ (eq. 9) gives each
comparison ``l = (i, j)`` (``i`` preferred over ``j``) the probability

.. math::

    P(\xi_i \succ \xi_j) = \Phi\left(\frac{g_i - g_j}{\sqrt{2}\, s_l}\right),
    \qquad s_l = \begin{cases} 1 & \text{primary comparison} \\
    \beta & \text{simulated comparison.}\end{cases}

As in BoTorch's :class:`~botorch.models.likelihoods.pairwise.PairwiseProbitLikelihood`
the primary noise ``sigma`` is fixed at one and the kernel's outputscale carries the
signal-to-noise ratio, so ``sigma_sim = beta * sigma`` is exactly the paper's modified
likelihood.

With prior knowledge (a simulated comparison or a prior-mean offset) nothing is
clamped, unlike BoTorch's probit likelihood: ``log Phi``, its gradient and its Hessian
are evaluated stably for any ``z`` (``log_ndtr`` and the inverse Mills ratio via
``erfcx``), so 243 confidently satisfied simulated comparisons keep informing the
hyperparameters instead of saturating. Without prior knowledge the likelihood applies
BoTorch's clamp by default, so it is BoTorch's likelihood exactly
(``clamp`` of :class:`SplitPairwiseLikelihood` says which), computed by BoTorch's own
methods (:meth:`SplitPairwiseLikelihood.is_botorchs`).

:class:`SplitLogitLikelihood` is the same split for BoTorch's logistic (Bradley-Terry)
link, :class:`~botorch.models.likelihoods.pairwise.PairwiseLogitLikelihood`:
``P = sigmoid((g_i - g_j) / s_l)``, with BoTorch's clamp (``|logit| <= 8`` in its
``p`` and ``log_p``) under the same rule. Which to pick: the probit is the paper's, and the link of
the virtual decision maker's own noise model (Gaussian utility noise); the logit has
heavier tails, so a comparison that contradicts the model costs less, which is kinder
to a passenger who sometimes answers against their own preference. Both are
subclasses of BoTorch's likelihood of their link, and
:class:`SplitPairwiseLikelihood` holds what they share (``beta``, the mask, the
prior-mean offset).

.. [Theiner2025prior]
    L. Theiner, S. Hirt, A. Steinke and R. Findeisen. Exploiting Prior Knowledge in
    Preferential Learning of Individualized Autonomous Vehicle Driving Styles. 2025.
"""

from __future__ import annotations

import math
from abc import abstractmethod

import torch
from botorch.models.likelihoods.pairwise import PairwiseLikelihood, PairwiseLogitLikelihood, PairwiseProbitLikelihood
from gpytorch.constraints import GreaterThan, Interval, Positive
from gpytorch.priors import LogNormalPrior, Prior
from torch import Tensor

from botorch_pkpbo.comparison_matrix import comparison_indices, pairwise_outer_sum  # noqa: F401 (re-exported)
from botorch_pkpbo.copying import GraphFreeCopy
from botorch_pkpbo.probit import inverse_mills_ratio, probit_curvature
from botorch_pkpbo.validation import beta_state_error, clamp_state_text, mask_state_error


class SplitPairwiseLikelihood(GraphFreeCopy, PairwiseLikelihood):
    r"""A pairwise likelihood with noise scale ``1`` for primary and ``beta`` for
    simulated comparisons [Theiner2025prior]_, for any link ``F``:
    ``P(i > j) = F((g_i - g_j) / (c s_l))``. Subclasses give the link (``c``,
    ``log F``, its slope and curvature); use :class:`SplitProbitLikelihood` or
    :class:`SplitLogitLikelihood`.

    The mask of simulated comparisons is held by the likelihood (the model sets it
    whenever its training data change) and lines up with the rows of the comparison
    matrix ``D`` passed to every method.

    Example:
        >>> lik = SplitProbitLikelihood(beta=10.0)  # or SplitLogitLikelihood
        >>> lik.simulated = torch.tensor([False, True])
        >>> D = torch.tensor([[1.0, -1.0, 0.0], [0.0, 1.0, -1.0]], dtype=torch.float64)
        >>> lik.log_p(torch.zeros(3, dtype=torch.float64), D).shape
        torch.Size([2])
    """

    def __init__(
        self,
        beta: float = 10.0,
        learn_beta: bool = False,
        beta_prior: Prior | None = None,
        beta_constraint: Interval | None = None,
        clamp: bool | None = None,
    ) -> None:
        r"""
        Args:
            beta: Ratio ``sigma_sim / sigma`` of the simulated comparisons' noise
                to the primary one's; must be positive.
            learn_beta: If True, ``beta`` is a hyperparameter fitted together with the
                kernel's by evidence maximization. If False it stays fixed.
            beta_prior: Prior on ``beta`` when it is learned. Defaults to
                ``LogNormalPrior(log(10), 1)``: the paper's ``sigma_sim >> sigma``
                with ``beta = 10`` as its median and a factor ``e`` as one standard
                deviation in log space.
            beta_constraint: Constraint on ``beta``; ``Positive()`` for a fixed beta and
                ``GreaterThan(1.0)`` for a learned one by default: a learned ``beta``
                never trusts the simulation more than the
                passenger (the paper's ``sigma_sim >= sigma``). Measured with a
                misleading prior and a positive-only constraint, the evidence drove
                ``beta`` below 1 after a few answers, with the outputscale at its
                bound, so the simulated comparisons overruled the passenger's.
            clamp: Apply BoTorch's clamp of ``z`` (``botorch_clamp``): ``None``
                (default) where the likelihood holds no prior knowledge (no simulated
                comparison, no prior-mean offset), so that it is then BoTorch's
                likelihood exactly; ``True`` always; ``False`` never (the loop's
                answers models, as they were measured).
        """
        super().__init__()
        beta_value = float(beta)
        if not math.isfinite(beta_value) or beta_value <= 0:
            raise ValueError(f"beta must be a positive finite number, got {beta!r}.")
        if beta_constraint is None:
            beta_constraint = GreaterThan(1.0) if learn_beta else Positive()
        if beta_value <= beta_constraint.lower_bound.item():
            raise ValueError(
                f"beta = {beta_value} must exceed the lower bound {beta_constraint.lower_bound.item()} of "
                "its constraint (a learned beta defaults to GreaterThan(1.0))."
            )
        self.learn_beta = learn_beta
        self.register_parameter(
            "raw_beta",
            torch.nn.Parameter(torch.zeros((), dtype=torch.float64), requires_grad=learn_beta),
        )
        self.register_constraint("raw_beta", beta_constraint)
        if learn_beta:
            prior = LogNormalPrior(math.log(10.0), 1.0) if beta_prior is None else beta_prior
            self.register_prior("beta_prior", prior, _beta_param, _beta_closure)
        self.beta = beta_value
        # the mask is part of the model's data: a buffer, so it is in the state_dict
        self.simulated: Tensor | None
        self.register_buffer("simulated", None)
        #: ``(batch_shape x) n`` prior-mean utilities ``m`` added to the (residual) utilities
        #: in every comparison, set by the model; ``None`` means zero.
        self.utility_offset: Tensor | None = None
        self.clamp = clamp

    #: BoTorch's clamp of this link: the limit of ``|z|``, and whether the gradient and
    #: the Hessian see the clamped ``z`` too (BoTorch's probit) or only ``p`` and ``log_p``.
    botorch_clamp: tuple[float, bool] = (math.inf, False)

    def clamps(self) -> bool:
        r"""Whether BoTorch's clamp applies now (see ``clamp`` in the constructor)."""
        return self.clamps_with(getattr(self, "clamp", None))  # a likelihood pickled before the attribute

    def clamps_with(self, clamp: bool | None) -> bool:
        r"""Whether BoTorch's clamp would apply on this likelihood's data with setting ``clamp``."""
        if clamp is not None:
            return bool(clamp)
        return self.utility_offset is None and (self.simulated is None or not bool(self.simulated.any()))

    def get_extra_state(self) -> Tensor:
        r"""The ``clamp`` setting (``-1`` for ``None``, ``0`` / ``1`` for ``False`` /
        ``True``), so that a state_dict says which likelihood it was fitted with; a
        tensor, as BoTorch's fits copy every state value as one."""
        clamp = getattr(self, "clamp", None)
        return torch.tensor(-1 if clamp is None else int(clamp), dtype=torch.int8)

    def set_extra_state(self, state: Tensor) -> None:
        r"""Nothing to set: :meth:`_load_from_state_dict` refuses a ``clamp`` that differs."""

    def _clamped(self, z: Tensor, derivative: bool) -> Tensor:
        limit, in_derivatives = self.botorch_clamp
        if (in_derivatives or not derivative) and self.clamps():
            return z.clamp(-limit, limit)
        return z

    def _load_from_state_dict(
        self, state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs
    ):
        beta_error = beta_state_error(state_dict, prefix, self.raw_beta_constraint, self.learn_beta)
        if beta_error is not None:
            error_msgs.append(beta_error)
            return
        clamp_error = self._clamp_state_error(state_dict.get(prefix + "_extra_state"))
        if clamp_error is not None:
            error_msgs.append(clamp_error)
            return
        state_dict = {prefix + "_extra_state": self.get_extra_state(), **state_dict}  # PairwiseGP saves none
        key = prefix + "simulated"
        saved = state_dict.get(key)
        mask_error = mask_state_error(saved, self.simulated)
        if mask_error is not None:
            error_msgs.append(mask_error)
        if saved is not None and mask_error is not None:
            state_dict = {k: v for k, v in state_dict.items() if k != key}
        if saved is None and self.simulated is not None:
            state_dict = {**state_dict, key: self.simulated}  # a mask of primaries only was not saved by PairwiseGP
        super()._load_from_state_dict(
            state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs
        )

    def _clamp_state_error(self, saved: object) -> str | None:
        r"""Why a saved ``clamp`` would give another posterior on this model's data (or ``None``)."""
        if not torch.is_tensor(saved) or saved.numel() != 1:
            return None
        clamp = None if int(saved) < 0 else bool(int(saved))
        if self.clamps_with(clamp) == self.clamps():
            return None
        return clamp_state_text(clamp, getattr(self, "clamp", None), self.clamps())

    @property
    def beta(self) -> Tensor:
        r"""The ratio ``sigma_sim / sigma`` (a 0-dim tensor)."""
        return self.raw_beta_constraint.transform(self.raw_beta)

    @beta.setter
    def beta(self, value: float | Tensor) -> None:
        value = torch.as_tensor(value, dtype=self.raw_beta.dtype, device=self.raw_beta.device)
        lower = self.raw_beta_constraint.lower_bound.item()
        if not torch.isfinite(value).all() or (value <= max(lower, 0.0)).any():
            raise ValueError(f"beta must be a finite number above {max(lower, 0.0)}, got {value}.")
        with torch.no_grad():
            self.raw_beta.copy_(self.raw_beta_constraint.inverse_transform(value))

    def noise_scale(self, m: int, reference: Tensor) -> Tensor:
        r"""Per-comparison noise scale ``s_l``.

        Args:
            m: Number of comparisons (rows of ``D``).
            reference: A tensor whose dtype and device the result takes.

        Returns:
            A ``(batch_shape x) m`` tensor: ``1`` for primary, ``beta`` for simulated.
        """
        one = torch.ones((), dtype=reference.dtype, device=reference.device)
        if self.simulated is None:
            return one.expand(m)
        if self.simulated.shape[-1] != m:
            raise ValueError(
                f"The likelihood's simulated mask covers {self.simulated.shape[-1]} comparisons but D has {m} rows."
            )
        if not bool(self.simulated.any()):  # beta scales nothing: skip its transform (a fit calls this often)
            return one.expand(self.simulated.shape)
        beta = self.beta.to(reference)
        return torch.where(self.simulated.to(reference.device), beta, one)

    def _z_and_scale(self, utility: Tensor, D: Tensor) -> tuple[Tensor, Tensor]:
        scale = self.noise_scale(D.shape[-2], utility)
        if self.utility_offset is not None:
            if self.utility_offset.shape[-1] != utility.shape[-1]:
                raise ValueError(
                    f"The likelihood's utility offset has {self.utility_offset.shape[-1]} entries "
                    f"but there are {utility.shape[-1]} utilities."
                )
            utility = utility + self.utility_offset.to(utility)
        diff = (D.to(utility) @ utility.unsqueeze(-1)).squeeze(-1)
        return diff / (self.link_scale * scale), scale

    def p(self, utility: Tensor, D: Tensor, log: bool = False) -> Tensor:
        r"""Probability of each comparison.

        Args:
            utility: A ``(batch_shape x) n`` tensor of latent utilities.
            D: A ``(batch_shape x) m x n`` comparison matrix, ``+1`` at the winner and
                ``-1`` at the loser of each row.
            log: Return :meth:`log_p` instead (the argument of BoTorch's probit ``p``,
                which ignores it).

        Returns:
            A ``(batch_shape x) m`` tensor of probabilities.
        """
        if log:
            return self.log_p(utility, D)
        if self.is_botorchs(D):
            return super().p(utility=utility, D=D)  # type: ignore[safe-super]  # the link's class defines it
        z, _ = self._z_and_scale(utility, D)
        return self.link_cdf(self._clamped(z, derivative=False))

    def log_p(self, utility: Tensor, D: Tensor) -> Tensor:
        r"""Log probability of each comparison, ``log F(z_l)`` (clamped where :meth:`clamps`).

        Args:
            utility: A ``(batch_shape x) n`` tensor of latent utilities.
            D: A ``(batch_shape x) m x n`` comparison matrix.

        Returns:
            A ``(batch_shape x) m`` tensor.
        """
        if self.is_botorchs(D):
            return super().log_p(utility=utility, D=D)
        z, _ = self._z_and_scale(utility, D)
        return self.link_log_cdf(self._clamped(z, derivative=False))

    def negative_log_gradient_sum(self, utility: Tensor, D: Tensor) -> Tensor:
        r"""Gradient of ``-sum_l log F(z_l)`` with respect to the utilities.

        Args:
            utility: A ``(batch_shape x) n`` tensor of latent utilities.
            D: A ``(batch_shape x) m x n`` comparison matrix.

        Returns:
            A ``(batch_shape x) n`` tensor.
        """
        if self.is_botorchs(D):
            return super().negative_log_gradient_sum(utility=utility, D=D)
        z, scale = self._z_and_scale(utility, D)
        dz_du = 1.0 / (self.link_scale * scale)
        weight = -self.link_hazard(self._clamped(z, derivative=True)) * dz_du
        return (weight.unsqueeze(-2) @ D.to(utility)).squeeze(-2)

    def negative_log_hessian_sum(self, utility: Tensor, D: Tensor) -> Tensor:
        r"""Hessian of ``-sum_l log F(z_l)`` with respect to the utilities.

        Args:
            utility: A ``(batch_shape x) n`` tensor of latent utilities.
            D: A ``(batch_shape x) m x n`` comparison matrix.

        Returns:
            A ``(batch_shape x) n x n`` positive semi-definite tensor.
        """
        if self.is_botorchs(D):
            return super().negative_log_hessian_sum(utility=utility, D=D)
        return pairwise_outer_sum(self.comparison_curvature(utility, D), D)

    def is_botorchs(self, D: Tensor) -> bool:
        r"""Whether this likelihood is BoTorch's on ``D``: its clamp applies, no prior-mean
        offset, every comparison primary. Then :meth:`p`, :meth:`log_p` and the derivatives
        are BoTorch's own computations (the same values, and ``PairwiseGP``'s gradient graph)."""
        if not self.clamps() or self.utility_offset is not None:
            return False
        mask = self.simulated
        return mask is None or (mask.shape[-1] == D.shape[-2] and not bool(mask.any()))

    def comparison_curvature(self, utility: Tensor, D: Tensor) -> Tensor:
        r"""Curvature ``c_l`` of ``-log F(z_l)`` along ``f_winner - f_loser``.

        The Hessian is ``D^T diag(c) D``; the MAP search uses ``c`` directly to
        build ``L^T D^T diag(c) D L`` without the dense ``n x n`` products.

        Args:
            utility: A ``(batch_shape x) n`` tensor of latent utilities.
            D: A ``(batch_shape x) m x n`` comparison matrix.

        Returns:
            A ``(batch_shape x) m`` nonnegative tensor.
        """
        z, scale = self._z_and_scale(utility, D)
        return self.link_curvature(self._clamped(z, derivative=True)) / (self.link_scale * scale).square()

    # ---------------------------------------------------------------- the link
    #: ``c`` in ``z = (g_i - g_j) / (c s_l)``.
    link_scale: float = 1.0

    @abstractmethod
    def link_cdf(self, z: Tensor) -> Tensor:
        r"""``F(z)``."""

    @abstractmethod
    def link_log_cdf(self, z: Tensor) -> Tensor:
        r"""``log F(z)``, stable for any ``z``."""

    @abstractmethod
    def link_hazard(self, z: Tensor) -> Tensor:
        r"""``F'(z) / F(z)``, the slope of ``-log F`` (with a minus sign)."""

    @abstractmethod
    def link_curvature(self, z: Tensor) -> Tensor:
        r"""``d^2/dz^2 -log F(z)``, nonnegative."""


class SplitProbitLikelihood(SplitPairwiseLikelihood, PairwiseProbitLikelihood):
    r"""Probit likelihood with noise scale ``1`` for primary and ``beta`` for simulated
    comparisons [Theiner2025prior]_: ``P = Phi((g_i - g_j) / (sqrt(2) s_l))``, the
    paper's eq. 9 and, with no simulated comparisons, BoTorch's
    :class:`~botorch.models.likelihoods.pairwise.PairwiseProbitLikelihood`, its clamp of
    ``|z| <= 3`` included unless told otherwise. Arguments as :class:`SplitPairwiseLikelihood`.
    """

    link_scale = math.sqrt(2.0)
    botorch_clamp = (float(PairwiseProbitLikelihood._zlim), True)

    def link_cdf(self, z: Tensor) -> Tensor:
        return torch.special.ndtr(z)

    def link_log_cdf(self, z: Tensor) -> Tensor:
        return torch.special.log_ndtr(z)

    def link_hazard(self, z: Tensor) -> Tensor:
        return inverse_mills_ratio(z)

    def link_curvature(self, z: Tensor) -> Tensor:
        return probit_curvature(z)


class SplitLogitLikelihood(SplitPairwiseLikelihood, PairwiseLogitLikelihood):
    r"""Logistic (Bradley-Terry) likelihood with noise scale ``1`` for primary and
    ``beta`` for simulated comparisons: ``P = sigmoid((g_i - g_j) / s_l)``. With no
    simulated comparisons it is BoTorch's
    :class:`~botorch.models.likelihoods.pairwise.PairwiseLogitLikelihood`, its clamp of
    ``|logit| <= 8`` in ``p`` and ``log_p`` included unless told otherwise. Arguments as
    :class:`SplitPairwiseLikelihood`.
    """

    link_scale = 1.0
    botorch_clamp = (float(PairwiseLogitLikelihood._logit_lim), False)

    def link_cdf(self, z: Tensor) -> Tensor:
        return torch.sigmoid(z)

    def link_log_cdf(self, z: Tensor) -> Tensor:
        return torch.nn.functional.logsigmoid(z)

    def link_hazard(self, z: Tensor) -> Tensor:
        return torch.sigmoid(-z)

    def link_curvature(self, z: Tensor) -> Tensor:
        return torch.sigmoid(z) * torch.sigmoid(-z)


def _beta_param(module: SplitPairwiseLikelihood) -> Tensor:
    return module.beta


def _beta_closure(module: SplitPairwiseLikelihood, value: Tensor) -> None:
    # BoTorch's fit retries set parameters to prior samples; keep them admissible
    lower = module.raw_beta_constraint.lower_bound.item()
    module.beta = value.clamp_min(lower + 1e-6)


def split_likelihood(
    likelihood: PairwiseLikelihood | None,
    beta: float = 10.0,
    learn_beta: bool = False,
    beta_prior: Prior | None = None,
) -> SplitPairwiseLikelihood:
    r"""The split likelihood a model uses for the ``likelihood`` a user gave.

    BoTorch's probit and logit likelihoods name a link; the model uses that link for
    the passenger and the same link scaled by ``beta`` for the simulation.

    Args:
        likelihood: ``None`` (probit), BoTorch's ``PairwiseProbitLikelihood`` or
            ``PairwiseLogitLikelihood`` (or a subclass that keeps their link), or a
            :class:`SplitPairwiseLikelihood`.
        beta: Ratio ``sigma_sim / sigma`` for a likelihood built here.
        learn_beta: Fit ``beta`` with the kernel, for a likelihood built here.
        beta_prior: Prior on a learned ``beta``, for a likelihood built here.

    Returns:
        ``likelihood`` itself if it is split already, else a new split likelihood.
    """
    if isinstance(likelihood, SplitPairwiseLikelihood):
        if beta != 10.0 or learn_beta or beta_prior is not None:
            raise ValueError(
                "give beta, learn_beta and beta_prior to the likelihood, not to the model, "
                "when passing a split likelihood."
            )
        return likelihood
    if likelihood is None:
        return SplitProbitLikelihood(beta=beta, learn_beta=learn_beta, beta_prior=beta_prior)
    for botorch_link, split in (
        (PairwiseProbitLikelihood, SplitProbitLikelihood),
        (PairwiseLogitLikelihood, SplitLogitLikelihood),
    ):
        if isinstance(likelihood, botorch_link):
            overridden = _overridden_link_methods(type(likelihood), botorch_link)
            if overridden:
                raise TypeError(
                    f"{type(likelihood).__name__} overrides {', '.join(overridden)} of BoTorch's "
                    f"{botorch_link.__name__}: the split likelihood would not use them. Subclass "
                    f"{split.__name__} instead, or pass the BoTorch likelihood itself."
                )
            return split(beta=beta, learn_beta=learn_beta, beta_prior=beta_prior)
    raise TypeError(
        f"likelihood must be BoTorch's PairwiseProbitLikelihood or PairwiseLogitLikelihood, a "
        f"SplitProbitLikelihood or SplitLogitLikelihood, or None; got {type(likelihood).__name__}."
    )


#: The methods that define a pairwise likelihood's link.
_LINK_METHODS = ("p", "log_p", "negative_log_gradient_sum", "negative_log_hessian_sum")


def _overridden_link_methods(cls: type, base: type) -> list[str]:
    r"""The link methods ``cls`` (a subclass of BoTorch's ``base``) defines anew."""
    return [name for name in _LINK_METHODS if getattr(cls, name, None) is not getattr(base, name, None)]
