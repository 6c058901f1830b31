"""The twin-rotor vertical plant (34)–(35): trim, integration accuracy, gradients, errors."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from jaxhinf import plants


@pytest.fixture(scope="module")
def plant():
    return plants.trms_vertical()


def test_paper_figures_are_kept(plant):
    p = plant.params
    assert (p.J_v, p.I_v, p.k_v, p.B_minus_A, p.C, p.l_m, p.Ts) == (
        0.02421,
        4.5e-5,
        0.0127,
        0.05,
        0.0936,
        0.2,
        0.1,
    )


def test_rotor_maps_reproduce_the_published_linearization():
    # Gu et al. (2013) at u = 0.3: d omega/du = 4874.57 rpm, dF/d omega = 3.0772e-4 N/rpm,
    # time constant 4874.57/6100 s; checked here by finite differences of the static maps
    rpm = 2 * np.pi / 60
    plant = plants.trms_vertical(gain_scale=1.0)
    p = plant.params

    def omega_of_u(u):  # the static map u -> omega: M(U) = M_r(omega)
        c = [p.c2, p.c1, -p.k_u * u]
        return (-c[1] + np.sqrt(c[1] ** 2 - 4 * c[0] * c[2])) / (2 * c[0])

    h = 1e-6
    slope = (omega_of_u(0.3 + h) - omega_of_u(0.3 - h)) / (2 * h) / rpm
    w = omega_of_u(0.3)
    dF = (float(plant.thrust(w + h)) - float(plant.thrust(w - h))) / (2 * h) * rpm
    tau = p.I_v / (p.c1 + 2 * p.c2 * w)
    assert slope == pytest.approx(4874.573566, rel=1e-6)
    assert dF == pytest.approx(3.077225698e-4, rel=1e-6)
    assert tau == pytest.approx(4874.573566 / 6100, rel=1e-9)


def test_trim_is_an_equilibrium(plant):
    for alpha in (-0.1, 0.0, 0.1, 0.2):
        x, u = plant.trim(alpha)
        np.testing.assert_allclose(plant.dynamics(x, u), 0.0, atol=1e-12)
        np.testing.assert_allclose(plant.step(x, u), x, atol=1e-10)


def test_rk4_matches_scipy_reference(plant):
    # independent float64 reference: scipy's adaptive RK45 at tight tolerances
    rng = np.random.default_rng(0)
    u = float(plant.u0) + 0.05 * rng.standard_normal(60)
    x0 = np.asarray(plant.x0)
    y = np.asarray(plant.simulate(jnp.asarray(u)))
    ref = [x0[0]]
    x = x0
    dyn = jax.jit(plant.dynamics)
    for k in range(59):
        sol = solve_ivp(lambda t, s, uk=u[k]: np.asarray(dyn(s, uk)),
                        (0, 0.1), x, rtol=1e-11, atol=1e-12)  # fmt: skip
        x = sol.y[:, -1]
        ref.append(x[0])
    # RK4 with h = 0.01 s: local error ~h^5 times the fast rotor pole (1/0.8 s); 1e-7 rad
    np.testing.assert_allclose(y, ref, atol=1e-7)


def test_grad_of_output_equals_central_differences(plant):
    u = jnp.full(40, 0.3)

    def f(u):
        return jnp.sum(plant.simulate(u) ** 2)

    g = jax.grad(f)(u)
    rng = np.random.default_rng(1)
    v = jnp.asarray(rng.standard_normal(40))
    h = 1e-5
    fd = (f(u + h * v) - f(u - h * v)) / (2 * h)
    assert float(g @ v) == pytest.approx(float(fd), rel=1e-6)


def test_noise_from_explicit_key(plant):
    u = jnp.full(30, float(plant.u0))
    y0 = plant.simulate(u)
    y1 = plant.simulate(u, key=jax.random.PRNGKey(3), noise_std=1e-3)
    y2 = plant.simulate(u, key=jax.random.PRNGKey(3), noise_std=1e-3)
    np.testing.assert_array_equal(y1, y2)
    assert 5e-4 < float(jnp.std(y1 - y0)) < 2e-3


def test_plant_is_hashable_static(plant):
    assert hash(plant) == hash(plants.trms_vertical())


def test_errors():
    with pytest.raises(ValueError, match="n_substeps must be an integer"):
        plants.trms_vertical(n_substeps=0)
    with pytest.raises(ValueError, match="drag_share must be a float in"):
        plants.trms_vertical(drag_share=1.5)
    with pytest.raises(ValueError, match="gain_scale must be a positive finite float"):
        plants.trms_vertical(gain_scale=0.0)
    with pytest.raises(TypeError, match="params must be a TRMSParams"):
        plants.trms_vertical(params={"J_v": 1.0})
    with pytest.raises(ValueError, match=r"params.J_v must be a positive"):
        plants.trms_vertical(params=plants.TRMSParams(J_v=-1.0))
    with pytest.raises(ValueError, match="u_min must be below"):
        plants.trms_vertical(params=plants.TRMSParams(u_min=1.0, u_max=-1.0))


def test_calibration_makes_the_papers_controllers_stable():
    # gain_scale=0.5 (default): rho0 is a stable start and the paper's J1 result (Table 1)
    # improves on it; with Gu et al.'s gain unchanged the paper's J1 controller diverges
    from jaxhinf import tuning

    r = tuning.paper_reference()

    def j1(plant, rho):
        return float(0.5 * jnp.mean(tuning.run_closed_loop(plant, rho, r).e ** 2))

    cal, raw = plants.trms_vertical(), plants.trms_vertical(gain_scale=1.0)
    j_start, j_paper = j1(cal, [0.012, 0.001]), j1(cal, [0.0254, 0.0147])
    # the scale that needs no model: J1 with the loop open (e = r)
    j_open = float(0.5 * jnp.mean(r**2))
    # rho0 must be a working loop (it removes most of the error energy of the open loop: 9 %
    # is left here) that the paper's Table 1 controller improves on (by 53 % here), as in the
    # paper: a stable, poorly tuned start, not merely a stable one
    assert j_start < 0.25 * j_open
    assert j_paper < 0.55 * j_start
    assert j1(raw, [0.0254, 0.0147]) > 1.0
