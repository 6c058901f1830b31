"""IDDA's ask/tell driver, its option groups and the first signature's keywords (issue 30, item 4).

The driver run by hand must give what :func:`tuning.idda` gives bitwise (the rig protocol is the
algorithm, not an approximation of it), including the retried steps of the safeguard; the flat
keywords of the first signature still work, with a warning, and give the same numbers.
"""

from __future__ import annotations

import itertools
import warnings

import jax
import numpy as np
import pytest

import jaxhinf as jh
from jaxhinf import plants, tuning

RHO0 = [0.012, 0.001]


@pytest.fixture(scope="module")
def setup():
    return plants.trms_vertical(), tuning.paper_reference()[:400]


def _by_hand(plant, r, key, **groups):
    drv = tuning.IDDA(RHO0, r, plant.Ts, nn_key=jax.random.PRNGKey(1), **groups)
    asked = []
    while not drv.done:
        rho = drv.ask()
        asked.append((drv.iteration, rho))
        k = jax.random.fold_in(key, drv.iteration)
        drv.tell(tuning.run_closed_loop(plant, rho, r, k, 1e-3))
    return drv, asked


def _same(a, b):
    assert a.status == b.status and a.n_experiments == b.n_experiments
    np.testing.assert_array_equal(a.rho, b.rho)
    for x, y in zip(jax.tree.leaves(a.history), jax.tree.leaves(b.history), strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(
    "groups",
    [
        # BFGS with a binding Delta u constraint: resets and the named secant memory
        dict(cost=tuning.CostOptions(du_bounds=(-0.02, 0.02)),
             steps=tuning.StepOptions("bfgs", 0.3, max_iter=3)),
        # ARX J2 with the cost safeguard and a long step: rejected steps are halved (9
        # experiments for 4 iterates, measured)
        dict(cost=tuning.CostOptions("J2"), models=tuning.ModelOptions("arx"),
             steps=tuning.StepOptions(step_size=1.5, max_iter=3),
             safeguard=tuning.SafeguardOptions("cost")),
    ],
    ids=["bfgs-du", "arx-safeguard"],
)  # fmt: skip
def test_the_driver_by_hand_equals_idda_bitwise(setup, groups):
    plant, r = setup
    key = jax.random.PRNGKey(0)
    drv, asked = _by_hand(plant, r, key, **groups)
    res = tuning.idda(plant, RHO0, r, key=key, nn_key=jax.random.PRNGKey(1), exact=False,
                      **groups)  # fmt: skip
    _same(drv.result(), res)
    assert drv.n_experiments == len(asked) == res.n_experiments
    # every iterate asked at least once, in order; a retried step keeps its iterate number
    js = [j for j, _ in asked]
    assert js == sorted(js) and set(js) == set(range(res.n_iterations + 1))
    assert drv.result().notes and str(drv.result().status_name) in {"max_iter", "filter"}


def test_a_retried_step_is_the_halved_step(setup):
    # the safeguard's retry asks for rho_prev + (rho - rho_prev) / 2: the rig sees it
    plant, r = setup
    drv, asked = _by_hand(plant, r, jax.random.PRNGKey(0), cost=tuning.CostOptions("J2"),
                          models=tuning.ModelOptions("arx"), safeguard="cost",
                          steps=tuning.StepOptions(step_size=1.5, max_iter=3))  # fmt: skip
    hist = drv.result().history.rho
    retries = [(a, b) for a, b in itertools.pairwise(asked) if a[0] == b[0]]
    assert retries, "the case must exercise the safeguard"
    for (j, first), (_, second) in retries:
        np.testing.assert_allclose(second - hist[j - 1], 0.5 * (first - hist[j - 1]), rtol=1e-12)


def test_the_first_signature_warns_and_gives_the_same_numbers(setup):
    plant, r = setup
    common = dict(key=jax.random.PRNGKey(0), nn_key=jax.random.PRNGKey(1), exact=False)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        old = tuning.idda(plant, RHO0, r, du_bounds=(-0.02, 0.02), method="bfgs", step_size=0.3,
                          max_iter=2, n_hidden=5, y_limit=2.0, **common)  # fmt: skip
    assert {x.category for x in w} == {FutureWarning} and len(w) == 4
    said = " ".join(str(x.message) for x in w)
    assert "pass du_bounds as cost=CostOptions(du_bounds=...)" in said
    assert "steps=StepOptions(method=..., step_size=..., max_iter=...)" in said
    assert "models=ModelOptions(n_hidden=...)" in said and "safeguard=SafeguardOptions(" in said
    new = tuning.idda(plant, RHO0, r, cost=tuning.CostOptions(du_bounds=(-0.02, 0.02)),
                      steps=tuning.StepOptions("bfgs", 0.3, max_iter=2),
                      models=tuning.ModelOptions(n_hidden=5),
                      safeguard=tuning.SafeguardOptions(y_limit=2.0), **common)  # fmt: skip
    _same(old, new)
    # the first result's flat fields read the history, with a warning naming the new field
    with pytest.warns(FutureWarning, match=r"read IDDAResult.history.max_du"):
        np.testing.assert_array_equal(new.history_max_du, new.history.max_du)
    with pytest.warns(FutureWarning, match=r"history.bfgs_reset"):
        np.testing.assert_array_equal(new.bfgs_resets, new.history.bfgs_reset)
    with pytest.raises(AttributeError, match="no attribute 'history_x'"):
        _ = new.history_x


def test_the_history_is_one_pytree(setup):
    plant, r = setup
    res = tuning.idda(plant, RHO0, r, steps=tuning.StepOptions(max_iter=1), exact=False)
    leaves = jax.tree.leaves(res.history)
    assert len(leaves) == 13 and all(leaf.shape[0] == 2 for leaf in leaves)
    doubled = jax.tree.map(lambda x: 2 * x, res.history)
    np.testing.assert_array_equal(doubled.rho, 2 * res.history.rho)
    # the gradient errors from the rows, against numpy on the same vectors
    g, gx = res.history.grad, res.history.grad_exact
    assert np.all(np.isnan(gx)) and np.all(np.isnan(res.history.grad_angle_deg))
    h = tuning.IDDAHistory.from_rows([{
        "rho": np.zeros(2), "J_tilde": 0.0, "J": 0.0, "phi": 0.0, "penalty": 0.0,
        "grad": np.array([1.0, 0.0]), "grad_exact": np.array([1.0, 1.0]), "max_du": 0.0,
        "max_u": 0.0, "nn_error_y": np.zeros(1), "bfgs_reset": True}])  # fmt: skip
    np.testing.assert_allclose(h.grad_angle_deg, [45.0], rtol=1e-12)
    np.testing.assert_allclose(h.grad_rel_error, [1 / np.sqrt(2)], rtol=1e-12)
    assert g.shape == (2, 2)
    with pytest.raises(ValueError, match="at least one iterate"):
        tuning.IDDAHistory.from_rows([])


def test_the_groups_are_frozen_and_hashable():
    c = tuning.CostOptions("J2", du_bounds=[-0.02, 0.02])
    assert c.du_bounds == (-0.02, 0.02) and hash(c) == hash(
        tuning.CostOptions("J2", du_bounds=(-0.02, 0.02))
    )
    with pytest.raises(AttributeError):
        c.alpha = 1.0
    assert tuning.ModelOptions("arx").regressors == (4, (1, 2, 3, 4), (0, 1, 2, 3))  # Sec. V-A
    assert tuning.ModelOptions().cutoff is None and tuning.ModelOptions("arx").cutoff == 0.05
    s = tuning.StepOptions(step_size=0.9, step_decay=0.6)
    assert s.gamma(0) == 0.9 and s.gamma(2) == pytest.approx(0.9 / 3**0.6, rel=1e-15)


def test_the_driver_refuses_what_is_out_of_order(setup):
    plant, r = setup
    drv = tuning.IDDA(RHO0, r, plant.Ts, steps=tuning.StepOptions(max_iter=0))
    with pytest.raises(jh.OrderError, match="no experiment has been accepted yet"):
        drv.result()
    data = tuning.run_closed_loop(plant, drv.ask(), r, jax.random.PRNGKey(0), 1e-3)
    with pytest.raises(jh.ShapeError, match=r"the experiment's y must have shape \(400,\)"):
        drv.tell(data._replace(y=data.y[:-1]))
    with pytest.raises(jh.InputTypeError, match="must return ClosedLoopData, got tuple"):
        drv.tell(tuple(data))
    assert drv.n_experiments == 0  # refused records are not counted
    drv.tell(data)
    assert drv.done and str(drv.result().status_name) == "max_iter"
    with pytest.raises(jh.OrderError, match="IDDA has finished"):
        drv.ask()
    with pytest.raises(jh.OrderError, match="no experiment was asked for"):
        drv.tell(data)
    # an unstable first experiment names the controller
    bad = tuning.IDDA([0.06, 0.05], r, plant.Ts)
    with pytest.raises(jh.UnstableSystemError, match=r"rho0=\[0.06, 0.05\] does not stabilize"):
        bad.tell(tuning.run_closed_loop(plant, bad.ask(), r, jax.random.PRNGKey(0), 1e-3))
    for kw, error, match in [
        (dict(models=tuning.ModelOptions(gradient="exact")), ValueError,
         'gradient="exact" needs the simulated plant'),
        (dict(cost=2), TypeError, "cost must be a CostOptions, got int"),
        (dict(steps="bfgs"), TypeError, "steps must be a StepOptions, got str"),
    ]:  # fmt: skip
        with pytest.raises(error, match=match):
            tuning.IDDA(RHO0, r, plant.Ts, **kw)
    with pytest.raises(ValueError, match="Ts must be a positive finite float"):
        tuning.IDDA(RHO0, r, 0.0)
    with pytest.raises(ValueError, match='gradient="exact" needs the simulated plant'):
        tuning.idda(plant, RHO0, r, models=tuning.ModelOptions(gradient="exact"),
                    experiment=lambda rho, r, key: None)  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the grouped call warns about nothing
        tuning.CostOptions("custom", gamma_y=(1.0, 0.0), gamma_u=(0.0, 0.0))
