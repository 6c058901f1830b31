"""Numpy signals handed to the device (``jaxhinf/_host.py``).

``jax.device_put`` and ``jit`` use a 64-byte aligned numpy array in place on the CPU and compute
asynchronously (jax-ml/jax#37830), so a caller who refills the buffer right after the call used
to change the result still being computed. These tests refill the input at once and compare
with a result computed from a copy.
"""

from __future__ import annotations

import numpy as np
import pytest

import jaxhinf as jh
from jaxhinf._host import ALIGNMENT, host_signal

# 16 MB: the computation takes tens of ms, the refill a few, so a race shows.
M, N = 256, 8192


def _unaligned(shape):
    flat = jh.aligned_empty(int(np.prod(shape)) + 1)
    return flat[1:].reshape(shape)  # 8 bytes past a 64-byte boundary


@pytest.fixture
def system():
    return jh.StateSpace([[0.9, 0.2], [-0.2, 0.9]], [[1.0], [0.0]], [[1.0, 0.5]], [[0.1]])


def _call(name, g, x):
    h = jh.markov(g, 64)
    return {
        "simulate": lambda: jh.simulate(g, x),
        "toeplitz_matvec": lambda: jh.toeplitz_matvec(h, x),
        "toeplitz_rmatvec": lambda: jh.toeplitz_rmatvec(h, x),
    }[name]()


@pytest.mark.parametrize("layout", ["aligned", "unaligned"])
@pytest.mark.parametrize("name", ["simulate", "toeplitz_matvec", "toeplitz_rmatvec"])
def test_refilling_the_input_right_after_the_call_leaves_the_result_unchanged(
    rng, system, name, layout
):
    x = jh.aligned_empty((M, 1, N)) if layout == "aligned" else _unaligned((M, 1, N))
    assert (x.ctypes.data % ALIGNMENT == 0) == (layout == "aligned")
    x[...] = rng.standard_normal(x.shape)
    expected = np.asarray(_call(name, system, x.copy()))
    y = _call(name, system, x)
    x[...] = 0.0  # a Monte Carlo loop refilling its buffer for the next batch
    np.testing.assert_array_equal(np.asarray(y), expected)


def test_an_aligned_signal_is_used_in_place_and_released_before_the_call_returns(rng, system):
    u = jh.aligned_empty((M, 1, N))
    u[...] = rng.standard_normal(u.shape)
    x, aliased = host_signal(u)
    assert aliased and x.unsafe_buffer_pointer() == u.ctypes.data  # no copy
    y = jh.simulate(system, u)
    assert y.is_ready()  # the caller may reuse u now


@pytest.mark.parametrize(
    "make",
    [
        _unaligned,  # misaligned
        lambda s: np.asfortranarray(np.ones(s)),  # not C-contiguous
        lambda s: np.ones(s, dtype=">f8"),  # big-endian
        lambda s: jh.aligned_empty((1, 1, 64)),  # small: a copy costs less than waiting
    ],
)
def test_other_signals_are_copied_into_a_private_aligned_buffer(make):
    u = make((8, 1, 4096))
    u[...] = 1.5
    x, aliased = host_signal(u)
    assert not aliased
    assert x.unsafe_buffer_pointer() != u.ctypes.data
    assert x.dtype == np.float64 and x.shape == u.shape
    np.testing.assert_array_equal(np.asarray(x), u)


def test_non_float_signals_and_lists_go_through_asarray():
    for u in ([[1.0, 2.0]], np.arange(6).reshape(1, 1, 6)):
        x, aliased = host_signal(u)
        assert not aliased
        np.testing.assert_array_equal(np.asarray(x), np.asarray(u))


def test_aligned_empty():
    for shape, dtype in (((3, 1, 100), np.float64), (7, np.float32), ((0, 4), np.complex128)):
        a = jh.aligned_empty(shape, dtype)
        assert a.size == 0 or a.ctypes.data % ALIGNMENT == 0  # an empty array has no data
        assert a.flags.c_contiguous and a.flags.writeable
        assert a.shape == ((shape,) if isinstance(shape, int) else shape) and a.dtype == dtype


@pytest.mark.parametrize("bad", [(-1, 3), (2.5,), ("4",)])
def test_aligned_empty_rejects_bad_shapes(bad):
    with pytest.raises(jh.InputError, match="shape must be non-negative integers"):
        jh.aligned_empty(bad)
