import os

os.environ.setdefault("JAXHINF_X64", "1")

import jaxhinf  # noqa: E402,F401  (enables float64 before any test builds arrays)
import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture
def rng():
    return np.random.default_rng(20141114)
