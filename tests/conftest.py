import os

os.environ.setdefault("JAXHINF_X64", "1")

import numpy as np
import pytest

import jaxhinf  # noqa: F401  (enables float64 before any test builds arrays)


@pytest.fixture
def rng():
    return np.random.default_rng(20141114)
