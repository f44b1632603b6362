import pytest

from tests.botorch_pkpbo.session.helpers import write_prior


@pytest.fixture
def prior_file(tmp_path):
    return write_prior(tmp_path / "prior.npz")
