"""The Sanathanan-Koerner step of the control-relevant fit (25): poles kept strictly inside the
unit disc, rejected non-finite steps, a fit that once failed on another CPU's rounding, and the
AVIS nominal model and Table I unchanged (to 1e-6) when the plant is perturbed by 1e-12 relative
(in the slow group: `python -m pytest -m slow`).

References: exact recovery of a known model (dense numpy frequency responses), SLICOT
(``criterion``) for J(P^, C), and the unperturbed fit for the perturbation test.
"""

import numpy as np
import pytest

import jaxhinf as jh
import jaxhinf.robust as rb
import jaxhinf.robust._sk_fit as nm
from jaxhinf._errors import SolverError
from jaxhinf.robust._util import freqresp_at


def static(D):
    D = np.atleast_2d(np.asarray(D, float))
    return jh.StateSpace(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D)


def test_poles_outside_are_reflected_and_on_the_circle_clamped():
    p = 1.2 * np.exp(0.3j)
    poles = np.array([1.0 + 0j, 1 - 1e-13 + 0j, p, np.conj(p), 0.5 + 0j, -1.0 + 0j])
    out, n_reflected, n_clamped = nm._inside(poles)
    assert n_reflected == 2 and n_clamped == 3  # the pair; 1, 1 - 1e-13 and -1
    assert np.max(np.abs(out)) <= nm.RADIUS_MAX
    np.testing.assert_allclose(out[2], 1 / np.conj(p), rtol=1e-15)
    assert out[3] == np.conj(out[2])  # conjugate pairs stay exact
    assert out[4] == 0.5 and out[5] == -nm.RADIUS_MAX and out[0] == nm.RADIUS_MAX
    A, b = nm._pole_basis(out)
    assert A.shape == (6, 6) and np.all(np.abs(np.linalg.eigvals(A)) <= nm.RADIUS_MAX + 1e-15)
    np.testing.assert_array_equal(b, [1, 1, 1, 1, 2, 0])  # four real poles, one pair


def _low_frequency_plant():
    """2 x 2, four lightly damped modes at 0.002 ... 0.03 rad/sample: roots clustered at z = 1."""
    rng = np.random.default_rng(7)
    theta = np.array([0.002, 0.006, 0.015, 0.03])
    A = np.zeros((8, 8))
    for k, t in enumerate(theta):
        z = (1 - 0.05 * t) * np.exp(1j * t)
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[z.real, z.imag], [-z.imag, z.real]]
    B = rng.standard_normal((8, 2)) * theta.repeat(2)[:, None]
    C = rng.standard_normal((2, 8))
    return jh.StateSpace(A, B, C, 0.1 * np.eye(2))


def test_clustered_low_frequency_roots_are_recovered_exactly():
    """The monomial SK of the first version evaluated ``1 + sum alpha_j z^-j`` with roots this
    close to ``z = 1`` in cancellation; the pole form recovers the model to the data's rounding."""
    P = _low_frequency_plant()
    K = static(0.05 * np.eye(2))
    fit = rb.control_relevant_fit(P, K, order=8, n_grid=300, refine=False)
    assert fit.status_name == "ok" and fit.sk_converged and fit.order == 8
    w = np.geomspace(1e-5, np.pi, 500)
    err = np.max(np.abs(freqresp_at(fit.P_hat, np.exp(1j * w)) - freqresp_at(P, np.exp(1j * w))))
    assert err < 1e-6 * np.max(np.abs(freqresp_at(P, np.exp(1j * w))))
    assert jh.is_stable(fit.P_hat)


def test_a_non_finite_step_is_rejected_and_reported(monkeypatch):
    P = _low_frequency_plant()
    K = static(0.05 * np.eye(2))
    calls = []
    step = nm._denominator_step

    def failing(*args):
        calls.append(1)
        c = step(*args)
        return c if len(calls) < 3 else np.full_like(c, np.nan)

    monkeypatch.setattr(nm, "_denominator_step", failing)
    fit = rb.control_relevant_fit(P, K, order=8, n_grid=300, refine=False)
    assert "Sanathanan-Koerner iteration 3: non-finite denominator, step rejected" in fit.notes
    assert fit.status_name == "partial" and fit.sk_iterations == 3 and not fit.sk_converged
    assert jh.is_stable(fit.P_hat) and np.isfinite(fit.weighted_error)


def test_a_fit_without_any_finite_iterate_raises_a_solver_error(monkeypatch):
    def nan_lstsq(M, rhs):
        return np.full(M.shape[1], np.nan), np.nan

    monkeypatch.setattr(nm, "_real_lstsq", nan_lstsq)
    with pytest.raises(SolverError, match="iteration 0: non-finite numerator"):
        rb.control_relevant_fit(_low_frequency_plant(), static(0.05 * np.eye(2)), order=8)


def test_balanced_truncation_bad_input():
    with pytest.raises(jh.UnstableSystemError, match="stable"):
        rb.balanced_truncation(jh.StateSpace(np.diag([1.1, 0.5]), np.ones((2, 1)),
                                             np.ones((1, 2)), np.zeros((1, 1))), 1)  # fmt: skip
    with pytest.raises(ValueError, match="order must be an integer"):
        rb.balanced_truncation(_low_frequency_plant(), -1)


# -- robustness to rounding: 1e-12 relative perturbations of the AVIS plant ----------------


def perturbed_params(seed, size=1e-12):
    """``AVISParams`` with every float entry times ``1 + size N(0, 1)`` (``seed`` 0: none)."""
    from jaxhinf import plants

    p = plants.avis_params()
    if seed == 0:
        return p
    rng = np.random.default_rng(seed)

    def pert(name, x):
        x = np.asarray(x)
        if name.endswith("polarity"):  # signs, not measured figures
            return x
        return x * (1 + size * rng.standard_normal(x.shape))

    return type(p)(*(pert(name, x) for name, x in zip(p._fields, p)))


def _table_one(seed):
    """The model side of the AVIS study (quick mode): fit, Delta_o, SLICOT, Table I."""
    from jaxhinf.robust._avis_study._table import table_one

    s = rb.avis_setup(params=perturbed_params(seed))
    r = {"setup": s, "gamma": float(s["truth"].gamma)}
    quick = dict(n_iter=1, n_grid=80, n_samples=10)  # as 'jaxhinf avis --quick'
    rows = table_one(r, 10, log=lambda m: None, rp_options=quick)
    return s, {row["controller"]: row for row in rows}


@pytest.fixture(scope="module")
def table_one_reference():
    return _table_one(0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(1, 11))
def test_avis_fit_and_table_one_are_insensitive_to_rounding(seed, table_one_reference):
    """The plant's figures times ``1 + 1e-12 N(0, 1)`` (the size of two CPUs' BLAS
    differences): the same nominal model to 1e-6, the same ||Delta_o|| and the same Table I
    (finite or infinite entries, destabilizing samples, values to 1e-4: the table prints four
    digits, and J(P_o, C_NP) of the fragile H-infinity controller moves by up to 7e-6 when
    P^ moves by 1e-9)."""
    (s0, t0), (s, t) = table_one_reference, _table_one(seed)
    assert s["fit_status"] == s0["fit_status"] == "ok"
    assert s["P_hat"].n_states == s0["P_hat"].n_states == 8
    z = np.exp(1j * np.geomspace(1e-4, np.pi, 400))
    G, G0 = freqresp_at(s["P_hat"], z), freqresp_at(s0["P_hat"], z)
    assert np.max(np.abs(G - G0)) < 1e-6 * np.max(np.abs(G0))
    assert float(s["truth"].gamma) == pytest.approx(float(s0["truth"].gamma), rel=1e-6)
    assert s["J_nominal"] == pytest.approx(s0["J_nominal"], rel=1e-6)
    assert t.keys() == t0.keys() == {"C_exp", "C_NP", "C_RP"}
    for name, row in t.items():
        ref = t0[name]
        assert row["destabilized"] == ref["destabilized"], name
        for key in ("J_nominal", "J_wc_sampled", "J_wc_bound", "J_true"):
            assert np.isinf(row[key]) == np.isinf(ref[key]), (name, key)
            if np.isfinite(ref[key]):
                assert row[key] == pytest.approx(ref[key], rel=1e-4), (name, key)
    # and the structure of the paper's Table I
    assert np.isinf(t["C_NP"]["J_wc_bound"]) and t["C_NP"]["destabilized"] > 0
    assert t["C_RP"]["destabilized"] == 0 and np.isfinite(t["C_RP"]["J_wc_bound"])
    assert t["C_NP"]["J_nominal"] < t["C_RP"]["J_nominal"] < t["C_exp"]["J_nominal"]


@pytest.mark.slow
def test_sb10ads_own_controller_is_refused_whenever_it_misses_its_level():
    """``margin=0`` (SB10AD's near-optimal controller as it is) on the AVIS four-block problem
    under the same perturbations: whatever this CPU's rounding makes of it, a controller is
    either refused (SolverError) or reaches its level; before the check, one of these
    perturbations returned a stable controller with J(P^, C) = 22.8 at gamma = 2.01. The
    default margin gives every perturbation a controller, within 1e-6 of the unperturbed J."""
    refused, values = 0, []
    for seed in range(11):
        s = rb.avis_setup(params=perturbed_params(seed))
        P, W, V = s["P_hat"], s["W"], s["V"]
        try:
            res = rb.hinf_synthesis(P, W, V, margin=0.0)
        except SolverError as err:
            assert "above its level" in str(err)
            refused += 1
        else:
            assert res.criterion.value <= res.gamma * (1 + 1e-6)
        values.append(rb.hinf_synthesis(P, W, V).criterion.value)
    assert refused < 11
    np.testing.assert_allclose(values, values[0], rtol=1e-6)
