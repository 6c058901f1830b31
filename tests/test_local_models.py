"""Signals, ETFE/H1 and the local polynomial / rational models (issue 4).

References: numpy's FFT, a per-bin ``numpy.linalg.lstsq`` fit built equation by equation
(``_reference.lrm_numpy``), the true frequency response of the simulated system
(``jaxhinf.freqresp``, checked against scipy elsewhere), SLICOT for the H-infinity norm, and a
Monte Carlo over noise realizations for the statistical claims.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.io
from _reference import CompileCounter, lrm_numpy, random_stable_system

import jaxhinf as jh
from jaxhinf import kernels
from jaxhinf._local._models import from_variable

DATA = Path(__file__).parent / "data" / "exdata_ol.mat"


def _resonance(w0, zeta):
    """A lightly damped second-order resonance, ZOH-discretized at dt = 1."""
    csys = jh.StateSpace(
        [[0.0, 1.0], [-(w0**2), -2 * zeta * w0]], [[0.0], [w0**2]], [[1.0, 0.0]], [[0.0]], dt=None
    )
    return jh.c2d(csys, 1.0)


def _mimo_data(N=256, seed=0, n_states=4, key=1):
    rng = np.random.default_rng(seed)
    sys = jh.StateSpace(*random_stable_system(rng, n_states, 2, 2))
    ms = jh.multisine(N, np.arange(1, N // 2), n_inputs=2, key=jax.random.key(key))
    y = jh.simulate(sys, ms.u)  # one period from rest: a transient in every experiment
    w = 2 * np.pi * ms.bins / N
    return sys, jh.dft(ms.u, ms.bins), jh.dft(y, ms.bins), w


# --------------------------------------------------------------------------- signals


def test_dft_convention_matches_numpy_and_parseval(rng):
    x = rng.standard_normal((3, 2, 100))
    X = jh.dft(x)
    np.testing.assert_allclose(X, np.fft.fft(x, axis=-1) / 10.0, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(np.sum(abs(X) ** 2, -1), np.sum(x**2, -1), rtol=1e-12)
    np.testing.assert_allclose(jh.dft(x, [3, 7]), X[..., [3, 7]])


@pytest.mark.parametrize("phases", ["random", "schroeder"])
def test_multisine_spectrum_amplitude_and_rms(phases):
    N, bins = 200, np.arange(3, 40, 2)
    ms = jh.multisine(N, bins, amplitude=0.5, phases=phases, key=jax.random.key(3))
    assert ms.u.shape == (1, 1, N)
    X = np.asarray(jh.dft(ms.u))[0, 0]
    np.testing.assert_allclose(abs(X[bins]), 0.5 * np.sqrt(N) / 2, rtol=1e-12)
    others = np.setdiff1d(np.arange(1, N // 2), bins)
    assert np.max(abs(X[others])) < 1e-12
    np.testing.assert_allclose(ms.spectrum[0, 0], X[bins], atol=1e-12)
    # a cosine of amplitude a has power a^2 / 2
    np.testing.assert_allclose(np.mean(ms.u**2), bins.size * 0.25 / 2, rtol=1e-12)
    scaled = jh.multisine(N, bins, rms=2.0, phases=phases, n_periods=3, key=jax.random.key(3))
    assert scaled.u.shape == (1, 1, 3 * N)
    np.testing.assert_allclose(np.std(scaled.u), 2.0, rtol=1e-12)
    np.testing.assert_allclose(scaled.u[..., :N], scaled.u[..., N : 2 * N])


def test_schroeder_phases_lower_the_crest_factor():
    bins = np.arange(1, 200)
    crest = {}
    for phases in ("random", "schroeder"):
        u = jh.multisine(1024, bins, phases=phases, key=jax.random.key(0)).u[0, 0]
        crest[phases] = float(jnp.max(abs(u)) / jnp.std(u))
    assert crest["schroeder"] < 2.0 < crest["random"]


def test_mimo_designs_condition_the_input_matrix():
    bins = np.arange(1, 60)
    ortho = jh.multisine(128, bins, n_inputs=3, key=jax.random.key(0))
    assert ortho.u.shape == (3, 3, 128)
    S = np.moveaxis(np.asarray(ortho.spectrum), -1, 0)  # (K, E, q)
    # every line's input matrix is a scaled unitary matrix: condition number 1
    np.testing.assert_allclose(np.linalg.cond(S), 1.0, rtol=1e-10)
    zip_ = jh.multisine(128, bins, n_inputs=2, design="zippered", key=jax.random.key(0))
    X = np.asarray(jh.dft(zip_.u))[0]
    assert np.max(abs(X[0, bins[1::2]])) < 1e-12 and np.max(abs(X[1, bins[0::2]])) < 1e-12
    assert np.min(abs(X[0, bins[0::2]])) > 1.0
    ind = jh.multisine(
        128, bins, n_inputs=2, design="independent", n_experiments=4, key=jax.random.key(0)
    )
    assert ind.u.shape == (4, 2, 128)


def test_excited_bins_grids():
    np.testing.assert_array_equal(jh.excited_bins(100, 0.0, 0.5), np.arange(1, 8))  # rad/sample
    lin = jh.excited_bins(1000, 10.0, 100.0, dt=1e-3, n_lines=10)
    np.testing.assert_array_equal(lin, np.arange(10, 101, 10))
    log = jh.excited_bins(4000, 1.0, 1000.0, dt=1 / 4000, grid="log", n_lines=30)
    ratios = np.diff(np.log(log))
    assert log[0] == 1 and log[-1] == 1000 and np.ptp(ratios[-10:]) < 0.02


def test_split_periods_and_h1_noise_estimate(rng):
    P, N = 8, 64
    bins = np.arange(1, 32)
    ms = jh.multisine(N, bins, n_periods=P, key=jax.random.key(0))
    sys = jh.StateSpace([[0.7]], [[1.0]], [[1.0]], [[0.0]])
    sigma = 0.05
    y = jh.simulate(sys, ms.u) + sigma * rng.standard_normal((1, 1, P * N))
    U = jh.dft(jh.split_periods(ms.u, P)[:, 1:], bins)  # drop the transient period
    Y = jh.dft(jh.split_periods(y, P)[:, 1:], bins)
    assert U.shape == (1, P - 1, 1, bins.size)
    est = jh.h1(U, Y)
    # H1 of a periodic input is the mean over periods of Y / U ...
    np.testing.assert_allclose(
        est.frf[:, 0, 0], np.mean(Y[0, :, 0] / U[0, :, 0], axis=0), rtol=1e-12
    )
    # ... and its noise estimate the sample variance over periods
    np.testing.assert_allclose(
        est.noise_cov[:, 0, 0].real, np.var(np.asarray(Y[0, :, 0]), axis=0, ddof=1), rtol=1e-10
    )
    assert est.n_averages == P - 1
    np.testing.assert_allclose(np.mean(est.noise_cov[:, 0, 0].real), sigma**2, rtol=0.2)


def test_etfe_mimo_inverts_the_input_matrix():
    sys, U, Y, w = _mimo_data()
    G = np.asarray(jh.freqresp(sys, w))
    e = jh.etfe(U, Y)
    Umat = np.transpose(np.asarray(U), (2, 1, 0))  # (K, q, E): column e is experiment e
    direct = np.einsum("epk,keq->kpq", np.asarray(Y), np.linalg.inv(Umat))
    np.testing.assert_allclose(e.frf, direct, rtol=1e-9, atol=1e-12)
    # the transient leaks into the ETFE of a single period from rest
    assert np.median(abs(np.asarray(e.frf) - G) / abs(G)) > 1e-3
    assert e.noise_cov is None


# --------------------------------------------------------------------------- LRM / LPM


@pytest.mark.parametrize(
    "options",
    [
        dict(orders=(2, 2, 2)),  # 2x2 matrix denominator of degree 2: McMillan degree 4
        dict(orders=(4, 4, 4), denominator="scalar"),
        dict(orders=(2, 2, 2), sk_iterations=2),
    ],
    ids=["matrix", "scalar", "matrix-sk"],
)
def test_lrm_recovers_a_discrete_system_with_transient_exactly(options):
    sys, U, Y, w = _mimo_data()
    G = np.asarray(jh.freqresp(sys, w))
    m = jh.lrm(U, Y, 8, frequency=w, **options)
    scale = np.max(abs(G))
    assert np.max(abs(np.asarray(m.frf) - G)) / scale < 1e-8
    # between the bins, anywhere inside the validity range
    for frac in (-0.5, -0.21, 0.37, 0.5):
        wi = w + frac * (w[1] - w[0])
        Gi = np.asarray(jh.freqresp(sys, wi))
        assert np.max(abs(np.asarray(m.evaluate(wi[:, None])[:, 0]) - Gi)) / scale < 1e-6


@pytest.mark.slow
def test_sanathanan_koerner_lrm_is_insensitive_to_rounding():
    """Noisy data perturbed by 1e-12 relative in 10 random directions (one batched call): the
    SK-iterated local models and their peak agree with the unperturbed fit to 1e-8."""
    _, U, Y, w = _mimo_data(seed=3)
    rng = np.random.default_rng(5)
    Y = np.asarray(Y) + 1e-3 * np.max(abs(np.asarray(Y))) * (
        rng.standard_normal(Y.shape) + 1j * rng.standard_normal(Y.shape)
    )
    U = np.asarray(U)

    def pert(X):
        e = rng.standard_normal((10, *X.shape)) + 1j * rng.standard_normal((10, *X.shape))
        return np.concatenate([X[None], X[None] * (1 + 1e-12 * e)])

    m = jh.lrm(pert(U), pert(Y), 8, (2, 2, 2), frequency=w, sk_iterations=3)
    frf = np.asarray(m.frf)
    assert np.max(abs(frf[1:] - frf[:1])) < 1e-8 * np.max(abs(frf[0]))
    peak = np.asarray(jh.hinf_from_local_models(m).gamma)
    np.testing.assert_allclose(peak[1:], peak[0], rtol=1e-8)


def test_linear_variable_is_an_approximation_that_improves_with_order():
    sys, U, Y, w = _mimo_data()
    G = np.asarray(jh.freqresp(sys, w))
    err = [
        np.max(abs(np.asarray(jh.lrm(U, Y, 8, (o, o, o), variable="linear", frequency=w).frf) - G))
        for o in (1, 3)
    ]
    assert err[1] < 1e-3 * err[0]


def test_lpm_error_decreases_with_order():
    sys = jh.StateSpace([[0.6]], [[1.0]], [[1.0]], [[0.0]])
    N = 512
    ms = jh.multisine(N, np.arange(1, N // 2), key=jax.random.key(0))
    U, Y = jh.dft(ms.u, ms.bins), jh.dft(jh.simulate(sys, ms.u), ms.bins)
    w = 2 * np.pi * ms.bins / N
    G = np.asarray(jh.freqresp(sys, w))[:, 0, 0]
    err = []
    for order in (0, 2, 6):
        m = jh.lpm(U, Y, 8, order, frequency=w)
        err.append(np.median(abs(np.asarray(m.frf[:, 0, 0]) - G) / abs(G)))
    # the local polynomial residual is O(delta^{R+1}) (even and odd orders pair up on a
    # symmetric window), so every two orders gain several decades
    assert err[1] < 1e-2 * err[0] and err[2] < 1e-3 * err[1]


def test_the_transient_term_removes_the_leakage():
    sys = jh.StateSpace([[0.9]], [[1.0]], [[0.1]], [[0.0]])
    N = 256
    ms = jh.multisine(N, np.arange(1, N // 2), n_periods=2, key=jax.random.key(0))
    y = jh.simulate(sys, ms.u)
    bins, w = ms.bins, 2 * np.pi * ms.bins / N
    G = np.asarray(jh.freqresp(sys, w))[:, 0, 0]

    def err(m):
        return np.median(abs(np.asarray(m.frf[:, 0, 0]) - G) / abs(G))

    first = (jh.dft(ms.u[..., :N], bins), jh.dft(y[..., :N], bins))  # from rest: transient
    steady = (jh.dft(ms.u[..., N:], bins), jh.dft(y[..., N:], bins))  # periodic steady state
    leak = np.median(abs(np.asarray(jh.etfe(*first).frf[:, 0, 0]) - G) / abs(G))
    assert leak > 1e-2
    assert err(jh.lrm(*first, 4, (1, 1, 1), frequency=w, transient=False)) > 0.3 * leak
    assert err(jh.lrm(*first, 4, (1, 1, 1), frequency=w)) < 1e-12
    # in steady state the transient term is not needed
    assert err(jh.lrm(*steady, 4, (1, 1, 1), frequency=w, transient=False)) < 1e-12


@pytest.mark.parametrize(
    "orders, denominator, variable",
    [
        ((2, 0, 2), "matrix", "bilinear"),
        ((2, 2, 1), "matrix", "linear"),
        ((2, 2, 2), "scalar", "bilinear"),
    ],
)
def test_local_fit_matches_a_per_bin_numpy_lstsq(rng, orders, denominator, variable):
    E, q, p, K = 2, 2, 2, 40
    U = rng.standard_normal((E, q, K)) + 1j * rng.standard_normal((E, q, K))
    Y = rng.standard_normal((E, p, K)) + 1j * rng.standard_normal((E, p, K))
    w = np.sort(rng.uniform(0.1, 2.5, K))  # non-uniform grid: checks the local spacing too
    ref_frf, ref_num = lrm_numpy(U, Y, w, 6, orders, denominator, variable)
    m = jh.lrm(U, Y, 6, orders, frequency=w, denominator=denominator, variable=variable)
    np.testing.assert_allclose(m.frf, ref_frf, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(m.num, ref_num, rtol=1e-9, atol=1e-9)
    svd = jh.lrm(
        U, Y, 6, orders, frequency=w, denominator=denominator, variable=variable, solver="svd"
    )
    np.testing.assert_allclose(svd.frf, ref_frf, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("orders", [(2, 2, 2), (3, 0, 1)])
def test_uniform_grid_shares_the_interior_x_and_matches_a_per_bin_lstsq(rng, orders):
    """On a uniform grid the interior windows are fitted with one x (``shared_run``); edges and
    interior must still agree with the per-bin reference, with every other output as well."""
    E, q, p, K, nw = 2, 2, 2, 160, 6
    U = rng.standard_normal((E, q, K)) + 1j * rng.standard_normal((E, q, K))
    Y = rng.standard_normal((E, p, K)) + 1j * rng.standard_normal((E, p, K))
    w = 2 * np.pi * np.arange(1, K + 1) / 1024
    m = jh.lrm(U, Y, nw, orders, frequency=w)
    ref_frf, ref_num = lrm_numpy(U, Y, w, nw, orders)
    np.testing.assert_allclose(m.frf, ref_frf, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(m.num, ref_num, rtol=1e-9, atol=1e-9)
    every_other = jh.lrm(U, Y, nw, orders, frequency=w, at=np.arange(0, K, 2))  # a run of 74
    np.testing.assert_allclose(every_other.frf, ref_frf[::2], rtol=1e-10, atol=1e-10)
    # the same fit without the shared run (every window its own x), on the split CPU path and
    # traced under jit (one executable): all outputs agree
    index = kernels.window_starts(K, nw, np.arange(K))[:, None] + np.arange(2 * nw + 1)
    xi = np.tan((w[index] - w[:, None]) / 2)
    x = jnp.asarray(xi / np.max(abs(xi), axis=1, keepdims=True))
    run = kernels.shared_window_run(w, index, np.arange(K), 1e-14)
    assert run == (nw, K - nw)
    Uw, Yw = kernels.gather_windows(U, index), kernels.gather_windows(Y, index)
    opts = dict(n_num=orders[0], n_den=orders[1], n_trans=orders[2])
    plain = kernels.local_fit(Uw, Yw, x, **opts)
    fits = [
        kernels.local_fit(Uw, Yw, x, **opts, shared_run=run),
        jax.jit(lambda a, b, c: kernels.local_fit(a, b, c, **opts, shared_run=run))(Uw, Yw, x),
    ]
    for fit in fits:
        for key, val in plain._asdict().items():
            scale = float(np.max(abs(np.asarray(val, complex))))
            np.testing.assert_allclose(
                getattr(fit, key), val, rtol=1e-8, atol=1e-10 * max(scale, 1.0)
            )
    # a batch of data sets shares the run too
    Yb = jnp.stack([Yw, 2 * Yw])
    batched = kernels.local_fit(jnp.stack([Uw, Uw]), Yb, x, **opts, shared_run=run)
    np.testing.assert_allclose(batched.num[0], plain.num, rtol=1e-8, atol=1e-10)
    with pytest.raises(ValueError, match="shared_run"):
        kernels.local_fit(Uw, Yw, x, **opts, shared_run=(10, K + 1))


def test_shared_window_run_finds_the_interior_of_uniform_grids_only():
    K, nw = 300, 5
    width = 2 * nw + 1
    at = np.arange(K)
    index = kernels.window_starts(K, nw, at)[:, None] + np.arange(width)

    def x_of(w):
        xi = np.tan((w[index] - w[:, None]) / 2)
        return xi / np.max(abs(xi), axis=1, keepdims=True)

    def run(w, **kw):
        return kernels.shared_window_run(w, index, at, 1e-14, **kw)

    uniform = np.linspace(0.01, 3.0, K)
    a, b = run(uniform)
    assert (a, b) == (nw, K - nw)
    # the windows of the run do share x (to rounding), the edge windows do not
    x = x_of(uniform)
    assert np.max(abs(x[a:b] - x[a])) < 1e-11
    assert np.min(np.max(abs(x[:a] - x[a]), axis=1)) > 0.01
    assert run(np.geomspace(0.01, 3.0, K)) is None
    assert run(uniform, min_length=K) is None
    # a grid that changes spacing: the longer uniform stretch is the run; bin 194 still has
    # lines 189..199, all of the first spacing
    two = np.concatenate([np.linspace(0.01, 1.0, 200), 1.0 + 0.02 * np.arange(1, 101)])
    assert run(two) == (nw, 200 - nw)
    # a subset of the bins (every other line): the windows are still uniform
    sub = np.arange(0, K, 2)
    idx = kernels.window_starts(K, nw, sub)[:, None] + np.arange(width)
    assert kernels.shared_window_run(uniform, idx, sub, 1e-14) == (3, 148)  # lines 6..294


def test_descriptor_realization_equals_the_model():
    _sys, U, Y, w = _mimo_data()
    for m in (jh.lrm(U, Y, 8, (2, 2, 2), frequency=w), jh.lpm(U, Y, 8, 3, frequency=w)):
        r = m.descriptor()
        xi = np.linspace(r.lower, r.upper, 5).T  # (K, 5)
        wq = np.asarray(from_variable(xi, m.frequency[:, None], m.spacing[:, None], m.variable))
        direct = np.asarray(m.evaluate(wq))
        E, A, B, C, D = (np.asarray(X) for X in (r.E, r.A, r.B, r.C, r.D))
        real = (
            np.einsum(
                "kpn,kmnq->kmpq",
                C,
                np.linalg.solve(xi[..., None, None] * E[:, None] - A[:, None], B[:, None]),
            )
            + D[:, None]
        )
        np.testing.assert_allclose(real, direct, rtol=1e-8, atol=1e-10 * np.max(abs(direct)))
        assert E.shape[-1] == 2 * (max(m.orders[0], m.orders[1]) + 1)


def test_batched_fit_equals_a_loop_and_does_not_recompile(rng):
    _sys, U, Y, w = _mimo_data()
    Yb = Y + 1e-3 * (rng.standard_normal((3, *Y.shape)) + 1j * rng.standard_normal((3, *Y.shape)))
    batched = jh.lrm(U, Yb, 6, (2, 2, 2), frequency=w)
    assert batched.frf.shape == (3, w.size, 2, 2)
    for r in range(3):
        np.testing.assert_allclose(
            batched.frf[r], jh.lrm(U, Yb[r], 6, (2, 2, 2), frequency=w).frf, rtol=1e-10, atol=1e-12
        )
    Yb2 = Yb * 2
    with CompileCounter() as counter:
        jh.lrm(U, Yb2, 6, (2, 2, 2), frequency=w)
    assert counter.count == 0
    pk = jh.local_peak(batched)
    assert pk.gamma.shape == (3,) and pk.gamma_k.shape == (3, w.size)


# --------------------------------------------------------------------------- noise


def _noisy_first_order(R, sigma=0.2, N=512):
    """R noisy single-period experiments from rest on ``1 / (z - 0.5)``, one batched array."""
    sys = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    ms = jh.multisine(N, np.arange(1, N // 2), key=jax.random.key(0))
    y0 = jh.simulate(sys, ms.u)
    v = sigma * jax.random.normal(jax.random.key(1), (R, 1, 1, N))
    w = 2 * np.pi * ms.bins / N
    G = np.asarray(jh.freqresp(sys, w))[:, 0, 0]
    return jh.dft(ms.u, ms.bins), jh.dft(y0 + v, ms.bins), w, G


def _z_scores(m, G):
    est = np.asarray(m.frf[:, :, 0, 0])  # (R, K)
    var = np.asarray(m.frf_cov[:, :, 0, 0].real)
    R = est.shape[0]
    return (est.mean(0) - G) / np.sqrt(var.mean(0) / R), np.mean(np.var(est, 0)) / np.mean(var)


def test_lpm_is_unbiased_and_its_noise_and_frf_variances_are_right():
    """R = 400 noise realizations in one batched call (Pintelon & Schoukens' LPM claims)."""
    sigma = 0.2
    U, Y, w, G = _noisy_first_order(400, sigma)
    m = jh.lpm(U, Y, 6, 2, frequency=w)
    z, var_ratio = _z_scores(m, G)
    # complex z-scores of the Monte Carlo mean: E|z|^2 = 1 per bin (neighbouring bins share
    # lines, so the mean over bins scatters more than independent bins would)
    assert 0.6 < np.mean(abs(z) ** 2) < 1.4 and np.max(abs(z)) < 4.5
    # the DFT of white noise with the 1/sqrt(N) scaling has variance sigma^2 per line
    np.testing.assert_allclose(np.mean(m.noise_cov[..., 0, 0].real), sigma**2, rtol=0.03)
    # the estimated FRF variance matches the Monte Carlo variance
    np.testing.assert_allclose(var_ratio, 1.0, atol=0.08)


def test_linearized_lrm_is_biased_and_underestimates_noise_when_overparameterized():
    """The documented limits of Levy's linearization (see ``lrm``'s Notes)."""
    sigma = 0.2
    U, Y, w, G = _noisy_first_order(400, sigma)
    exact = jh.lrm(U, Y, 6, (1, 1, 1), frequency=w)  # the true structure
    over = jh.lrm(U, Y, 6, (2, 2, 2), frequency=w)
    z_exact, _ = _z_scores(exact, G)
    # noisy Y in the regressor: a bias several times the standard deviation of the mean
    assert np.mean(abs(z_exact) ** 2) > 2.0
    ratio = {
        name: float(np.mean(m.noise_cov[..., 0, 0].real) / sigma**2)
        for name, m in (("exact", exact), ("over", over))
    }
    assert 0.95 < ratio["exact"] < 1.05
    assert ratio["over"] < 0.93  # the extra denominator freedom fits part of the noise


# --------------------------------------------------------------------------- peaks


def test_inter_grid_peak_of_a_resonance_between_the_bins():
    N = 512
    w0 = 2 * np.pi * 40.5 / N  # halfway between lines 40 and 41
    sys = _resonance(w0, 0.01)
    true = jh.hinf_norm(sys).gamma
    ms = jh.multisine(N, np.arange(1, N // 2), key=jax.random.key(0))
    y = jh.simulate(sys, ms.u) + 1e-4 * jax.random.normal(jax.random.key(5), (1, 1, N))
    bins, w = ms.bins, 2 * np.pi * ms.bins / N
    m = jh.lrm(jh.dft(ms.u, bins), jh.dft(y, bins), 6, (2, 2, 2), frequency=w)
    pk = jh.local_peak(m)
    db = lambda g: 20 * np.log10(g)  # noqa: E731
    assert abs(db(pk.gamma) - db(true)) < 0.1
    assert db(true) - db(pk.gamma_at_grid) > 1.0
    assert abs(pk.frequency - jh.hinf_norm(sys).frequency) < 0.25 * (w[1] - w[0])
    assert pk.gamma_k.shape == (w.size,) and int(pk.bin) in (39, 40)


def test_local_peak_refinement_finds_the_maximum_of_each_model():
    _sys, U, Y, w = _mimo_data()
    m = jh.lrm(U, Y, 8, (2, 2, 2), frequency=w)
    pk = jh.local_peak(m, n_grid=8)
    dense = np.asarray(kernels.sigma_max(m.evaluate(m.validity_grid(2001))))
    np.testing.assert_array_less(dense.max(-1), np.asarray(pk.gamma_k) * (1 + 1e-9))
    np.testing.assert_allclose(pk.gamma_k, dense.max(-1), rtol=1e-6)


# --------------------------------------------------------------------------- real data


def _real(name):
    d = scipy.io.loadmat(DATA)
    N, P = 1000, 20
    bins = np.arange(5, 451)  # the excited lines of the 1000-sample multisine
    U = jh.dft(d["iq_ref"].ravel().reshape(P, 1, 1, N), bins)  # (period, experiment, 1, K)
    Y = jh.dft(d[name].ravel().reshape(P, 1, 1, N), bins)
    return U, Y, 2 * np.pi * bins / N


@pytest.mark.parametrize("output", ["theta_s", "iq_ad"])
def test_single_period_local_models_beat_the_etfe_on_real_data(output):
    U, Y, w = _real(output)
    ref = np.asarray(jh.h1(U[None, :, 0], Y[None, :, 0]).frf[:, 0, 0])  # 20-period average

    def dev(G):
        return np.median(abs(np.asarray(G)[:, 0, 0] - ref) / abs(ref))

    # the first period, as a single-period experiment from rest would record it
    etfe = dev(jh.etfe(U[0], Y[0]).frf)
    lpm = dev(jh.lpm(U[0], Y[0], 8, 2, frequency=w).frf)
    lrm = dev(jh.lrm(U[0], Y[0], 8, (2, 2, 2), frequency=w).frf)
    assert lpm < 0.85 * etfe and lrm < 0.85 * etfe, (etfe, lpm, lrm)


# --------------------------------------------------------------------------- bad input


def test_bad_input_is_reported_clearly():
    _sys, U, Y, w = _mimo_data()
    with pytest.raises(jh.ShapeError, match="agree in n_experiments and K"):
        jh.lrm(U, Y[..., :-1], 4)
    with pytest.raises(jh.ShapeError, match=r"\(\.\.\., n_experiments, channels, K\)"):
        jh.lrm(U[0, 0], Y[0, 0], 4)
    with pytest.raises(ValueError, match="outside the measured band"):
        jh.lrm(U, Y, 4, frequency=w, at=[0, w.size])
    with pytest.raises(jh.NonFiniteError, match="Y must be finite"):
        jh.lrm(U, Y.at[0, 0, 3].set(np.nan), 4, frequency=w)
    with pytest.raises(ValueError, match="no degrees of freedom"):
        jh.lrm(U[:1], Y[:1], 2, (2, 2, 2), frequency=w)
    with pytest.raises(ValueError, match="does not fit"):
        jh.lpm(U[..., :5], Y[..., :5], 3)
    with pytest.raises(ValueError, match="needs frequency"):
        jh.lrm(U, Y, 4, variable="bilinear")
    with pytest.raises(ValueError, match="strictly increasing"):
        jh.lrm(U, Y, 4, frequency=w[::-1])
    with pytest.raises(ValueError, match="beyond the window"):
        jh.lrm(U, Y, 4, frequency=w, validity=(-5, 5))
    with pytest.raises(ValueError, match="r_min < r_max"):
        jh.lrm(U, Y, 4, frequency=w, validity=(1, -1))
    with pytest.raises(ValueError, match="orders must be"):
        jh.lrm(U, Y, 4, (2, 2))
    with pytest.raises(ValueError, match="denominator must be one of"):
        jh.lrm(U, Y, 4, frequency=w, denominator="full")
    # two equal inputs cannot be told apart, whatever the experiments
    same = U.at[:, 1].set(U[:, 0])
    with pytest.raises(ValueError, match="rank deficient"):
        jh.lpm(same, Y, 6, 1, frequency=w, transient=False)
    r = jh.lpm(same, Y, 6, 1, frequency=w, transient=False, solver="svd")
    assert not bool(jnp.any(r.full_rank))
    with pytest.raises(ValueError, match="at least q = 2 experiments"):
        jh.etfe(U[:1], Y[:1])
    with pytest.raises(ValueError, match="needs >= 2 records"):
        jh.h1(U[:1, None], Y[:1, None])
    with pytest.raises(TypeError, match="LocalModels"):
        jh.local_peak(U)


def test_bad_signal_arguments_are_reported_clearly():
    with pytest.raises(ValueError, match="below Nyquist"):
        jh.multisine(64, [0, 3], key=jax.random.key(0))
    with pytest.raises(ValueError, match="below Nyquist"):
        jh.multisine(64, [3, 32], key=jax.random.key(0))
    with pytest.raises(ValueError, match="repeated"):
        jh.multisine(64, [3, 3], key=jax.random.key(0))
    with pytest.raises(ValueError, match="needs key"):
        jh.multisine(64, [3, 4])
    with pytest.raises(ValueError, match="only used with design='independent'"):
        jh.multisine(64, [3, 4], n_inputs=2, n_experiments=3, key=jax.random.key(0))
    with pytest.raises(ValueError, match="needs phases='random'"):
        jh.multisine(64, [3, 4], n_inputs=2, design="independent", phases="schroeder")
    with pytest.raises(jh.ShapeError, match="amplitude"):
        jh.multisine(64, [3, 4], amplitude=[1.0, 2.0, 3.0], key=jax.random.key(0))
    with pytest.raises(ValueError, match="design must be one of"):
        jh.multisine(64, [3, 4], design="hadamard", key=jax.random.key(0))
    with pytest.raises(ValueError, match="no DFT line"):
        jh.excited_bins(100, 0.001, 0.002)
    with pytest.raises(ValueError, match="needs n_lines"):
        jh.excited_bins(100, 0.1, 1.0, grid="log")
    with pytest.raises(jh.ShapeError, match="multiple"):
        jh.split_periods(jnp.zeros((1, 10)), 3)
    with pytest.raises(ValueError, match=r"bins must lie in \[0, 9\]"):
        jh.dft(jnp.zeros(10), [10])
