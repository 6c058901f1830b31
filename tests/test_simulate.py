"""Exact simulation ``jh.simulate`` by every method, batching, gradients, c2d and errors.

References (independent of jaxhinf): ``scipy.signal.dlsim`` (``dlsim_reference``), the plain
numpy state recursion ``simulate_numpy`` and the dense lifted matrix built by
``scipy.linalg.toeplitz`` from numpy Markov parameters (``lifted_dense_scipy``), all float64.

Tolerances (max-norm relative error ``rel_err``):

* ``RTOL = 1e-10`` in float64 for every method. All methods are exact algorithms; what is left is
  rounding, about ``eps * (number of accumulated terms) * (growth of the Markov parameters)``.
  With poles at |z| = 0.999 and zeta = 1e-3 the impulse response hardly decays over N = 600, so
  FFT/lifted sums of ~N terms of O(1) size give errors of ~1e-13; 1e-10 leaves margin while
  still catching any indexing, transposition or off-by-one error (which are O(1)).
* ``RTOL32 = 1e-4`` in float32 (eps = 6e-8): the same accumulation for well-damped systems and
  N = 300 stays ~1e-6; 1e-4 is what the design documents for float32 Monte Carlo runs.
* Gradients: central differences with step 1e-6 on the float64 numpy reference have truncation
  error ~h^2 = 1e-12 and rounding error ~eps*|f|/h ~ 1e-10 |f|; ``GRAD_RTOL = 1e-6`` (norm-wise)
  is far above both.
* c2d against ``scipy.signal.cont2discrete``: both are matrix exponentials accurate to ~1e-15
  for ||A dt|| ~ 1; 1e-12.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _reference import (
    CompileCounter,
    as_decimal,
    c2d_zoh_scipy,
    dlsim_reference,
    lifted_dense_scipy,
    markov_numpy,
    non_normal_system,
    random_stable_continuous,
    random_stable_system,
    rel_err,
    simulate_decimal,
    simulate_numpy,
)
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxhinf as jh
from jaxhinf import kernels

RTOL = 1e-10
RTOL32 = 1e-4
GRAD_RTOL = 1e-6
# "auto" only dispatches to one of the four (test_simulate_auto and the property test cover it).
METHODS = ["scan", "lifted", "fft", "dense"]


def _dense_reference(A, B, C, D, u):
    """y = T u with T the dense lifted matrix of the numpy Markov parameters (zero state)."""
    q, N = u.shape
    T = lifted_dense_scipy(markov_numpy(A, B, C, D, N), N)
    return (T @ u.reshape(q * N)).reshape(C.shape[0], N)


def _norm_rel(a, b) -> float:
    a, b = np.asarray(a).ravel(), np.asarray(b).ravel()
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


# ------------------------------------------------------------------ accuracy of every method

# (n, p, q, N, options of random_stable_system); every N is prime, so it is not a multiple of
# any lifted block length other than N itself.
CASES = [
    (1, 1, 1, 601, {"radius": (0.99, 0.999)}),
    (8, 3, 2, 401, {"lightly_damped": 2, "zeta": 1e-3}),
    (12, 1, 3, 331, {"lightly_damped": 3, "near_unit": 1}),
    (40, 6, 6, 211, {"lightly_damped": 4, "zeta": 1e-3}),
]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", CASES, ids=[f"n{c[0]}-{c[1]}x{c[2]}-N{c[3]}" for c in CASES])
def test_simulate_matches_dlsim_and_dense(rng, method, case):
    n, p, q, N, opts = case
    A, B, C, D = random_stable_system(rng, n, p, q, **opts)
    u = rng.standard_normal((q, N))
    y = jh.simulate(jh.StateSpace(A, B, C, D), u, method=method)
    assert y.shape == (p, N)
    assert y.dtype == jnp.float64
    assert rel_err(y, dlsim_reference(A, B, C, D, u)) <= RTOL
    assert rel_err(y, _dense_reference(A, B, C, D, u)) <= RTOL


@pytest.mark.parametrize("N", [53, 331])  # auto picks "dense" for short records, else another
def test_simulate_auto(rng, N):
    A, B, C, D = random_stable_system(rng, 7, 2, 3, lightly_damped=2, near_unit=1)
    u = rng.standard_normal((3, N))
    y = jh.simulate(jh.StateSpace(A, B, C, D), u)  # method="auto" is the default
    assert rel_err(y, dlsim_reference(A, B, C, D, u)) <= RTOL
    assert rel_err(y, _dense_reference(A, B, C, D, u)) <= RTOL


X0_CASES = [
    (7, 2, 3, 307, {"lightly_damped": 2, "near_unit": 1}),
    (30, 5, 4, 401, {"lightly_damped": 3, "zeta": 1e-3}),
]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", X0_CASES, ids=[f"n{c[0]}-N{c[3]}" for c in X0_CASES])
def test_simulate_initial_state(rng, method, case):
    n, p, q, N, opts = case
    A, B, C, D = random_stable_system(rng, n, p, q, **opts)
    u = rng.standard_normal((q, N))
    x0 = 3.0 * rng.standard_normal(n)
    y = jh.simulate(jh.StateSpace(A, B, C, D), u, x0=x0, method=method)
    assert rel_err(y, dlsim_reference(A, B, C, D, u, x0)) <= RTOL
    # the free response alone (u = 0) is C A^k x0
    y0 = jh.simulate(jh.StateSpace(A, B, C, D), np.zeros((q, N)), x0=x0, method=method)
    assert rel_err(y0, simulate_numpy(A, B, C, D, np.zeros((q, N)), x0)) <= RTOL


@pytest.mark.parametrize("block_length", [1, 7, 211, 250])
def test_lifted_block_length(rng, block_length):
    A, B, C, D = random_stable_system(rng, 9, 3, 2, lightly_damped=2, near_unit=1)
    N = 211  # block_length 1, 7 (211 = 30*7 + 1), N, > N
    u = rng.standard_normal((2, N))
    x0 = rng.standard_normal(9)
    y = jh.simulate(jh.StateSpace(A, B, C, D), u, x0=x0, method="lifted", block_length=block_length)
    assert rel_err(y, dlsim_reference(A, B, C, D, u, x0)) <= RTOL


def test_default_block_length_shrinks_with_channels():
    from jaxhinf.kernels import default_block_length

    # SISO: 4 n within [32, 128]; MIMO: 4 n / sqrt(p q), so the Toeplitz term p q L stays small
    assert [default_block_length(16384, n) for n in (2, 8, 16, 32, 64)] == [32, 32, 64, 128, 128]
    assert default_block_length(16384, 16, 2, 2) == 32
    assert default_block_length(16384, 32, 2, 2) == 64
    assert default_block_length(16384, 24, 3, 3) == 32
    assert default_block_length(16384, 64, 1, 4) == 128
    assert default_block_length(20, 16, 1, 1) == 20  # never longer than the signal
    assert default_block_length(0, 4) == 1


@pytest.mark.parametrize("method", METHODS)
def test_kernel_writes_into_a_donated_input(rng, method):
    # docs/concepts/systems.rst promises this for p = q: y takes u's buffer. 3x3 of order 24 with
    # N = 100 also covers the MIMO default block (32 samples) and its partial last block, which
    # the lifted recursion pads and cuts.
    from functools import partial

    from jaxhinf import kernels

    A, B, C, D = random_stable_system(rng, 24, 3, 3, lightly_damped=2, near_unit=1)
    u_np = rng.standard_normal((4, 3, 100))
    x0 = rng.standard_normal(24)
    sim = jax.jit(partial(kernels.simulate, A, B, C, D, x0=x0, method=method), donate_argnums=0)
    u = jnp.asarray(u_np)
    ptr = u.unsafe_buffer_pointer()
    y = sim(u)
    assert u.is_deleted() and y.unsafe_buffer_pointer() == ptr
    for k in range(4):
        assert rel_err(y[k], dlsim_reference(A, B, C, D, u_np[k], x0)) <= RTOL


@pytest.mark.parametrize("method", METHODS)
def test_zero_feedthrough(rng, method):
    A, B, C, _ = random_stable_system(rng, 5, 3, 2, lightly_damped=1)
    D = np.zeros((3, 2))
    u = rng.standard_normal((2, 157))
    y = np.asarray(jh.simulate(jh.StateSpace(A, B, C, D), u, method=method))
    # strictly proper: y_0 = 0 (to rounding: the FFT path spreads eps-sized errors)
    assert np.max(np.abs(y[:, 0])) <= RTOL * np.max(np.abs(y))
    assert rel_err(y, dlsim_reference(A, B, C, D, u)) <= RTOL


@pytest.mark.parametrize("method", METHODS)
def test_static_gain(rng, method):
    N = 97
    D = rng.standard_normal((3, 2))
    sys = jh.StateSpace(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((3, 0)), D)
    u = rng.standard_normal((2, N))
    y = jh.simulate(sys, u, method=method)
    assert y.shape == (3, N)
    assert rel_err(y, D @ u) <= RTOL
    y = jh.simulate(sys, u, x0=np.zeros(0), method=method)
    assert rel_err(y, D @ u) <= RTOL


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("N", [1, 5])
def test_first_order_short_records(rng, method, N):
    A, B, C, D = random_stable_system(rng, 1, 2, 2)
    u = rng.standard_normal((2, N))
    x0 = rng.standard_normal(1)
    y = jh.simulate(jh.StateSpace(A, B, C, D), u, x0=x0, method=method)
    assert rel_err(y, simulate_numpy(A, B, C, D, u, x0)) <= RTOL


def test_simulate_accepts_tuple(rng):
    A, B, C, D = random_stable_system(rng, 4, 2, 2)
    u = rng.standard_normal((2, 50))
    assert rel_err(jh.simulate((A, B, C, D), u), dlsim_reference(A, B, C, D, u)) <= RTOL


@pytest.mark.parametrize("method", METHODS)
def test_float32(rng, method):
    A, B, C, D = random_stable_system(rng, 6, 2, 3, radius=(0.2, 0.9))
    u = rng.standard_normal((3, 307))
    x0 = rng.standard_normal(6)
    sys32 = jh.StateSpace(*(X.astype(np.float32) for X in (A, B, C, D)))
    y = jh.simulate(sys32, u.astype(np.float32), x0=x0.astype(np.float32), method=method)
    assert y.dtype == jnp.float32
    # reference: float64 recursion on the float32-rounded data
    A32, B32, C32, D32 = (X.astype(np.float32).astype(float) for X in (A, B, C, D))
    ref = simulate_numpy(
        A32, B32, C32, D32, u.astype(np.float32).astype(float), x0.astype(np.float32).astype(float)
    )
    err = rel_err(y, ref)
    assert err <= RTOL32
    assert err > 0  # it really ran in float32


# -------------------------------------------------------------------------------- batching


def _systems(rng, k, n, p, q, **opts):
    mats = [random_stable_system(rng, n, p, q, **opts) for _ in range(k)]
    return [np.stack(m) for m in zip(*mats)]


@pytest.mark.parametrize("method", METHODS)
def test_signal_batch(rng, method):
    A, B, C, D = random_stable_system(rng, 5, 2, 3, lightly_damped=1)
    u = rng.standard_normal((3, 2, 3, 131))
    y = np.asarray(jh.simulate(jh.StateSpace(A, B, C, D), u, method=method))
    assert y.shape == (3, 2, 2, 131)
    for i in range(3):
        for j in range(2):
            assert rel_err(y[i, j], dlsim_reference(A, B, C, D, u[i, j])) <= RTOL
    # a batch of initial states (2, n) broadcast against the signal batch (3, 2)
    X0 = rng.standard_normal((2, 5))
    y = np.asarray(jh.simulate(jh.StateSpace(A, B, C, D), u, x0=X0, method=method))
    assert y.shape == (3, 2, 2, 131)
    for i in range(3):
        for j in range(2):
            assert rel_err(y[i, j], dlsim_reference(A, B, C, D, u[i, j], X0[j])) <= RTOL


@pytest.mark.parametrize("method", METHODS)
def test_system_batch_and_broadcast(rng, method):
    A, B, C, D = _systems(rng, 4, 4, 2, 2, lightly_damped=1)
    N = 101
    # systems batched (4,) in A and C, shared B and D; signals (3, 1) and initial states (3, 1)
    # broadcast against them -> (3, 4)
    sysb = jh.StateSpace(A, B[0], C, D[0])
    U = rng.standard_normal((3, 1, 2, N))
    X0 = rng.standard_normal((3, 1, 4))
    y = np.asarray(jh.simulate(sysb, U, x0=X0, method=method))
    assert y.shape == (3, 4, 2, N)
    for i in range(3):
        for k in range(4):
            ref = dlsim_reference(A[k], B[0], C[k], D[0], U[i, 0], X0[i, 0])
            assert rel_err(y[i, k], ref) <= RTOL


@pytest.mark.parametrize("method", METHODS)
def test_vmap_over_signals_equals_loop(rng, method):
    A, B, C, D = random_stable_system(rng, 6, 2, 2, near_unit=1)
    sys = jh.StateSpace(A, B, C, D)
    U = rng.standard_normal((4, 2, 90))
    X0 = rng.standard_normal((4, 6))
    y = np.asarray(
        jax.jit(jax.vmap(lambda u, x0: jh.simulate(sys, u, x0=x0, method=method)))(U, X0)
    )
    for k in range(4):
        loop = np.asarray(jh.simulate(sys, U[k], x0=X0[k], method=method))
        assert rel_err(y[k], loop) <= RTOL
        assert rel_err(y[k], dlsim_reference(A, B, C, D, U[k], X0[k])) <= RTOL


@pytest.mark.parametrize("method", METHODS)
def test_vmap_over_systems_equals_loop(rng, method):
    A, B, C, D = _systems(rng, 3, 5, 2, 3, lightly_damped=1)
    u = rng.standard_normal((3, 80))
    refs = [dlsim_reference(A[k], B[k], C[k], D[k], u) for k in range(3)]
    # a StateSpace pytree mapped over its leaves
    y1 = np.asarray(jax.vmap(lambda S: jh.simulate(S, u, method=method))(jh.StateSpace(A, B, C, D)))

    # a system rebuilt from mapped matrices inside the function, C shared (in_axes None)
    def build(Ak, Bk, Dk):
        return jh.simulate(jh.StateSpace.tree_unflatten(1.0, (Ak, Bk, C[0], Dk)), u, method=method)

    y2 = np.asarray(jax.vmap(build)(A, B, D)) if method == "lifted" else None
    for k in range(3):  # a loop over the systems, with the independent reference
        assert rel_err(y1[k], refs[k]) <= RTOL
        if y2 is not None:
            assert rel_err(y2[k], dlsim_reference(A[k], B[k], C[0], D[k], u)) <= RTOL


# ------------------------------------------------------------------------------- gradients


def _fd_grad(f, x, step=1e-6):
    """Central differences of a numpy scalar function, entry by entry."""
    x = np.array(x, float)
    g = np.empty_like(x)
    for idx in np.ndindex(x.shape):
        e = np.zeros_like(x)
        e[idx] = step
        g[idx] = (f(x + e) - f(x - e)) / (2 * step)
    return g


@pytest.mark.parametrize("method", ["scan", "lifted", "fft"])
def test_grad_matches_finite_differences(rng, method):
    A, B, C, D = random_stable_system(rng, 3, 2, 2, radius=(0.3, 0.85))
    u = rng.standard_normal((2, 40))
    x0 = rng.standard_normal(3)
    args = [A, B, C, D, u, x0]

    def f_jax(A, B, C, D, u, x0):
        y = jh.simulate(jh.StateSpace(A, B, C, D), u, x0=x0, method=method, block_length=None)
        return jnp.sum(y**2)

    def f_np(*a):
        return float(np.sum(simulate_numpy(*a) ** 2))

    grads = jax.grad(f_jax, argnums=tuple(range(6)))(*(jnp.asarray(a) for a in args))
    for i, name in enumerate(["A", "B", "C", "D", "u", "x0"]):

        def fi(x, i=i):
            return f_np(*(x if j == i else a for j, a in enumerate(args)))

        fd = _fd_grad(fi, args[i])
        assert _norm_rel(grads[i], fd) <= GRAD_RTOL, name


@pytest.mark.parametrize("n_samples", [1000, 70_000])  # below and above the device-side check
def test_jit_grad_with_a_closed_over_input(rng, n_samples):
    """``jit(grad(loss))`` through ``jh.simulate`` with the input closed over (a concrete array
    inside the trace): equal to the un-jitted gradient and to central differences of a numpy
    simulation; a NaN in the closed-over input is still reported."""
    A, B, C, D = random_stable_system(rng, 2, 1, 1, radius=(0.3, 0.8))
    u = jnp.asarray(rng.standard_normal((1, n_samples)))

    def loss(a):
        sys = jh.StateSpace(jnp.asarray(A).at[0, 0].add(a), B, C, D)
        return jnp.sum(jh.simulate(sys, u) ** 2) / n_samples

    g_jit = float(jax.jit(jax.grad(loss))(0.0))
    assert g_jit == pytest.approx(float(jax.grad(loss)(0.0)), rel=1e-12)

    def f_np(a):
        Aa = A.copy()
        Aa[0, 0] += a
        return float(np.sum(simulate_numpy(Aa, B, C, D, np.asarray(u)) ** 2) / n_samples)

    step = 1e-6
    assert g_jit == pytest.approx((f_np(step) - f_np(-step)) / (2 * step), rel=1e-5)

    bad = u.at[0, n_samples // 2].set(jnp.nan)
    with pytest.raises(jh.NonFiniteError, match="u must be finite"):
        jax.jit(jax.grad(lambda a: jnp.sum(jh.simulate(jh.StateSpace(A * (1 + a), B, C, D),
                                                       bad))))(0.0)  # fmt: skip


def test_grad_through_c2d(rng):
    Ac, Bc, Cc, Dc = random_stable_continuous(rng, 3, 2, 1)
    u = rng.standard_normal((1, 50))
    dt = 0.1

    def f_jax(Ac):
        sysd = jh.c2d(jh.StateSpace(Ac, Bc, Cc, Dc, dt=None), dt)
        return jnp.sum(jh.simulate(sysd, u, method="scan") ** 2)

    def f_np(Ac):
        Ad, Bd, Cd, Dd = c2d_zoh_scipy(Ac, Bc, Cc, Dc, dt)
        return float(np.sum(simulate_numpy(Ad, Bd, Cd, Dd, u) ** 2))

    g = jax.grad(f_jax)(jnp.asarray(Ac))
    assert _norm_rel(g, _fd_grad(f_np, Ac)) <= GRAD_RTOL


@pytest.mark.parametrize("n, p, q, dt", [(1, 1, 1, 0.01), (8, 3, 2, 0.5)])
def test_c2d_matches_scipy(rng, n, p, q, dt):
    Ac, Bc, Cc, Dc = random_stable_continuous(rng, n, p, q)
    sysd = jh.c2d(jh.StateSpace(Ac, Bc, Cc, Dc, dt=None), dt)
    Ad, Bd, Cd, Dd = c2d_zoh_scipy(Ac, Bc, Cc, Dc, dt)
    assert sysd.dt == dt
    assert rel_err(sysd.A, Ad) <= 1e-12
    assert rel_err(sysd.B, Bd) <= 1e-12
    np.testing.assert_array_equal(np.asarray(sysd.C), Cd)
    np.testing.assert_array_equal(np.asarray(sysd.D), Dd)


def test_c2d_batched(rng):
    mats = [random_stable_continuous(rng, 3, 1, 2) for _ in range(3)]
    Ac = np.stack([m[0] for m in mats])
    Bc = mats[0][1]
    sysd = jh.c2d(jh.StateSpace(Ac, Bc, mats[0][2], mats[0][3], dt=None), 0.2)
    for k in range(3):
        Ad, Bd, _, _ = c2d_zoh_scipy(Ac[k], Bc, mats[0][2], mats[0][3], 0.2)
        assert rel_err(sysd.A[k], Ad) <= 1e-12
        assert rel_err(sysd.B[k], Bd) <= 1e-12


def test_c2d_errors(rng):
    A, B, C, D = random_stable_continuous(rng, 2, 1, 1)
    with pytest.raises(jh.SampleTimeError, match="c2d needs a continuous-time system"):
        jh.c2d(jh.StateSpace(A, B, C, D, dt=0.1), 0.1)
    with pytest.raises(jh.SampleTimeError, match="dt must be a positive"):
        jh.c2d(jh.StateSpace(A, B, C, D, dt=None), -0.1)
    with pytest.raises(jh.SampleTimeError, match="c2d needs a sample time"):
        jh.c2d(jh.StateSpace(A, B, C, D, dt=None), None)


# --------------------------------------------------------------------------- recompilation


@pytest.mark.parametrize("method", [*METHODS, "auto"])
@pytest.mark.parametrize("with_x0", [False, True])
def test_no_recompilation(rng, method, with_x0):
    A, B, C, D = random_stable_system(rng, 4, 2, 3)
    u = rng.standard_normal((3, 149))
    x0 = rng.standard_normal(4) if with_x0 else None

    def call(s):
        sys = jh.StateSpace(A + s * 0.01, B - s, C, D)
        return jax.block_until_ready(
            jh.simulate(sys, u + s, x0=None if x0 is None else x0 + s, method=method)
        )

    call(0.0)
    size = kernels.simulate._cache_size()
    with CompileCounter() as cc:
        call(1.0)  # new values, same shapes and dtypes
    assert kernels.simulate._cache_size() == size
    assert cc.count == 0


def test_compile_counter_sees_compilations(rng):
    # guards the counter used above: a shape used nowhere else must compile
    A, B, C, D = random_stable_system(rng, 2, 1, 1)
    with CompileCounter() as cc:
        jax.block_until_ready(jh.simulate(jh.StateSpace(A, B, C, D), np.ones((1, 1009))))
    assert cc.count >= 1


# ----------------------------------------------------------------------------- error paths


@pytest.fixture
def sys3(rng):
    return jh.StateSpace(*random_stable_system(rng, 3, 2, 2))


def test_error_u_shape(sys3):
    with pytest.raises(jh.ShapeError, match="u must have 2 input channels"):
        jh.simulate(sys3, np.ones((3, 10)))
    with pytest.raises(jh.ShapeError, match=r"u must have shape \(\.\.\., input, N\)"):
        jh.simulate(sys3, np.ones(10))
    with pytest.raises(jh.ShapeError, match=r"u must have at least one sample \(N >= 1\)"):
        jh.simulate(sys3, np.ones((2, 0)))


def test_error_x0_shape(sys3):
    with pytest.raises(jh.ShapeError, match="x0 must have shape"):
        jh.simulate(sys3, np.ones((2, 10)), x0=np.ones(2))
    with pytest.raises(jh.ShapeError, match="x0 must have shape"):
        jh.simulate(sys3, np.ones((2, 10)), x0=1.0)


def test_error_non_finite(rng, sys3):
    u = np.ones((2, 10))
    u[1, 4] = np.nan
    with pytest.raises(jh.NonFiniteError, match="u must be finite"):
        jh.simulate(sys3, u)
    with pytest.raises(jh.NonFiniteError, match="x0 must be finite"):
        jh.simulate(sys3, np.ones((2, 10)), x0=np.array([0.0, np.inf, 0.0]))
    A, B, C, D = random_stable_system(rng, 3, 2, 2)
    for name in "ABCD":
        mats = {"A": A.copy(), "B": B.copy(), "C": C.copy(), "D": D.copy()}
        mats[name][0, 0] = np.inf
        with pytest.raises(jh.NonFiniteError, match=f"{name} must be finite"):
            jh.simulate(jh.StateSpace(*mats.values()), np.ones((2, 10)))
        with pytest.raises(jh.NonFiniteError, match=f"{name} must be finite"):
            jh.simulate(tuple(mats.values()), np.ones((2, 10)))


def test_error_non_finite_unchecked_system(rng):
    # A system built without the constructor's checks (tree_unflatten, as c2d and the
    # interconnections do) must still be checked by simulate: NaN in, NaN out is a silent failure.
    A, B, C, D = random_stable_system(rng, 3, 2, 2)
    A[1, 1] = np.nan
    bad = jh.StateSpace.tree_unflatten(1.0, tuple(jnp.asarray(X) for X in (A, B, C, D)))
    with pytest.raises(jh.NonFiniteError, match="A must be finite"):
        jh.simulate(bad, np.ones((2, 10)))


def test_error_continuous_system(rng):
    A, B, C, D = random_stable_system(rng, 2, 1, 1)
    csys = jh.StateSpace(A, B, C, D, dt=None)
    with pytest.raises(jh.SampleTimeError, match="sys must be a discrete-time system"):
        jh.simulate(csys, np.ones((1, 5)))
    with pytest.raises(jh.SampleTimeError, match="sys must be a discrete-time system"):
        jh.markov(csys, 5)
    with pytest.raises(jh.SampleTimeError, match="sys must be a discrete-time system"):
        jh.lifted_matrix(csys, 5)


def test_error_method(sys3):
    with pytest.raises(ValueError, match="method must be one of"):
        jh.simulate(sys3, np.ones((2, 10)), method="euler")
    with pytest.raises(ValueError, match="method"):
        kernels.simulate(sys3.A, sys3.B, sys3.C, sys3.D, jnp.ones((2, 10)), method="euler")


@pytest.mark.parametrize("bad", [0, -1, 2.5, True])
def test_error_block_length(sys3, bad):
    with pytest.raises(ValueError, match="block_length must be an integer"):
        jh.simulate(sys3, np.ones((2, 10)), method="lifted", block_length=bad)


def test_error_batch_mismatch(rng):
    A, B, C, D = _systems(rng, 4, 3, 2, 2)
    sysb = jh.StateSpace(A, B, C, D)
    with pytest.raises(jh.ShapeError, match="batch dimensions do not broadcast"):
        jh.simulate(sysb, np.ones((3, 2, 10)))
    sys1 = jh.StateSpace(A[0], B[0], C[0], D[0])
    with pytest.raises(jh.ShapeError, match=r"batch dimensions do not broadcast.*x0"):
        jh.simulate(sys1, np.ones((3, 2, 10)), x0=np.ones((2, 3)))


# --------------------------------------------------------------------- property-based check


@settings(max_examples=3, deadline=None, database=None)
@given(
    n=st.integers(0, 6),
    p=st.integers(1, 3),
    q=st.integers(1, 3),
    N=st.integers(1, 50),
    seed=st.integers(0, 2**31 - 1),
    light=st.booleans(),
)
def test_property_methods_agree_and_adjoint(n, p, q, N, seed, light):
    rng = np.random.default_rng(seed)
    A, B, C, D = random_stable_system(rng, n, p, q, lightly_damped=int(light), near_unit=int(light))
    u = rng.standard_normal((q, N))
    x0 = rng.standard_normal(n)
    sys = jh.StateSpace(A, B, C, D)
    ref = simulate_numpy(A, B, C, D, u, x0)
    for method in [*METHODS, "auto"]:
        assert rel_err(jh.simulate(sys, u, x0=x0, method=method), ref) <= RTOL, method
    # toeplitz_rmatvec is the adjoint of toeplitz_matvec: <T u, y> = <u, T^T y>
    h = markov_numpy(A, B, C, D, N)
    y = rng.standard_normal((p, N))
    Tu = np.asarray(jh.toeplitz_matvec(h, u))
    Tty = np.asarray(jh.toeplitz_rmatvec(h, y))
    lhs, rhs = np.sum(Tu * y), np.sum(u * Tty)
    scale = np.linalg.norm(Tu) * np.linalg.norm(y) + np.linalg.norm(u) * np.linalg.norm(Tty)
    assert abs(lhs - rhs) <= 1e-12 * scale
    # and both equal the dense lifted matrix
    T = lifted_dense_scipy(h, N)
    assert rel_err(Tu, (T @ u.reshape(-1)).reshape(p, N)) <= RTOL


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("with_x0", [False, True])
def test_every_method_is_as_accurate_as_the_recursion_on_non_normal_systems(method, seed, with_x0):
    """13 states, poles of radius up to 0.999, eigenvector condition ~4e3, against a 50-digit
    recursion: every method within 1e-10 relative (the reused powers of the lifted, FFT and
    dense paths lost 2e-9 to 3e-8 here when rounded the ordinary way)."""
    rng = np.random.default_rng(seed)
    A, B, C, D = non_normal_system(rng)
    assert np.linalg.cond(np.linalg.eig(A)[1]) > 1e3
    u = rng.standard_normal((2, 256))
    x0 = rng.standard_normal(13) if with_x0 else None
    ref = simulate_decimal(A, B, C, D, u, x0)
    y = np.asarray(jh.simulate(jh.StateSpace(A, B, C, D), u, x0, method=method))
    assert float(np.max(np.abs(y - ref)) / np.max(np.abs(ref))) < 1e-10


@pytest.mark.parametrize("seed", [0, 1])
def test_markov_parameters_of_non_normal_systems_are_correctly_rounded(seed):
    import decimal

    rng = np.random.default_rng(seed)
    A, B, C, D = non_normal_system(rng)
    h = np.asarray(jh.markov(jh.StateSpace(A, B, C, D), 1000))
    with decimal.localcontext() as ctx:  # 50 digits, the same on every platform
        ctx.prec = 50
        Ad, Bd, Cd = (as_decimal(M) for M in (A, B, C))
        G, ref = Bd, [as_decimal(D)]
        for _ in range(999):
            ref.append(Cd @ G)
            G = Ad @ G
        ref = np.stack(ref).astype(float)
    assert float(np.max(np.abs(h - ref)) / np.max(np.abs(ref))) < 1e-13


def test_double_double_products_are_exact_beyond_float64():
    """The error-free transformations survive XLA's compilation (no reassociation, no lost
    low parts): a product with heavy cancellation, against 50-digit decimal arithmetic."""
    import decimal

    from jaxhinf.kernels import _dd

    rng = np.random.default_rng(3)
    X = rng.standard_normal((5, 40)) * np.logspace(0, 8, 40)
    Y = rng.standard_normal((40, 3))
    Y[-1] = -(X[:, :-1] @ Y[:-1])[0] / X[0, -1]  # row 0 of X @ Y cancels to rounding
    hi, lo = jax.jit(lambda a, b: _dd.matmul(_dd.dd(a), _dd.dd(b)))(X, Y)
    A = rng.standard_normal((6, 6)) / 3
    P37 = np.asarray(_dd.rounded(_dd.power(jnp.asarray(A), 37)))
    with decimal.localcontext() as ctx:
        ctx.prec = 50
        Xd, Yd = as_decimal(X), as_decimal(Y)
        err = as_decimal(hi) + as_decimal(lo) - Xd @ Yd
        scale = np.abs(Xd) @ np.abs(Yd)
        assert float(np.max(np.abs(err) / scale)) < 1e-18  # double-double, not float64 (1e-16)
        P, Ad = as_decimal(np.eye(6)), as_decimal(A)
        for _ in range(37):
            P = P @ Ad
        P = P.astype(float)
    assert float(np.max(np.abs(P37 - P)) / np.max(np.abs(P))) < 1e-15
