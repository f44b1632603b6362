r"""An in-memory ask/tell PBO loop, standard or prior-informed [Theiner2025prior]_.

Each :meth:`PBOLoop.ask` fits a fresh model to all answers so far (a deterministic
function of the data: the same answers give the same next pair) and maximizes EUBO
with :func:`~botorch_pkpbo.acquisition.next_pair`. With prior data the model is a
:class:`~botorch_pkpbo.models.PriorInformedPairwiseGP`; without, it is BoTorch's
:class:`~botorch.models.PairwiseGP` and the first pair is drawn at random, as in
standard PBO. :class:`botorch_pkpbo.session.PreferenceSession` adds durable storage.
"""

from __future__ import annotations

import warnings

import numpy as np
import numpy.typing as npt
import torch
from botorch.acquisition import PosteriorMean
from botorch.exceptions.errors import ModelFittingError
from botorch.exceptions.warnings import OptimizationWarning
from botorch.fit import fit_gpytorch_mll
from botorch.models import PairwiseGP
from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood
from botorch.models.transforms.input import Normalize
from botorch.optim import optimize_acqf

from botorch_pkpbo.acquisition import next_pair
from botorch_pkpbo.models import PriorInformedPairwiseGP
from botorch_pkpbo.prior_data import PriorData

Array = npt.NDArray[np.float64]
WINNERS = ("a", "b", "none")


class LoopError(ValueError):
    r"""A call that does not fit the loop's state (nothing is changed)."""


class PBOLoop:
    r"""Ask for a pair, tell which ride won, repeat.

    Args:
        bounds: ``2 x d`` box of ``theta``.
        prior: The virtual decision maker's comparisons; ``None`` for standard PBO.
        beta: ``sigma_sim / sigma`` of the prior comparisons.
        learn_beta: Fit ``beta`` with the kernel hyperparameters.
        seed: Seeds the random first pair, BoTorch's generators before every fit and
            the acquisition optimization; the pair after ``n`` answers depends only
            on the answers and the seed.
        num_restarts: ``optimize_acqf`` restarts.
        raw_samples: ``optimize_acqf`` raw samples.
    """

    def __init__(
        self, bounds: npt.ArrayLike, prior: PriorData | None = None, beta: float = 10.0,
        learn_beta: bool = False, seed: int = 0, num_restarts: int = 8, raw_samples: int = 256,
    ) -> None:
        self.bounds = torch.as_tensor(np.asarray(bounds, dtype=np.float64))
        if self.bounds.ndim != 2 or self.bounds.shape[0] != 2 or not (self.bounds[0] < self.bounds[1]).all():
            raise LoopError(f"bounds must be 2 x d with lower < upper, got {self.bounds.tolist()}.")
        self.d = self.bounds.shape[1]
        if prior is not None and prior.datapoints.shape[-1] != self.d:
            raise LoopError(f"prior has d={prior.datapoints.shape[-1]} but bounds have d={self.d}.")
        self.prior, self.beta, self.learn_beta, self.seed = prior, beta, learn_beta, seed
        self.num_restarts, self.raw_samples = num_restarts, raw_samples
        self.X = torch.empty(0, self.d, dtype=torch.float64)
        self.C = torch.empty(0, 2, dtype=torch.long)
        self.pending: tuple[Array, Array] | None = None
        self.n_answers = 0
        self._model: PairwiseGP | None = None

    # ---------------------------------------------------------------- ask/tell
    def ask(self) -> tuple[Array, Array]:
        r"""The pending pair, or the next one (EUBO, or random for a first standard pair)."""
        if self.pending is None:
            self._seed(1000 + self.n_answers)
            if self.prior is None and len(self.C) == 0:
                u = torch.rand(2, self.d, generator=torch.Generator().manual_seed(self.seed), dtype=torch.float64)
                pair = self.bounds[0] + u * (self.bounds[1] - self.bounds[0])
            else:
                generator = torch.Generator().manual_seed(self.seed * 100_003 + self.n_answers)
                pair = next_pair(self.model(), self.bounds, self.num_restarts, self.raw_samples, generator)
            self.pending = (pair[0].numpy().copy(), pair[1].numpy().copy())
        return self.pending

    def tell(self, winner: str) -> None:
        r"""Record the answer to the pending pair: ``"a"``, ``"b"`` or ``"none"``.

        ``"none"`` (no preference) is consumed without adding a comparison: a tie
        carries no information the probit likelihood can use.
        """
        if winner not in WINNERS:
            raise LoopError(f"winner must be one of {WINNERS}, got {winner!r}.")
        if self.pending is None:
            raise LoopError("no pending pair: call ask() first.")
        theta_a, theta_b = self.pending
        if winner != "none":
            self.add_comparison(theta_a, theta_b, winner)
        self.pending = None
        self.n_answers += 1

    def add_comparison(self, theta_a: Array, theta_b: Array, winner: str) -> None:
        r"""Append one primary comparison (used by :meth:`tell` and to replay a session)."""
        pair = torch.as_tensor(np.stack([theta_a, theta_b]), dtype=torch.float64)
        order = [0, 1] if winner == "a" else [1, 0]
        self.C = torch.cat([self.C, torch.tensor([order]) + len(self.X)])
        self.X = torch.cat([self.X, pair])
        self._model = None

    # ------------------------------------------------------------------ model
    def _seed(self, offset: int) -> None:
        torch.manual_seed(self.seed * 7919 + offset)
        np.random.seed((self.seed * 7919 + offset) % 2**32)  # PairwiseGP draws from NumPy's global generator

    def model(self) -> PairwiseGP:
        r"""The model fitted to the prior and all comparisons so far (cached)."""
        if self._model is None:
            if self.prior is None and len(self.C) == 0:
                raise LoopError("standard PBO has no model before the first answer.")
            self._seed(self.n_answers)
            transform = Normalize(self.d, bounds=self.bounds)
            if self.prior is None:
                model = PairwiseGP(self.X, self.C, input_transform=transform)
            else:
                model = PriorInformedPairwiseGP.from_comparison_sets(
                    self.X, self.C, self.prior.datapoints, self.prior.comparisons,
                    beta=self.beta, learn_beta=self.learn_beta, input_transform=transform,
                )
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", module="linear_operator")
                try:
                    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
                except ModelFittingError as exc:
                    # A passenger session must go on: keep the hyperparameters the fit
                    # restored and say so, rather than stop the loop.
                    warnings.warn(f"hyperparameter fit failed ({exc}); using the model's current "
                                  "hyperparameters for this iteration.", OptimizationWarning, stacklevel=2)
            self._model = model
        return self._model

    def best(self) -> tuple[Array, float]:
        r"""The ``theta`` maximizing the posterior mean utility, and that mean."""
        self._seed(2000 + self.n_answers)
        candidate, value = optimize_acqf(
            PosteriorMean(self.model()), bounds=self.bounds, q=1,
            num_restarts=self.num_restarts, raw_samples=self.raw_samples,
        )
        return candidate[0].detach().numpy().copy(), float(value)
