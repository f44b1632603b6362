import numpy as np
import pytest
import torch

torch.set_num_threads(1)


@pytest.fixture(autouse=True, scope="session")
def _compile_cache(tmp_path_factory):
    r"""Compiled planner derivatives go to a folder of this test run, not the user's cache."""
    patch = pytest.MonkeyPatch()
    patch.setenv("PKPBO_COMPILE_CACHE", str(tmp_path_factory.mktemp("compiled")))
    yield
    patch.undo()


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
    np.random.seed(0)
