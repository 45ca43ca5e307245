import numpy as np
import pytest

import rapm


@pytest.fixture(params=rapm.preset_names())
def mechanism(request):
    """Every shipped mechanism."""
    return rapm.load_mechanism(request.param)


@pytest.fixture
def shang():
    return rapm.load_mechanism("shang2009")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def fivebar():
    return rapm.load_mechanism("fivebar")
