"""Markov parameters, the lifted (block Toeplitz) matrix and its fast products.

References (independent of jaxhinf): ``markov_numpy`` (plain recursion), ``lifted_dense_numpy``
(entry by entry) and ``lifted_dense_scipy`` (``scipy.linalg.toeplitz`` per block), in float64.

Tolerances: every quantity here is a short sum of products of O(1) numbers, so float64 results
agree with the references to a few ulps times the number of terms; 1e-12 relative (max-norm,
``rel_err``) leaves two to three decades of margin, also for poles at |z| = 0.999 and
zeta = 1e-3 resonances where the Markov parameters barely decay.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _reference import (
    CompileCounter,
    lifted_dense_numpy,
    lifted_dense_scipy,
    markov_numpy,
    random_stable_system,
    rel_err,
)

import jaxhinf as jh
from jaxhinf import kernels

RTOL = 1e-12  # see the module docstring


# ------------------------------------------------------------------------------------- markov


@pytest.mark.parametrize(
    "n, p, q, N, opts",
    [
        (1, 1, 1, 1, {}),
        (1, 1, 1, 37, {}),
        (3, 2, 1, 2, {}),
        (5, 2, 3, 64, {}),
        (12, 3, 2, 301, {"lightly_damped": 3, "zeta": 1e-3}),
        (20, 2, 2, 250, {"near_unit": 2}),
        (40, 4, 3, 97, {"lightly_damped": 2, "near_unit": 1}),
    ],
)
def test_markov_matches_numpy(rng, n, p, q, N, opts):
    A, B, C, D = random_stable_system(rng, n, p, q, **opts)
    h = jh.markov(jh.StateSpace(A, B, C, D), N)
    assert h.shape == (N, p, q)
    assert h.dtype == jnp.float64
    assert rel_err(h, markov_numpy(A, B, C, D, N)) <= RTOL


def test_markov_static_gain(rng):
    D = rng.standard_normal((3, 2))
    h = jh.markov(jh.StateSpace(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((3, 0)), D), 6)
    expected = np.zeros((6, 3, 2))
    expected[0] = D
    np.testing.assert_array_equal(np.asarray(h), expected)


def test_markov_batched_systems(rng):
    systems = [random_stable_system(rng, 4, 2, 3) for _ in range(5)]
    A, B, C, D = (np.stack(m) for m in zip(*systems))
    h = np.asarray(jh.markov(jh.StateSpace(A, B, C, D), 30))
    assert h.shape == (5, 30, 2, 3)
    for k, s in enumerate(systems):
        assert rel_err(h[k], markov_numpy(*s, 30)) <= RTOL
    # a batch in A only broadcasts against shared B, C, D
    h2 = np.asarray(jh.markov(jh.StateSpace(A, B[0], C[0], D[0]), 30))
    for k in range(5):
        assert rel_err(h2[k], markov_numpy(A[k], B[0], C[0], D[0], 30)) <= RTOL


# ------------------------------------------------------------------------------ lifted matrix


def test_lifted_references_agree(rng):
    # the fast scipy reference is the entry-by-entry one (guards the reference itself)
    h = rng.standard_normal((4, 2, 3))
    for N in (1, 3, 4, 9):
        np.testing.assert_array_equal(lifted_dense_scipy(h, N), lifted_dense_numpy(h, N))


def test_lifted_matrix_small_known():
    # h[k] = 0.5^(k-1) for k >= 1, D = 1: hand-written Toeplitz matrix
    g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[1.0]])
    T = np.asarray(jh.lifted_matrix(g, 4))
    expected = np.array(
        [[1.0, 0, 0, 0], [1.0, 1.0, 0, 0], [0.5, 1.0, 1.0, 0], [0.25, 0.5, 1.0, 1.0]]
    )
    np.testing.assert_array_equal(T, expected)


@pytest.mark.parametrize("n, p, q, N", [(1, 1, 1, 5), (3, 2, 3, 17), (6, 3, 2, 40), (2, 1, 4, 1)])
def test_lifted_matrix_from_system(rng, n, p, q, N):
    A, B, C, D = random_stable_system(rng, n, p, q, lightly_damped=1)
    T = jh.lifted_matrix(jh.StateSpace(A, B, C, D), N)
    assert T.shape == (p * N, q * N)
    T_ref = lifted_dense_numpy(markov_numpy(A, B, C, D, N), N)
    assert rel_err(T, T_ref) <= RTOL
    # the layout of (18): y.reshape(p*N) = T @ u.reshape(q*N) with y the state recursion
    from _reference import simulate_numpy

    u = rng.standard_normal((q, N))
    y = simulate_numpy(A, B, C, D, u)
    assert rel_err(np.asarray(T) @ u.reshape(q * N), y.reshape(p * N)) <= RTOL


@pytest.mark.parametrize("Nh, N", [(1, 6), (3, 10), (10, 10), (15, 7)])
@pytest.mark.parametrize("as_jax", [False, True])
def test_lifted_matrix_from_markov(rng, Nh, N, as_jax):
    # measured Markov parameters, shorter than N (zero beyond) or longer (truncated)
    h = rng.standard_normal((Nh, 2, 3))
    arg = jnp.asarray(h) if as_jax else h
    T = jh.lifted_matrix(arg, N)
    np.testing.assert_allclose(np.asarray(T), lifted_dense_numpy(h, N), rtol=0, atol=0)


def test_lifted_matrix_batched_markov(rng):
    h = rng.standard_normal((2, 3, 5, 2, 2))
    T = np.asarray(jh.lifted_matrix(h, 8))
    assert T.shape == (2, 3, 16, 16)
    for a in range(2):
        for b in range(3):
            np.testing.assert_array_equal(np.asarray(T[a, b]), lifted_dense_numpy(h[a, b], 8))


# ---------------------------------------------------------------- toeplitz_matvec / rmatvec


def _dense_apply(h, u, N):
    """Reference ``T(h) u`` for unbatched h (Nh, p, q) and u (q, N)."""
    T = lifted_dense_scipy(h, N)
    return (T @ u.reshape(-1)).reshape(h.shape[1], N)


def _dense_rapply(h, y, N):
    T = lifted_dense_scipy(h, N)
    return (T.T @ y.reshape(-1)).reshape(h.shape[2], N)


@pytest.mark.parametrize("method", ["fft", "dense"])
@pytest.mark.parametrize(
    "Nh, p, q, N", [(1, 1, 1, 1), (8, 1, 1, 33), (50, 2, 3, 50), (20, 3, 2, 64), (90, 2, 2, 41)]
)
def test_toeplitz_matvec_rmatvec_measured_h(rng, method, Nh, p, q, N):
    h = rng.standard_normal((Nh, p, q))  # a "measured" impulse response, not from a system
    u = rng.standard_normal((q, N))
    y = rng.standard_normal((p, N))
    out = jh.toeplitz_matvec(h, u, method=method)
    assert out.shape == (p, N)
    assert rel_err(out, _dense_apply(h, u, N)) <= RTOL
    back = jh.toeplitz_rmatvec(h, y, method=method)
    assert back.shape == (q, N)
    assert rel_err(back, _dense_rapply(h, y, N)) <= RTOL


@pytest.mark.parametrize("method", ["fft", "dense"])
def test_toeplitz_from_lightly_damped_system(rng, method):
    A, B, C, D = random_stable_system(rng, 10, 2, 2, lightly_damped=3, near_unit=1)
    N = 300
    h = jh.markov(jh.StateSpace(A, B, C, D), N)
    h_ref = markov_numpy(A, B, C, D, N)
    u = rng.standard_normal((2, N))
    assert rel_err(jh.toeplitz_matvec(h, u, method=method), _dense_apply(h_ref, u, N)) <= RTOL
    assert rel_err(jh.toeplitz_rmatvec(h, u, method=method), _dense_rapply(h_ref, u, N)) <= RTOL


@pytest.mark.parametrize("method", ["fft", "dense"])
@pytest.mark.parametrize("which", ["h", "u", "both"])
def test_toeplitz_complex(rng, method, which):
    Nh, p, q, N = 12, 2, 3, 29
    h = rng.standard_normal((Nh, p, q))
    u = rng.standard_normal((q, N))
    y = rng.standard_normal((p, N))
    if which in ("h", "both"):
        h = h + 1j * rng.standard_normal(h.shape)
    if which in ("u", "both"):
        u = u + 1j * rng.standard_normal(u.shape)
        y = y + 1j * rng.standard_normal(y.shape)
    out = jh.toeplitz_matvec(h, u, method=method)
    assert jnp.iscomplexobj(out)
    assert rel_err(out, _dense_apply(h, u, N)) <= RTOL
    # the transpose (not the conjugate transpose), as in (15)/(19)-(21)
    assert rel_err(jh.toeplitz_rmatvec(h, y, method=method), _dense_rapply(h, y, N)) <= RTOL


@pytest.mark.parametrize("method", ["fft", "dense"])
def test_toeplitz_batch_broadcast(rng, method):
    Nh, p, q, N = 9, 2, 3, 21
    h = rng.standard_normal((2, 1, Nh, p, q))
    u = rng.standard_normal((4, q, N))
    y = rng.standard_normal((4, p, N))
    out = np.asarray(jh.toeplitz_matvec(h, u, method=method))
    back = np.asarray(jh.toeplitz_rmatvec(h, y, method=method))
    assert out.shape == (2, 4, p, N)
    assert back.shape == (2, 4, q, N)
    for a in range(2):
        for b in range(4):
            assert rel_err(out[a, b], _dense_apply(h[a, 0], u[b], N)) <= RTOL
            assert rel_err(back[a, b], _dense_rapply(h[a, 0], y[b], N)) <= RTOL
    # unbatched h against batched u, and batched h against unbatched u
    out = np.asarray(jh.toeplitz_matvec(h[0, 0], u, method=method))
    for b in range(4):
        assert rel_err(out[b], _dense_apply(h[0, 0], u[b], N)) <= RTOL
    out = np.asarray(jh.toeplitz_matvec(h[:, 0], u[0], method=method))
    for a in range(2):
        assert rel_err(out[a], _dense_apply(h[a, 0], u[0], N)) <= RTOL


def test_toeplitz_integer_inputs_are_exact(rng):
    # Integer impulse responses and signals (e.g. counts, +-1 test sequences) have an exact
    # integer convolution; both methods must return it (the FFT result must not be truncated
    # towards zero when cast back to an integer dtype).
    h = rng.integers(-3, 4, (7, 2, 2))
    u = rng.integers(-3, 4, (2, 37))
    expected = _dense_apply(h.astype(float), u.astype(float), 37)
    for method in ("dense", "fft"):
        out = np.asarray(jh.toeplitz_matvec(h, u, method=method))
        np.testing.assert_allclose(out, expected, rtol=0, atol=1e-9, err_msg=method)


def test_toeplitz_under_jit_and_vmap(rng):
    h = rng.standard_normal((6, 2, 2))
    U = rng.standard_normal((5, 2, 30))
    f = jax.jit(jax.vmap(lambda u: jh.toeplitz_matvec(h, u)))
    out = np.asarray(f(U))
    for k in range(5):
        assert rel_err(out[k], _dense_apply(h, U[k], 30)) <= RTOL


def test_toeplitz_grad_is_rmatvec(rng):
    # d/du <y, T u> = T^T y: reverse-mode through the FFT product equals the dense transpose
    h = rng.standard_normal((10, 2, 3))
    u = rng.standard_normal((3, 25))
    y = rng.standard_normal((2, 25))
    g = jax.grad(lambda v: jnp.sum(y * jh.toeplitz_matvec(h, v)))(jnp.asarray(u))
    assert rel_err(g, _dense_rapply(h, y, 25)) <= RTOL


# --------------------------------------------------------------------------- recompilation


def test_compile_counter_sees_compilations(rng):
    # guards the counter: a fresh shape must register at least one compilation
    with CompileCounter() as cc:
        jh.toeplitz_matvec(rng.standard_normal((3, 1, 1)), rng.standard_normal((1, 1237)))
    assert cc.count >= 1


def test_no_recompilation_markov_toeplitz(rng):
    A, B, C, D = random_stable_system(rng, 5, 2, 3)
    h = rng.standard_normal((40, 2, 3))
    u = rng.standard_normal((3, 77))
    y = rng.standard_normal((2, 77))
    calls = [
        (kernels.markov, lambda s: jh.markov(jh.StateSpace(A + s, B, C, D), 77)),
        (kernels.lifted_matrix, lambda s: jh.lifted_matrix(h + s, 77)),
        (kernels.toeplitz_matvec, lambda s: jh.toeplitz_matvec(h + s, u - s, method="fft")),
        (kernels.toeplitz_matvec, lambda s: jh.toeplitz_matvec(h + s, u - s, method="dense")),
        (kernels.toeplitz_rmatvec, lambda s: jh.toeplitz_rmatvec(h + s, y - s)),
    ]
    for fn, call in calls:
        jax.block_until_ready(call(0.0))
        size = fn._cache_size()
        with CompileCounter() as cc:
            jax.block_until_ready(call(0.01))  # new values, same shapes and dtypes
        assert fn._cache_size() == size
        assert cc.count == 0


# ----------------------------------------------------------------------------- error paths


def test_markov_errors(rng):
    A, B, C, D = random_stable_system(rng, 2, 1, 1)
    g = jh.StateSpace(A, B, C, D)
    for bad in (0, -3, 2.0, True, "5"):
        with pytest.raises(ValueError, match="N must be an integer"):
            jh.markov(g, bad)
    with pytest.raises(jh.SampleTimeError, match="sys must be a discrete-time"):
        jh.markov(jh.StateSpace(A, B, C, D, dt=None), 5)
    with pytest.raises(ValueError, match="N must be an integer"):
        jh.lifted_matrix(g, 0)
    with pytest.raises(ValueError, match="N must be an integer"):
        jh.lifted_matrix(rng.standard_normal((3, 1, 1)), 1.5)


def test_toeplitz_errors(rng):
    h = rng.standard_normal((5, 2, 3))
    with pytest.raises(jh.ShapeError, match="h must have shape"):
        jh.toeplitz_matvec(h[:, 0], rng.standard_normal((3, 8)))
    with pytest.raises(jh.ShapeError, match="h must have shape"):
        jh.toeplitz_rmatvec(h[0], rng.standard_normal((2, 8)))
    with pytest.raises(jh.ShapeError, match="sys_or_markov must have shape"):
        jh.lifted_matrix(h[0], 4)
    with pytest.raises(jh.ShapeError, match="u must have 3 input channels"):
        jh.toeplitz_matvec(h, rng.standard_normal((2, 8)))
    with pytest.raises(jh.ShapeError, match="u must have shape"):
        jh.toeplitz_matvec(h, rng.standard_normal(8))
    with pytest.raises(jh.ShapeError, match="y must have 2 output channels"):
        jh.toeplitz_rmatvec(h, rng.standard_normal((3, 8)))
    with pytest.raises(ValueError, match="method must be one of"):
        jh.toeplitz_matvec(h, rng.standard_normal((3, 8)), method="direct")
    with pytest.raises(ValueError, match="method must be one of"):
        jh.toeplitz_rmatvec(h, rng.standard_normal((2, 8)), method="scan")
    bad_h = h.copy()
    bad_h[2, 1, 1] = np.nan
    with pytest.raises(jh.NonFiniteError, match="h must be finite"):
        jh.toeplitz_matvec(bad_h, rng.standard_normal((3, 8)))
    with pytest.raises(jh.NonFiniteError, match="sys_or_markov must be finite"):
        jh.lifted_matrix(bad_h, 4)
    bad_u = rng.standard_normal((3, 8))
    bad_u[0, 3] = np.inf
    with pytest.raises(jh.NonFiniteError, match="u must be finite"):
        jh.toeplitz_matvec(h, bad_u)
    with pytest.raises(jh.NonFiniteError, match="y must be finite"):
        jh.toeplitz_rmatvec(h, np.full((2, 8), -np.inf))


@pytest.mark.parametrize("fn", ["toeplitz_matvec", "toeplitz_rmatvec"])
def test_toeplitz_batch_mismatch_is_shape_error(rng, fn):
    # batch dims (2,) of h and (3,) of the signal do not broadcast: a ShapeError at the boundary
    # naming the batch dimensions, not an einsum error from inside the kernel
    h = rng.standard_normal((2, 5, 2, 2))
    with pytest.raises(jh.ShapeError, match="batch"):
        getattr(jh, fn)(h, rng.standard_normal((3, 2, 8)))
