"""Docstrings (examples run, arguments documented), the demo and the command line."""

import subprocess
import sys

import pytest
from _reference import assert_documented

import jaxhinf as jh
from jaxhinf._cli import _demo

PUBLIC = [
    getattr(jh, name)
    for name in sorted(dir(jh))
    if not name.startswith("_")
    and callable(getattr(jh, name))
    and not isinstance(getattr(jh, name), type(jh))
    and not (isinstance(getattr(jh, name), type) and issubclass(getattr(jh, name), Exception))
]


@pytest.mark.parametrize("obj", PUBLIC, ids=lambda f: f.__name__)
def test_public_functions_have_examples_and_document_arguments(obj):
    assert_documented(obj)


@pytest.mark.slow
def test_demo_numbers_are_consistent():
    r = _demo.demo_numbers(N=1024, n_iter=30)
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
