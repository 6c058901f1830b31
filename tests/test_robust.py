"""jaxhinf.robust: four-block T(P, C) (8), criterion (7), coprime factorizations, the dual-Youla
set (27)-(29), the bound (28) and Procedure 4 (30)-(31) of Oomen et al. 2014.

References are independent of the code under test: dense numpy frequency-response formulas
(inverses of complex matrices at every grid point), SLICOT norms, and simulations of the
state-space Delta_o. Tolerances: frequency-response identities to 1e-10 (rounding of products
of small well-conditioned matrices), Procedure 4 to 1e-10 relative to the signal size.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from _reference import assert_documented

import jaxhinf as jh
import jaxhinf.robust as rb

W_GRID = np.linspace(0.0, np.pi, 97)


def fr(sys, w=W_GRID):
    """Reference frequency response C (zI - A)^{-1} B + D by dense numpy solves (no JAX)."""
    A, B, C, D = (np.asarray(X, np.float64) for X in (sys.A, sys.B, sys.C, sys.D))
    z = np.exp(1j * np.asarray(w, np.float64))
    if A.shape[0] == 0:
        return np.broadcast_to(D, z.shape + D.shape).astype(complex)
    X = np.linalg.solve(
        z[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(B, z.shape + B.shape)
    )
    return C @ X + D


def herm(G):
    return np.conj(np.swapaxes(G, -1, -2))


def rand_sys(rng, n, p, q, radius, dt=1.0, feedthrough=True):
    A = rng.standard_normal((n, n))
    A *= radius / np.max(np.abs(np.linalg.eigvals(A)))
    D = rng.standard_normal((p, q)) if feedthrough else np.zeros((p, q))
    return jh.StateSpace(A, rng.standard_normal((n, q)), rng.standard_normal((p, n)), D, dt=dt)


def lqg(P):
    """Observer-based stabilizing controller for u = -C y (our sign: u = r1 + C (r2 - y))."""
    A, B, Cp, D = (np.asarray(X) for X in (P.A, P.B, P.C, P.D))
    n, q = B.shape
    p = Cp.shape[0]
    X = scipy.linalg.solve_discrete_are(A, B, np.eye(n), np.eye(q))
    K = np.linalg.solve(np.eye(q) + B.T @ X @ B, B.T @ X @ A)
    S = scipy.linalg.solve_discrete_are(A.T, Cp.T, np.eye(n), np.eye(p))
    L = A @ S @ Cp.T @ np.linalg.inv(Cp @ S @ Cp.T + np.eye(p))
    Ac = A - B @ K - L @ Cp + L @ D @ K
    return jh.StateSpace(Ac, L, K, np.zeros((q, p)), dt=P.dt)


def dense_T(P, C, w=W_GRID):
    Pw, Cw = fr(P, w), fr(C, w)
    q = Pw.shape[-1]
    S = np.linalg.inv(np.eye(q) + Cw @ Pw)
    left = np.concatenate([Pw, np.broadcast_to(np.eye(q), Pw.shape[:-2] + (q, q))], axis=-2)
    right = np.concatenate([Cw, np.broadcast_to(np.eye(q), Cw.shape[:-2] + (q, q))], axis=-1)
    return left @ S @ right


def assert_stable(*systems):
    for s in systems:
        if s.n_states:
            assert np.max(np.abs(np.linalg.eigvals(np.asarray(s.A)))) < 1


def unstable_setup(seed=0, n=3, p=2, q=1):
    rng = np.random.default_rng(seed)
    P = rand_sys(rng, n, p, q, 1.15)
    return P, lqg(P)


def stable_setup(seed=1, p=2, q=2):
    """Stable model and a stable small-gain controller (Procedure 4 needs a stable C)."""
    rng = np.random.default_rng(seed)
    P = rand_sys(rng, 3, p, q, 0.8)
    Cs = rand_sys(rng, 2, q, p, 0.5)
    k = 0.5 / (jh.hinf_norm(P).gamma * jh.hinf_norm(Cs).gamma)
    C = jh.StateSpace(Cs.A, Cs.B, k * Cs.C, k * Cs.D)
    return P, C


def weights(p, q, dt=1.0):
    """Stable, minimum-phase dynamic weights W on [y; u] and V on [r2; r1]."""
    Wy = jh.StateSpace(0.7 * np.eye(p), np.eye(p), 0.6 * np.eye(p), 2.0 * np.eye(p), dt=dt)
    Vy = jh.StateSpace(0.5 * np.eye(p), np.eye(p), -0.3 * np.eye(p), 0.5 * np.eye(p), dt=dt)
    W = jh.append(
        Wy,
        jh.StateSpace(np.zeros((0, 0)), np.zeros((0, q)), np.zeros((q, 0)), 0.7 * np.eye(q), dt=dt),
    )
    V = jh.append(
        Vy,
        jh.StateSpace(np.zeros((0, 0)), np.zeros((0, q)), np.zeros((q, 0)), 1.3 * np.eye(q), dt=dt),
    )
    return W, V


# ------------------------------------------------------------------------ four block (8), (7)


@pytest.mark.parametrize("seed, p, q", [(0, 2, 1), (3, 2, 2)])
def test_four_block_matches_dense_frequency_response(seed, p, q):
    P, C = unstable_setup(seed, 3, p, q)
    T = rb.four_block(P, C)
    assert T.shape == (p + q, p + q)
    assert rb.internally_stable(P, C)
    ref = dense_T(P, C)
    np.testing.assert_allclose(fr(T), ref, rtol=0, atol=1e-10 * np.max(np.abs(ref)))


def test_criterion_is_slicot_norm_of_weighted_loop_and_flags_instability():
    P, C = unstable_setup(0)
    W, V = weights(2, 1)
    res = rb.criterion(P, C, W, V)
    assert res.stable and res.spectral_radius < 1
    w = np.linspace(0, np.pi, 4001)
    dense = fr(W, w) @ dense_T(P, C, w) @ fr(V, w)
    grid_peak = np.max(np.linalg.svd(dense, compute_uv=False))
    assert grid_peak <= res.value * (1 + 1e-10)
    assert grid_peak >= res.value * (1 - 1e-3)  # the grid resolves the peak to 0.1 %
    # no controller: the unstable plant is not stabilized -> inf and a flag, not a number
    zero = jh.StateSpace(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.zeros((1, 2)))
    bad = rb.criterion(P, zero)
    assert bad.value == np.inf and not bad.stable and bad.spectral_radius >= 1


# ------------------------------------------------------------------------ factorizations


@pytest.mark.parametrize("seed, p, q", [(0, 2, 1), (4, 1, 2), (5, 2, 2)])
def test_normalized_coprime_factorizations(seed, p, q):
    rng = np.random.default_rng(seed)
    P = rand_sys(rng, 3, p, q, 1.2)
    Pw = fr(P)
    r = rb.normalized_rcf(P)
    l = rb.normalized_lcf(P)
    assert_stable(r.N, r.D, r.X, r.Y, l.N, l.D, l.X, l.Y)
    N, D, X, Y = (fr(s) for s in (r.N, r.D, r.X, r.Y))
    np.testing.assert_allclose(N @ np.linalg.inv(D), Pw, atol=1e-10 * np.max(np.abs(Pw)))
    np.testing.assert_allclose(
        herm(N) @ N + herm(D) @ D, np.broadcast_to(np.eye(q), D.shape), atol=1e-10
    )
    # Bezout with stable X, Y: coprime
    np.testing.assert_allclose(X @ N + Y @ D, np.broadcast_to(np.eye(q), D.shape), atol=1e-10)
    N, D, X, Y = (fr(s) for s in (l.N, l.D, l.X, l.Y))
    np.testing.assert_allclose(np.linalg.inv(D) @ N, Pw, atol=1e-10 * np.max(np.abs(Pw)))
    np.testing.assert_allclose(
        N @ herm(N) + D @ herm(D), np.broadcast_to(np.eye(p), D.shape), atol=1e-10
    )
    np.testing.assert_allclose(N @ X + D @ Y, np.broadcast_to(np.eye(p), D.shape), atol=1e-10)


def test_weighted_normalized_factorization_of_controller():
    _, C = unstable_setup(0)  # C is 1 x 2 (LQG): any stabilizable C works
    q, p = C.shape
    Wy = jh.StateSpace(0.7 * np.eye(p), np.eye(p), 0.6 * np.eye(p), 2.0 * np.eye(p))
    Wu = np.array([[0.4]])
    f = rb.weighted_normalized_factorization(C, W_u=Wu, W_y=Wy)
    assert_stable(f.N, f.D, f.X, f.Y)
    Nc, Dc = fr(f.N), fr(f.D)
    Cw = fr(C)
    np.testing.assert_allclose(Nc @ np.linalg.inv(Dc), Cw, atol=1e-10 * np.max(np.abs(Cw)))
    G = np.concatenate([fr(Wy) @ Dc, -Wu @ Nc], axis=-2)  # W [D_c; -N_c]
    np.testing.assert_allclose(herm(G) @ G, np.broadcast_to(np.eye(p), Dc.shape), atol=1e-10)
    np.testing.assert_allclose(
        fr(f.X) @ Nc + fr(f.Y) @ Dc, np.broadcast_to(np.eye(p), Dc.shape), atol=1e-9
    )
    # a full (non block-diagonal) W: the same property with W [D_c; -N_c]
    rng = np.random.default_rng(7)
    Wfull = np.eye(p + q) + 0.3 * rng.standard_normal((p + q, p + q))
    g = rb.weighted_normalized_factorization(C, W=Wfull)
    G = Wfull @ np.concatenate([fr(g.D), -fr(g.N)], axis=-2)
    np.testing.assert_allclose(herm(G) @ G, np.broadcast_to(np.eye(p), Dc.shape), atol=1e-10)
    # identity weights: the normalized right coprime factorization
    h = rb.weighted_normalized_factorization(C)
    G = np.concatenate([fr(h.N), fr(h.D)], axis=-2)
    np.testing.assert_allclose(herm(G) @ G, np.broadcast_to(np.eye(p), Dc.shape), atol=1e-10)


def test_v_normalized_lcf_and_robust_control_relevant_factorization():
    P, C = unstable_setup(3, 3, 2, 2)
    p, q = P.shape
    _, V = weights(p, q)
    lcf = rb.weighted_normalized_lcf(C, V=V)
    Vw = fr(V)
    G = np.concatenate([fr(lcf.N), fr(lcf.D)], axis=-1) @ Vw
    np.testing.assert_allclose(
        G @ herm(G), np.broadcast_to(np.eye(q), G.shape[:-2] + (q, q)), atol=1e-10
    )
    np.testing.assert_allclose(
        np.linalg.inv(fr(lcf.D)) @ fr(lcf.N), fr(C), atol=1e-9 * np.max(np.abs(fr(C)))
    )
    f = rb.robust_control_relevant_factorization(P, C, V=V)
    assert_stable(f.N, f.D)
    Nh, Dh, Cw, Pw = fr(f.N), fr(f.D), fr(C), fr(P)
    np.testing.assert_allclose(Nh @ np.linalg.inv(Dh), Pw, atol=1e-10 * np.max(np.abs(Pw)))
    eye_q = np.broadcast_to(np.eye(q), Dh.shape)
    np.testing.assert_allclose(fr(f.X) @ Nh + fr(f.Y) @ Dh, eye_q, atol=1e-10)  # Bezout
    # the defining property: (D^ + C N^)^{-1} [C, I] V is co-inner
    M12 = np.linalg.inv(Dh + Cw @ Nh) @ np.concatenate([Cw, eye_q], axis=-1) @ Vw
    np.testing.assert_allclose(M12 @ herm(M12), eye_q, atol=1e-10)


# ------------------------------------------------------------------------ dual-Youla set (27)


@pytest.mark.parametrize("setup", ["unstable", "stable"])
def test_dual_youla_round_trip_and_lft(setup):
    P, C = unstable_setup(0) if setup == "unstable" else stable_setup(1)
    p, q = P.shape
    W, V = weights(p, q)
    dy = rb.dual_youla(P, C, W, V)
    rng = np.random.default_rng(11)
    for _ in range(3):
        # a random P_o near P^: the model plus a small stable perturbation
        E = rand_sys(rng, 2, p, q, 0.7)
        s = 0.05 / jh.hinf_norm(E).gamma
        P_o = jh.parallel(P, jh.StateSpace(E.A, E.B, s * E.C, s * E.D))
        d = dy.delta_from_plant(P_o)
        assert_stable(d)
        ref = fr(P_o)
        np.testing.assert_allclose(fr(dy.plant(d)), ref, atol=1e-9 * np.max(np.abs(ref)))
        # (29) directly, densely: D_c^{-1} (I + P_o C)^{-1} (P_o - P^) D^
        Pow, Cw = fr(P_o), fr(C)
        d29 = (
            np.linalg.inv(fr(dy.controller.D))
            @ np.linalg.inv(np.eye(p) + Pow @ Cw)
            @ (Pow - fr(P))
            @ fr(dy.model.D)
        )
        np.testing.assert_allclose(fr(d), d29, atol=1e-10 * max(1.0, np.max(np.abs(d29))))
    # Delta -> P(Delta) -> Delta, and F_u(M^, Delta) = W T(P(Delta), C) V
    Delta = rb.random_delta(0.3, p, q, 1.0, 2, seed=2)[1]
    back = dy.delta_from_plant(dy.plant(Delta))
    np.testing.assert_allclose(fr(back), fr(Delta), atol=1e-9)
    M12, M21, M22 = (fr(M) for M in dy.factors())
    lft = M22 + M21 @ fr(Delta) @ M12
    np.testing.assert_allclose(
        fr(rb.weighted_four_block(dy.plant(Delta), C, W, V)), lft, atol=1e-9 * np.max(np.abs(lft))
    )
    Mg = fr(dy.generalized_plant())
    np.testing.assert_allclose(Mg[:, :q, :p], 0, atol=1e-12)  # M11 = 0
    np.testing.assert_allclose(Mg[:, q:, p:], M22, atol=1e-12)
    # M21 inner, M12 co-inner (the two halves of (28))
    np.testing.assert_allclose(
        herm(M21) @ M21, np.broadcast_to(np.eye(p), M21.shape[:-2] + (p, p)), atol=1e-10
    )
    np.testing.assert_allclose(
        M12 @ herm(M12), np.broadcast_to(np.eye(q), M12.shape[:-2] + (q, q)), atol=1e-10
    )


BOUND_EXCESS = {}


@pytest.mark.parametrize("setup", ["unstable", "stable"])
def test_bound_28_on_100_random_delta(setup):
    P, C = unstable_setup(0) if setup == "unstable" else stable_setup(1)
    p, q = P.shape
    W, V = weights(p, q)
    dy = rb.dual_youla(P, C, W, V)
    gamma = 0.4
    wc = dy.worst_case(gamma, n_samples=100, seed=3)
    assert wc.values.shape == (100,) and np.all(np.isfinite(wc.values))  # all stabilized
    excess = wc.values - wc.nominal - gamma
    BOUND_EXCESS[setup] = float(np.max(excess))
    print(
        f"(28) {setup}: J(P^)={wc.nominal:.6g}, max J(P(D)) - J(P^) - gamma = {np.max(excess):.3e}"
    )
    assert np.all(excess <= 1e-9 * wc.bound), np.max(excess)
    assert wc.sampled <= wc.bound * (1 + 1e-9)
    assert abs(wc.lft_bound - wc.bound) <= 1e-8 * wc.bound  # ||M21|| = ||M12|| = 1
    assert wc.sampled > wc.nominal  # the samples do move the criterion


# ------------------------------------------------------------------------ Procedure 4


def test_procedure4_reproduces_delta_o_noise_free():
    P_hat, C = stable_setup(1)
    p, q = P_hat.shape
    W, V = weights(p, q)
    dy = rb.dual_youla(P_hat, C, W, V)
    Delta_true = rb.random_delta(0.3, p, q, 1.0, 2, seed=5)[1]
    P_o = dy.plant(Delta_true)
    exp = rb.DualYoulaExperiment(P_hat, C, rb.closed_loop_experiment(P_o, C), model_set=dy)
    assert (exp.n_inputs, exp.n_outputs) == (q, p)
    u = jax.random.normal(jax.random.PRNGKey(1), (3, q, 400))
    y = np.asarray(exp(u))
    ref = np.asarray(jh.simulate(dy.delta_from_plant(P_o), u, method="scan"))
    err = np.max(np.abs(y - ref)) / np.max(np.abs(ref))
    print(f"Procedure 4 identity: max |y_Delta - Delta_o u| / max |Delta_o u| = {err:.2e}")
    assert err < 1e-10
    # Delta_o recovered from P_o is the Delta that made it (same Markov parameters)
    ref2 = np.asarray(jh.simulate(Delta_true, u, method="scan"))
    assert np.max(np.abs(y - ref2)) / np.max(np.abs(ref2)) < 1e-10
    assert exp.n_experiments == 3
    # lifted check: the finite-time operator is exactly the lifted Delta_o (both from rest)
    N = 40
    impulses = np.eye(q * N).reshape(q * N, q, N)  # column j t of the lifted operator
    T_meas = np.asarray(exp(impulses)).reshape(q * N, p * N).T
    T_ref = np.asarray(jh.lifted_matrix(dy.delta_from_plant(P_o), N))
    assert np.max(np.abs(T_meas - T_ref)) < 1e-10 * np.max(np.abs(T_ref))


def test_procedure4_numpy_filters_reproduce_delta_o():
    # method="numpy" (what campaign commands use: nothing compiled) against a plain float64
    # recursion of Delta_o's own realization (tests/_reference.simulate_numpy)
    from _reference import simulate_numpy

    P_hat, C = stable_setup(1)
    p, q = P_hat.shape
    dy = rb.dual_youla(P_hat, C, *weights(p, q))
    P_o = dy.plant(rb.random_delta(0.3, p, q, 1.0, 2, seed=5)[1])
    truth = rb.closed_loop_experiment(P_o, C)
    loop = lambda r: np.asarray(truth(r)[1])  # noqa: E731  (the rig: measured y only)
    exp = rb.DualYoulaExperiment(P_hat, C, loop, model_set=dy, method="numpy")
    u = np.random.default_rng(2).standard_normal((3, q, 400))
    y = exp(u)
    assert isinstance(y, np.ndarray) and y.shape == (3, p, 400)
    d = dy.delta_from_plant(P_o)
    mats = [np.asarray(M) for M in (d.A, d.B, d.C, d.D)]
    ref = np.stack([simulate_numpy(*mats, x) for x in u])
    assert np.max(np.abs(y - ref)) / np.max(np.abs(ref)) < 1e-10


def test_procedure4_with_noise_and_tuple_free_experiment():
    P_hat, C = stable_setup(1)
    p, q = P_hat.shape
    dy = rb.dual_youla(P_hat, C)
    P_o = dy.plant(rb.random_delta(0.3, p, q, 1.0, 2, seed=5)[1])
    noisy = rb.closed_loop_experiment(P_o, C, noise_std=1e-3, key=jax.random.PRNGKey(3))
    exp = rb.DualYoulaExperiment(P_hat, C, noisy, model_set=dy)
    u = jax.random.normal(jax.random.PRNGKey(1), (q, 300))
    y1, y2 = np.asarray(exp(u)), np.asarray(exp(u))
    ref = np.asarray(jh.simulate(dy.delta_from_plant(P_o), u))
    assert 0 < np.max(np.abs(y1 - y2))  # fresh noise per experiment
    assert np.max(np.abs(y1 - ref)) < 0.1 * np.max(np.abs(ref))
    # an experiment that returns y only
    clean = rb.closed_loop_experiment(P_o, C)
    exp_y = rb.DualYoulaExperiment(P_hat, C, lambda r: clean(r)[1], model_set=dy)
    np.testing.assert_allclose(np.asarray(exp_y(u)), ref, atol=1e-10 * np.max(np.abs(ref)))


def test_procedure4_power_iteration_estimates_delta_o_norm():
    P_hat, C = stable_setup(1)
    p, q = P_hat.shape
    dy = rb.dual_youla(P_hat, C)
    rng = np.random.default_rng(2)
    Ds = rand_sys(rng, 2, p, q, 0.85)
    s = 0.4 / jh.hinf_norm(Ds).gamma
    P_o = dy.plant(jh.StateSpace(Ds.A, Ds.B, s * Ds.C, s * Ds.D))
    truth = float(jh.hinf_norm(dy.delta_from_plant(P_o)).gamma)
    exp = rb.DualYoulaExperiment(P_hat, C, rb.closed_loop_experiment(P_o, C), model_set=dy)
    u0 = jax.random.normal(jax.random.PRNGKey(0), (q, 512))
    # Procedure 2 (as published) and the Lanczos variant, both through the closed loop
    for method, n_iter in (("paper", 40), ("lanczos", 25)):
        res = jh.power_iteration(exp, u0, n_iter=n_iter, method=method, n_outputs=exp.n_outputs)
        rel = abs(float(res.gamma) - truth) / truth
        print(f"Procedure 2 ({method}) via Procedure 4: {float(res.gamma):.6g}, SLICOT {truth:.6g}")
        assert rel < 0.01
        assert float(res.gamma) <= truth * (1 + 1e-9)  # finite-time norm is below the H-inf norm
        assert int(res.n_experiments) == 5 * int(res.n_iterations)  # 1 + p q per iteration


# ------------------------------------------------------------------------ docs and bad input

PUBLIC = [
    getattr(rb, n) for n in sorted(dir(rb)) if not n.startswith("_") and callable(getattr(rb, n))
]


@pytest.mark.parametrize("obj", PUBLIC, ids=lambda f: f.__name__)
def test_public_names_have_examples_and_document_arguments(obj):
    assert_documented(obj)


def test_bad_input():
    P, C = stable_setup(1)
    with pytest.raises(jh.ShapeError, match=r"C must map the 2 outputs of P"):
        rb.four_block(P, jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[1.0]]))
    with pytest.raises(jh.SampleTimeError, match="sample time"):
        rb.four_block(P, jh.StateSpace(C.A, C.B, C.C, C.D, dt=0.1))
    with pytest.raises(jh.SampleTimeError, match="discrete-time"):
        rb.normalized_rcf(jh.StateSpace([[-1.0]], [[1.0]], [[1.0]], [[0.0]], dt=None))
    with pytest.raises(jh.ShapeError, match=r"W must be a 4 x 4"):
        rb.criterion(P, C, W=np.eye(3))
    with pytest.raises(jh.ShapeError, match=r"W_y must be a 2 x 2"):
        rb.weighted_normalized_factorization(C, W_y=np.ones((2, 3)))
    with pytest.raises(ValueError, match="either W or"):
        rb.weighted_normalized_factorization(C, W_y=np.eye(2), W=np.eye(4))
    with pytest.raises(jh.UnstableSystemError, match="V must be stable"):
        rb.criterion(P, C, V=jh.StateSpace(1.5 * np.eye(4), np.eye(4), np.eye(4), np.eye(4)))
    with pytest.raises(jh.ShapeError, match="single system"):
        rb.four_block(
            jh.StateSpace(np.zeros((3, 1, 1)), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))),
            C,
        )
    # unstable closed loop
    Pu, _ = unstable_setup(0)
    zero = jh.StateSpace(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.zeros((1, 2)))
    with pytest.raises(jh.UnstableSystemError, match="does not internally stabilize P_hat"):
        rb.dual_youla(Pu, zero)
    with pytest.raises(jh.UnstableSystemError, match="does not internally stabilize P_hat"):
        rb.robust_control_relevant_factorization(Pu, zero)
    dy = rb.dual_youla(P, C)
    with pytest.raises(jh.UnstableSystemError, match="C does not stabilize P_o"):
        big = jh.StateSpace(P.A, P.B, -50.0 * P.C, -50.0 * P.D)
        dy.delta_from_plant(big)
    with pytest.raises(jh.ShapeError, match="P_o must have shape"):
        dy.delta_from_plant(jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]]))
    with pytest.raises(jh.ShapeError, match=r"Delta must have shape \(2, 2\)"):
        dy.plant(jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]]))
    with pytest.raises(jh.UnstableSystemError, match="Delta must be stable"):
        dy.plant(jh.StateSpace(1.1 * np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2))))
    with pytest.raises(ValueError, match="gamma must be a float >= 0"):
        dy.worst_case(-1.0, n_samples=2)
    with pytest.raises(ValueError, match="noise_std must be finite"):
        rb.closed_loop_experiment(P, C, noise_std=-1.0)
    exp = rb.DualYoulaExperiment(P, C, rb.closed_loop_experiment(P, C), model_set=dy)
    with pytest.raises(jh.ShapeError, match=r"u_Delta must have shape \(\.\.\., 2, N\)"):
        exp(jnp.ones((3, 10)))
    bad_exp = rb.DualYoulaExperiment(P, C, lambda r: (r, r[..., :1, :]), model_set=dy)
    with pytest.raises(jh.ShapeError, match="returned y of shape"):
        bad_exp(jnp.ones((2, 10)))
    with pytest.raises(TypeError, match="experiment must be a callable"):
        rb.DualYoulaExperiment(P, C, 3.0, model_set=dy)
    with pytest.raises(TypeError, match="model_set must be a DualYoula"):
        rb.DualYoulaExperiment(P, C, exp, model_set=3)
    # an unstable controller makes the filters of (30)-(31) unstable: warned
    Pu, Cu = unstable_setup(2)
    assert np.max(np.abs(np.linalg.eigvals(np.asarray(Cu.A)))) > 1  # an unstable LQG controller
    with pytest.warns(RuntimeWarning, match="filters of Procedure 4"):
        rb.DualYoulaExperiment(Pu, Cu, rb.closed_loop_experiment(Pu, Cu))


def test_closed_loop_experiment_simulates_with_the_method_asked_for():
    # the method used to be dropped (every experiment ran "scan"); by hand: u = r - 0.4 y,
    # y(k+1) = 0.5 y(k) + u(k)
    P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    r = np.ones((1, 6))
    y_ref, u_ref, y = np.zeros(6), np.zeros(6), 0.0
    for k in range(6):
        y_ref[k] = y
        u_ref[k] = r[0, k] - 0.4 * y
        y = 0.5 * y + u_ref[k]
    for method in ("scan", "dense", "fft"):
        exp = rb.closed_loop_experiment(P, C, method=method)
        assert exp.method == method
        u, y = exp(jnp.asarray(r))
        np.testing.assert_allclose(np.asarray(u)[0], u_ref, atol=1e-12)
        np.testing.assert_allclose(np.asarray(y)[0], y_ref, atol=1e-12)
