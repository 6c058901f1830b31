"""Settings for every test the suite collects: tests/ and the docstrings of jaxhinf/ and kernels/."""

import os

os.environ.setdefault("JAXHINF_X64", "1")
# No persistent XLA compilation cache in the test session, in process or in the subprocesses
# (they inherit the environment): every run compiles from scratch, as on a new machine, and
# reads nothing another run or a process killed by a test left. The tests of the cache itself
# (tests/test_compile_cache.py) run their commands in fresh processes with a cache of their
# own. JAX_COMPILATION_CACHE_DIR or JAXHINF_NO_COMPILATION_CACHE set by the caller wins.
os.environ.setdefault("JAXHINF_NO_COMPILATION_CACHE", "1")
# XLA's optimization passes off (JAX's jax_disable_most_optimizations), in process and in the
# subprocesses: the suite is compile-bound (thousands of small programs, each compiled once, on
# arrays too small for the optimizations to pay), and without them it takes about a third less
# (a subset: 50 s -> 28 s; the suite: 1225 s -> 1019 s on a loaded machine). The arithmetic is
# the same up to rounding, which the tests must not hang on anyway; .ci/slow runs the slow
# group, and CI the README's main study, with the optimizations a user gets. Export
# JAX_DISABLE_MOST_OPTIMIZATIONS=0 to run the suite optimized.
os.environ.setdefault("JAX_DISABLE_MOST_OPTIMIZATIONS", "1")

import gc

import pytest

import jaxhinf  # noqa: F401  (enables float64 before any test or example builds arrays)


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop every compiled program after each test module.

    A worker of the full suite compiles thousands of programs, and JAX keeps each one (and its
    machine code) for the life of the process; four CI runs crashed one worker each late in
    the suite inside XLA (compiling, serializing or loading a program), none reproducibly.
    Tests that check recompilation do so within one module.
    """
    yield
    import jax

    jax.clear_caches()
    gc.collect()
