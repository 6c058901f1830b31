"""Docstrings (examples run, arguments documented), the demo and the command line."""

import doctest
import inspect
import subprocess
import sys

import pytest

import jaxhinf as jh
from jaxhinf import (
    _demo,
    _errors,
    _freqresp,
    _frf,
    _hinf,
    _hinf_local,
    _interconnect,
    _lifted,
    _linf,
    _local_models,
    _signals,
    _system,
)
from jaxhinf.plants import _two_mass

PUBLIC = [
    getattr(jh, name)
    for name in sorted(dir(jh))
    if not name.startswith("_")
    and callable(getattr(jh, name))
    and not isinstance(getattr(jh, name), type(jh))
    and not (isinstance(getattr(jh, name), type) and issubclass(getattr(jh, name), Exception))
]


@pytest.mark.parametrize(
    "module",
    [
        _system,
        _interconnect,
        _freqresp,
        _lifted,
        _hinf,
        _signals,
        _frf,
        _local_models,
        _linf,
        _hinf_local,
        _errors,
        _two_mass,
    ],
)
def test_docstring_examples_run(module):
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0
    assert result.failed == 0


@pytest.mark.parametrize("obj", PUBLIC, ids=lambda f: f.__name__)
def test_public_functions_have_examples_and_document_arguments(obj):
    doc = inspect.getdoc(obj) or ""
    if inspect.isclass(obj) and issubclass(obj, tuple):  # result NamedTuples document attributes
        for field in obj._fields:
            assert field in doc, f"{obj.__name__}: attribute {field!r} is not documented"
        return
    assert "Examples" in doc, f"{obj.__name__} has no Examples section"
    target = obj.__init__ if inspect.isclass(obj) else obj
    for name in inspect.signature(target).parameters:
        if name in ("self", "argv"):
            continue
        assert name in doc, f"{obj.__name__}: argument {name!r} is not documented"


@pytest.mark.slow
def test_demo_numbers_are_consistent():
    r = _demo.run_demo(N=1024, n_iter=30)
    # power iteration estimates the finite-time norm from below, which is below the H-inf norm
    assert r["power_gamma"] <= r["finite_time_norm"] * (1 + 1e-9)
    assert r["finite_time_norm"] <= r["slicot_gamma"] * (1 + 1e-9)
    assert abs(r["grid_gamma"] - r["slicot_gamma"]) <= 1e-9 * r["slicot_gamma"]
    assert r["experiments"] == 30 * 5  # Procedure 2 on a 2x2 system: 1 + p q per iteration


def test_command_line_help_and_errors():
    out = subprocess.run(
        [sys.executable, "-m", "jaxhinf", "--help"], capture_output=True, text=True
    )
    assert out.returncode == 0 and "demo" in out.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "jaxhinf", "nonsense"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "invalid choice" in bad.stderr
