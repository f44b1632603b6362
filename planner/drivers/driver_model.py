r"""Heteroscedastic GP driver model of speed over path position [Theiner2025prior]_.

A most-likely heteroscedastic GP (Kersting et al., 2007, *Most likely heteroscedastic
Gaussian process regression*, ICML): a GP of the speed ``v(s)`` whose noise variance
``r(s)`` (lap-to-lap variation of the drivers) is itself modelled by a GP on
``log r(s)``, alternating

1. fit the speed GP (first with a constant noise),
2. estimate the noise at every grid point from the laps' residuals around its mean,
   ``e_k = mean_l (v_lk - mu_k)^2 + var_f,k``,
3. fit a GP to ``log e_k`` and refit the speed GP with noise ``r(s) = exp(mean)``.

**The laps share an s grid**, which is exploited exactly: with noise depending on
``s`` only, the posterior given ``L_k`` laps at ``s_k`` equals the posterior given
their mean with noise ``r_k / L_k``, so the GPs are fitted on ``K`` grid points, not
``L x K`` samples. On a closed track the kernel is periodic in ``s`` (period = lap
length), so the model has no seam at ``s = 0``.

The utility of a planned trajectory (the virtual decision maker's) is its log
likelihood under the model's predictive distribution at the trajectory's own
``s`` points, with the **full covariance along s**:
``Sigma = Cov_post[f(s), f(s')] + R(s, s')``.

**Correlated lap-to-lap variation.** A driver who is slower into a bend stays slower
through it, so a lap's deviations from the mean are correlated along ``s``. A
diagonal noise ``R = diag(r(s))`` ignores that and overstates the utility differences
between trajectories several-fold. After the heteroscedastic fit we therefore
estimate one correlation length ``lambda`` from the laps' standardized residuals
(their empirical autocorrelation, least squares) and use
``R(s, s') = sqrt(r(s) r(s')) exp(-|s - s'| / lambda)`` (an Ornstein-Uhlenbeck
correlation, on a closed track of the chord distance, so it is periodic), also as the
noise of the lap mean when conditioning the speed GP (``R / L``). A smooth
(squared-exponential) correlation was tried first: its covariance is numerically
singular on a 5 m grid and turned every small wiggle of a planned lap into a
utility of ``-1e9``. ``correlated_noise=False`` gives the plain diagonal model.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import gpytorch
import numpy as np
import numpy.typing as npt
import pandas as pd
import torch
from botorch.fit import fit_gpytorch_mll
from gpytorch.kernels import PeriodicKernel, RBFKernel, ScaleKernel
from gpytorch.likelihoods import FixedNoiseGaussianLikelihood, GaussianLikelihood
from gpytorch.means import ConstantMean
from gpytorch.mlls import ExactMarginalLogLikelihood
from torch import Tensor

from planner.drivers.laps import LapDataError, resample_laps, validate_laps

Array = npt.NDArray[np.float64]
#: Relative jitter schedule of the Cholesky factorizations: ``jitter * mean(diag)``.
JITTER_SCHEDULE = (0.0, 1e-10, 1e-8, 1e-6, 1e-4)
_FACTORS_KEPT = 4  # tracks and steps whose predictive factors a model keeps
_LENGTHSCALE_M = 30.0  # initial correlation length of the speed GP


class _GridGP(gpytorch.models.ExactGP):
    def __init__(self, x: Tensor, y: Tensor, likelihood, period: float | None) -> None:
        super().__init__(x, y, likelihood)
        self.mean_module = ConstantMean()
        if period is None:
            base = RBFKernel()
            base.lengthscale = _LENGTHSCALE_M
        else:
            base = PeriodicKernel()
            base.period_length = period
            base.raw_period_length.requires_grad_(False)
            base.lengthscale = 2 * math.pi * _LENGTHSCALE_M / period
        self.covar_module = ScaleKernel(base)
        self.double()

    def transform_inputs(self, X: Tensor, input_transform: object = None) -> Tensor:
        r"""No input transform (what ``botorch.fit.fit_gpytorch_mll`` asks for)."""
        return X

    def forward(self, x: Tensor) -> gpytorch.distributions.MultivariateNormal:
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


def _fit(model: _GridGP) -> _GridGP:
    model.train()
    fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model))
    model.eval()
    return model


def _cholesky(matrix: Tensor) -> Tensor:
    scale = matrix.diagonal().mean()
    eye = torch.eye(matrix.shape[-1], dtype=matrix.dtype)
    for jitter in JITTER_SCHEDULE:
        chol, info = torch.linalg.cholesky_ex(matrix + jitter * scale * eye)
        if info == 0:
            return chol
    raise np.linalg.LinAlgError(
        f"covariance not positive definite even with jitter {JITTER_SCHEDULE[-1]:g} x mean diagonal."
    )


@dataclass
class _Standardization:
    mean: float
    std: float


class DriverModel:
    r"""A fitted heteroscedastic GP of speed over path position.

    Build it with :meth:`fit`. Example:

    >>> model = DriverModel.fit(laps)                     # doctest: +SKIP
    >>> mean, variance = model.predict(s)                 # doctest: +SKIP
    >>> utility = model.log_likelihood(traj.s, traj.v)    # doctest: +SKIP
    """

    def __init__(
        self,
        speed_gp: _GridGP,
        noise_gp: _GridGP,
        scaling: _Standardization,
        styles: list[str],
        n_laps: int,
        length_m: float | None,
        correlation_length_m: float | None,
    ) -> None:
        self._speed_gp, self._noise_gp, self._scaling = speed_gp, noise_gp, scaling
        self.styles, self.n_laps, self.length_m = styles, n_laps, length_m
        self.correlation_length_m = correlation_length_m
        self._grid = speed_gp.train_inputs[0].squeeze(-1)
        with torch.no_grad():
            self._noise_chol, self._noise_alpha = _conditioning(
                noise_gp, torch.diag_embed(noise_gp.likelihood.noise.expand(self._grid.shape))
            )
            r = self._log_noise(self._grid).exp()
            self._speed_chol, self._speed_alpha = _conditioning(
                speed_gp, self._noise_covariance(self._grid, r) / n_laps
            )
        # every lap of one track and step has the same positions: factorize once per s
        self._factors: dict[bytes, tuple[Array, Tensor]] = {}

    @property
    def correlated(self) -> bool:
        r"""Whether the lap-to-lap noise is correlated along ``s``."""
        return self.correlation_length_m is not None

    def _correlation(self, s1: Tensor, s2: Tensor) -> Tensor:
        if self.correlation_length_m is None:
            raise ValueError("this driver model's noise is uncorrelated; it has no correlation length.")
        return _correlation(s1, s2, self.correlation_length_m, self.length_m)

    def _noise_covariance(self, s: Tensor, r: Tensor) -> Tensor:
        if not self.correlated:
            return torch.diag_embed(r)
        root = r.sqrt()
        return root.unsqueeze(-1) * self._correlation(s, s) * root.unsqueeze(-2)

    def _log_noise(self, s: Tensor) -> Tensor:
        gp = self._noise_gp
        with torch.no_grad():
            k = gp.covar_module(s.unsqueeze(-1), gp.train_inputs[0]).to_dense()
            return gp.mean_module(s.unsqueeze(-1)) + (k @ self._noise_alpha).squeeze(-1)

    # ------------------------------------------------------------------ fitting
    @classmethod
    def fit(
        cls,
        laps: pd.DataFrame,
        styles: list[str] | None = None,
        length_m: float | None = None,
        iterations: int = 3,
        correlated_noise: bool = True,
        on_round: Callable[[], None] | None = None,
    ) -> DriverModel:
        r"""Fit the model to demonstration laps.

        Args:
            laps: A laps table (``lap, style, s, v``); laps that do not share the
                first lap's ``s`` grid are interpolated onto it.
            styles: Use only these styles (all by default).
            length_m: Lap length of a closed track (periodic kernel). Defaults to
                ``laps.attrs["length_m"]``; ``None`` there too means an open path.
            iterations: Rounds of the most-likely heteroscedastic alternation.
            correlated_noise: Estimate the correlation of the lap-to-lap variation
                along ``s`` (needs at least two laps); else the noise is diagonal.
            on_round: Called after the first fit and after each round (a progress
                bar's update: ``iterations + 1`` calls).

        Returns:
            The fitted model.
        """
        laps = validate_laps(laps)
        if styles is not None:
            unknown = sorted(set(styles) - set(laps["style"]))
            if unknown:
                raise LapDataError(f"no laps of style(s) {unknown}; the table has {sorted(laps['style'].unique())}.")
            laps = laps[laps["style"].isin(styles)]
        length_m = laps.attrs.get("length_m") if length_m is None else length_m
        Y, s_grid = _lap_matrix(laps, length_m)
        n_laps = Y.shape[0]
        if np.ptp(Y) <= 1e-9 * max(float(np.abs(Y).max()), 1.0):
            raise LapDataError(
                f"the laps' speeds do not vary (every v = {Y.flat[0]:g} m/s): a driver model "
                "is fitted to recorded speed profiles."
            )
        scaling = _Standardization(float(Y.mean()), float(Y.std()))
        Yn = torch.as_tensor((Y - scaling.mean) / scaling.std)
        x = torch.tensor(s_grid, dtype=torch.float64).unsqueeze(-1)
        y_mean = Yn.mean(0)
        within = Yn.var(0, unbiased=True).mean() if n_laps > 1 else torch.tensor(0.05)
        speed_gp = _fit(
            _GridGP(x, y_mean, FixedNoiseGaussianLikelihood(noise=torch.full_like(y_mean, within / n_laps)), length_m)
        )
        if iterations < 1:
            raise ValueError(f"iterations must be at least 1 (the noise model is fitted in them), got {iterations}.")
        noise_gp = None
        if on_round is not None:
            on_round()
        for _ in range(iterations):
            with torch.no_grad(), gpytorch.settings.debug(False):  # predicting at the training grid on purpose
                posterior = speed_gp(x)
                residual = ((Yn - posterior.mean) ** 2).mean(0) + posterior.variance
            noise_gp = _fit(_GridGP(x, residual.clamp_min(1e-10).log(), GaussianLikelihood(), length_m))
            with torch.no_grad(), gpytorch.settings.debug(False):
                noise = noise_gp(x).mean.exp()
            speed_gp = _refit_with_noise(speed_gp, x, y_mean, noise / n_laps, length_m)
            if on_round is not None:
                on_round()
        correlation_length = None
        if correlated_noise and n_laps > 1:
            with torch.no_grad(), gpytorch.settings.debug(False):
                standardized = (Yn - speed_gp(x).mean) / noise.sqrt()
            correlation_length = _fit_correlation_length(standardized.numpy(), s_grid, length_m)
        styles_used = sorted(laps["style"].unique())
        assert noise_gp is not None  # fitted in the first iteration
        return cls(speed_gp, noise_gp, scaling, styles_used, n_laps, length_m, correlation_length)

    # -------------------------------------------------------------- prediction
    def _latent(self, s: Array, full: bool) -> tuple[Tensor, Tensor]:
        gp = self._speed_gp
        xs = torch.tensor(s, dtype=torch.float64).unsqueeze(-1)
        with torch.no_grad():
            k_sx = gp.covar_module(xs, gp.train_inputs[0]).to_dense()
            mean = gp.mean_module(xs) + (k_sx @ self._speed_alpha).squeeze(-1)
            v = torch.linalg.solve_triangular(self._speed_chol, k_sx.T, upper=False)
            if full:
                cov = gp.covar_module(xs).to_dense() - v.T @ v
            else:
                cov = gp.covar_module(xs, diag=True) - v.square().sum(0)
        return mean, cov

    def noise_variance(self, s: npt.ArrayLike) -> Array:
        r"""Input-dependent noise variance ``r(s)`` of a single lap (m^2/s^2)."""
        s = torch.tensor(_checked_positions(s), dtype=torch.float64)
        return (self._log_noise(s).exp() * self._scaling.std**2).numpy()

    def predict(self, s: npt.ArrayLike) -> tuple[Array, Array]:
        r"""Predictive mean and variance of a lap's speed at ``s``.

        Args:
            s: Path positions (m).

        Returns:
            ``(mean, variance)`` NumPy arrays; the variance is the latent GP's
            posterior variance plus the input-dependent noise ``r(s)``.
        """
        s = _checked_positions(s)
        mean, var_f = self._latent(s, full=False)
        scale = self._scaling
        variance = var_f.clamp_min(0).numpy() * scale.std**2 + self.noise_variance(s)
        return mean.numpy() * scale.std + scale.mean, variance

    def predictive_distribution(self, s: npt.ArrayLike) -> tuple[Array, Array]:
        r"""Mean and full covariance of a lap's speeds at ``s`` (``n`` and ``n x n``)."""
        s = _checked_positions(s)
        mean, cov_f = self._latent(s, full=True)
        scale = self._scaling
        st = torch.tensor(s, dtype=torch.float64)
        noise = self._noise_covariance(st, self._log_noise(st).exp()).numpy()
        cov = (cov_f.numpy() + noise) * scale.std**2
        return mean.numpy() * scale.std + scale.mean, 0.5 * (cov + cov.T)

    def _factor(self, s: Array) -> tuple[Array, Tensor]:
        r"""The predictive mean at ``s`` and the Cholesky factor of its covariance (cached per ``s``)."""
        factors = self.__dict__.setdefault("_factors", {})  # a model pickled before the cache has none
        key = s.tobytes()
        if key not in factors:
            if len(factors) >= _FACTORS_KEPT:
                factors.pop(next(iter(factors)))
            mean, cov = self.predictive_distribution(s)
            factors[key] = (mean, _cholesky(torch.as_tensor(cov)))
        return factors[key]

    def log_likelihood(self, s: npt.ArrayLike, v: npt.ArrayLike) -> float:
        r"""``log N(v; mu(s), Sigma(s))`` with the full covariance along ``s``.

        The Cholesky factorization adds jitter from :data:`JITTER_SCHEDULE` (times
        the mean variance) only if needed; it raises rather than return NaN.

        Args:
            s: ``n`` path positions of a trajectory (m).
            v: Its ``n`` speeds (m/s).

        Returns:
            The log likelihood (a float).
        """
        s = _checked_positions(s)
        v = np.asarray(v, dtype=np.float64)
        if v.shape != s.shape or not np.all(np.isfinite(v)):
            raise ValueError(f"v must be {s.shape[0]} finite speeds matching s, got shape {v.shape}.")
        mean, chol = self._factor(s)
        residual = torch.as_tensor(v - mean).unsqueeze(-1)
        white = torch.linalg.solve_triangular(chol, residual, upper=False)
        value = -0.5 * (white.square().sum() + s.size * math.log(2 * math.pi)) - chol.diagonal().log().sum()
        return float(value)


def _conditioning(gp: _GridGP, noise_covariance: Tensor) -> tuple[Tensor, Tensor]:
    r"""Cholesky factor of ``K + N`` and ``(K + N)^{-1} (y - m)`` on the training grid."""
    x = gp.train_inputs[0]
    with torch.no_grad():
        chol = _cholesky(gp.covar_module(x).to_dense() + noise_covariance)
        centred = (gp.train_targets - gp.mean_module.constant).unsqueeze(-1)
        return chol, torch.cholesky_solve(centred, chol)


def _correlation(s1: Tensor, s2: Tensor, length: float, period: float | None) -> Tensor:
    delta = s1.unsqueeze(-1) - s2.unsqueeze(-2)
    if period is not None:  # chord length: the distance of the loop embedded in a circle
        delta = period / math.pi * torch.sin(math.pi * delta / period)
    return torch.exp(-delta.abs() / length)


def _fit_correlation_length(standardized: Array, s_grid: Array, period: float | None) -> float:
    r"""Least-squares fit of ``exp(-lag / lambda)`` to the residuals' autocorrelation."""
    step = float(np.median(np.diff(s_grid)))
    max_lag = max(2, min(len(s_grid) // 4, int(300.0 / step)))
    centred = standardized - standardized.mean(axis=1, keepdims=True)
    variance = (centred**2).mean()
    lags = np.arange(1, max_lag)
    if period is None:
        acf = np.array([(centred[:, :-lag] * centred[:, lag:]).mean() for lag in lags]) / variance
    else:
        acf = np.array([(centred * np.roll(centred, -lag, axis=1)).mean() for lag in lags]) / variance
    distance = lags * step
    candidates = np.geomspace(step / 4, 300.0, 400)
    errors = [np.sum((acf - np.exp(-distance / c)) ** 2) for c in candidates]
    return float(candidates[int(np.argmin(errors))])


def _refit_with_noise(previous: _GridGP, x: Tensor, y: Tensor, noise: Tensor, period: float | None) -> _GridGP:
    model = _GridGP(x, y, FixedNoiseGaussianLikelihood(noise=noise), period)
    model.load_state_dict(
        {k: v for k, v in previous.state_dict().items() if not k.startswith("likelihood")}, strict=False
    )
    return _fit(model)


def _checked_positions(s: npt.ArrayLike) -> Array:
    s = np.asarray(s, dtype=np.float64)
    if s.ndim != 1 or s.size == 0 or not np.all(np.isfinite(s)):
        raise ValueError(f"s must be a non-empty 1-D array of finite path positions, got shape {s.shape}.")
    return s


def _lap_matrix(laps: pd.DataFrame, length_m: float | None) -> tuple[Array, Array]:
    r"""``L x K`` speeds on the first lap's grid (other grids are interpolated)."""
    groups = [g for _, g in laps.groupby("lap", sort=True)]
    s_grid = groups[0].s.to_numpy()
    if not all(len(g) == len(s_grid) and np.allclose(g.s.to_numpy(), s_grid) for g in groups):
        laps = resample_laps(laps, s_grid, length_m)
        groups = [g for _, g in laps.groupby("lap", sort=True)]
    return np.stack([g.v.to_numpy() for g in groups]), s_grid
