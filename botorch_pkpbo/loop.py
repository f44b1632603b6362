r"""An in-memory ask/tell PBO loop, standard or prior-informed [Theiner2025prior]_.

Each :meth:`PBOLoop.ask` fits a fresh model to all answers so far (a deterministic
function of the data: the same answers give the same next pair) and maximizes EUBO
with :func:`~botorch_pkpbo.acquisition.next_pair`. With prior data the model is a
:class:`~botorch_pkpbo.models.PriorInformedPairwiseGP`; without, it is BoTorch's
:class:`~botorch.models.PairwiseGP` and the first pair is drawn at random, as in
standard PBO. :class:`botorch_pkpbo.session.PreferenceSession` adds durable storage.

Randomness is local to the loop: every fit and acquisition runs inside
:func:`isolated_rng`, which seeds torch's and NumPy's generators from the loop's seed
and the step, and restores the caller's generator states afterwards (BoTorch's
``PairwiseGP`` and ``optimize_acqf`` draw from the global generators).
"""

from __future__ import annotations

import contextlib
import logging
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import replace
from typing import Any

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
from botorch_pkpbo.settings import PBOSettings

Array = npt.NDArray[np.float64]
WINNERS = ("a", "b", "none")
#: One answer: ``(theta_a, theta_b, winner)`` with winner ``"a"``, ``"b"`` or ``"none"``.
Answer = tuple[npt.ArrayLike, npt.ArrayLike, str]
logger = logging.getLogger(__name__)

# Offsets that give the fit, the acquisition and the recommendation of step n their
# own seeds (kept from the first release, so results are reproduced exactly).
_FIT, _ASK, _BEST, _SEED_STRIDE = 0, 1000, 2000, 7919


class LoopError(ValueError):
    r"""A call that does not fit the loop's state (nothing is changed)."""


@contextlib.contextmanager
def isolated_rng(seed: int) -> Iterator[None]:
    r"""Seed torch's and NumPy's global generators, restore them on exit.

    Args:
        seed: The seed used inside the block.
    """
    numpy_state = np.random.get_state()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        np.random.seed(seed % 2**32)
        try:
            yield
        finally:
            np.random.set_state(numpy_state)


class PBOLoop:
    r"""Ask for a pair, tell which ride won, repeat.

    Args:
        settings: The loop's settings (bounds, beta, seed, ...).
        prior: The virtual decision maker's comparisons; ``None`` for standard PBO.

    Example:
        >>> loop = PBOLoop(PBOSettings(bounds=((0.0, 0.0), (1.0, 1.0))))
        >>> theta_a, theta_b = loop.ask()
        >>> loop.tell("b")
    """

    def __init__(self, settings: PBOSettings, prior: PriorData | None = None) -> None:
        if not isinstance(settings, PBOSettings):
            raise LoopError(f"settings must be a PBOSettings, got {type(settings).__name__}.")
        self.settings = settings
        self.bounds = torch.as_tensor(settings.bounds_array)
        self.d = settings.dim
        if prior is not None and prior.datapoints.shape[-1] != self.d:
            raise LoopError(f"prior has d={prior.datapoints.shape[-1]} but bounds have d={self.d}.")
        self.prior = prior
        self.X = torch.empty(0, self.d, dtype=torch.float64)
        self.C = torch.empty(0, 2, dtype=torch.long)
        self.pending: tuple[Array, Array] | None = None
        self.n_answers = 0
        self._model: PairwiseGP | None = None

    @classmethod
    def from_options(cls, bounds: npt.ArrayLike, prior: PriorData | None = None, **options: Any) -> PBOLoop:
        r"""A loop from bounds and :class:`PBOSettings` keyword options."""
        return cls(PBOSettings(bounds=np.asarray(bounds, dtype=np.float64).tolist(), **options), prior)

    def _step_seed(self, offset: int) -> int:
        return self.settings.seed * _SEED_STRIDE + offset + self.n_answers

    # ---------------------------------------------------------------- ask/tell
    def ask(self) -> tuple[Array, Array]:
        r"""The pending pair, or the next one (EUBO, or random for a first standard pair)."""
        if self.pending is None:
            if self.prior is None and len(self.C) == 0:
                u = torch.rand(2, self.d, generator=torch.Generator().manual_seed(self.settings.seed),
                               dtype=torch.float64)
                pair = self.bounds[0] + u * (self.bounds[1] - self.bounds[0])
            else:
                model = self.model()
                generator = torch.Generator().manual_seed(self.settings.seed * 100_003 + self.n_answers)
                with isolated_rng(self._step_seed(_ASK)):
                    pair = next_pair(model, self.bounds, self.settings.num_restarts,
                                     self.settings.raw_samples, generator)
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

    def add_comparison(self, theta_a: npt.ArrayLike, theta_b: npt.ArrayLike, winner: str) -> None:
        r"""Append one primary comparison of ``theta_a`` and ``theta_b`` (``winner`` ``"a"`` or ``"b"``)."""
        if winner not in ("a", "b"):
            raise LoopError(f"a comparison's winner must be 'a' or 'b', got {winner!r}.")
        pair = torch.as_tensor(np.stack([np.asarray(theta_a), np.asarray(theta_b)]), dtype=torch.float64)
        order = [0, 1] if winner == "a" else [1, 0]
        self.C = torch.cat([self.C, torch.tensor([order]) + len(self.X)])
        self.X = torch.cat([self.X, pair])
        self._model = None

    def restore(self, answers: Sequence[Answer], pending: tuple[npt.ArrayLike, npt.ArrayLike] | None = None) -> None:
        r"""Replace the loop's state by recorded answers and an optional pending pair.

        Args:
            answers: Every answer so far, in order (``"none"`` answers count but add
                no comparison).
            pending: The pair awaiting an answer, if any.
        """
        self.X = torch.empty(0, self.d, dtype=torch.float64)
        self.C = torch.empty(0, 2, dtype=torch.long)
        self._model = None
        for theta_a, theta_b, winner in answers:
            if winner not in WINNERS:
                raise LoopError(f"winner must be one of {WINNERS}, got {winner!r}.")
            if winner != "none":
                self.add_comparison(theta_a, theta_b, winner)
        self.n_answers = len(answers)
        self.pending = None if pending is None else tuple(np.asarray(t, dtype=np.float64) for t in pending)

    # ------------------------------------------------------------------ model
    def model(self) -> PairwiseGP:
        r"""The model fitted to the prior and all comparisons so far (cached)."""
        if self._model is None:
            if self.prior is None and len(self.C) == 0:
                raise LoopError("standard PBO has no model before the first answer.")
            with isolated_rng(self._step_seed(_FIT)):
                self._model = self._fitted_model()
        return self._model

    def _fitted_model(self) -> PairwiseGP:
        s = self.settings
        transform = Normalize(self.d, bounds=self.bounds)
        if self.prior is None:
            model = PairwiseGP(self.X, self.C, input_transform=transform)
        else:
            model = PriorInformedPairwiseGP.from_comparison_sets(
                self.X, self.C, self.prior.datapoints, self.prior.comparisons,
                beta=s.beta, learn_beta=s.learn_beta, input_transform=transform,
            )
        try:
            fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
        except ModelFittingError as exc:
            # A passenger session must go on: keep the hyperparameters the fit
            # restored and say so, rather than stop the loop.
            logger.warning("hyperparameter fit failed (%s); using the model's current hyperparameters.", exc)
            warnings.warn(f"hyperparameter fit failed ({exc}); using the model's current "
                          "hyperparameters for this iteration.", OptimizationWarning, stacklevel=3)
        return model

    def best(self) -> tuple[Array, float]:
        r"""The ``theta`` maximizing the posterior mean utility, and that mean."""
        model = self.model()
        with isolated_rng(self._step_seed(_BEST)):
            candidate, value = optimize_acqf(
                PosteriorMean(model), bounds=self.bounds, q=1,
                num_restarts=self.settings.num_restarts, raw_samples=self.settings.raw_samples,
            )
        return candidate[0].detach().numpy().copy(), float(value)

    def with_settings(self, **changes: Any) -> PBOLoop:
        r"""A new, empty loop with some settings changed (same prior)."""
        return PBOLoop(replace(self.settings, **changes), self.prior)
