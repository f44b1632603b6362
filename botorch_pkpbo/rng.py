r"""Randomness local to a block: the loop's fits and acquisitions draw from the global
generators (BoTorch's ``PairwiseGP`` and ``optimize_acqf`` do), seeded per step and
restored afterwards so that a caller's own draws are untouched."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import torch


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
