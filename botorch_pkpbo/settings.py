r"""Settings of a PBO loop, one dataclass shared by the loop, sessions and studies.

:class:`PBOSettings` is what :class:`~botorch_pkpbo.loop.PBOLoop` is built from, what a
:class:`~botorch_pkpbo.session.PreferenceSession` stores (``asdict``) and what a study
configuration embeds, so that the loop's options are declared once.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
import numpy.typing as npt


class SettingsError(ValueError):
    r"""A setting that is out of range or unknown."""


@dataclass(frozen=True)
class PBOSettings:
    r"""Everything that determines a PBO loop besides its data.

    Attributes:
        bounds: ``2 x d`` box of ``theta`` (lower row, upper row), as nested tuples.
        beta: ``sigma_sim / sigma`` of the prior comparisons (the initial value if
            learned).
        learn_beta: Fit ``beta`` with the kernel hyperparameters.
        seed: Seeds the random first pair, the model fit and the acquisition
            optimization; the pair after ``n`` answers depends only on the answers
            and the seed.
        num_restarts: ``optimize_acqf`` restarts.
        raw_samples: ``optimize_acqf`` raw samples.
    """

    bounds: tuple[tuple[float, ...], tuple[float, ...]]
    beta: float = 10.0
    learn_beta: bool = False
    seed: int = 0
    num_restarts: int = 8
    raw_samples: int = 256

    def __post_init__(self) -> None:
        bounds = np.asarray(self.bounds, dtype=np.float64)
        if bounds.ndim != 2 or bounds.shape[0] != 2 or bounds.shape[1] < 1:
            raise SettingsError(f"bounds must be 2 x d, got shape {bounds.shape}.")
        if not np.all(np.isfinite(bounds)) or not np.all(bounds[0] < bounds[1]):
            raise SettingsError(f"bounds must be finite with lower < upper, got {bounds.tolist()}.")
        object.__setattr__(self, "bounds", tuple(tuple(float(v) for v in row) for row in bounds))
        if not (isinstance(self.beta, (int, float)) and math.isfinite(self.beta) and self.beta > 0):
            raise SettingsError(f"beta must be a positive finite number, got {self.beta!r}.")
        for name in ("num_restarts", "raw_samples"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise SettingsError(f"{name} must be a positive integer, got {value!r}.")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SettingsError(f"seed must be a non-negative integer, got {self.seed!r}.")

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
