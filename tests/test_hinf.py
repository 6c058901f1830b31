"""hinf_norm: SLICOT AB13DD path and the batched JAX grid-and-refine path."""

import warnings

import control
import numpy as np
import pytest
from _reference import random_stable_system, slicot_hinf

import jaxhinf as jh


def _sigma_numpy(A, B, C, D, w, discrete=True):
    s = np.exp(1j * w) if discrete else 1j * w
    G = np.stack([C @ np.linalg.solve(x * np.eye(A.shape[0]) - A, B) + D for x in s])
    return np.linalg.svd(G, compute_uv=False)[:, 0]


CASES = [
    dict(n=6, p=2, q=2),
    dict(n=10, p=3, q=2, lightly_damped=2, zeta=1e-3),
    dict(n=12, p=2, q=3, lightly_damped=3, zeta=1e-4),
    dict(n=8, p=1, q=1, near_unit=1, lightly_damped=1),
    dict(n=20, p=4, q=4, lightly_damped=4, zeta=1e-3),
    dict(n=40, p=6, q=6, lightly_damped=5, zeta=1e-3, near_unit=1),
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"n{c['n']}p{c['p']}q{c['q']}")
def test_slicot_path_against_dense_frequency_grid(case):
    rng = np.random.default_rng(case["n"])
    A, B, C, D = random_stable_system(rng, **case)
    res = jh.hinf_norm(jh.StateSpace(A, B, C, D, dt=0.001))
    assert res.method == "slicot" and bool(res.stable)
    # An independent lower bound: a dense numpy grid around the reported peak and over [0, pi].
    w = np.concatenate(
        [np.linspace(0, np.pi, 4001), res.frequency + np.linspace(-1e-3, 1e-3, 2001)]
    )
    w = np.clip(w, 0, np.pi)
    grid = _sigma_numpy(A, B, C, D, w).max()
    assert grid <= res.gamma * (1 + 1e-12)
    assert abs(grid - res.gamma) / res.gamma < 1e-9  # the fine local grid resolves the peak
    assert abs(res.frequency_hz - res.frequency / (2 * np.pi * 0.001)) < 1e-9 * max(
        1.0, res.frequency_hz
    )


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"n{c['n']}p{c['p']}q{c['q']}")
def test_grid_path_matches_ab13dd(case):
    rng = np.random.default_rng(100 + case["n"])
    A, B, C, D = random_stable_system(rng, **case)
    ref, _ = slicot_hinf(A, B, C, D)
    res = jh.hinf_norm(jh.StateSpace(A, B, C, D), method="grid")
    assert abs(res.gamma - ref) / ref < 1e-9
    # the peak frequency itself is only determined to about sqrt(eps) relative near a flat peak
    assert _sigma_numpy(A, B, C, D, np.array([res.frequency]))[0] == pytest.approx(ref, rel=1e-9)


def test_grid_path_batched_matches_ab13dd_per_system():
    rng = np.random.default_rng(7)
    systems = [random_stable_system(rng, 8, 2, 2, lightly_damped=2, zeta=1e-3) for _ in range(12)]
    mats = [np.stack(m) for m in zip(*systems)]
    res = jh.hinf_norm(jh.StateSpace(*mats))
    assert res.method == "grid" and res.gamma.shape == (12,)
    ref = np.array([slicot_hinf(*s)[0] for s in systems])
    np.testing.assert_allclose(res.gamma, ref, rtol=1e-9)
    res_slicot = jh.hinf_norm(jh.StateSpace(*mats), method="slicot")
    np.testing.assert_allclose(res_slicot.gamma, ref, rtol=1e-12)


def test_continuous_time_both_paths():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((6, 6))
    A = A - (np.max(np.linalg.eigvals(A).real) + 0.01) * np.eye(
        6
    )  # stable, slowest pole near the axis
    B, C, D = rng.standard_normal((6, 2)), rng.standard_normal((2, 6)), np.zeros((2, 2))
    ref, _ = slicot_hinf(A, B, C, D, discrete=False)
    sys = jh.StateSpace(A, B, C, D, dt=None)
    assert jh.hinf_norm(sys).gamma == pytest.approx(ref, rel=1e-12)
    assert jh.hinf_norm(sys, method="grid").gamma == pytest.approx(ref, rel=1e-9)


def test_near_unit_circle_where_system_norm_is_fragile():
    # A real pole at 0.9999 and a zeta = 1e-4 resonance: stable, huge but finite norm.
    rng = np.random.default_rng(11)
    A, B, C, D = random_stable_system(rng, 6, 2, 2, lightly_damped=1, zeta=1e-4)
    A[0, :] = 0.0
    A[:, 0] = 0.0
    A[0, 0] = 0.9999
    sys = jh.StateSpace(A, B, C, D)
    res = jh.hinf_norm(sys)
    assert np.isfinite(res.gamma) and bool(res.stable)
    w = np.concatenate(
        [np.linspace(0, np.pi, 20001), res.frequency + np.linspace(-1e-4, 1e-4, 2001)]
    )
    grid = _sigma_numpy(A, B, C, D, np.clip(w, 0, np.pi)).max()
    assert abs(grid - res.gamma) / res.gamma < 1e-9
    assert jh.hinf_norm(sys, method="grid").gamma == pytest.approx(res.gamma, rel=1e-9)
    cres = control.system_norm(sys.to_control(), "inf")
    # python-control may return inf here; whenever it is finite it must agree.
    if np.isfinite(cres):
        assert cres == pytest.approx(res.gamma, rel=1e-6)


def test_unstable_static_and_errors():
    unstable = jh.StateSpace([[1.2]], [[1.0]], [[1.0]], [[0.0]])
    for m in ("slicot", "grid"):
        res = jh.hinf_norm(unstable, method=m)
        assert res.gamma == np.inf and np.isnan(res.frequency) and not res.stable
    static = jh.StateSpace(
        np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), [[3.0, 0.0], [0.0, 4.0]]
    )
    assert jh.hinf_norm(static).gamma == pytest.approx(4.0, rel=1e-14)
    with pytest.raises(ValueError, match="method must be one of"):
        jh.hinf_norm(unstable, method="magic")
    with pytest.raises(ValueError, match="n_grid must be an integer"):
        jh.hinf_norm(unstable, n_grid=2)


def test_peak_gain_kernel_no_recompile():
    rng = np.random.default_rng(5)
    for k in range(3):
        A, B, C, D = random_stable_system(rng, 5, 2, 2)
        jh.hinf_norm(jh.StateSpace(A, B, C, D), method="grid")
        if k == 0:
            size = jh.kernels.peak_gain._cache_size()
    assert jh.kernels.peak_gain._cache_size() == size


def _two_sided_reference(A, B, C, D, n=200_001):
    """max sigma_max over w in [-pi, pi] on a dense grid, refined by a bounded search."""
    import scipy.optimize

    w = np.linspace(-np.pi, np.pi, n)
    f = np.concatenate([_sigma_numpy(A, B, C, D, chunk) for chunk in np.array_split(w, 40)])
    i = int(np.argmax(f))
    r = scipy.optimize.minimize_scalar(lambda x: -_sigma_numpy(A, B, C, D, np.array([x]))[0],
                                       bounds=(w[i - 1], w[i + 1]), method="bounded",
                                       options=dict(xatol=1e-14))  # fmt: skip
    return max(f[i], -r.fun), (w[i] if f[i] >= -r.fun else r.x)


def test_complex_systems_on_the_grid_path_search_both_signs_of_the_frequency():
    # one pole at 0.8 e^{j}: |1 / (e^{jw} - p)| peaks at 1 / 0.2 = 5 at w = +1 only
    B, C, D = np.ones((1, 1), complex), np.ones((1, 1), complex), np.zeros((1, 1), complex)
    for angle in (1.0, -1.0):
        r = jh.hinf_norm(jh.StateSpace([[0.8 * np.exp(1j * angle)]], B, C, D))
        assert r.method == "grid" and bool(r.stable)
        assert abs(float(r.gamma) - 5.0) < 1e-12 * 5 and abs(float(r.frequency) - angle) < 1e-6
    # a 2x2 complex system with its peak at negative frequency, against a dense two-sided grid
    rng = np.random.default_rng(3)
    lam = np.array([0.97 * np.exp(-0.6j), 0.9 * np.exp(2.1j), 0.5 + 0.1j])
    T = rng.standard_normal((3, 3)) + 1j * rng.standard_normal((3, 3))
    A = T @ np.diag(lam) @ np.linalg.inv(T)
    Bc = rng.standard_normal((3, 2)) + 1j * rng.standard_normal((3, 2))
    Cc = rng.standard_normal((2, 3)) + 1j * rng.standard_normal((2, 3))
    Dc = 0.1 * (rng.standard_normal((2, 2)) + 1j * rng.standard_normal((2, 2)))
    ref, w_ref = _two_sided_reference(A, Bc, Cc, Dc)
    r = jh.hinf_norm(jh.StateSpace(A, Bc, Cc, Dc))
    assert abs(float(r.gamma) / ref - 1) < 1e-9 and abs(float(r.frequency) - w_ref) < 1e-5
    assert float(r.frequency) < 0
    with pytest.raises(jh.InputError, match="complex coefficients: SLICOT AB13DD"):
        jh.hinf_norm(jh.StateSpace(A, Bc, Cc, Dc), method="slicot")


def test_biproper_continuous_supremum_at_infinity():
    """(s+2)(s+3) / ((s+4)(s+5)) rises to sigma_max(D) = 1 as w -> inf: no finite peak."""
    sys = jh.as_statespace(control.tf([1, 5, 6], [1, 9, 20]))
    for method in ("grid", "slicot"):
        r = jh.hinf_norm(sys, method=method)
        assert float(r.gamma) == pytest.approx(1.0, abs=1e-12) and np.isinf(float(r.frequency))
    # a finite peak above sigma_max(D) still wins
    peaked = jh.as_statespace(control.tf([1, 1, 100], [1, 0.1, 100]))  # 10 at w = 10
    rg, rs = jh.hinf_norm(peaked, method="grid"), jh.hinf_norm(peaked, method="slicot")
    assert float(rg.gamma) == pytest.approx(float(rs.gamma), rel=1e-9) and float(rg.gamma) > 9
    assert np.isfinite(float(rg.frequency))


@pytest.mark.parametrize("theta", [0.01, 0.3, 2.0])
def test_poles_on_the_unit_circle_are_unbounded_on_both_paths(theta):
    """A rotation's eigenvalues compute at |z| = 1 - 1e-16 or 1: not stable, gamma = inf."""
    A = np.array([[np.cos(theta), np.sin(theta)], [-np.sin(theta), np.cos(theta)]])
    sys = jh.StateSpace(A, [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]])
    for method in ("grid", "slicot"):
        r = jh.hinf_norm(sys, method=method)
        assert np.isinf(float(r.gamma)) and not bool(r.stable) and np.isnan(float(r.frequency))
    # batched, beside a stable system: only the marginal one is flagged
    both = jh.StateSpace(np.stack([A, 0.9 * A]), [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]])
    r = jh.hinf_norm(both)
    assert r.stable.tolist() == [False, True] and np.isinf(r.gamma[0]) and np.isfinite(r.gamma[1])


@pytest.mark.parametrize("method", ["grid", "slicot"])
def test_no_inputs_or_no_outputs_is_the_zero_operator(method):
    A = 0.5 * np.eye(2)
    for B, C, D in ((np.zeros((2, 0)), np.ones((1, 2)), np.zeros((1, 0))),
                    (np.ones((2, 1)), np.zeros((0, 2)), np.zeros((0, 1)))):  # fmt: skip
        assert float(jh.hinf_norm(jh.StateSpace(A, B, C, D), method=method).gamma) == 0.0


def test_grid_path_in_memory_chunks_equals_the_whole_grid(monkeypatch):
    """A memory limit splits the grid into chunks of frequencies and the batch into groups
    (n = 400 asked for 29 GB at once): the same bits, and SLICOT's value."""
    import jaxhinf._hinf as hinf_module

    rng = np.random.default_rng(0)
    A, B, C, D = random_stable_system(rng, 30, 2, 2, lightly_damped=2)
    sys = jh.StateSpace(np.stack([A, 0.99 * A, 0.98 * A]), B, C, D)
    whole = jh.hinf_norm(sys, method="grid")
    monkeypatch.setattr(hinf_module, "GRID_MEMORY", 48 * 30 * 30 * 40)  # chunks of 40, groups of 1
    chunked = jh.hinf_norm(sys, method="grid")
    np.testing.assert_array_equal(chunked.gamma, whole.gamma)
    np.testing.assert_array_equal(chunked.frequency, whole.frequency)
    ref = [slicot_hinf(np.asarray(sys[i].A), B, C, D)[0] for i in range(3)]
    np.testing.assert_allclose(chunked.gamma, ref, rtol=1e-9)


def test_slicot_in_a_killable_subprocess_agrees_and_times_out(monkeypatch):
    rng = np.random.default_rng(12)
    A, B, C, D = random_stable_system(rng, 10, 2, 2, lightly_damped=2, zeta=1e-3)
    sys = jh.StateSpace(A, B, C, D)
    inproc, child = jh.hinf_norm(sys), jh.hinf_norm(sys, timeout=120)
    assert float(child.gamma) == float(inproc.gamma)  # the same SLICOT call, bit for bit
    import jaxhinf._hinf as hinf_module

    monkeypatch.setattr(hinf_module, "_AB13DD_WORKER", "import time; time.sleep(30)")
    with pytest.raises(jh.SolverError, match=r"did not finish within timeout=0.5 s on 10 states"):
        jh.hinf_norm(sys, timeout=0.5)
    with pytest.raises(jh.InputError, match="timeout must be"):
        jh.hinf_norm(sys, timeout=-1)
    monkeypatch.setattr(hinf_module, "LARGE_SLICOT", 5)
    with pytest.warns(RuntimeWarning, match=r"AB13DD on 10 states takes minutes"):
        jh.hinf_norm(sys)


# ----------------------------------------------------------------------------- AB13DD checked
def _dense_peak(A, B, C, D, discrete=True):
    """An attained value near the peak, numpy only: a dense grid, then a bounded search."""
    from scipy.optimize import minimize_scalar

    top = np.pi if discrete else 10 * np.abs(np.linalg.eigvals(A)).max()
    w = np.linspace(1e-6, top, 40001)
    s = _sigma_numpy(A, B, C, D, w, discrete)
    k = int(np.argmax(s))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
    best = minimize_scalar(lambda x: -_sigma_numpy(A, B, C, D, np.array([x]), discrete)[0],
                           bounds=(lo, hi), method="bounded", options={"xatol": 1e-13})  # fmt: skip
    return max(float(-best.fun), float(s[k]))


def test_a_badly_conditioned_realization_gets_the_true_norm():
    # AB13DD returned a local peak 0.13 % low on this realization (tests/data/README.md); the
    # answer is checked against the frequency response and the grid search replaces it
    with np.load("tests/data/avis_delta_o.npz") as f:
        A, B, C, D = (f[k] for k in "ABCD")
    ref = _dense_peak(A, B, C, D)
    assert 30.2 < ref < 30.21
    rng = np.random.default_rng(0)
    Ap = A * (1 + 1e-12 * rng.standard_normal(A.shape))  # another rounding of the realization
    for M in (A, Ap):
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            res = jh.hinf_norm(jh.StateSpace(M, B, C, D, dt=0.001))
        assert abs(res.gamma - ref) <= 1e-8 * ref, (res, ref)
        # where this machine's AB13DD stops short, it says so (here it did, measured)
        said = [str(w.message) for w in seen]
        assert (res.method == "slicot+grid") == bool(said), said
        assert all("SLICOT AB13DD returned" in m for m in said), said


@pytest.mark.parametrize("discrete", [True, False])
@pytest.mark.parametrize("wrong", ["low", "high"])
def test_a_contradicted_ab13dd_answer_is_replaced_with_a_warning(monkeypatch, discrete, wrong):
    from jaxhinf import _hinf

    rng = np.random.default_rng(3)
    A, B, C, D = random_stable_system(rng, 8, 2, 2, lightly_damped=2, zeta=1e-3)
    if not discrete:  # a stable continuous system with the same resonances
        A = (A - np.eye(8)) / 1e-3
    ref = _dense_peak(A, B, C, D, discrete)
    true = _hinf._slicot_one
    # AB13DD's answer at a local peak (too low), or a value above anything attained (too high)
    factor = 0.9 if wrong == "low" else 1.1

    def lying(*args):
        g, w = true(*args)
        return g * factor, w

    monkeypatch.setattr(_hinf, "_slicot_one", lying)
    if wrong == "high":  # the fallback above NUMPY_FALLBACK_STATES: the JAX grid path
        monkeypatch.setattr(_hinf, "NUMPY_FALLBACK_STATES", 4)
    sys_ = jh.StateSpace(A, B, C, D, dt=0.001 if discrete else None)
    with pytest.warns(RuntimeWarning, match="SLICOT AB13DD returned .* the grid search's"):
        res = jh.hinf_norm(sys_)
    assert res.method == "slicot+grid"
    assert abs(res.gamma - ref) <= 1e-8 * ref, (res, ref)
    assert _sigma_numpy(A, B, C, D, np.array([res.frequency]), discrete)[0] == pytest.approx(
        res.gamma, rel=1e-9
    )
