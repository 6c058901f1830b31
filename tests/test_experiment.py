"""Experiment.from_system: noise-free operator (13), white/coloured noise, SNR, keys, errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal as ss
from _reference import random_stable_system, rel_err, simulate_numpy

import jaxhinf as jh


@pytest.fixture
def system(rng):
    return jh.StateSpace(*random_stable_system(rng, 6, 2, 3), dt=0.01)


def test_noise_free_is_the_finite_time_operator(system, rng):
    N = 200
    exp = jh.Experiment.from_system(system, N)
    u = rng.standard_normal((4, 3, N))
    T = np.asarray(jh.lifted_matrix(system, N))
    y = np.asarray(exp(u))
    ref = (u.reshape(4, -1) @ T.T).reshape(4, 2, N)
    assert rel_err(y, ref) < 1e-12
    x0 = rng.standard_normal(6)
    exp0 = jh.Experiment.from_system(system, N, x0=x0)
    ref0 = simulate_numpy(
        *(np.asarray(M) for M in (system.A, system.B, system.C, system.D)), u[0], x0
    )
    assert rel_err(exp0(u[0]), ref0) < 1e-12


def test_white_noise_level_keys_and_vmap(system):
    N = 4096
    std = np.array([0.5, 2.0])
    exp = jh.Experiment.from_system(system, N, noise_std=std, key=jax.random.PRNGKey(1))
    u = jnp.zeros((3, N))
    e = np.asarray(exp(u))  # zero input: the output is the noise alone
    # sample std of 4096 Gaussian samples: relative standard error 1/sqrt(2N) ~ 1.1 %; 5 %: > 4 sigma
    np.testing.assert_allclose(e.std(axis=-1), std, rtol=0.05)
    assert (
        abs(np.corrcoef(e[0, :-1], e[0, 1:])[0, 1]) < 0.06
    )  # white: lag-1 correlation ~ N(0, 1/N)
    np.testing.assert_array_equal(exp(u), exp(u))  # the default key: deterministic
    e2 = np.asarray(exp(u, jax.random.PRNGKey(2)))
    assert not np.allclose(e, e2)
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    batched = jax.vmap(exp, in_axes=(None, 0))(u, keys)
    for k in range(3):
        np.testing.assert_array_equal(batched[k], exp(u, keys[k]))


def test_snr_sets_the_power_ratio(system, rng):
    N = 8192
    exp = jh.Experiment.from_system(system, N, snr=10.0, key=jax.random.PRNGKey(0))
    clean = jh.Experiment.from_system(system, N)
    u = jnp.asarray(rng.standard_normal((3, N)))
    y0 = np.asarray(clean(u))
    e = np.asarray(exp(u)) - y0
    ratio = np.mean(y0**2, axis=-1) / np.mean(e**2, axis=-1)
    np.testing.assert_allclose(ratio, 10.0, rtol=1e-10)  # scaled to the record's own power


def test_coloured_noise_has_the_filter_spectrum(system):
    N = 16384
    H = jh.StateSpace([[0.9, 0.0], [0.0, 0.5]], np.eye(2), np.eye(2), np.zeros((2, 2)), dt=0.01)
    exp = jh.Experiment.from_system(
        system, N, noise_std=1.0, noise_filter=H, key=jax.random.PRNGKey(5)
    )
    e = np.asarray(exp(jnp.zeros((3, N))))
    # stationary AR(1) with pole a driven by unit white noise: variance 1/(1-a^2), lag-1 corr a
    np.testing.assert_allclose(e.var(axis=-1), [1 / (1 - 0.81), 1 / (1 - 0.25)], rtol=0.1)
    np.testing.assert_allclose([np.corrcoef(x[:-1], x[1:])[0, 1] for x in e], [0.9, 0.5], atol=0.03)
    # and is the scipy filter of the same white record
    w = np.asarray(jax.random.normal(jax.random.PRNGKey(5), (2, N + N), np.float32), np.float64)
    ref = np.stack([ss.lfilter([0.0, 1.0], [1.0, -a], x)[N:] for x, a in zip(w, (0.9, 0.5))])
    assert rel_err(e, ref) < 1e-10


def test_experiment_is_a_pytree_under_jit(system):
    exp = jh.Experiment.from_system(system, 64, noise_std=0.1, key=jax.random.PRNGKey(0))
    f = jax.jit(lambda e, u, k: e(u, k))
    u = jnp.ones((3, 64))
    np.testing.assert_allclose(
        f(exp, u, jax.random.PRNGKey(4)), exp(u, jax.random.PRNGKey(4)), rtol=1e-13
    )


def test_experiment_errors(system):
    with pytest.raises(ValueError, match="explicit key"):
        jh.Experiment.from_system(system, 64, noise_std=0.1)
    with pytest.raises(ValueError, match="either noise_std or snr"):
        jh.Experiment.from_system(system, 64, noise_std=0.1, snr=3.0, key=jax.random.PRNGKey(0))
    with pytest.raises(jh.ShapeError, match=r"noise_std must be a scalar or have shape \(2,\)"):
        jh.Experiment.from_system(system, 64, noise_std=[0.1, 0.2, 0.3], key=jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="noise_std must be >= 0"):
        jh.Experiment.from_system(system, 64, noise_std=-1.0, key=jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match="snr must be > 0"):
        jh.Experiment.from_system(system, 64, snr=0.0, key=jax.random.PRNGKey(0))
    with pytest.raises(jh.ShapeError, match="noise_filter must be a discrete 2x2"):
        jh.Experiment.from_system(
            system,
            64,
            noise_std=1.0,
            noise_filter=jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]]),
            key=jax.random.PRNGKey(0),
        )
    with pytest.raises(jh.SampleTimeError, match="discrete-time"):
        jh.Experiment.from_system(jh.StateSpace([[-1.0]], [[1.0]], [[1.0]], [[0.0]], dt=None), 64)
    with pytest.raises(jh.ShapeError, match=r"x0 must have shape \(6,\)"):
        jh.Experiment.from_system(system, 64, x0=np.zeros(3))
    with pytest.raises(ValueError, match="N must be an integer"):
        jh.Experiment.from_system(system, 0)
    exp = jh.Experiment.from_system(system, 64)
    with pytest.raises(jh.ShapeError, match=r"u must have shape \(\.\.\., 3, 64\)"):
        exp(jnp.zeros((3, 65)))


def test_measure_reads_one_output_per_experiment(system, rng):
    N = 2048
    u = jnp.asarray(rng.standard_normal((6, 3, N)))
    read = jnp.array([0, 1, 1, 0, 1, 0])
    clean = jh.Experiment.from_system(system, N)
    full = np.asarray(clean(u))
    np.testing.assert_array_equal(clean.measure(u, read), full[np.arange(6), np.asarray(read)])
    std = np.array([0.5, 2.0])
    noisy = jh.Experiment.from_system(system, N, noise_std=std, key=jax.random.PRNGKey(2))
    e = np.asarray(noisy.measure(u, read)) - full[np.arange(6), np.asarray(read)]
    np.testing.assert_allclose(
        e.std(axis=-1), std[np.asarray(read)], rtol=0.08
    )  # 1/sqrt(2N) ~ 1.6 %
    snr = jh.Experiment.from_system(system, N, snr=[4.0, 40.0], key=jax.random.PRNGKey(3))
    y = full[np.arange(6), np.asarray(read)]
    e = np.asarray(snr.measure(u, read)) - y
    np.testing.assert_allclose(
        np.mean(y**2, -1) / np.mean(e**2, -1), np.array([4.0, 40.0])[np.asarray(read)], rtol=1e-10
    )
    with pytest.raises(jh.ShapeError, match=r"outputs must have shape \(6,\)"):
        clean.measure(u, read[:3])
    with pytest.raises(jh.ShapeError, match=r"u must have shape \(\.\.\., k, 3, 2048\)"):
        clean.measure(u[0], read)


@pytest.mark.parametrize("pole", [1.2, 1.0, -1.0])
def test_unstable_plant_is_refused_unless_allowed(pole):
    sys = jh.StateSpace([[pole]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(jh.UnstableSystemError, match=r"not stable \(largest pole radius"):
        jh.Experiment.from_system(sys, 64)
    exp = jh.Experiment.from_system(sys, 64, allow_unstable=True)  # the finite-time norm (12)
    y = np.asarray(exp(np.ones((1, 64))))
    assert np.allclose(y[0, -1], sum(pole**k for k in range(63)))
