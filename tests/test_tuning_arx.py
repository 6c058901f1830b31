"""Beyond the paper in IDDA: ARX closed-loop models on prefiltered data, and the cost safeguard.

References: the exact closed loop of a linear plant (its sensitivities are exact), and
``jax.grad`` of the same simulated twin-rotor experiment.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_tuning import LIN, RHO, exact_model

import jaxhinf as jh
from jaxhinf import plants, tuning
from jaxhinf.tuning import _arx

# the PI loop around the 2nd-order LIN is 3rd order; y has one sample of delay, u none
LIN_STRUCTURE = (3, (1, 2, 3), (0, 1, 2, 3))


@pytest.fixture(scope="module")
def lin_data():
    r = np.concatenate([np.ones(60), np.linspace(1, 0, 40), np.zeros(60)])
    return r, tuning.run_closed_loop(LIN, RHO, r)


def angle_deg(a, b):
    c = np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)
    return float(np.degrees(np.arccos(c)))


@pytest.mark.parametrize("prefilter", [None, 0.2])
def test_arx_of_the_loop_order_gives_the_exact_sensitivities(lin_data, prefilter):
    _, data = lin_data
    m = tuning.identify_closed_loop(
        data, jax.random.PRNGKey(0), model="arx", structure=LIN_STRUCTURE, prefilter=prefilter
    )
    assert isinstance(m.model_y, tuning.ARXModel) and m.error_y.shape == (1,)
    # the equation error is ~1e-11; the free run amplifies the rounding of the fit (cond ~7e6)
    # through the loop's slow pole
    for err, x in ((m.error_y, data.y), (m.error_u, data.u)):
        assert float(err[0]) < 1e-4 * float(jnp.linalg.norm(x)), (err, prefilter)
    s = tuning.estimate_sensitivities(RHO, data, m.model_y, m.model_u, second_order="model")
    ref = tuning.estimate_sensitivities(RHO, data, *exact_model(RHO), second_order="model")
    for name in ("dy", "du", "d2y", "d2u"):
        a, b = np.asarray(getattr(s, name)), np.asarray(getattr(ref, name))
        err = np.abs(a - b).max() / np.abs(b).max()
        assert err < 1e-6, (name, err)  # measured 3e-9 (dy) to 2e-8 (d2y)


def test_lfilter_matches_scipy():
    import scipy.signal

    x = np.random.default_rng(0).normal(size=300)
    b, a = _arx.butter_lowpass(0.1)
    np.testing.assert_allclose(_arx.lfilter(b, a, jnp.asarray(x)), scipy.signal.lfilter(b, a, x),
                               atol=1e-12)  # fmt: skip


def test_prefiltered_arx_gradient_is_right_near_the_j1_optimum():
    # Near the optimum the gradient is a small difference of large terms: with 1 mrad noise
    # the unfiltered least-squares fit is biased and its gradient points backwards (measured
    # 171 deg); the prefiltered fit (cutoff 0.05 x Nyquist) is within a few degrees
    # (measured 0 deg, relative error 0.21, at three noise seeds).
    plant, r = plants.trms_vertical(), tuning.paper_reference()
    rho, key = np.array([0.0274, 0.016]), jax.random.PRNGKey(0)
    d = tuning.run_closed_loop(plant, rho, r, key, 1e-3)
    gx = np.asarray(jax.grad(lambda p: tuning.exact_cost(plant, p, r, key, 1e-3))(jnp.asarray(rho)))
    out = {}
    for pf in (None, 0.05):
        m = tuning.identify_closed_loop(d, key, model="arx", structure="extended", prefilter=pf)
        s = tuning.estimate_sensitivities(rho, d, m.model_y, m.model_u, second_order="none")
        out[pf] = np.asarray(tuning.cost_and_gradient(d, s).grad)
    assert angle_deg(out[0.05], gx) < 10 and np.linalg.norm(out[0.05] - gx) < 0.5 * np.linalg.norm(
        gx
    )
    assert angle_deg(out[None], gx) > 90


def test_idda_with_arx_models_reaches_the_j1_optimum():
    # measured: J1 9.93e-5 at [0.0253 0.0133] after 19 iterations, the exact-gradient run's
    # 9.92e-5; the NN run ends at 1.04e-4 (rho0: 2.12e-4)
    plant, r = plants.trms_vertical(), tuning.paper_reference()
    res = tuning.idda(plant, [0.012, 0.001], r, models=tuning.ModelOptions("arx"),
                      steps=tuning.StepOptions(step_size=0.9, max_iter=19), exact=False,
                      key=jax.random.PRNGKey(0))  # fmt: skip
    j1 = float(0.5 * jnp.mean(tuning.run_closed_loop(plant, res.rho, r).e ** 2))
    assert j1 < 1.0e-4, (res.rho, j1)
    assert res.history.nn_error_y.shape == (20, 1)


def test_cost_safeguard_keeps_the_measured_cost_from_rising():
    # J2 with ARX gradients and the paper's gamma_j = 0.6/(j+1)^0.6: the first step jumps to
    # rho2 ~ rho1 (status "filter"); with the safeguard the rejected steps are halved and the
    # run ends near the exact J2 optimum ([0.0169 0.0166] measured, grid argmin [0.017 0.016])
    plant, r = plants.trms_vertical(), tuning.paper_reference()
    kw = dict(cost="J2", models=tuning.ModelOptions("arx"), exact=False,
              steps=tuning.StepOptions(step_size=0.6, max_iter=5), key=jax.random.PRNGKey(0))  # fmt: skip
    plain = tuning.idda(plant, [0.012, 0.001], r, **kw)
    guarded = tuning.idda(plant, [0.012, 0.001], r, safeguard="cost", **kw)
    assert plain.status_name == "filter" and plain.status == jh.Status.FILTER.code
    assert guarded.status_name == "max_iter" and guarded.n_experiments > guarded.n_iterations + 1
    J = guarded.history.J  # phi = 0: no constraints
    assert np.all(J[1:] <= J[:-1] * 1.02), J
    assert J[-1] < 0.6 * J[0]


def test_bad_options():
    plant, r = plants.trms_vertical(), tuning.paper_reference()[:200]
    bad = [
        (dict(models=dict(model="gp")), "model"),
        (dict(safeguard="armijo"), "safeguard"),
        (dict(safeguard=dict(tol=-0.1)), "safeguard_tol"),
        (dict(models=dict(prefilter=1.5)), "prefilter"),
        (dict(models=dict(prefilter="none")), "prefilter"),
        (dict(models=dict(structure=(0, (1,), (0,)))), "structure"),
        (dict(models=dict(structure=(2, (9,), (0,)))), "structure"),
        (dict(models=dict(structure=(2, "ab"))), "structure"),
        (dict(models=dict(structure="cubic")), "structure"),
    ]
    groups = {"models": tuning.ModelOptions, "safeguard": tuning.SafeguardOptions}
    for kw, match in bad:
        with pytest.raises(ValueError, match=match):
            kw = {k: groups[k](**v) if isinstance(v, dict) else v for k, v in kw.items()}
            tuning.idda(plant, [0.012, 0.001], r, steps=tuning.StepOptions(max_iter=1), **kw)
    d = tuning.run_closed_loop(plant, [0.012, 0.001], r)
    with pytest.raises(ValueError, match="model"):
        tuning.identify_closed_loop(d, jax.random.PRNGKey(0), model="gp")


def test_j1_j2_and_the_constrained_case_share_one_executable():
    # the weights, bounds and steps of S3 are traced: only the structural options compile
    from _reference import CompileCounter

    plant, r = plants.trms_vertical(), tuning.paper_reference()[:300]
    kw = dict(steps=tuning.StepOptions(max_iter=1), exact=False, key=jax.random.PRNGKey(0))
    tuning.idda(plant, [0.012, 0.001], r, **kw)
    with CompileCounter() as cc:
        tuning.idda(plant, [0.012, 0.001], r, cost=tuning.CostOptions("J2", alpha=3e3), **kw)
        tuning.idda(plant, [0.012, 0.001], r, cost=tuning.CostOptions(du_bounds=(-0.03, 0.02)),
                    models=tuning.ModelOptions(mu_rel=0.02), **kw)  # fmt: skip
    assert cc.count == 0


def test_nn_prefilter_trains_on_the_low_passed_record():
    # model="nn" with a prefilter trains on r, y, u filtered alike (deviations from rest):
    # its training error is then the error against the filtered y, which has no noise left
    # above the cutoff, so it ends below the unfiltered run's noise floor sigma sqrt(N)
    plant, r = plants.trms_vertical(), tuning.paper_reference()[:300]
    d = tuning.run_closed_loop(plant, [0.012, 0.001], r, jax.random.PRNGKey(0), 1e-3)
    plain = tuning.identify_closed_loop(d, jax.random.PRNGKey(1))
    low = tuning.identify_closed_loop(d, jax.random.PRNGKey(1), prefilter=0.1)
    floor = 1e-3 * np.sqrt(len(r))
    assert float(plain.error_y[-1]) > floor > 2 * float(low.error_y[-1])
    assert np.all(np.isfinite(np.asarray(low.model_y.W)))
