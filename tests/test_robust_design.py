"""Control-relevant nominal model (25), H-infinity synthesis C^NP and robust synthesis C^RP.

References are independent of the code under test: dense numpy frequency responses, SLICOT
AB13DD norms (jaxhinf.robust.criterion), SLICOT AB09AD balanced truncation called here
directly, and Delta samples on the boundary of the model set. Tolerances: exact recovery to
1e-6 (the brief), gamma of SB10AD against AB13DD to 1 % (SB10AD stops its gamma iteration at
a relative tolerance), frequency-response identities to 1e-10.
"""

import time

import numpy as np
import pytest

import jaxhinf as jh
import jaxhinf.robust as rb
import jaxhinf.robust._hinf_synthesis as syn
from jaxhinf._errors import IllPosedError, SolverError

W_GRID = np.linspace(0.01, np.pi, 80)


def fr(sys, w=W_GRID):
    A, B, C, D = (np.asarray(X, np.float64) for X in (sys.A, sys.B, sys.C, sys.D))
    z = np.exp(1j * w)
    if A.shape[0] == 0:
        return np.broadcast_to(D, z.shape + D.shape).astype(complex)
    X = np.linalg.solve(
        z[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(B, z.shape + B.shape)
    )
    return C @ X + D


def static(D):
    D = np.atleast_2d(np.asarray(D, float))
    return jh.StateSpace(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D)


@pytest.fixture(scope="module")
def mimo():
    """A stable 2 x 2 plant of order 4 (two lightly coupled resonances) and a static controller."""
    rng = np.random.default_rng(3)
    poles = [0.9 * np.exp(0.4j), 0.8 * np.exp(1.3j)]
    A = np.zeros((4, 4))
    for k, z in enumerate(poles):
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[z.real, z.imag], [-z.imag, z.real]]
    B = rng.standard_normal((4, 2)) * 0.3
    C = rng.standard_normal((2, 4)) * 0.3
    P = jh.StateSpace(A, B, C, np.zeros((2, 2)))
    K = static(0.2 * np.eye(2))
    assert rb.internally_stable(P, K)
    return P, K


@pytest.fixture(scope="module")
def siso():
    """A resonant SISO model, a weak C^exp and performance-heavy weights (C^NP is fragile)."""
    P = jh.StateSpace([[1.6, -0.8], [1.0, 0.0]], [[1.0], [0.0]], [[0.1, 0.08]], [[0.0]])
    C = static([[0.5]])
    a = 10.0
    return P, C, np.diag([a, 1.0]), np.diag([1 / a, 1.0])


def grid_error(P_o, P_hat, C, W=None, V=None):
    m = sum(P_o.shape)
    Wf = np.eye(m) if W is None else W
    Vf = np.eye(m) if V is None else V
    T = fr(rb.four_block(P_o, C)) - fr(rb.four_block(P_hat, C))
    return float(np.max(np.linalg.svd(Wf @ T @ Vf, compute_uv=False)[:, 0]))


# -- control_relevant_fit ------------------------------------------------------------------


def test_fit_recovers_exact_order(mimo):
    P, K = mimo
    W = np.diag([2.0, 1.0, 1.0, 0.5])
    fit = rb.control_relevant_fit(P, K, W, None, order=4, n_grid=150)
    assert fit.order == 4 and fit.status_name == "ok"
    assert fit.weighted_error < 1e-6
    assert grid_error(P, fit.P_hat, K, W) < 1e-6  # independent check on another grid
    assert fit.criterion.value == pytest.approx(rb.criterion(P, K, W).value, rel=1e-6)
    assert jh.is_stable(fit.P_hat)


def test_fit_from_frf_data(mimo):
    P, K = mimo
    w = np.linspace(0.005, np.pi, 300)
    fit = rb.control_relevant_fit(fr(P, w), K, order=4, frequencies=w)
    assert fit.weighted_error < 1e-6


def test_fit_reduced_order_beats_balanced_truncation(mimo):
    from slycot import ab09ad

    P, K = mimo
    A, B, C, D = (np.asarray(X) for X in (P.A, P.B, P.C, P.D))
    nr, Ar, Br, Cr, _ = ab09ad("D", "B", "N", 4, 2, 2, A, B, C, nr=2, tol=0.0)[:5]
    bt = jh.StateSpace(Ar[:nr, :nr], Br[:nr], Cr[:, :nr], D)
    fit = rb.control_relevant_fit(P, K, order=2, n_grid=150)
    e_fit, e_bt = grid_error(P, fit.P_hat, K), grid_error(P, bt, K)
    assert fit.order == 2 and jh.is_stable(fit.P_hat)
    assert e_fit < e_bt, (e_fit, e_bt)
    assert fit.weighted_error <= fit.weighted_error_initial + 1e-12


def test_fit_bad_input(mimo):
    P, K = mimo
    with pytest.raises(ValueError, match="order must be an integer"):
        rb.control_relevant_fit(P, K, order=-1)
    with pytest.raises(ValueError, match=r"frequencies .* are required"):
        rb.control_relevant_fit(np.ones((5, 2, 2)), K, order=2)
    with pytest.raises(ValueError, match="must have shape"):
        rb.control_relevant_fit(np.ones((5, 2, 2)), K, order=2, frequencies=np.ones(4))
    with pytest.raises(ValueError, match=r"\(0, pi\]"):
        rb.control_relevant_fit(np.ones((2, 2, 2)), K, order=2, frequencies=[0.0, 1.0])
    with pytest.raises(ValueError, match="C must have shape"):
        rb.control_relevant_fit(P, static(np.ones((1, 2))), order=2)


# -- hinf_synthesis ------------------------------------------------------------------------


def test_generalized_plant_closes_to_weighted_four_block(siso):
    P, C, W, V = siso
    G = rb.four_block_generalized_plant(P, W, V)
    lhs = fr(jh.lft(G, C))
    rhs = W @ fr(rb.four_block(P, C)) @ V
    np.testing.assert_allclose(lhs, rhs, atol=1e-10)


def test_bilinear_map_roundtrip_and_norm(mimo):
    P, _ = mimo
    A, B, C, D = (np.asarray(X) for X in (P.A, P.B, P.C, P.D))
    back = syn._c2d(*syn._d2c(A, B, C, D))
    for X, Y in zip(back, (A, B, C, D)):
        np.testing.assert_allclose(X, Y, atol=1e-12)
    Ac, Bc, Cc, Dc = syn._d2c(A, B, C, D)
    # G_c(j tan(w/2)) = G_d(e^{jw})
    w = 0.7
    s = 1j * np.tan(w / 2)
    Gc = Cc @ np.linalg.solve(s * np.eye(4) - Ac, Bc) + Dc
    np.testing.assert_allclose(Gc, fr(P, np.array([w]))[0], atol=1e-12)


def test_hinf_synthesis_is_optimal_and_checked(siso):
    P, C, W, V = siso
    res = rb.hinf_synthesis(P, W, V)
    assert res.criterion.stable
    assert res.criterion.value == pytest.approx(res.gamma, rel=1e-2)
    assert res.criterion.value < rb.criterion(P, C, W, V).value


def test_hinf_synthesis_mimo(mimo):
    P, K = mimo
    res = rb.hinf_synthesis(P)
    assert res.criterion.stable and res.criterion.value == pytest.approx(res.gamma, rel=1e-2)
    assert res.criterion.value < rb.criterion(P, K).value


def test_controller_at_the_margin_above_python_controls_optimum(siso, mimo):
    """gamma_optimal is SB10AD's optimum as python-control's hinfsyn finds it on the same
    (bilinear-mapped, D22-free) continuous plant; the controller is built for
    (1 + margin) gamma_optimal and AB13DD's norm of the closed loop lies between the two."""
    import control

    for P, W, V, margin in ((siso[0], siso[2], siso[3], 1e-3), (mimo[0], None, None, 1e-2)):
        res = rb.hinf_synthesis(P, W, V, margin=margin)
        G = rb.four_block_generalized_plant(P, W, V)
        A, B, C, D = syn._d2c(*(np.asarray(X) for X in (G.A, G.B, G.C, G.D)))
        p, q = P.shape
        D = D.copy()
        D[-p:, -q:] = 0.0  # the loop shift: the optimal level does not depend on D22
        _, _, ref, _ = control.hinfsyn(control.ss(A, B, C, D), p, q)
        assert res.gamma_optimal == pytest.approx(ref, rel=1e-6)
        assert res.gamma == pytest.approx((1 + margin) * ref, rel=1e-6)
        J = res.criterion.value
        assert res.criterion.stable and ref * (1 - 1e-6) <= J <= res.gamma * (1 + 1e-6)
        assert J > ref * (1 + margin / 10)  # built for the level asked, not the optimum


def test_a_controller_that_misses_its_level_is_refused(siso, monkeypatch):
    """SB10AD's answer is checked by AB13DD: a level it does not reach raises, never returns."""
    P, _, W, V = siso
    real = syn._run_sb10ad

    def claims_too_much(*args):
        gam, gam_opt, *rest = real(*args)
        return (gam / 2, gam_opt / 2, *rest)

    monkeypatch.setattr(syn, "_run_sb10ad", claims_too_much)
    with pytest.raises(SolverError, match=r"above its level gamma = .*use a larger margin"):
        rb.hinf_synthesis(P, W, V)


@pytest.mark.parametrize("margin", [-1e-3, 1.0, True, "0.01", float("nan")])
def test_margin_must_be_in_zero_one(siso, margin):
    P, _, W, V = siso
    with pytest.raises(jh.InputError, match=r"margin must be a number in \[0, 1\)"):
        rb.hinf_synthesis(P, W, V, margin=margin)


def test_ill_posed_rejected_before_solver(siso, monkeypatch):
    P, _, _, _ = siso

    def boom(*args, **kwargs):
        raise AssertionError("SB10AD must not be called on an ill-posed problem")

    monkeypatch.setattr(syn, "_run_sb10ad", boom)
    t = time.perf_counter()
    with pytest.raises(IllPosedError, match=r"D12 .* full column rank"):
        rb.hinf_synthesis(P, W=np.diag([1.0, 0.0]))  # control input not penalized
    with pytest.raises(IllPosedError, match=r"D21 .* full row rank"):
        rb.hinf_synthesis(P, V=np.diag([0.0, 1.0]))  # measurement noise-free
    assert time.perf_counter() - t < 5.0


def test_undetectable_mode_rejected():
    # an unstable mode not seen by the measurement
    G = jh.StateSpace(
        np.diag([1.5, 0.5]),
        [[1.0, 1.0], [1.0, 1.0]],
        [[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]],
        [[0.0, 1.0], [0.0, 1.0], [1.0, 0.0]],
    )
    with pytest.raises(IllPosedError, match="not detectable"):
        rb.check_hinf_assumptions(G, 1, 1)


def test_solver_timeout_raises_solver_error(siso, monkeypatch):
    P, _, W, V = siso
    monkeypatch.setattr(syn, "_WORKER", "import time; time.sleep(60)")
    t = time.perf_counter()
    with pytest.raises(SolverError, match=r"did not finish within 1.0 s"):
        rb.hinf_synthesis(P, W, V, timeout=1.0)
    assert time.perf_counter() - t < 10.0


def test_solver_failure_raises_solver_error(siso, monkeypatch):
    P, _, W, V = siso
    monkeypatch.setattr(syn, "_WORKER", "import sys; sys.stderr.write('boom'); sys.exit(3)")
    with pytest.raises(SolverError, match="SB10AD failed: boom"):
        rb.hinf_synthesis(P, W, V)


def test_hinf_bad_input(siso):
    P, _, _, _ = siso
    G = rb.four_block_generalized_plant(P)
    with pytest.raises(ValueError, match="n_con"):
        rb.hinf_controller(G, 1, 5)
    with pytest.raises(ValueError, match="timeout must be"):
        rb.hinf_controller(G, 1, 1, timeout=-1)


# -- robust synthesis ----------------------------------------------------------------------


def test_uncertain_plant_matches_dual_youla(siso):
    P, C, W, V = siso
    dy = rb.dual_youla(P, C, W, V)
    M = fr(jh.lft(rb.uncertain_generalized_plant(dy), C))
    ref = fr(dy.generalized_plant())
    np.testing.assert_allclose(M, ref, atol=1e-9)
    assert np.max(np.abs(M[:, :1, :1])) < 1e-10  # M11 = 0 for C^exp
    # and closing a Delta gives W T(P(Delta), C) V
    d = rb.random_delta(0.3, 1, 1, 1.0, 2, seed=1)[1]
    # upper LFT F_u(M, Delta) by the explicit formula
    Mf = fr(jh.lft(rb.uncertain_generalized_plant(dy), C))
    Df = fr(d)
    Fu = Mf[:, 1:, 1:] + Mf[:, 1:, :1] @ Df @ np.linalg.inv(1 - Mf[:, :1, :1] @ Df) @ Mf[:, :1, 1:]
    np.testing.assert_allclose(Fu, W @ fr(rb.four_block(dy.plant(d), C)) @ V, atol=1e-9)


def test_robust_synthesis_beats_fragile_nominal_controller(siso):
    P, C, W, V = siso
    gamma = 0.3
    dy = rb.dual_youla(P, C, W, V)
    c_np = rb.hinf_synthesis(P, W, V).controller
    wc_exp = rb.worst_case_performance(dy, C, gamma, n_samples=10, n_grid=100)
    wc_np = rb.worst_case_performance(dy, c_np, gamma, n_samples=10, n_grid=100)
    res = rb.robust_synthesis(dy, gamma, n_iter=2, n_grid=100, n_samples=10)
    wc_rp = res.performance
    # (28) for C^exp; the mu bound is an upper bound of the samples (to grid resolution)
    assert wc_exp.sampled <= wc_exp.nominal + gamma + 1e-9
    for wc in (wc_exp, wc_np, wc_rp):
        assert wc.sampled <= wc.mu_bound * 1.01
    # C^NP is nominally best but fragile; C^RP has a far smaller worst case
    assert wc_np.nominal < wc_rp.nominal < wc_exp.nominal
    assert wc_rp.sampled < 0.5 * wc_np.sampled
    assert wc_rp.static_bound < wc_np.static_bound
    assert wc_rp.robust_stability < 1


def test_robust_bad_input(siso):
    P, C, W, V = siso
    dy = rb.dual_youla(P, C, W, V)
    with pytest.raises(TypeError, match="model_set must be a DualYoula"):
        rb.robust_synthesis(P, 0.1)
    with pytest.raises(ValueError, match="gamma must be a float > 0"):
        rb.robust_synthesis(dy, -1.0)
    with pytest.raises(ValueError, match="C must have shape"):
        rb.worst_case_performance(dy, static(np.ones((2, 1))), 0.1)


def test_beta_per_frequency_is_the_smallest_feasible_beta():
    # closed form beta = sigma_max(B (I - T^H T)^{-1/2}) against the definition: at beta the
    # scaled norm is 1, just below it it exceeds 1; inf exactly where ||T|| >= 1
    from jaxhinf.robust._mu import _beta_per_freq

    rng = np.random.default_rng(0)
    K, q, p = 300, 2, 2
    Mf = 0.3 * (rng.normal(size=(K, 4, 4)) + 1j * rng.normal(size=(K, 4, 4)))
    gamma, d = 0.8, rng.uniform(0.5, 2.0, K)
    beta = _beta_per_freq(Mf, p, q, gamma, d)
    dd = d[:, None, None]
    T = np.concatenate([gamma * Mf[:, :q, :p], gamma * dd * Mf[:, :q, p:]], axis=2)
    B = np.concatenate([Mf[:, q:, :p] / dd, Mf[:, q:, p:]], axis=2)
    ok = np.isfinite(beta)
    assert 50 < ok.sum() < K  # both cases occur
    np.testing.assert_array_equal(ok, np.linalg.svd(T, compute_uv=False)[:, 0] < 1)

    def scaled_norm(b):
        N = np.concatenate([T[ok], B[ok] / b[:, None, None]], axis=1)
        return np.linalg.svd(N, compute_uv=False)[:, 0]

    np.testing.assert_allclose(scaled_norm(beta[ok]), 1.0, atol=1e-12)
    assert np.all(scaled_norm(beta[ok] * (1 - 1e-8)) > 1)


@pytest.mark.slow
def test_dk_iteration_is_insensitive_to_rounding(siso):
    """The plant perturbed by 1e-12 relative in 10 random directions: D-K lands on the same
    controller (its worst case, mu bound and D-scale to 1e-6; the K-steps' gammas alike)."""
    P, C, W, V = siso

    def dk(plant):
        res = rb.robust_synthesis(rb.dual_youla(plant, C, W, V), 0.3, n_iter=2, n_grid=100,
                                  n_samples=10)  # fmt: skip
        pf = res.performance
        return np.array([pf.nominal, pf.sampled, pf.mu_bound, pf.static_bound, res.d_scale,
                         *(g for h in res.history for g in h[1:])])  # fmt: skip

    ref = dk(P)
    rng = np.random.default_rng(16)
    A, B, Cm, D = (np.asarray(X) for X in (P.A, P.B, P.C, P.D))
    for _ in range(10):
        pert = [X * (1 + 1e-12 * rng.standard_normal(X.shape)) for X in (A, B, Cm)]
        np.testing.assert_allclose(dk(jh.StateSpace(*pert, D)), ref, rtol=1e-6)


def test_static_plant_with_static_weights_is_refused_before_slicot():
    with pytest.raises(jh.InputError, match="G has no states"):
        rb.hinf_synthesis(static([[1.0]]), np.eye(2), np.eye(2))


def test_the_solver_worker_ignores_modules_in_the_current_directory(siso, tmp_path, monkeypatch):
    """A slycot.py where the user runs jaxhinf is never imported by the SB10AD subprocess."""
    P, _, W, V = siso
    (tmp_path / "slycot.py").write_text(
        "import pathlib; pathlib.Path('planted-ran').write_text('x'); raise SystemExit(7)\n"
    )
    monkeypatch.chdir(tmp_path)
    res = rb.hinf_synthesis(P, W, V)
    assert np.isfinite(res.gamma) and not (tmp_path / "planted-ran").exists()
