import numpy as np
import pytest

import jaxhinf  # noqa: F401  (enables float64 before any test builds arrays)


@pytest.fixture
def rng():
    return np.random.default_rng(20141114)


# scripts the tests run as subprocesses: --doctest-modules must not import them (they parse argv)
collect_ignore = ["mc_worker.py", "thread_worker.py", "check_avis_report.py", "campaign_worker.py"]
