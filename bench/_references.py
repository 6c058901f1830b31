"""The independent references and random systems of the benchmarks: those of the tests.

``tests/_reference.py`` (numpy, scipy and slycot only; no jaxhinf code) is the one copy; it is
loaded by its path (the test session's module when it has one), so that ``python -m bench`` needs no
``tests`` package on ``sys.path`` (an installed package of that name would shadow it).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path


def _load():
    path = Path(__file__).resolve().parents[1] / "tests" / "_reference.py"
    loaded = sys.modules.get("_reference")  # the test session's, if it has imported it
    if loaded is not None and Path(getattr(loaded, "__file__", "")).resolve() == path:
        return loaded
    spec = importlib.util.spec_from_file_location("_jaxhinf_bench_reference", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


_ref = _load()
dlsim_reference = _ref.dlsim_reference
longdouble_reference = _ref.longdouble_reference
non_normal_system = _ref.non_normal_system
random_descriptor_model = _ref.random_descriptor_model
random_modal_system = _ref.random_modal_system
rel_err = _ref.rel_err
resonant_siso_system = _ref.resonant_siso_system
