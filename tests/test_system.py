"""StateSpace pytree, conversions, c2d, stability, frequency responses, interconnections."""

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal as ss
from _reference import random_stable_system, rel_err

import jaxhinf as jh


def _sys(rng, n=4, p=2, q=3, dt=1.0, **kw):
    return jh.StateSpace(*random_stable_system(rng, n, p, q, **kw), dt=dt)


def _ctrl_freqresp(sysc, w, dt):
    """python-control's frequency response at w (rad/sample for discrete), (K, p, q)."""
    resp = control.frequency_response(sysc, w / dt if dt else w)
    return np.moveaxis(np.asarray(resp.complex).reshape(sysc.noutputs, sysc.ninputs, -1), -1, 0)


# ---------------------------------------------------------------- construction and pytree


def test_statespace_shapes_and_pytree_roundtrip(rng):
    sys = _sys(rng, 5, 2, 3, dt=0.01)
    assert (sys.n_states, sys.n_inputs, sys.n_outputs, sys.shape) == (5, 3, 2, (2, 3))
    assert sys.A.dtype == jnp.float64
    leaves, treedef = jax.tree_util.tree_flatten(sys)
    assert len(leaves) == 4
    back = jax.tree_util.tree_unflatten(treedef, leaves)
    assert back.dt == 0.01 and np.array_equal(back.A, sys.A)
    # dt is static: jit over a system does not trace it
    f = jax.jit(lambda s: s.A * s.dt)
    np.testing.assert_allclose(f(sys), np.asarray(sys.A) * 0.01, rtol=0, atol=0)


def test_batched_statespace_and_indexing(rng):
    mats = [np.stack(m) for m in zip(*(random_stable_system(rng, 3, 1, 2) for _ in range(4)))]
    sys = jh.StateSpace(*mats)
    assert sys.batch_shape == (4,)
    one = sys[2]
    assert one.batch_shape == () and np.array_equal(one.B, mats[1][2])
    # batch dims broadcast: a shared D
    sys2 = jh.StateSpace(mats[0], mats[1], mats[2], mats[3][0])
    assert sys2.batch_shape == (4,)


def test_float32_is_kept():
    sys = jh.StateSpace(
        np.eye(2, dtype=np.float32) * 0.5,
        np.ones((2, 1), np.float32),
        np.ones((1, 2), np.float32),
        np.zeros((1, 1), np.float32),
    )
    assert sys.A.dtype == jnp.float32


@pytest.mark.parametrize(
    ("mats", "match"),
    [
        (([[0.5]], [[1.0]], [[1.0]], [1.0]), "D must be a matrix"),
        (
            (np.eye(2), np.ones((3, 1)), np.ones((1, 2)), np.zeros((1, 1))),
            r"B must have shape \(\.\.\., 2, 1\)",
        ),
        ((np.eye(2), np.ones((2, 1)), np.ones((1, 3)), np.zeros((1, 1))), r"C must have shape"),
        ((np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.zeros((2, 1))), r"D must have shape"),
        (
            (np.ones((2, 3)), np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1))),
            r"A must have shape",
        ),
        (
            (np.ones((3, 2, 2)), np.ones((4, 2, 1)), np.ones((1, 2)), np.zeros((1, 1))),
            "batch dimensions",
        ),
    ],
)
def test_statespace_shape_errors(mats, match):
    with pytest.raises(jh.ShapeError, match=match):
        jh.StateSpace(*mats)


def test_statespace_nonfinite_and_dt_errors():
    with pytest.raises(jh.NonFiniteError, match="A must be finite"):
        jh.StateSpace([[np.nan]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(jh.NonFiniteError, match="D must be finite"):
        jh.StateSpace([[0.1]], [[1.0]], [[1.0]], [[np.inf]])
    with pytest.raises(jh.SampleTimeError, match=r"dt must be a positive"):
        jh.StateSpace([[0.1]], [[1.0]], [[1.0]], [[0.0]], dt=-1.0)
    with pytest.raises(TypeError, match="dt must be"):
        jh.StateSpace([[0.1]], [[1.0]], [[1.0]], [[0.0]], dt="fast")


# ---------------------------------------------------------------- conversions


def test_as_statespace_from_control_scipy_and_tuples(rng):
    A, B, C, D = random_stable_system(rng, 4, 2, 2)
    w = np.linspace(0.01, 3.0, 17)
    ref = _ctrl_freqresp(control.ss(A, B, C, D, 0.5), w, 0.5)
    for obj in [control.ss(A, B, C, D, 0.5), (A, B, C, D, 0.5), ss.dlti(A, B, C, D, dt=0.5)]:
        sys = jh.as_statespace(obj)
        assert sys.dt == 0.5
        assert rel_err(jh.freqresp(sys, w), ref) < 1e-12
    tf = control.tf([1.0, 0.3], [1.0, -1.2, 0.5], 0.1)
    sys = jh.as_statespace(tf)
    assert sys.dt == 0.1
    assert rel_err(jh.freqresp(sys, w)[:, 0, 0], np.asarray(tf(np.exp(1j * w)))) < 1e-12
    assert jh.as_statespace((A, B, C, D)).dt == 1.0
    assert jh.as_statespace(control.ss(-np.eye(2), np.ones((2, 1)), np.ones((1, 2)), 0)).dt is None
    assert jh.as_statespace(ss.lti([1.0], [1.0, 1.0])).dt is None


def test_to_control_roundtrip(rng):
    sys = _sys(rng, 3, 2, 2, dt=0.2)
    back = sys.to_control()
    assert back.dt == 0.2
    np.testing.assert_array_equal(back.A, np.asarray(sys.A))
    with pytest.raises(jh.ShapeError, match="single system"):
        jh.StateSpace(
            np.zeros((2, 1, 1)), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))
        ).to_control()


def test_as_statespace_errors():
    with pytest.raises(TypeError, match=r"expected a jaxhinf\.StateSpace"):
        jh.as_statespace("not a system")
    with pytest.raises(jh.ShapeError, match="tuple system"):
        jh.as_statespace((1.0, 2.0))


# ---------------------------------------------------------------- c2d and stability


def test_c2d_matches_scipy_zoh(rng):
    A = rng.standard_normal((4, 4)) - 3 * np.eye(4)
    B, C, D = rng.standard_normal((4, 2)), rng.standard_normal((3, 4)), rng.standard_normal((3, 2))
    sysd = jh.c2d(jh.StateSpace(A, B, C, D, dt=None), 0.05)
    Ad, Bd, *_ = ss.cont2discrete((A, B, C, D), 0.05, method="zoh")
    assert sysd.dt == 0.05
    assert rel_err(sysd.A, Ad) < 1e-12 and rel_err(sysd.B, Bd) < 1e-12


def test_c2d_gradient_matches_finite_differences(rng):
    A = rng.standard_normal((3, 3)) - 2 * np.eye(3)
    B = rng.standard_normal((3, 1))

    def f(a):
        s = jh.c2d(jh.StateSpace(a, B, np.ones((1, 3)), np.zeros((1, 1)), dt=None), 0.1)
        return jnp.sum(s.A**2) + jnp.sum(s.B)

    g = jax.grad(f)(jnp.asarray(A))
    fd = np.zeros_like(A)
    h = 1e-6
    for i in np.ndindex(A.shape):
        E = np.zeros_like(A)
        E[i] = h
        fd[i] = (f(A + E) - f(A - E)) / (2 * h)
    np.testing.assert_allclose(
        g, fd, rtol=1e-6, atol=1e-9
    )  # central differences: O(h^2) + rounding/h


def test_c2d_errors(rng):
    with pytest.raises(jh.SampleTimeError, match="continuous-time"):
        jh.c2d(_sys(rng), 0.1)
    with pytest.raises(jh.SampleTimeError, match=r"dt must be a positive"):
        jh.c2d(jh.StateSpace([[-1.0]], [[1.0]], [[1.0]], [[0.0]], dt=None), 0.0)


def test_is_stable(rng):
    assert jh.is_stable(_sys(rng, lightly_damped=2))
    assert not jh.is_stable(jh.StateSpace([[1.0001]], [[1.0]], [[1.0]], [[0.0]]))
    assert jh.is_stable(jh.StateSpace([[-1.0]], [[1.0]], [[1.0]], [[0.0]], dt=None))
    assert not jh.is_stable(jh.StateSpace([[0.1]], [[1.0]], [[1.0]], [[0.0]], dt=None))
    batch = jh.StateSpace(
        np.array([[[0.5]], [[1.5]]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))
    )
    np.testing.assert_array_equal(jh.is_stable(batch), [True, False])


# ---------------------------------------------------------------- frequency response


def test_freqresp_and_sigma_max_against_control(rng):
    sys = _sys(rng, 6, 3, 2, dt=0.001, lightly_damped=1)
    w = np.linspace(0.0, np.pi, 101)
    ref = _ctrl_freqresp(sys.to_control(), w, 0.001)
    assert rel_err(jh.freqresp(sys, w), ref) < 1e-10
    smax = np.linalg.svd(ref, compute_uv=False)[:, 0]
    assert rel_err(jh.sigma_max(sys, w), smax) < 1e-10
    # Hz and rad/s at the boundary
    f_hz = w / (2 * np.pi * 0.001)
    assert rel_err(jh.freqresp(sys, f_hz, unit="Hz"), ref) < 1e-10
    assert rel_err(jh.freqresp(sys, w / 0.001, unit="rad/s"), ref) < 1e-10


def test_freqresp_continuous_and_batched(rng):
    A = -np.diag([1.0, 2.0, 5.0])
    B, C, D = np.ones((3, 1)), np.ones((2, 3)), np.zeros((2, 1))
    sys = jh.StateSpace(A, B, C, D, dt=None)
    w = np.array([0.0, 1.0, 10.0])
    ref = np.stack([C @ np.linalg.solve(1j * x * np.eye(3) - A, B) + D for x in w])
    assert rel_err(jh.freqresp(sys, w), ref) < 1e-13
    mats = [np.stack(m) for m in zip(*(random_stable_system(rng, 3, 2, 2) for _ in range(3)))]
    batch = jh.StateSpace(*mats)
    G = jh.freqresp(batch, w)
    assert G.shape == (3, 3, 2, 2)
    for k in range(3):
        assert rel_err(G[k], jh.freqresp(batch[k], w)) < 1e-14


def test_freqresp_unit_errors(rng):
    with pytest.raises(ValueError, match="unit must be one of"):
        jh.freqresp(_sys(rng), [0.1], unit="furlongs")
    with pytest.raises(ValueError, match="rad/sample"):
        jh.freqresp(
            jh.StateSpace([[-1.0]], [[1.0]], [[1.0]], [[0.0]], dt=None), [0.1], unit="rad/sample"
        )


# ---------------------------------------------------------------- interconnections


def _fr(sys, w):
    return np.asarray(jh.freqresp(sys, w))


W = np.linspace(0.05, 3.0, 13)


def test_series_parallel_feedback_lft_against_frequency_algebra(rng):
    G1 = _sys(rng, 3, 2, 2)
    G2 = _sys(rng, 4, 2, 2)
    F1, F2 = _fr(G1, W), _fr(G2, W)
    eye = np.eye(2)
    assert rel_err(_fr(jh.series(G1, G2), W), F2 @ F1) < 1e-12
    assert rel_err(_fr(jh.parallel(G1, G2), W), F1 + F2) < 1e-12
    neg = np.linalg.solve(eye + F1 @ F2, F1)  # (I + G1 G2)^{-1} G1 ... written as left solve
    assert rel_err(_fr(jh.feedback(G1, G2), W), np.linalg.inv(eye + F1 @ F2) @ F1) < 1e-10
    assert rel_err(neg, np.linalg.inv(eye + F1 @ F2) @ F1) < 1e-12
    pos = np.linalg.inv(eye - F1 @ F2) @ F1
    assert rel_err(_fr(jh.feedback(G1, G2, sign=+1), W), pos) < 1e-10
    unit = np.linalg.inv(eye + F1) @ F1
    assert rel_err(_fr(jh.feedback(G1), W), unit) < 1e-10
    # lower LFT: P = [[P11, P12], [P21, P22]] with 1 exogenous input/output, K 1x1
    P = _sys(rng, 4, 2, 2)
    K = _sys(rng, 2, 1, 1)
    FP, FK = _fr(P, W), _fr(K, W)
    ref = FP[:, :1, :1] + FP[:, :1, 1:] @ FK @ np.linalg.inv(1 - FP[:, 1:, 1:] @ FK) @ FP[:, 1:, :1]
    assert rel_err(_fr(jh.lft(P, K), W), ref) < 1e-10


def test_feedback_matches_python_control(rng):
    G1, G2 = _sys(rng, 3, 1, 1), _sys(rng, 2, 1, 1)
    ref = control.feedback(G1.to_control(), G2.to_control())
    assert rel_err(_fr(jh.feedback(G1, G2), W), _ctrl_freqresp(ref, W, 1.0)) < 1e-10


def test_interconnection_errors(rng):
    G = _sys(rng, 3, 2, 3)
    with pytest.raises(jh.ShapeError, match="series: sys1 has 2 outputs but sys2 has 3 inputs"):
        jh.series(G, G)
    with pytest.raises(jh.ShapeError, match="parallel"):
        jh.parallel(G, _sys(rng, 3, 2, 2))
    with pytest.raises(jh.ShapeError, match="feedback: sys2 must map"):
        jh.feedback(G, _sys(rng, 2, 2, 2))
    with pytest.raises(ValueError, match="sign must be"):
        jh.feedback(_sys(rng, 2, 1, 1), sign=0)
    with pytest.raises(jh.SampleTimeError, match="different sample times"):
        jh.parallel(_sys(rng, 2, 1, 1, dt=0.1), _sys(rng, 2, 1, 1, dt=0.2))
    with pytest.raises(jh.ShapeError, match="lft"):
        jh.lft(_sys(rng, 2, 1, 1), _sys(rng, 2, 1, 1), n_u=2, n_y=2)
    # D1 D2 = -1 makes I + D1 D2 singular under negative feedback
    one = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[1.0]])
    minus = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[-1.0]])
    with pytest.raises(jh.IllPosedError, match="not well posed"):
        jh.feedback(one, minus)


def test_interconnection_under_jit_and_batch(rng):
    G1, G2 = _sys(rng, 3, 1, 1), _sys(rng, 2, 1, 1)
    f = jax.jit(lambda a, b: jh.feedback(a, b).A)
    np.testing.assert_allclose(f(G1, G2), jh.feedback(G1, G2).A, rtol=1e-14)
    mats = [np.stack(m) for m in zip(*(random_stable_system(rng, 3, 1, 1) for _ in range(3)))]
    batch = jh.StateSpace(*mats)
    closed = jh.series(batch, G2)
    assert closed.batch_shape == (3,)
    for k in range(3):
        assert rel_err(_fr(closed[k], W), _fr(jh.series(batch[k], G2), W)) < 1e-13


def test_finite_check_survives_overflowing_sums():
    from jaxhinf._checks import check_finite

    check_finite("x", jnp.full((10,), 1e308))  # the sum overflows, every entry is finite
    with pytest.raises(jh.NonFiniteError, match="x must be finite"):
        check_finite("x", jnp.full((10,), 1e308).at[3].set(jnp.nan))
    with pytest.raises(jh.NonFiniteError, match="y must be finite"):
        check_finite("y", np.array([1.0, -np.inf]))


def test_dt_none_means_continuous_time_everywhere():
    mats = ([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    assert jh.StateSpace(*mats, dt=None).dt is None
    assert jh.as_statespace(mats, dt=None).dt is None  # was 1.0: one meaning for None
    assert jh.as_statespace(mats).dt == 1.0  # StateSpace's default when nothing is said
    assert (
        jh.as_statespace((*mats, 0.1)).dt == 0.1 and jh.as_statespace((*mats, 0.1), None).dt is None
    )
    d = jh.StateSpace(*mats, dt=0.5)
    assert jh.as_statespace(d) is d and jh.as_statespace(d, dt=None).dt is None
    assert jh.as_statespace(control.ss(*mats), dt=None).dt is None
    assert jh.as_statespace(control.ss(*mats, 0.2)).dt == 0.2


def test_improper_transfer_function_is_a_clear_error():
    with pytest.raises(jh.InputError, match="non-proper"):
        jh.as_statespace(control.tf([1.0, 2.0, 3.0], [1.0, 1.0]))


def test_string_and_ragged_matrices_are_errors_naming_the_matrix():
    with pytest.raises(jh.InputTypeError, match="A must hold numbers, got an array of dtype <U1"):
        jh.StateSpace([["a"]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(jh.ShapeError, match="B must be a rectangular matrix of numbers"):
        jh.StateSpace([[0.5]], [[1.0, 2.0], [1.0]], [[1.0]], [[0.0]])
