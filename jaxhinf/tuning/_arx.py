"""Linear ARX closed-loop models fitted to prefiltered data: an alternative to the NNs [R (6)–(7)].

Beyond the paper. The gradient [R (26)] needs the closed loop's response to the perturbed
references [R (5)], which differ from the nominal reference only by a small filtered error
signal; near the optimum the gradient is a small difference of large terms and the models'
error decides its sign. Two things spoil the NN estimate there on the twin rotor (see
``examples/idda_trms.py``): the paper's regressors are of lower order than the loop, and the
equation-error (series-parallel) fit is biased by the output noise in its regressors. A
linear ARX model of the loop's order removes the first; fitting it to data prefiltered by the
same low-pass ``L`` on both sides, ``A(q) L y = B(q) L r + c``, removes most of the second
(``L`` keeps the band where the loop responds and attenuates the white noise that biases the
least-squares fit). The model is linear in its parameters, so the fit is one least-squares
solve with no random initialization.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.signal

from .._errors import InputError
from ._nn import PAD, regressors


class ARXModel(NamedTuple):
    """``out(k) = sum_i a_i out(k-i) + sum_l b_l r(k - lag_l) + c``, deviations from rest.

    A linear closed-loop model ``M_ry`` or ``M_ru`` (beyond the paper, in place of the NNs of
    [R (6)–(7)]), fitted by least squares on prefiltered data by
    ``identify_closed_loop(..., model="arx")``: deterministic, of the loop's order.

    Attributes
    ----------
    theta : jax.Array, shape (n_theta,)
        ``[a_1 .. a_n_out, b_1 .., c]``, ``n_theta = n_out + len(r_lags) + 1``.
    out_rest, r_rest : jax.Array, shape ()
        Rest values the model's signals are deviations from.
    r_lags : tuple of int
        Reference lags (static).
    n_out : int
        Number of past outputs (static).

    See Also
    --------
    identify_closed_loop : fits it with ``model="arx"``.
    NNModel : the paper's NARX network it replaces.
    ClosedLoopModels : holds the two models of an iteration.
    ModelOptions : ``ModelOptions("arx")`` selects it in IDDA.

    Examples
    --------
    >>> import jax
    >>> from jaxhinf import plants, tuning
    >>> r = tuning.paper_reference()[:300]
    >>> d = tuning.run_closed_loop(plants.trms_vertical(), [0.012, 0.001], r)
    >>> m = tuning.identify_closed_loop(d, jax.random.PRNGKey(0), model="arx")
    >>> isinstance(m.model_y, tuning.ARXModel), m.model_y.n_out, m.model_y.theta.ndim
    (True, 2, 1)
    """

    theta: jax.Array
    out_rest: jax.Array
    r_rest: jax.Array
    r_lags: tuple
    n_out: int


def butter_lowpass(cutoff: float, order: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Butterworth low-pass ``(b, a)``, ``cutoff`` as a fraction of the Nyquist frequency."""
    if not (isinstance(cutoff, int | float) and 0 < cutoff < 1):
        raise InputError(f"prefilter must be None or a cutoff in (0, 1) x Nyquist, got {cutoff!r}")
    b, a = scipy.signal.butter(order, cutoff)
    return np.asarray(b, float), np.asarray(a, float)


def lfilter(b: np.ndarray, a: np.ndarray, x: jax.Array) -> jax.Array:
    """Causal IIR filter ``a(q) y = b(q) x`` from zero state (direct form II transposed, ``a[0] = 1``)."""
    b, a = jnp.asarray(b / a[0], x.dtype), jnp.asarray(a / a[0], x.dtype)
    n = b.shape[0]

    def body(z, xk):
        yk = b[0] * xk + z[0]
        z = jnp.concatenate([z[1:], jnp.zeros(1, x.dtype)]) + b[1:] * xk - a[1:] * yk
        return z, yk

    return jax.lax.scan(body, jnp.zeros(n - 1, x.dtype), x)[1]


def fit_arx(out, r, out_rest, r_rest, *, r_lags, n_out, prefilter=None) -> ARXModel:
    """Least-squares ARX fit of ``r -> out`` on one record, optionally prefiltered.

    Parameters
    ----------
    out, r : (N,) measured output (``y`` or ``u``) and reference; the loop is at rest
        (``out_rest``, ``r_rest``) before ``k = 0``.
    out_rest, r_rest : rest values.
    r_lags : reference lags among the regressors (``0`` for a direct feedthrough).
    n_out : number of past outputs (the model order).
    prefilter : ``None`` or ``(b, a)`` of the low-pass ``L`` applied to both deviation
        signals before the fit (:func:`butter_lowpass`).

    Returns
    -------
    model : ARXModel
        The fitted ``theta`` with the rest values, ``r_lags`` and ``n_out``.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf.tuning import _arx
    >>> r = jnp.concatenate([jnp.ones(30), jnp.zeros(30)])
    >>> y = jnp.zeros(60)
    >>> for k in range(1, 60):  # y(k) = 0.5 y(k-1) + 0.5 r(k-1)
    ...     y = y.at[k].set(0.5 * y[k - 1] + 0.5 * r[k - 1])
    >>> m = _arx.fit_arx(y, r, 0.0, 0.0, r_lags=(1,), n_out=1)
    >>> [round(float(v), 9) + 0.0 for v in m.theta]
    [0.5, 0.5, 0.0]
    >>> float(jnp.max(jnp.abs(_arx.simulate_arx(m, r) - y))) < 1e-12
    True
    """
    do, dr = out - out_rest, r - r_rest
    if prefilter is not None:
        do, dr = lfilter(*prefilter, do), lfilter(*prefilter, dr)
    zeros = jnp.zeros(PAD, out.dtype)
    X = regressors(jnp.concatenate([zeros, do]), jnp.concatenate([zeros, dr]), r_lags, n_out)
    X = jnp.concatenate([X, jnp.ones((X.shape[0], 1), X.dtype)], axis=1)
    scale = jnp.maximum(jnp.linalg.norm(X, axis=0), 1e-300)  # column scaling of the QR solve
    q, rr = jnp.linalg.qr(X / scale)
    theta = jax.scipy.linalg.solve_triangular(rr, q.T @ do) / scale
    return ARXModel(theta, jnp.asarray(out_rest), jnp.asarray(r_rest), tuple(r_lags), n_out)


def simulate_arx(model: ARXModel, r: jax.Array) -> jax.Array:
    """Free-run response of the model to a reference ``r (N,)`` from rest (``y_bar`` of [R (8)])."""
    n_out, lags = int(model.n_out), tuple(int(v) for v in model.r_lags)
    a, b, c = model.theta[:n_out], model.theta[n_out:-1], model.theta[-1]
    dr = jnp.concatenate([jnp.zeros(PAD, r.dtype), r - model.r_rest])
    n = r.shape[0]
    r_cols = jnp.stack([dr[PAD - lag : PAD - lag + n] for lag in lags], axis=1) @ b

    def body(past, rk):
        o = past @ a + rk + c
        return jnp.concatenate([o[None], past[:-1]]), o

    return model.out_rest + jax.lax.scan(body, jnp.zeros(n_out, r.dtype), r_cols)[1]
