r"""The virtual decision maker's utilities as a numeric prior mean of the preference GP.

Comparisons say which of two grid points the virtual DM prefers; its utilities say by
how much, everywhere on the grid, and where its optimum is. :class:`UtilityPrior`
turns the grid utilities into a smooth prior mean ``m(x) = a g(x)`` of the latent
utility, ``f = m + h`` with ``h ~ GP(0, k)``:

* ``g`` are the grid utilities, **standardized by rank** (normal scores
  ``Phi^{-1}((r - 1/2) / N)``): virtual-DM utilities are log likelihoods with heavy
  tails and ``-inf`` for failed solves, so a z-score would squash every interior
  difference; ranks keep the order, which is what a preference carries;
* ``g`` is interpolated between grid points by RBF kernel regression on the unit
  cube, its lengthscale chosen by closed-form leave-one-out error;
* the scale ``a >= 0`` is a hyperparameter fitted with the kernel's by evidence
  maximization (a log-normal prior), so the passenger's answers turn the prior down
  where it disagrees with them, and ``h`` corrects it where it is wrong (cf. GPs mixing
  numeric and preference data in one latent function). A constant offset of ``m``
  cancels in every comparison ``f(x_w) - f(x_l)``, so it is not a parameter.

In :class:`~botorch_pkpbo.models.PriorInformedPairwiseGP` the MAP search runs on the
residual ``h``, with ``m`` entering the likelihood as a per-comparison offset
(:attr:`~botorch_pkpbo.likelihoods.SplitProbitLikelihood.utility_offset`), so BoTorch's
zero-mean Laplace evidence (``PairwiseLaplaceMarginalLogLikelihood``) stays exact.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from gpytorch.constraints import Interval
from gpytorch.module import Module
from gpytorch.priors import LogNormalPrior, Prior
from scipy.special import ndtri
from torch import Tensor

#: Lengthscales (unit cube) among which leave-one-out error chooses the interpolant's.
LENGTHSCALE_CANDIDATES = (0.1, 0.15, 0.2, 0.3, 0.45)
_NUGGET = 1e-4


def rank_normal_scores(utilities: npt.ArrayLike) -> npt.NDArray[np.float64]:
    r"""Normal scores of the ranks: ``Phi^{-1}((rank - 1/2) / N)``, ties averaged.

    Args:
        utilities: ``N`` utilities (``-inf`` allowed: lowest rank; no NaN).

    Returns:
        ``N`` standardized scores with mean 0 and standard deviation about 1.
    """
    u = np.asarray(utilities, dtype=np.float64)
    if u.ndim != 1 or u.size < 2:
        raise ValueError(f"utilities must be a vector of at least 2 values, got shape {u.shape}.")
    if np.isnan(u).any() or np.isposinf(u).any():
        raise ValueError("utilities contain NaN or +inf.")
    order = np.argsort(u, kind="stable")
    ranks = np.empty(u.size)
    ranks[order] = np.arange(1, u.size + 1)
    for value in np.unique(u[np.isfinite(u) | np.isneginf(u)]):  # average ranks of ties
        tied = u == value
        if tied.sum() > 1:
            ranks[tied] = ranks[tied].mean()
    return ndtri((ranks - 0.5) / u.size)


def _rbf(X: Tensor, Z: Tensor, lengthscale: float) -> Tensor:
    return torch.exp(-0.5 * torch.cdist(X, Z).square() / lengthscale**2)


def _loo_error(K: Tensor, y: Tensor) -> float:
    chol = torch.linalg.cholesky(K)
    alpha = torch.cholesky_solve(y.unsqueeze(-1), chol).squeeze(-1)
    inverse_diag = torch.cholesky_inverse(chol).diagonal()
    return float((alpha / inverse_diag).square().mean())


def _scale_of(prior: UtilityPrior) -> Tensor:
    return prior.scale


def _set_scale_of(prior: UtilityPrior, value: Tensor) -> None:
    prior._set_scale(value)


class UtilityPrior(Module):
    r"""Prior mean ``m(x) = a g(x)`` from a virtual DM's utilities on points of the unit cube.

    Args:
        points: ``N x d`` points in the model's (normalized) input space.
        scores: ``N`` standardized utilities ``g`` (see :func:`rank_normal_scores`).
        scale: Initial value of ``a``.
        scale_prior: Prior on ``a``; ``LogNormalPrior(log(2), 1)`` by default: a
            utility spread of about two probit noise units per standard deviation of
            ``g``, a factor ``e`` either way as one standard deviation.
        lengthscale: Interpolation lengthscale; chosen by leave-one-out error among
            :data:`LENGTHSCALE_CANDIDATES` if ``None``.
        weights: ``N`` interpolation weights solved before for these points, scores
            and ``lengthscale`` (:meth:`interpolation_state`; skips the solve, which is
            cubic in ``N``); requires ``lengthscale``.

    Example:
        >>> pts = torch.rand(20, 2, dtype=torch.float64)
        >>> prior = UtilityPrior(pts, torch.as_tensor(rank_normal_scores(-pts.sum(-1).numpy())))
        >>> prior(torch.rand(3, 2, dtype=torch.float64)).shape
        torch.Size([3])
    """

    def __init__(
        self,
        points: Tensor,
        scores: Tensor,
        scale: float = 2.0,
        scale_prior: Prior | None = None,
        lengthscale: float | None = None,
        weights: Tensor | None = None,
    ) -> None:
        super().__init__()
        points = torch.as_tensor(points, dtype=torch.float64)
        scores = torch.as_tensor(scores, dtype=torch.float64)
        if points.ndim != 2 or scores.shape != points.shape[:1]:
            raise ValueError(f"points must be N x d and scores N, got {tuple(points.shape)} and {tuple(scores.shape)}.")
        if not (torch.isfinite(points).all() and torch.isfinite(scores).all()):
            raise ValueError("points and scores must be finite.")
        if weights is not None and (lengthscale is None or torch.as_tensor(weights).shape != scores.shape):
            raise ValueError("weights need the lengthscale they were solved for and one weight per point.")
        eye = torch.eye(len(points), dtype=torch.float64)
        if lengthscale is None:
            errors = {ls: _loo_error(_rbf(points, points, ls) + _NUGGET * eye, scores) for ls in LENGTHSCALE_CANDIDATES}
            lengthscale = min(errors, key=lambda ls: errors[ls])
        # a buffer, so that a state_dict carries the whole interpolation
        self.register_buffer("interpolation_lengthscale", torch.tensor(float(lengthscale), dtype=torch.float64))
        if weights is None:
            K = _rbf(points, points, self.lengthscale) + _NUGGET * eye
            weights = torch.cholesky_solve(scores.unsqueeze(-1), torch.linalg.cholesky(K)).squeeze(-1)
        weights = torch.as_tensor(weights, dtype=torch.float64)
        self.register_buffer("points", points)
        self.register_buffer("weights", weights)
        self.register_parameter("raw_scale", torch.nn.Parameter(torch.zeros((), dtype=torch.float64)))
        self.register_constraint("raw_scale", Interval(0.0, 100.0))
        prior = LogNormalPrior(math.log(2.0), 1.0) if scale_prior is None else scale_prior
        self.register_prior("scale_prior", prior, _scale_of, _set_scale_of)
        self._set_scale(scale)

    @classmethod
    def from_grid(
        cls,
        grid: npt.ArrayLike,
        utilities: npt.ArrayLike,
        bounds: npt.ArrayLike,
        **kwargs: Any,
    ) -> UtilityPrior:
        r"""From raw grid points, their utilities and the box that normalizes inputs.

        Args:
            grid: ``N x d`` grid points in raw ``theta`` units.
            utilities: ``N`` virtual-DM utilities (``-inf`` allowed).
            bounds: ``2 x d`` box, as the model's ``Normalize`` input transform.
            **kwargs: Passed to the constructor.

        Returns:
            The prior.
        """
        grid, bounds = np.asarray(grid, dtype=np.float64), np.asarray(bounds, dtype=np.float64)
        unit = (grid - bounds[0]) / (bounds[1] - bounds[0])
        return cls(torch.as_tensor(unit), torch.as_tensor(rank_normal_scores(utilities)), **kwargs)

    @property
    def scale(self) -> Tensor:
        r"""The scale ``a`` (0-dim tensor)."""
        return self.raw_scale_constraint.transform(self.raw_scale)

    def _set_scale(self, value: float | Tensor) -> None:
        value = torch.as_tensor(value, dtype=torch.float64).clamp(1e-6, 100.0 - 1e-6)
        with torch.no_grad():
            self.raw_scale.copy_(self.raw_scale_constraint.inverse_transform(value))

    def standardized(self, X: Tensor) -> Tensor:
        r"""``g(X)`` for ``batch_shape x q x d`` normalized inputs (``batch_shape x q``)."""
        return _rbf(X.to(self.points), self.points, self.lengthscale) @ self.weights

    @property
    def lengthscale(self) -> float:
        r"""The interpolation lengthscale (unit cube)."""
        return float(self.interpolation_lengthscale)

    def interpolation_state(self) -> dict[str, float | list[float]]:
        r"""What the constructor solved (``lengthscale`` and ``weights``), as plain
        numbers: given back to it with the same points and scores, it skips the solve."""
        return {"lengthscale": self.lengthscale, "weights": self.weights.tolist()}

    def forward(self, X: Tensor) -> Tensor:
        r"""``m(X) = a g(X)`` for ``batch_shape x q x d`` normalized inputs (``batch_shape x q``)."""
        return self.scale * self.standardized(X)


def utility_prior_state_error(state_dict: dict[str, Tensor], prefix: str, prior: UtilityPrior | None) -> str | None:
    r"""Why a saved model's utility prior cannot be loaded into a model whose prior is ``prior``.

    A ``state_dict`` with a utility prior loaded into a model without one (or the other
    way round) would drop the prior mean or keep one the saved model did not have, so
    the posterior would mean something else. Between two utility priors the state
    restores the saved one exactly (its interpolation is buffers).

    Args:
        state_dict: The state being loaded.
        prefix: The utility prior's prefix in it, e.g. ``"utility_prior_module."``.
        prior: The model's utility prior (``None``: none).

    Returns:
        A message naming the difference and the fix, or ``None`` if both have one or neither.
    """
    saved = any(k.startswith(prefix) for k in state_dict)
    if saved and prior is None:
        return (
            "the state_dict holds a utility prior (prior mean) but this model has none: build the model with "
            "utility_prior=<any UtilityPrior of the same grid> before loading; the state restores the saved one."
        )
    if not saved and prior is not None:
        return "this model has a utility prior but the state_dict holds none: build the model without utility_prior."
    return None
