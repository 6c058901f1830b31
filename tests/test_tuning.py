"""IDDA (jaxhinf.tuning): gradient pipeline vs closed forms on a linear loop, ILC training,
penalties, SD vs BFGS, baselines, error paths, docstrings and recompilation."""

from __future__ import annotations

import inspect
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _reference import CompileCounter, assert_documented

import jaxhinf as jh
from jaxhinf import plants, tuning
from jaxhinf.tuning import _nn


# ----------------------------------------------------------------------------- a linear plant
class LinearPlant(NamedTuple):
    """Discrete LTI plant of the closed-loop protocol (x0 = 0, u0 = 0)."""

    A: tuple
    B: tuple
    C: tuple
    Ts: float = 0.1

    @property
    def x0(self):
        return jnp.zeros(len(self.A))

    @property
    def u0(self):
        return 0.0

    def step(self, x, u):
        return jnp.asarray(self.A) @ x + jnp.asarray(self.B) * u

    def output(self, x):
        return jnp.asarray(self.C) @ x


LIN = LinearPlant(A=((1.6, -0.68), (1.0, 0.0)), B=(1.0, 0.0), C=(0.05, 0.04))
RHO = np.array([0.6, 0.2])


def np_closed_loop(rho, r):
    """Independent numpy simulation of the PI loop around LIN (no jaxhinf)."""
    A, B, C = (np.asarray(v) for v in (LIN.A, LIN.B, LIN.C))
    x, u_prev, e_prev, y_out = np.zeros(2), 0.0, 0.0, []
    for rk in r:
        y = C @ x
        e = rk - y
        u = u_prev + rho[0] * e + rho[1] * e_prev
        x = A @ x + B * u
        y_out.append(y)
        u_prev, e_prev = u, e
    return np.asarray(y_out)


@pytest.fixture(scope="module")
def lin_data():
    r = np.concatenate([np.ones(60), np.linspace(1, 0, 40), np.zeros(60)])
    data = tuning.run_closed_loop(LIN, RHO, r)
    return r, data


def exact_model(rho):
    # the true closed loop r -> y (and r -> u) as the "identified model": the pipeline must
    # then return the exact sensitivities
    return (
        lambda rr, rest: tuning.run_closed_loop(LIN, rho, rr).y,
        lambda rr, rest: tuning.run_closed_loop(LIN, rho, rr).u,
    )


def test_closed_loop_matches_numpy(lin_data):
    r, data = lin_data
    np.testing.assert_allclose(data.y, np_closed_loop(RHO, r), atol=1e-13)


def test_first_order_sensitivities_equal_central_differences(lin_data):
    r, data = lin_data
    my, mu = exact_model(RHO)
    s = tuning.estimate_sensitivities(RHO, data, my, mu, second_order="none")
    h = 1e-6
    for i in range(2):
        d = np.eye(2)[i] * h
        fd = (np_closed_loop(RHO + d, r) - np_closed_loop(RHO - d, r)) / (2 * h)
        # linear loop: (8) with the exact model is exact; FD truncation ~h^2, rounding ~1e-10
        np.testing.assert_allclose(s.dy[i], fd, atol=1e-7 * np.abs(fd).max())


def test_second_order_model_equals_second_differences_and_paper_gives_zero(lin_data):
    r, data = lin_data
    my, mu = exact_model(RHO)
    s = tuning.estimate_sensitivities(RHO, data, my, mu, second_order="model")
    h = 1e-4
    for i in range(2):
        for j in range(2):
            di, dj = np.eye(2)[i] * h, np.eye(2)[j] * h
            fd = (
                np_closed_loop(RHO + di + dj, r)
                - np_closed_loop(RHO + di - dj, r)
                - np_closed_loop(RHO - di + dj, r)
                + np_closed_loop(RHO - di - dj, r)
            ) / (4 * h * h)
            np.testing.assert_allclose(s.d2y[i, j], fd, atol=1e-5 * np.abs(fd).max())
    # (22)-(23) literally: a linear closed loop is linear in r, so the estimate is ~0 (up to
    # the rounding of a second difference of the free run, ~1e-4 of the true value here)
    sp = tuning.estimate_sensitivities(RHO, data, my, mu, second_order="paper")
    assert np.abs(sp.d2y).max() < 1e-3 * np.abs(s.d2y).max()


def test_j2_gradient_matches_jax_grad_on_linear_loop(lin_data):
    r, data = lin_data
    my, mu = exact_model(RHO)
    s = tuning.estimate_sensitivities(RHO, data, my, mu)
    est = tuning.cost_and_gradient(data, s, gamma_y=(0.3, 0.0))
    g = jax.grad(lambda p: tuning.exact_cost(LIN, p, r, gamma_y=(0.3, 0.0)))(jnp.asarray(RHO))
    np.testing.assert_allclose(est.grad, g, rtol=1e-6)


def test_relative_sensitivity_gradient_matches_jax_grad_and_criterion_38(lin_data):
    # J2 with sensitivity_step = 0.01: the term weights kappa rho1 dy/d rho1 (rho-dependent
    # weight, extra gradient term) and equals alpha/2 times criterion (38) to first order
    r = lin_data[0]
    rho = np.array([0.2, -0.1])  # a stable loop around LIN, so that (38) is meaningful
    data = tuning.run_closed_loop(LIN, rho, r)
    my, mu = exact_model(rho)
    s = tuning.estimate_sensitivities(rho, data, my, mu)
    # (the same static options as the central-difference test below: one compilation)
    kw = dict(gamma_y=(1e4, 0.0), relative_step=0.01, penalty=3.0, du_bounds=(-0.5, 0.5))
    est = tuning.cost_and_gradient(data, s, rho=rho, **kw)
    f = lambda p: tuning.exact_cost(LIN, p, r, **kw)  # noqa: E731
    np.testing.assert_allclose(est.grad, jax.grad(f)(jnp.asarray(rho)), rtol=1e-6)
    assert float(est.J_tilde) == pytest.approx(float(f(jnp.asarray(rho))), rel=1e-10)
    assert float(est.phi) > 0  # the penalty is active
    crit38 = np.mean((np_closed_loop(rho * [1.01, 1.0], r) - np_closed_loop(rho, r)) ** 2)
    term = float(est.J) - 0.5 * float(np.mean(data.e**2))
    assert term == pytest.approx(0.5e4 * crit38, rel=0.03)
    with pytest.raises(ValueError, match="relative_step needs rho"):
        tuning.cost_and_gradient(data, s, relative_step=0.01)
    with pytest.raises(ValueError, match="relative_step must be a positive"):
        tuning.cost_and_gradient(data, s, rho=rho, relative_step=-1.0)


def test_controller_u_sensitivity_is_exact_given_exact_dy(lin_data):
    # d u / d rho from the known PI law and d y / d rho equals the exact one (here the model's)
    data = lin_data[1]
    my, mu = exact_model(RHO)
    s_model = tuning.estimate_sensitivities(RHO, data, my, mu, second_order="none")
    s_ctrl = tuning.estimate_sensitivities(RHO, data, my, mu, second_order="none",
                                           u_sensitivity="controller")  # fmt: skip
    scale = np.abs(s_model.du).max()
    np.testing.assert_allclose(s_ctrl.du, s_model.du, atol=1e-7 * scale)
    np.testing.assert_allclose(s_ctrl.ddu, s_model.ddu, atol=1e-6 * scale)
    with pytest.raises(ValueError, match="u_sensitivity must be 'model' or 'controller'"):
        tuning.estimate_sensitivities(RHO, data, my, mu, u_sensitivity="x")


def test_active_set_definitions():
    a = np.zeros((4, 6), bool)
    a[2, [1, 2]] = True
    b = np.zeros((4, 6), bool)
    b[2, [3]] = True  # other samples violate the same constraint
    assert tuning.active_set(a) == tuning.active_set(b) == (False, False, True, False)
    assert tuning.active_set(a, "sample") != tuning.active_set(b, "sample")
    with pytest.raises(ValueError, match=r"active must be a \(4, N\) boolean mask"):
        tuning.active_set(np.zeros((3, 6), bool))
    with pytest.raises(ValueError, match="definition must be 'block' or 'sample'"):
        tuning.active_set(a, "x")


def test_penalty_gradient_matches_jax_grad(lin_data):
    r, data = lin_data
    my, mu = exact_model(RHO)
    s = tuning.estimate_sensitivities(RHO, data, my, mu, second_order="none")
    bounds = (-0.5, 0.5)
    assert np.max(np.abs(data.du)) > 0.5  # some constraints are violated
    est = tuning.cost_and_gradient(data, s, du_bounds=bounds, u_bounds=(-2.0, 1.1), penalty=7.0)
    f = lambda p: tuning.exact_cost(LIN, p, r, penalty=7.0, du_bounds=bounds, u_bounds=(-2.0, 1.1))  # noqa: E731
    np.testing.assert_allclose(est.grad, jax.grad(f)(jnp.asarray(RHO)), rtol=1e-6)
    assert float(est.J_tilde) == pytest.approx(float(f(jnp.asarray(RHO))), rel=1e-12)


def test_exact_cost_grad_equals_central_differences(lin_data):
    # noisy experiment, J2 term with the rho-dependent weight of sensitivity_step, penalty
    r = lin_data[0]
    key = jax.random.PRNGKey(2)
    kw = dict(gamma_y=(1e4, 0.0), relative_step=0.01, penalty=3.0, du_bounds=(-0.5, 0.5))
    f = lambda p: tuning.exact_cost(LIN, p, r, key, 1e-3, **kw)  # noqa: E731
    rho = jnp.array([0.2, -0.1])
    g = jax.grad(f)(rho)
    h = 1e-6
    fd = [(f(rho + h * e) - f(rho - h * e)) / (2 * h) for e in jnp.eye(2)]
    np.testing.assert_allclose(g, fd, rtol=1e-5)


# ----------------------------------------------------------------------------- ILC training
def test_ilc_converges_on_a_realizable_target():
    # data from a NARX (9) of the same structure whose hidden weights are the student's N(0, 1)
    # initialization moved by 0.01: (17)-(18) is a Gauss-Newton step and must cut the error
    # by well over an order of magnitude in 4 iterations. A wrong sign or Jacobian in (15)-(17)
    # makes every increment worse, the safeguard keeps none and the error stays put.
    key = jax.random.PRNGKey(5)
    rng = np.random.default_rng(5)
    n, P = 400, _nn.PAD
    r = np.concatenate([np.zeros(P), np.repeat(rng.uniform(-0.1, 0.1, n // 20), 20)])
    V = np.asarray(jax.random.normal(key, (6, 4))) + 0.01 * rng.standard_normal((6, 4))
    # output weights giving y(k) = 1.5 y(k-1) - 0.6 y(k-2) + 0.1 r(k-2) as linearization at 0
    G = (1 - np.tanh(V[:, 0]) ** 2)[:, None] * V[:, 1:]
    w = np.linalg.lstsq(G.T, np.array([1.5, -0.6, 0.1]), rcond=None)[0]
    W = np.concatenate([[-w @ np.tanh(V[:, 0])], w])
    out = np.zeros(n + P)
    for k in range(n):
        x = np.array([1.0, out[P + k - 1], out[P + k - 2], r[P + k - 2]])
        out[P + k] = W[0] + W[1:] @ np.tanh(V @ x)
    hist = np.asarray(tuning.train_narx(out, r, key, n_iter=4, mode="series", Q=1e-8).error_history)
    assert np.all(np.diff(hist) < 0), hist
    assert hist[-1] < hist[0] / 30, hist


def test_ilc_reaches_the_noise_floor_on_plant_data():
    # one-step prediction of y with 1 mrad output noise cannot beat sigma sqrt(N); the trained
    # M_ry must be within 1.6x of it (the least-squares start already is close: Fig. 2's
    # 1000x fall is impossible at this noise level)
    plant = plants.trms_vertical()
    r = tuning.paper_reference()[:300]
    d = tuning.run_closed_loop(plant, [0.012, 0.001], r, jax.random.PRNGKey(0), 1e-3)
    m = tuning.identify_closed_loop(d, jax.random.PRNGKey(1))
    hist = np.asarray(m.error_y)
    floor = 1e-3 * np.sqrt(len(r))
    assert np.all(np.diff(hist) <= 0), hist
    assert floor < hist[-1] < 1.6 * floor, (hist, floor)


def _nn_gradient(plant, rho, r, noise, seed):
    key = jax.random.PRNGKey(0)
    d = tuning.run_closed_loop(plant, rho, r, key, noise)
    m = tuning.identify_closed_loop(d, jax.random.PRNGKey(seed))
    s = tuning.estimate_sensitivities(rho, d, m.model_y, m.model_u, second_order="none")
    g = np.asarray(tuning.cost_and_gradient(d, s).grad)
    gx = np.asarray(jax.grad(lambda p: tuning.exact_cost(plant, p, r, key, noise))(rho))
    cos = g @ gx / np.linalg.norm(g) / np.linalg.norm(gx)
    return np.degrees(np.arccos(min(cos, 1.0))), np.linalg.norm(g - gx) / np.linalg.norm(gx)


def test_nn_gradient_is_close_to_exact_on_a_linear_loop():
    # stable PI loop around LIN (order 3; the paper's NN regressors are order 2), no noise
    r = jnp.asarray(np.concatenate([np.full(150, 0.1), np.linspace(0.1, 0, 100), np.zeros(150)]))
    for seed in range(1):  # 8 seeds in examples/idda_trms.py: 0.1-2.5 deg
        angle, rel = _nn_gradient(LIN, jnp.array([0.2, -0.1]), r, 0.0, seed)
        assert angle < 1.0 and rel < 0.3, (seed, angle, rel)


# ----------------------------------------------------------------------------- IDDA
@pytest.fixture(scope="module")
def short():
    return plants.trms_vertical(), tuning.paper_reference()[:400]


def test_idda_with_nn_gradient_reduces_j1():
    plant, r = plants.trms_vertical(), tuning.paper_reference()
    res = tuning.idda(plant, [0.012, 0.001], r, steps=tuning.StepOptions(step_size=0.9, max_iter=2),
                      key=jax.random.PRNGKey(0), nn_key=jax.random.PRNGKey(1))  # fmt: skip
    # the NN gradient against jax.grad of the same experiment at every iterate (measured:
    # 7.0, 0.5, 0.7 deg); with the plain least-squares W it pointed the wrong way
    h = res.history
    assert np.all(h.grad_angle_deg < 10.0), h.grad_angle_deg
    clean = [float(0.5 * jnp.mean(tuning.run_closed_loop(plant, p, r).e ** 2))
             for p in h.rho]  # fmt: skip
    assert res.status_name == "max_iter" and clean[-1] < 0.7 * clean[0], clean


def test_idda_reduces_j1():
    # the full 90 s experiment, gamma_0 = 0.3 (the paper's constrained-case step)
    plant, r = plants.trms_vertical(), tuning.paper_reference()
    res = tuning.idda(plant, [0.012, 0.001], r, steps=tuning.StepOptions(step_size=0.3, max_iter=2),
                      models=tuning.ModelOptions(gradient="exact"), key=jax.random.PRNGKey(0))  # fmt: skip
    assert res.n_iterations == 2 and res.n_experiments >= 3  # + rejected steps
    clean = [float(0.5 * jnp.mean(tuning.run_closed_loop(plant, p, r).e ** 2))
             for p in res.history.rho]  # fmt: skip
    assert clean[-1] < 0.95 * clean[0]
    assert np.all(np.isfinite(res.history.grad_angle_deg))


def test_bfgs_meets_the_du_constraint_before_steepest_descent():
    # Sec. V-C with the paper's gamma_j = 0.3/(j+1)^0.6, p_j = 15 j^0.5, d u / d rho from the
    # PI law (M_ru misses the step transient where the Delta u constraint binds). Measured
    # (seed 0): BFGS within |Delta u| <= 0.02 from iterate 3 on (max 0.0187); steepest
    # descent oscillates across the bound (0.0206 at 6, 0.0571 at 8). Over 5 noise/NN seeds
    # and 15 iterations BFGS met it first in all 5 (examples/idda_trms.py).
    plant, r = plants.trms_vertical(), tuning.paper_reference()
    kw = dict(cost=tuning.CostOptions(du_bounds=(-0.02, 0.02)),
              models=tuning.ModelOptions(u_sensitivity="controller"),
              exact=False, key=jax.random.PRNGKey(0), nn_key=jax.random.PRNGKey(1))  # fmt: skip
    sd = tuning.idda(plant, [0.012, 0.001], r, steps=tuning.StepOptions("sd", 0.3, max_iter=8),
                     **kw)  # fmt: skip
    bfgs = tuning.idda(plant, [0.012, 0.001], r,
                       steps=tuning.StepOptions("bfgs", 0.3, max_iter=6), **kw)  # fmt: skip
    sd, bfgs = sd.history, bfgs.history
    assert bfgs.max_du[0] < 0.02 < bfgs.max_du.max()  # starts inside, crosses
    assert np.all(bfgs.max_du[4:] <= 0.02), bfgs.max_du
    assert np.any(sd.max_du[4:] > 0.02), sd.max_du
    # block definition: resets only where a constraint switched on/off (phi > 0 changes)
    on = bfgs.phi > 0
    np.testing.assert_array_equal(bfgs.bfgs_reset[1:], on[1:] != on[:-1])


def test_ift_and_spsa_reduce_j1(short):
    plant, r = short
    b = tuning.ift(plant, [0.012, 0.001], r, n_iter=3, key=jax.random.PRNGKey(0))
    assert b.n_experiments == 7 and b.history_J[-1] < b.history_J[0]
    s = tuning.spsa(plant, [0.012, 0.001], r, n_iter=4, a=0.002, c=5e-4, key=jax.random.PRNGKey(0))
    assert s.n_experiments == 9 and s.history_rho.shape == (5, 2)


def test_second_idda_call_does_not_recompile():
    # the full reference: its compilation is usually shared with the tests above
    plant, r = plants.trms_vertical(), tuning.paper_reference()
    kw = dict(steps=tuning.StepOptions(max_iter=1), exact=False, key=jax.random.PRNGKey(0))
    tuning.idda(plant, [0.012, 0.001], r, **kw)
    with CompileCounter() as cc:
        tuning.idda(plant, [0.0121, 0.0011], r, **kw)
    assert cc.count == 0


def test_compile_counter_sees_a_new_shape(short):
    plant, r = short
    tuning.run_closed_loop(plant, [0.012, 0.001], r)
    with CompileCounter() as cc:
        tuning.run_closed_loop(plant, [0.012, 0.001], r[:173])
    assert cc.count >= 1


# ----------------------------------------------------------------------------- error paths
def test_unstable_initial_controller_is_rejected(short):
    plant, r = short
    with pytest.raises(jh.UnstableSystemError, match="does not stabilize"):
        tuning.idda(plant, [0.06, 0.05], r, steps=tuning.StepOptions(max_iter=1))
    with pytest.raises(jh.UnstableSystemError, match="is unstable"):
        tuning.ift(plant, [0.06, 0.05], r, n_iter=1)


def test_bad_bounds_and_options(short):
    plant, r = short
    T = tuning
    bad = [  # (a call, its error, the words it must say)
        (lambda: T.CostOptions(du_bounds=(0.02, -0.02)), ValueError,
         "du_bounds must satisfy lower < upper"),
        (lambda: T.CostOptions(u_bounds=(1.0, 1.0)), ValueError,
         "u_bounds must satisfy lower < upper"),
        (lambda: T.CostOptions(du_bounds=(0.1,)), jh.ShapeError, "du_bounds must be a pair"),
        (lambda: T.CostOptions(u_bounds=(0.0, np.inf)), ValueError, "u_bounds must be finite"),
        (lambda: T.CostOptions("J3"), ValueError, "cost must be one of"),
        (lambda: T.CostOptions("custom"), ValueError, 'cost="custom" needs gamma_y'),
        (lambda: T.CostOptions("custom", gamma_y=(1, 2, 3), gamma_u=(0, 0)), jh.ShapeError,
         "gamma_y and gamma_u must be two values"),
        (lambda: T.CostOptions("J2", sensitivity_step=0.0), ValueError,
         "sensitivity_step must be None or a positive"),
        (lambda: T.CostOptions("J2", alpha=-1.0), ValueError, "alpha must be a finite float >= 0"),
        (lambda: T.StepOptions("newton"), ValueError, "method must be one of"),
        (lambda: T.StepOptions(active_set="samples"), ValueError, "active_set must be one of"),
        (lambda: T.StepOptions(max_iter=-1), ValueError, "max_iter must be an integer"),
        (lambda: T.StepOptions(step_size=0.0), ValueError, "step_size must be a positive"),
        (lambda: T.StepOptions(tol=np.nan), ValueError, "tol must be a finite float >= 0"),
        (lambda: T.ModelOptions(n_hidden=0), ValueError, "n_hidden must be an integer >= 1"),
        (lambda: T.ModelOptions(Q=0.0), ValueError, "Q must be a positive finite float"),
        (lambda: T.ModelOptions(mu_rel=1.0), ValueError, r"mu_rel must be in \(0, 1\)"),
        (lambda: T.ModelOptions(gradient="spsa"), ValueError, "gradient must be one of"),
        (lambda: T.SafeguardOptions(y_limit=0.0), ValueError, "y_limit must be a positive"),
        (lambda: T.SafeguardOptions(max_backtracks=1.5), ValueError,
         "max_backtracks must be an integer >= 0"),
        (lambda: T.idda(plant, [0.012, 0.001, 0.0], r), jh.ShapeError,
         r"rho must have shape \(2,\)"),
        (lambda: T.idda(plant, [0.001, 0.012], r), ValueError, r"\|rho2\| < \|rho1\|"),
        (lambda: T.idda(plant, [0.012, 0.001], r, cost="J2",
                        models=T.ModelOptions(second_order="none")), ValueError,
         "needs second-order information"),
        (lambda: T.idda(plant, [0.012, 0.001], np.ones((2, 50))), jh.ShapeError,
         r"r must have shape \(N,\)"),
        (lambda: T.idda(plant, [0.012, 0.001], np.full(50, np.nan)), jh.NonFiniteError,
         "r must be finite"),
        (lambda: T.idda(plant, [0.012, 0.001], r, steps=T.CostOptions()), ValueError,
         "steps must be a StepOptions, got CostOptions"),
        (lambda: T.idda(plant, [0.012, 0.001], r, noise_std=-1.0), ValueError,
         "noise_std must be a finite float >= 0"),
        (lambda: T.idda(plant, [0.012, 0.001], r, max_iters=3), TypeError,
         "unexpected keyword argument 'max_iters'"),
        (lambda: T.train_narx(np.ones(20), np.ones(20), jax.random.PRNGKey(0), mode="x"),
         ValueError, "mode must be 'parallel' or 'series'"),
        (lambda: T.run_closed_loop(plant, [0.012, 0.001], r, noise_std=-1.0), ValueError,
         "noise_std must be a finite float"),
    ]  # fmt: skip
    for call, error, match in bad:
        with pytest.raises(error, match=match):
            call()


def test_non_finite_measurements_are_rejected(short):
    plant, r = short

    def broken(rho, r, key):
        d = tuning.run_closed_loop(plant, rho, r, key, 1e-3)
        return d._replace(y=d.y.at[10].set(jnp.nan))

    with pytest.raises(jh.NonFiniteError, match="the measured y must be finite"):
        tuning.idda(plant, [0.012, 0.001], r, experiment=broken)

    def wrong_shape(rho, r, key):
        d = tuning.run_closed_loop(plant, rho, r, key, 1e-3)
        return d._replace(u=d.u[:-1])

    with pytest.raises(jh.ShapeError, match="the experiment's u must have shape"):
        tuning.idda(plant, [0.012, 0.001], r, experiment=wrong_shape)


# ----------------------------------------------------------------------------- documentation
PUBLIC = [
    getattr(pkg, name)
    for pkg in (tuning, plants)
    for name in sorted(getattr(pkg, "__all__", dir(pkg)))
    if not name.startswith("_")
    and callable(getattr(pkg, name))
    and not inspect.ismodule(getattr(pkg, name))
]


@pytest.mark.parametrize("obj", PUBLIC, ids=lambda f: f.__name__)
def test_public_api_documented(obj):
    assert_documented(obj)
