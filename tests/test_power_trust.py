"""Estimates a user can trust (issue 27): Procedure 1 gives the norm, convergence and record
length are said out loud. References: the dense lifted matrix and ``numpy.linalg.svd``, a plain
numpy power iteration, a numpy Lanczos, python-control's H-infinity norm."""

import control
import jax
import numpy as np
import pytest
from _reference import lifted_dense_scipy, markov_numpy, random_stable_system

import jaxhinf as jh
from jaxhinf._power import CONVERGENCE_RTOL


def _resonant(seed, n, p, q, radius=(0.5, 0.97)):
    """A random stable system whose poles all have radius in ``radius`` (resonant modes)."""
    rng = np.random.default_rng(seed)
    A, B, C, D = random_stable_system(rng, n, p, q, radius=radius)
    return (A, B, C, D), rng


def _sigma(abcd, N):
    T = lifted_dense_scipy(markov_numpy(*abcd, N), N)
    return np.linalg.svd(T, compute_uv=False)[0], T


def _numpy_power_ratio(T, u0, n_iter):
    """Procedure 1 in numpy: ``u <- T_N (T u)`` normalized, reporting ``||T u|| / ||u||``."""
    u = u0 / np.linalg.norm(u0)
    out = []
    for _ in range(n_iter):
        y = T @ u
        out.append(np.linalg.norm(y))
        u = y[::-1] / np.linalg.norm(y)
    return np.array(out)


def _numpy_lanczos(T, u0, k):
    """Largest singular value of ``T`` from ``k`` Golub-Kahan-Lanczos steps (full reorth.)."""
    M = T.T @ T
    Q = np.zeros((M.shape[0], k))
    q = u0 / np.linalg.norm(u0)
    for j in range(k):
        Q[:, j] = q
        w = M @ q
        w -= Q[:, : j + 1] @ (Q[:, : j + 1].T @ w)
        w -= Q[:, : j + 1] @ (Q[:, : j + 1].T @ w)
        q = w / np.linalg.norm(w)
    return np.sqrt(np.linalg.eigvalsh(Q.T @ M @ Q)[-1])


N_SISO = 512
SISO_SEEDS = range(20)


@pytest.fixture(scope="module")
def siso_runs():
    """20 random resonant SISO systems of order 6, noise-free, 40 iterations of both methods."""
    runs = []
    for seed in SISO_SEEDS:
        abcd, rng = _resonant(seed, 6, 1, 1)
        s, T = _sigma(abcd, N_SISO)
        u0 = rng.standard_normal((1, N_SISO))
        exp = jh.Experiment.from_system(jh.StateSpace(*abcd, dt=1e-3), N_SISO)
        paper = jh.power_iteration(exp, u0, n_iter=40)
        lanczos = jh.power_iteration(exp, u0, n_iter=40, method="lanczos")
        runs.append((s, T, u0, paper, lanczos))
    return runs


def test_procedure1_is_within_2_percent_of_the_finite_time_norm_and_never_above(siso_runs):
    paper_17 = []
    for s, _, _, paper, lanczos in siso_runs:
        g = float(paper.gamma)
        assert 0.98 * s <= g <= s * (1 + 1e-12)
        # never above at any iteration either: each value is ||Delta u|| / ||u||
        assert np.all(np.asarray(paper.history) <= s * (1 + 1e-12))
        assert 0.998 * s <= float(lanczos.gamma) <= s * (1 + 1e-12)
        paper_17.append(abs(float(paper.paper_history[-1])) / s)
    # the published (17), kept in paper_history, is not the norm on most of these systems
    assert sum(r < 0.99 for r in paper_17) >= len(paper_17) // 2


def test_procedure1_history_is_the_numpy_power_iteration(siso_runs):
    for s, T, u0, paper, _ in siso_runs[:5]:
        ref = _numpy_power_ratio(T, u0[0], 40)
        np.testing.assert_allclose(np.asarray(paper.history), ref, rtol=1e-8)
        assert np.all(np.diff(ref) >= -1e-12 * s)  # the ratio rises monotonically


def test_lanczos_is_at_least_the_numpy_lanczos_of_the_same_dimension(siso_runs):
    # 40 products of T_N Delta, restarted every 20 with Ritz vectors: no worse than one cycle,
    # whose 20-dimensional Krylov space of T_N Delta holds the 10-dimensional one of Delta^T Delta
    for s, T, u0, _, lanczos in siso_runs[:5]:
        ref = _numpy_lanczos(T, u0[0], 10)
        assert ref <= s * (1 + 1e-10)
        assert float(lanczos.gamma) >= ref * (1 - 1e-6)


def test_converged_results_are_within_twice_the_tolerance(siso_runs):
    for s, _, _, paper, lanczos in siso_runs:
        for res in (paper, lanczos):
            err = 1 - float(res.gamma) / s
            if bool(res.converged):
                assert err <= 2 * CONVERGENCE_RTOL
                assert not any("not converged" in w for w in res.warnings)
            else:
                assert any("not converged" in w for w in res.warnings)
            # the error estimate is not far below the truth; for the power iteration not far
            # above it either (lanczos's residual bound may be well above: conservative)
            est = float(res.error_estimate)
            assert err <= max(5 * est, 1e-4)
            assert res.method == "lanczos" or est <= max(5 * err, 1e-4)


@pytest.mark.parametrize("seed", [3, 8, 13])
def test_mimo_procedure2_and_lanczos_never_exceed_the_norm(seed):
    # Procedure 2 iterates on the positive semidefinite Delta^T Delta: no +-sigma cancellation.
    abcd, rng = _resonant(seed, 8, 2, 2)
    N = 160
    s, _ = _sigma(abcd, N)
    exp = jh.Experiment.from_system(jh.StateSpace(*abcd), N)
    u0 = rng.standard_normal((2, N))
    for method, lo in (("paper", 0.98), ("lanczos", 0.998)):
        res = jh.power_iteration(exp, u0, n_iter=40, method=method)
        assert lo * s <= float(res.gamma) <= s * (1 + 1e-12), method
        assert np.all(np.asarray(res.history) <= s * (1 + 1e-12))
    np.testing.assert_allclose(res.paper_history, np.nan)  # lanczos has no published estimator


def test_noisy_procedure1_is_biased_up_by_at_most_the_noise_energy():
    # E[gamma^2] lies in [sigma_N^2, sigma_N^2 + epsilon], epsilon = p N s^2 / ||u||^2
    abcd, rng = _resonant(4, 6, 1, 1)
    N, B = 256, 200
    s, _ = _sigma(abcd, N)
    std = np.sqrt(0.2 * s**2 / N)  # epsilon = sigma_N^2 / 5: an output SNR of 5
    exp = jh.Experiment.from_system(
        jh.StateSpace(*abcd), N, noise_std=std, key=jax.random.PRNGKey(1), noise_dtype=np.float64
    )
    u0 = rng.standard_normal((B, 1, N))
    level = 1.0  # unit input energy: epsilon = N std^2
    res = jh.power_iteration(exp, u0, n_iter=40, level=level, key=jax.random.PRNGKey(2))
    eps = N * std**2 / level**2
    g2 = np.asarray(res.gamma) ** 2
    se = g2.std() / np.sqrt(B)
    assert g2.mean() >= s**2 * 0.99 - 3 * se  # noise-free 40 iterations are within 1 %
    assert g2.mean() <= s**2 + eps + 3 * se
    # the stated correction is conservative: sqrt(gamma^2 - epsilon) is below sigma_N
    assert np.sqrt(max(g2.mean() - eps, 0.0)) <= s


def test_mimo_noise_biases_procedure2_down():
    abcd, rng = _resonant(5, 6, 2, 2)
    N, B = 128, 64
    s, _ = _sigma(abcd, N)
    exp = jh.Experiment.from_system(
        jh.StateSpace(*abcd), N, noise_std=0.05, key=jax.random.PRNGKey(3), noise_dtype=np.float64
    )
    res = jh.power_iteration(exp, rng.standard_normal((B, 2, N)), n_iter=40, level=1.0,
                             key=jax.random.PRNGKey(4))  # fmt: skip
    assert np.mean(np.asarray(res.gamma)) <= s


def test_stopped_early_says_not_converged_and_the_budget():
    abcd, rng = _resonant(2, 6, 1, 1)
    exp = jh.Experiment.from_system(jh.StateSpace(*abcd, dt=1e-3), 256)
    res = jh.power_iteration(exp, rng.standard_normal((1, 256)), n_iter=2)
    assert not bool(res.converged) and not np.isfinite(float(res.error_estimate))
    (w,) = [w for w in res.warnings if "not converged" in w]
    assert "too few" in w and "n_iter" in w
    res = jh.power_iteration(exp, rng.standard_normal((1, 256)), n_iter=40, max_experiments=5)
    assert not bool(res.converged)
    assert any("max_experiments" in w for w in res.warnings)
    # a batch counts the estimations
    batch = jh.power_iteration(exp, rng.standard_normal((3, 1, 256)), n_iter=2)
    assert any(w.startswith("3 of 3 estimations: not converged") for w in batch.warnings)


def test_result_repr_is_one_line_with_the_verdict():
    abcd, rng = _resonant(2, 6, 1, 1)
    exp = jh.Experiment.from_system(jh.StateSpace(*abcd, dt=1e-3), 128)
    res = jh.power_iteration(exp, rng.standard_normal((1, 128)), n_iter=3)
    text = repr(res)
    assert "\n" not in text and "converged=False" in text and "max_iter" in text


def _mode(freq_hz, zeta, dt, p=1, q=1, seed=0):
    """A lightly damped mode at ``freq_hz`` (sampled with ``dt``) plus a small direct term."""
    wn = 2 * np.pi * freq_hz
    rng = np.random.default_rng(seed)
    G = control.tf([wn**2], [1, 2 * zeta * wn, wn**2])
    sys = control.c2d(control.ss(G), dt, "zoh")
    A, B, C, D = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C, sys.D))
    B = B @ rng.standard_normal((1, q))
    C = rng.standard_normal((p, 1)) @ C
    D = 0.01 * rng.standard_normal((p, q))
    hinf = control.norm(control.ss(A, B, C, D, dt), "inf")
    return (A, B, C, D), hinf


@pytest.mark.parametrize("p", [1, 2])
def test_a_record_too_short_for_the_peak_is_named_and_a_long_one_is_not(p):
    # tau = 1 / (zeta wn dt) = 159 samples; N = 512 lies ~20 % below the H-infinity norm
    (A, B, C, D), hinf = _mode(50.0, 0.02, 1e-3, p=p, q=p)
    sys = jh.StateSpace(A, B, C, D, dt=1e-3)
    u0 = np.random.default_rng(1).standard_normal((p, 512))
    short = jh.power_iteration(jh.Experiment.from_system(sys, 512), u0, n_iter=40,
                               method="lanczos")  # fmt: skip
    s, _ = _sigma((A, B, C, D), 512)
    true = 1 - s / hinf
    assert true > 0.1
    assert abs(float(short.shortfall) - true) < 0.25 * true
    (w,) = [w for w in short.warnings if "short for the peak" in w]
    assert "N = 512" in w
    f = float(w.split("near ")[1].split(" Hz")[0])
    assert abs(f - 50.0) <= 1000 / 512  # within a frequency bin of the mode
    need = int(w.split("N >= ")[1].split()[0])
    assert 20 * 159 < need < 30 * 159  # ~22 tau for 1 %
    N = 8192
    u0 = np.random.default_rng(1).standard_normal((p, N))
    long = jh.power_iteration(jh.Experiment.from_system(sys, N), u0, n_iter=40, method="lanczos")
    assert float(long.gamma) >= 0.99 * hinf and float(long.gamma) <= hinf * (1 + 1e-9)
    assert float(long.shortfall) < 0.01
    assert not any("short for the peak" in w for w in long.warnings)


def test_the_issue_2x2_mode_at_12_hz():
    # zeta = 0.01 at 12 Hz, fs = 1 kHz: tau = 1326 samples; at N = 4096 the finite-time norm is
    # ~22 % below the H-infinity norm, at 8192 ~8.5 % (measured with both methods in issue 27)
    (A, B, C, D), hinf = _mode(12.0, 0.01, 1e-3, p=2, q=2, seed=3)
    sys = jh.StateSpace(A, B, C, D, dt=1e-3)
    for N, lo, hi in ((4096, 0.15, 0.3), (8192, 0.05, 0.12)):
        u0 = np.random.default_rng(0).standard_normal((2, N))
        res = jh.power_iteration(jh.Experiment.from_system(sys, N), u0, n_iter=30,
                                 method="lanczos")  # fmt: skip
        true = 1 - float(res.gamma) / hinf
        assert lo < true < hi
        assert abs(float(res.shortfall) - true) < 0.3 * true
        (w,) = [w for w in res.warnings if "short for the peak near" in w]
        assert abs(float(w.split("near ")[1].split(" Hz")[0]) - 12.0) <= 1000 / N


def test_saved_state_of_the_old_format_is_refused_with_a_reason(tmp_path):
    est = jh.PowerIteration(1, 1, 16, key=jax.random.PRNGKey(0), n_iter=3)
    path = tmp_path / "state.npz"
    est.save(path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    import json

    header = json.loads(str(arrays["header"]))
    header["format"] = "jaxhinf.PowerIteration/1"
    arrays["header"] = np.array(json.dumps(header))
    np.savez(path, **arrays)
    with pytest.raises(jh.InputError, match=r"older jaxhinf.*start the estimation again"):
        jh.PowerIteration.load(path)


def test_procedure4_through_the_closed_loop_gives_the_norm_of_delta_o():
    # Procedure 4 is Procedure 1 on Delta_o run through the loop (30)-(31): the same +-sigma
    # class. Model and plant: a lightly damped mode, the plant's 6 % higher; C a small gain.
    import jaxhinf.robust as rb

    def mode(w0, zeta):
        r, th = np.exp(-zeta * w0), w0 * np.sqrt(1 - zeta**2)
        A = r * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        return jh.StateSpace(A, [[1.0], [0.0]], [[0.0, 0.2]], [[0.0]])

    P_hat, P_o = mode(0.5, 0.03), mode(0.53, 0.03)
    C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.05]])
    exp = rb.DualYoulaExperiment(P_hat, C, rb.closed_loop_experiment(P_o, C))
    d = exp.model_set.delta_from_plant(P_o)
    N = 400
    s, _ = _sigma(tuple(np.asarray(M) for M in (d.A, d.B, d.C, d.D)), N)
    u0 = np.random.default_rng(0).standard_normal((1, N))
    res = jh.power_iteration(exp, u0, n_iter=40, n_outputs=1)
    assert 0.98 * s <= float(res.gamma) <= s * (1 + 1e-9)
    assert np.all(np.asarray(res.history) <= s * (1 + 1e-9))
    assert abs(float(res.paper_history[-1])) < 0.9 * s  # (17) here: -5.74 for a norm of 7.50


def test_saved_labels_come_back_and_bad_labels_are_refused(tmp_path):
    est = jh.PowerIteration(1, 1, 16, key=jax.random.PRNGKey(0), n_iter=3)
    path = tmp_path / "state.npz"
    est.save(path, meta={"campaign": "abc", "spec_sha256": "0" * 64})
    back = jh.PowerIteration.load(path)
    assert back.meta == {"campaign": "abc", "spec_sha256": "0" * 64}
    back.save(path)  # keeps its labels
    assert jh.PowerIteration.load(path).meta["campaign"] == "abc"
    for bad in ({"k": 1}, {"k": "x" * 300}, ["k"]):
        with pytest.raises(jh.InputError, match="meta"):
            est.save(path, meta=bad)


def test_the_stored_one_pole_table_is_the_exact_one():
    # recomputed here from its definition with scipy (eigh_tridiagonal of B B^T, lfilter)
    import scipy.linalg
    import scipy.signal

    from jaxhinf._power._record_length import one_pole_table

    x, lag, ratio = one_pole_table()
    N = 4096
    t = np.arange(N)
    for k in range(0, 64, 7):
        rho = np.exp(-1.0 / (x[k] * N))
        d = np.full(N, 1.0 + rho**2)
        d[0] = 1.0
        w, V = scipy.linalg.eigh_tridiagonal(d, np.full(N - 1, -rho), select="i",
                                             select_range=(0, 0))  # fmt: skip
        u = V[:, 0]
        y = scipy.signal.lfilter([1.0], [1.0, -rho], u)
        np.testing.assert_allclose(ratio[k], (1 - rho) / np.sqrt(w[0]), rtol=1e-9)
        np.testing.assert_allclose(lag[k], (t @ y**2 / (y @ y) - t @ u**2 / (u @ u)) / N,
                                   rtol=1e-8)  # fmt: skip
    assert np.all(np.diff(lag) > 0) and np.all(np.diff(ratio) < 0)
