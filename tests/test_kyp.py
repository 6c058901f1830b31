"""Finite-frequency L-infinity norms: level sets, the KYP LMI (Theorem 1), Algorithm 1, and the
global estimate (5) from local models (issue 5).

References: a 1e5-point grid of the modal form ``sum_i c_i b_i^T / (xi - lambda_i) + D``
(evaluated without any linear solve) refined by ``scipy.optimize.minimize_scalar``; the models
handed to jaxhinf are the same transfer functions in a random non-modal descriptor basis. SLICOT
(``hinf_norm``) for the global estimate of a known system.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import subprocess
import sys
import warnings

import jax
import numpy as np
import pytest
import scipy.optimize
from _reference import SUBPROCESS_TIMEOUT, CompileCounter, random_descriptor_model

import jaxhinf as jh
from jaxhinf import kernels
from jaxhinf._local import _kyp


def _reference_peak(modal, lo=-1.0, hi=1.0, n=100_000):
    lam, b, c, D = modal

    def G(x):
        x = np.atleast_1d(x)
        return np.einsum("pi,ki,iq->kpq", c, 1 / (x[:, None] - lam[None, :]), b) + D

    def s(x):
        return np.linalg.svd(G(x), compute_uv=False)[:, 0]

    x = np.linspace(lo, hi, n)
    f = np.concatenate([s(chunk) for chunk in np.array_split(x, 20)])
    i = int(np.argmax(f))
    a, b_ = x[max(i - 1, 0)], x[min(i + 1, n - 1)]
    r = scipy.optimize.minimize_scalar(
        lambda t: -s(t)[0], bounds=(a, b_), method="bounded", options=dict(xatol=1e-15)
    )
    return max(f[i], -r.fun)


SHAPES = {2: (2, 2), 5: (1, 2), 9: (2, 1), 16: (2, 2)}


def _suite(seed, per_dim):
    rng = np.random.default_rng(seed)
    return {
        n: [
            random_descriptor_model(rng, n, p, q, ("inside", "end", "left")[j % 3])
            for j in range(per_dim)
        ]
        for n, (p, q) in SHAPES.items()
    }


# 52 models, state dimension 2-16, peaks inside and at both ends
FAST_SUITE = _suite(5, 13)


@pytest.mark.parametrize("n", sorted(FAST_SUITE))
def test_fast_path_matches_refined_grid(n):
    group = FAST_SUITE[n]
    stacked = [np.stack(x) for x in zip(*(m for m, _ in group))]
    r = jh.finite_frequency_linf(*stacked, -1.0, 1.0)  # one batched call per shape
    ref = np.array([_reference_peak(modal) for _, modal in group])
    assert np.all(r.status_name == "converged")
    np.testing.assert_allclose(r.gamma, ref, rtol=1e-9)
    assert np.all(r.upper >= ref * (1 - 1e-12))  # the level test is an upper bound
    assert sum(len(g) for g in FAST_SUITE.values()) >= 50


def test_fast_path_batched_equals_loop_and_compiles_once():
    rng = np.random.default_rng(1)
    batch = [random_descriptor_model(rng, 2, 2, 2, w)[0] for w in ("inside", "end", "left")]
    stacked = [np.stack(x) for x in zip(*batch)]
    lo, hi = np.array([-1.0, -0.5, 0.0]), np.array([1.0, 0.5, 2.0])
    r = jh.finite_frequency_linf(*stacked, lo, hi)
    assert np.all((lo <= r.xi) & (r.xi <= hi))
    ri = jh.finite_frequency_linf(*batch[1], lo[1], hi[1])  # one of them alone
    np.testing.assert_allclose(r.gamma[1], ri.gamma, rtol=1e-12)
    args = [np.asarray(x) * 1.01 for x in stacked]
    kernels.segment_peak(*args, lo, hi)
    with CompileCounter() as counter:
        kernels.segment_peak(*[x * 1.02 for x in args], lo, hi)
    assert counter.count == 0


def test_fast_kernel_pure_path_agrees_with_driver():
    model, modal = FAST_SUITE[5][1]
    g, _, upper, n_iter, status = kernels.segment_peak(*model, -1.0, 1.0)
    r = jh.finite_frequency_linf(*model, -1.0, 1.0)
    assert int(status) == kernels.STATUS_CONVERGED and int(n_iter) >= 1
    np.testing.assert_allclose(g, r.gamma, rtol=1e-12)
    assert float(upper) >= float(g)
    # grid method: an attained value, never above the true peak
    rg = jh.finite_frequency_linf(*model, -1.0, 1.0, method="grid")
    assert float(rg.gamma) <= _reference_peak(modal) * (1 + 1e-12)
    assert str(rg.status_name) == "sampled" and np.isnan(rg.upper)


# LMIs for n = 2, 5, 9 (n = 16 takes ~5 s per solve: bench/kyp.py runs all 52)
LMI_SUITE = [m for n in (2, 5, 9) for m in FAST_SUITE[n][:5]]


def _check_certified_bracket(r, ref, rtol=1e-6):
    """The guarantee (the certified bracket holds the peak) and a status that tells the width."""
    assert bool(r.certified), r.status
    assert float(r.lower) <= ref * (1 + 1e-10) and ref <= float(r.gamma) * (1 + 1e-10)
    width = float(r.gamma) / float(r.lower) - 1
    assert width >= 0 and str(r.status_name) == ("certified" if width <= rtol else "certified-wide")
    return width


def test_lmi_certified_bracket_holds_the_refined_grid_peak():
    """``lower <= peak <= gamma`` always; the bracket is worked to ``rtol`` = 1e-6 by interior
    certificates at Clarabel tolerances of 1e-11, which this suite reaches in every case."""
    widths = []
    for model, modal in LMI_SUITE:
        r = jh.finite_frequency_linf(*model, -1.0, 1.0, method="lmi", executor="serial")
        widths.append(_check_certified_bracket(r, _reference_peak(modal)))
        assert int(r.n_solves) >= 1 and float(r.solve_time) > 0
    assert len(LMI_SUITE) >= 15 and max(widths) <= 1e-6, widths


def _descriptor_peak(model, lo=-1.0, hi=1.0, n=20_000):
    """The peak of ``C (xi E - A)^{-1} B + D`` by dense solves on a grid, refined."""
    E, A, B, C, D = model

    def s(x):
        x = np.atleast_1d(x)
        G = C @ np.linalg.solve(x[:, None, None] * E - A, np.broadcast_to(B, (x.size, *B.shape)))
        return np.linalg.svd(G + D, compute_uv=False)[:, 0]

    x = np.linspace(lo, hi, n)
    f = s(x)
    i = int(np.argmax(f))
    r = scipy.optimize.minimize_scalar(lambda t: -s(t)[0], bounds=(x[max(i - 1, 0)],
                                       x[min(i + 1, n - 1)]), method="bounded",
                                       options=dict(xatol=1e-15))  # fmt: skip
    return max(f[i], -r.fun)


@pytest.mark.parametrize("index", [1, 8, 14])
def test_lmi_certificates_are_insensitive_to_rounding(index):
    """The models perturbed by 1e-12 relative in 10 random directions: each is certified with
    a bracket that holds its own peak and meets the width asked for."""
    model, _ = LMI_SUITE[index]
    rng = np.random.default_rng(index)
    for _ in range(10):
        pert = [X * (1 + 1e-12 * (rng.standard_normal(X.shape) + 1j * rng.standard_normal(X.shape)))
                for X in model]  # fmt: skip
        r = jh.finite_frequency_linf(*pert, -1.0, 1.0, method="lmi", executor="serial")
        assert _check_certified_bracket(r, _descriptor_peak(pert)) <= 1e-6


def test_verification_rejects_a_bound_below_the_peak():
    (model, modal) = LMI_SUITE[4]
    ref = _reference_peak(modal)
    R = _kyp.realizations(*model, -1.0, 1.0, ref)[0]
    status, P, Q, t, _ = _kyp._solve(R, "direct", None, "CLARABEL", 1e-10)
    assert status.startswith("optimal")
    tv, fmax, qmin = _kyp._verify(R, P, Q, t)
    assert tv is not None and fmax < 0 and qmin > 0 and tv >= 1.0
    # the same P, Q cannot prove gamma = 0.999 * peak: F has a positive eigenvalue there
    F = _kyp.lmi_matrix(R, P, Q, 0.999**2)
    assert np.linalg.eigvalsh(F)[-1] > 0
    # and Algorithm 1's feasibility problem at 0.999 * peak gives no certificate (Lemma 1):
    # Clarabel says infeasible (or fails); nothing verifies
    st, P2, Q2, t2, _ = _kyp._solve(R, "feasibility", 0.999**2, "CLARABEL", 1e-10)
    assert not st.startswith("optimal") or _kyp._verify(R, P2, Q2, t2)[0] is None
    r = _kyp._with_retries([R], "feasibility", 0.999**2)
    assert not r["ok"]


def test_bisection_agrees_with_direct_sdp_and_costs_more_solves():
    for model, _ in LMI_SUITE[::5]:
        direct = jh.finite_frequency_linf(*model, -1.0, 1.0, method="lmi", executor="serial")
        bis = jh.finite_frequency_linf(*model, -1.0, 1.0, method="bisection", executor="serial")
        assert bool(bis.certified) and bool(direct.certified)
        np.testing.assert_allclose(bis.gamma, direct.gamma, rtol=1e-6)  # both tolerances
        assert float(bis.gamma) >= float(bis.lower)
        assert int(bis.n_solves) >= 10 * int(direct.n_solves)


def test_descriptor_with_singular_E_and_polynomial_models():
    # polynomial model G(xi) = N0 + N1 xi + N2 xi^2 (an LPM): E nilpotent, no finite pole
    rng = np.random.default_rng(3)
    num = rng.normal(size=(3, 2, 2)) + 1j * rng.normal(size=(3, 2, 2))
    den = np.eye(2)[None].astype(complex)
    E, A, B, C, D = (np.asarray(x) for x in kernels.local_descriptor(num, den))
    assert np.linalg.matrix_rank(E) < E.shape[0]
    x = np.linspace(-1, 1, 100_001)
    G = num[0] + num[1] * x[:, None, None] + num[2] * x[:, None, None] ** 2
    ref = np.linalg.svd(G, compute_uv=False)[:, 0].max()
    fast = jh.finite_frequency_linf(E, A, B, C, D, -1.0, 1.0)
    lmi = jh.finite_frequency_linf(E, A, B, C, D, -1.0, 1.0, method="lmi", executor="serial")
    np.testing.assert_allclose(fast.gamma, ref, rtol=1e-9)
    assert bool(lmi.certified) and str(lmi.realization_name) == "descriptor"
    assert float(fast.gamma) <= float(lmi.gamma) <= float(fast.gamma) * (1 + 1e-6)


# ------------------------------------------------------------------ global estimate (5)


@functools.cache
def _resonance_models(N=256):
    w0, zeta = 2 * np.pi * 27.5 / 256, 0.01
    csys = jh.StateSpace(
        [[0.0, 1.0], [-(w0**2), -2 * zeta * w0]], [[0.0], [w0**2]], [[1.0, 0.0]], [[0.0]], dt=None
    )
    sys = jh.c2d(csys, 1.0)
    ms = jh.multisine(N, np.arange(1, N // 2), key=jax.random.key(0))
    y = jh.simulate(sys, ms.u)
    w = 2 * np.pi * ms.bins / N
    models = jh.lrm(jh.dft(ms.u, ms.bins), jh.dft(y, ms.bins), 4, (2, 2, 2), frequency=w)
    return sys, models


def test_global_estimate_fast_lmi_grid_against_slicot():
    sys, models = _resonance_models()
    true = float(jh.hinf_norm(sys).gamma)
    fast = jh.hinf_from_local_models(models)
    lmi = jh.hinf_from_local_models(models, method="lmi", executor="serial")
    grid = jh.hinf_from_local_models(models, method="grid")
    assert abs(fast.gamma / true - 1) < 1e-8
    assert abs(lmi.gamma / true - 1) < 1e-6 and lmi.gamma >= fast.gamma
    assert abs(grid.gamma / true - 1) < 1e-4
    for r in (fast, lmi, grid):
        assert 20 * np.log10(true / r.gamma_at_grid) > 1.0  # the at-grid value misses
        assert r.gamma_k.shape == models.frequency.shape
    # the peak frequency: between bins 27 and 28 of 256
    f_true = float(jh.hinf_norm(sys).frequency)
    assert abs(float(fast.frequency) - f_true) < 1e-6
    assert 27 < float(fast.frequency) * 256 / (2 * np.pi) < 28
    assert lmi.n_certified >= 1 and lmi.stats["n_lmi"] >= lmi.n_certified
    assert "pruned" in set(lmi.status_name)
    assert all(np.isin(lmi.status_name[lmi.certified], ["certified", "certified-wide"]))
    assert lmi.gamma_lower <= lmi.gamma


def test_global_estimate_certify_all_and_executors():
    _, models = _resonance_models(64)
    serial = jh.hinf_from_local_models(models, method="lmi", certify_all=True, executor="serial")
    assert serial.n_certified == models.frequency.shape[0]
    with concurrent.futures.ThreadPoolExecutor(2) as ex:
        threaded = jh.hinf_from_local_models(models, method="lmi", prune_rtol=0.9, executor=ex)
    assert threaded.stats["n_lmi"] >= 3
    # one CVXPY problem per thread: the threads do not overwrite each other's parameters
    pick = threaded.certified
    np.testing.assert_allclose(threaded.gamma_k[pick], serial.gamma_k[pick], rtol=1e-9)


SCRIPT = """
import numpy as np
import jaxhinf as jh
# no `if __name__ == "__main__"` guard: the spawned workers must not re-run this file
E = np.ones((10, 1, 1)); A = (0.1 * np.arange(10) + 0.01j * (1 + np.arange(10)))[:, None, None]
B = C = np.ones((10, 1, 1)); D = np.zeros((10, 1, 1))
r = jh.finite_frequency_linf(E, A, B, C, D, -1.0, 1.0, method="lmi", executor="auto")
print("RESULT", ",".join(f"{g:.12g}" for g in r.gamma), int(r.certified.sum()))
"""


@pytest.mark.slow
def test_default_process_pool_from_a_script_without_main_guard(tmp_path):
    path = tmp_path / "unguarded.py"
    path.write_text(SCRIPT)
    out = subprocess.run([sys.executable, str(path)], capture_output=True, text=True,
                         timeout=SUBPROCESS_TIMEOUT, cwd=tmp_path)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT")]
    assert len(lines) == 1  # printed once: the workers did not run the script
    gammas, n_cert = lines[0].split()[1:]
    gammas = np.array([float(g) for g in gammas.split(",")])
    expected = 1 / (0.01 * (1 + np.arange(10)))  # 1 / distance of the pole from the segment
    np.testing.assert_allclose(gammas, expected, rtol=1e-6)
    assert int(n_cert) == 10 and np.all(gammas >= expected * (1 - 1e-12))


def test_global_estimate_dask_local_cluster():
    distributed = pytest.importorskip("distributed")
    _, models = _resonance_models()
    ref = jh.hinf_from_local_models(models, method="lmi", prune_rtol=0.3, executor="serial")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:  # fmt: skip
        with distributed.Client(cluster) as client:
            out = jh.hinf_from_local_models(
                models, method="lmi", prune_rtol=0.3, executor=client.get_executor()
            )
    np.testing.assert_allclose(out.gamma_k, ref.gamma_k, rtol=1e-9)


def test_global_estimate_batched_fast():
    _, models = _resonance_models()
    # two Monte Carlo "runs": the same models scaled by 1 and 2 (the norm scales with them)
    two = dataclasses.replace(
        models,
        frf=np.stack([models.frf, 2 * models.frf]),
        num=np.stack([models.num, 2 * models.num]),
        den=np.stack([models.den, models.den]),
        trans=np.stack([models.trans, models.trans]),
    )
    r = jh.hinf_from_local_models(two)
    one = jh.hinf_from_local_models(models)
    np.testing.assert_allclose(r.gamma, [one.gamma, 2 * one.gamma], rtol=1e-9)
    assert r.gamma_k.shape == (2, models.frequency.shape[0])
    with pytest.raises(jh.ShapeError, match="no batch dimensions"):
        jh.hinf_from_local_models(two, method="lmi")


# ------------------------------------------------------------------ bad input


def _simple():
    return np.eye(1), np.array([[0.2 + 0.01j]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))


def test_bad_input_errors():
    E, A, B, C, D = _simple()
    with pytest.raises(ValueError, match="r_min must be below r_max"):
        jh.finite_frequency_linf(E, A, B, C, D, 1.0, 1.0)
    with pytest.raises(ValueError, match="r_min must be below r_max"):
        jh.finite_frequency_linf(E, A, B, C, D, 0.5, -0.5)
    with pytest.raises(jh.NonFiniteError, match="A has non-finite"):
        jh.finite_frequency_linf(E, np.array([[np.nan]]), B, C, D, -1.0, 1.0)
    with pytest.raises(jh.NonFiniteError, match="r_min and r_max"):
        jh.finite_frequency_linf(E, A, B, C, D, -np.inf, 1.0)
    with pytest.raises(jh.ShapeError, match="expected B"):
        jh.finite_frequency_linf(E, A, np.ones((2, 1)), C, D, -1.0, 1.0)
    with pytest.raises(jh.ShapeError, match="E and A"):
        jh.finite_frequency_linf(np.eye(2), A, B, C, D, -1.0, 1.0)
    with pytest.raises(jh.ShapeError, match="matrix"):
        jh.finite_frequency_linf(E, A, np.ones(1), C, D, -1.0, 1.0)
    with pytest.raises(ValueError, match="method"):
        jh.finite_frequency_linf(E, A, B, C, D, -1.0, 1.0, method="kyp")
    with pytest.raises(TypeError, match="executor"):
        jh.finite_frequency_linf(E, A, B, C, D, -1.0, 1.0, method="lmi", executor=3)
    with pytest.raises(TypeError, match="LocalModels"):
        jh.hinf_from_local_models((E, A, B, C, D))
    _, models = _resonance_models()
    with pytest.raises(ValueError, match="prune_rtol"):
        jh.hinf_from_local_models(models, method="lmi", prune_rtol=1.5)
    with pytest.raises(ValueError, match="method"):
        jh.hinf_from_local_models(models, method="slicot")


def test_pole_on_the_segment_is_infinite():
    E, A, B, C, D = _simple()
    A = np.array([[0.3 + 0.0j]])  # a real pole inside [-1, 1]
    with pytest.warns(RuntimeWarning, match="pole on the segment"):
        r = jh.finite_frequency_linf(E, A, B, C, D, -1.0, 1.0)
    assert np.isinf(r.gamma) and str(r.status_name) == "pole"
    with pytest.warns(RuntimeWarning, match="pole on the segment"):
        r = jh.finite_frequency_linf(E, A, B, C, D, -1.0, 1.0, method="lmi")
    assert np.isinf(r.gamma) and str(r.status_name) == "pole" and not bool(r.certified)
    # outside the segment the same model is fine
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = jh.finite_frequency_linf(E, A, B, C, D, 0.5, 1.0)
    np.testing.assert_allclose(r.gamma, 1 / 0.2, rtol=1e-10)


def test_lmi_infeasible_at_every_gamma_is_reported():
    E, A, B, C, D = _simple()
    A = np.array([[0.3 + 0.0j]])
    s = _kyp.lmi_peak(E, A, B, C, D, -1.0, 1.0, 10.0)
    assert s.status == jh.Status.INFEASIBLE.code and not s.certified and np.isnan(s.gamma)
    b = _kyp.lmi_peak(E, A, B, C, D, -1.0, 1.0, 10.0, mode="bisection")
    assert not b.certified and np.isnan(b.gamma)


def test_lmi_with_far_poles_is_certified_in_one_solve():
    # local models have poles far outside their range (|lambda| ~ 1e3-1e4 in the scaled
    # variable); the row-scaled modal realization keeps the SDP well posed
    rng = np.random.default_rng(8)
    _, modal = random_descriptor_model(rng, 4, 2, 2)
    lam = modal[0].copy()
    lam[2:] = [3.8e3 + 50j, -2.0e2 + 3j]
    b, c = modal[1], modal[2] * np.array([1.0, 1.0, 60.0, 8.0])
    T = np.eye(4) + 0.3 * rng.normal(size=(4, 4))
    E, A, B, C = T, T @ np.diag(lam), T @ b, c
    ref = _reference_peak((lam, b, c, modal[3]))
    r = jh.finite_frequency_linf(E, A, B, C, modal[3], -1.0, 1.0, method="lmi", executor="serial")
    assert bool(r.certified) and str(r.realization_name) == "modal" and int(r.n_solves) == 1
    assert abs(float(r.gamma) - ref) <= 1e-6 * ref


def test_rank_deficient_local_models_are_flagged_and_left_out():
    """Lines the input does not excite give rank-deficient regressions (solver='svd' returns
    their minimum-norm fit): flagged, warned, left out of both maxima; none left: nan."""
    r, t = 0.95, 0.5  # a resonance at line 0.5 N / (2 pi) = 10.2, below the unexcited lines
    sys = jh.StateSpace([[2 * r * np.cos(t), -(r**2)], [1.0, 0.0]], [[1.0], [0.0]],
                        [[0.0, 0.1]], [[0.0]])  # fmt: skip
    N = 128
    bins = np.arange(1, N // 2)
    gap = (bins >= 25) & (bins < 46)  # wider than a window of 2 * 6 + 1 lines
    ms = jh.multisine(N, bins[~gap], key=jax.random.key(0))  # lines 25..45 carry no input
    U, Y = jh.dft(ms.u, bins), jh.dft(jh.simulate(sys, ms.u), bins)
    w = 2 * np.pi * bins / N
    with pytest.raises(jh.InputError, match="rank deficient"):
        jh.lrm(U, Y, 6, (2, 2, 2), frequency=w)  # the default solver refuses
    m = jh.lrm(U, Y, 6, (2, 2, 2), frequency=w, solver="svd")  # exact for this system
    bad = ~np.asarray(m.full_rank)
    assert bad.any()
    truth = float(jh.hinf_norm(sys).gamma)
    for method in ("fast", "grid"):
        with pytest.warns(RuntimeWarning, match="rank-deficient regression"):
            est = jh.hinf_from_local_models(m, method=method)
        assert np.all(est.status_name[bad] == "rank-deficient") and np.all(np.isnan(est.gamma_k[bad]))
        assert not bad[int(est.bin)] and abs(float(est.gamma) / truth - 1) < 1e-6
    m0 = jh.lrm(np.zeros_like(np.asarray(U)), Y, 6, (2, 2, 2), frequency=w, solver="svd")
    with pytest.warns(RuntimeWarning, match="rank-deficient"):
        est = jh.hinf_from_local_models(m0)
    assert np.isnan(est.gamma) and np.isnan(est.gamma_at_grid)
    assert set(est.status_name) == {"rank-deficient"}


def test_non_finite_local_models_are_refused_naming_the_argument():
    sys = jh.StateSpace([[0.9]], [[1.0]], [[0.1]], [[0.0]])
    ms = jh.multisine(128, np.arange(1, 64), key=jax.random.key(0))
    w = 2 * np.pi * ms.bins / 128
    m = jh.lrm(jh.dft(ms.u, ms.bins), jh.dft(jh.simulate(sys, ms.u), ms.bins), 3, (1, 1, 1),
               frequency=w)  # fmt: skip
    broken = dataclasses.replace(m, frf=m.frf.at[5, 0, 0].set(np.nan))
    with pytest.raises(jh.NonFiniteError, match=r"models: 1 local model\(s\) are not finite"):
        jh.hinf_from_local_models(broken)
