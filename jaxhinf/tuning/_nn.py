"""NARX neural-network models of the closed loop, [R (6)–(7), (9)], trained by ILC [R (10)–(18)].

One hidden layer of ``H`` tanh neurons and a linear output, ``y_hat(k+1) = W^T sigma(V x(k))``
[R (9)]. The network is seen as a system in the iteration domain whose inputs are the weight
increments; the increments minimizing ``E^T R E + U^T Q U`` of the linearized error
[R (12)–(16)] are the regularized Gauss–Newton step [R (17)], applied as the ILC update
[R (18)].
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._errors import InputError
from .._result import result

# Regressors of Sec. V-A, as lags of (output, reference) for the predicted sample k:
# M_ry: x = [1, y(k-1), y(k-2), r(k-2)] (the paper's [1 y(k) y(k-1) r(k-1)] for y(k+1));
# M_ru: x = [1, u(k-1), u(k-2), r(k), r(k-1)]. The paper lists r(k), r(k-1) for u(k+1); we
# align the reference with the PI controller's direct feedthrough (u(k) moves with r(k)),
# without which the model would place the jump of u at a reference step one sample late.
RY_LAGS = (2,)
RU_LAGS = (0, 1)
N_OUT_LAGS = 2
# (n_out, r_lags of M_ry, r_lags of M_ru): the paper's regressors and an extended set with the
# order of the twin-rotor closed loop (3 plant states and the integrator)
STRUCTURES = {"paper": (2, RY_LAGS, RU_LAGS), "extended": (4, (1, 2, 3, 4), (0, 1, 2, 3))}
PAD = 6  # samples of rest before k = 0 that the regressors read (enough for 6 lags)


class NNModel(NamedTuple):
    """A trained NARX network [R (9)] and the affine scalings of its inputs and output.

    ``TrainingResult.model``; as ``M_ry`` or ``M_ru`` of :class:`ClosedLoopModels` it is the
    closed-loop map :func:`estimate_sensitivities` filters the perturbed references through.

    Attributes
    ----------
    W : jax.Array, shape (H + 1,)
        Output weights, ``W[0]`` the output bias.
    V : jax.Array, shape (H, n_in + 1)
        Hidden weights, column 0 the hidden biases.
    x_mean, x_scale : jax.Array, shape (n_in,)
        Scaling of the regressors (``(x - x_mean) / x_scale``).
    z_mean, z_scale : jax.Array, shape ()
        Scaling of the output.
    r_lags : tuple of int
        Lags of the reference among the regressors (static).
    n_out : int
        Number of past outputs among the regressors (static).

    See Also
    --------
    train_narx : the training that returns it.
    ClosedLoopModels : holds one for ``M_ry`` and one for ``M_ru``.
    ARXModel : the linear alternative (``model="arx"``).
    identify_closed_loop : trains both models of one experiment.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> from jaxhinf import tuning
    >>> r = jnp.concatenate([jnp.zeros(6), jnp.full(200, 0.1)])
    >>> y = jnp.concatenate([jnp.zeros(7), 0.1 * (1 - 0.8 ** jnp.arange(1, 200))])
    >>> m = tuning.train_narx(y, r, jax.random.PRNGKey(0)).model  # 6 hidden neurons
    >>> isinstance(m, tuning.NNModel), m.W.shape, m.V.shape, m.r_lags, m.n_out
    (True, (7,), (6, 4), (2,), 2)
    """

    W: jax.Array
    V: jax.Array
    x_mean: jax.Array
    x_scale: jax.Array
    z_mean: jax.Array
    z_scale: jax.Array
    r_lags: tuple
    n_out: int = N_OUT_LAGS


@result
class TrainingResult:
    """Result of :func:`train_narx`.

    Attributes
    ----------
    model : NNModel
        The trained network.
    error_history : jax.Array, shape (n_iter + 1,)
        Training-error norm ``||E_j||_2`` (output units; scaled units for
        ``scaling="standard"``), entry 0 after the least-squares initialization of ``W`` (as
        in [R] Fig. 2).

    See Also
    --------
    train_narx : the function that returns it.
    NNModel : the trained network in ``model``.
    ClosedLoopModels : the two models of an IDDA iteration and their error histories.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> from jaxhinf import tuning
    >>> r = jnp.concatenate([jnp.zeros(6), jnp.full(200, 0.1)])
    >>> y = jnp.concatenate([jnp.zeros(7), 0.1 * (1 - 0.8 ** jnp.arange(1, 200))])
    >>> res = tuning.train_narx(y, r, jax.random.PRNGKey(0), n_iter=4)
    >>> type(res.model).__name__, res.error_history.shape  # entry 0: the least-squares start
    ('NNModel', (5,))
    """

    _summary = ("error_history", "model")

    model: NNModel
    error_history: jax.Array


def regressors(out: jax.Array, r: jax.Array, r_lags: tuple, n_out: int = N_OUT_LAGS) -> jax.Array:
    """``(N, n_in)`` regressors for samples ``k = 0..N-1`` from padded ``out``, ``r`` (length ``N+PAD``)."""
    n = out.shape[0] - PAD
    cols = [out[PAD - i : PAD - i + n] for i in range(1, n_out + 1)]
    cols += [r[PAD - lag : PAD - lag + n] for lag in r_lags]
    return jnp.stack(cols, axis=1)


def _hidden(V, xs):
    return jnp.tanh(xs @ V[:, 1:].T + V[:, 0])


def _features(V, xs):
    return jnp.concatenate([jnp.ones((xs.shape[0], 1), xs.dtype), _hidden(V, xs)], axis=1)


def _predict_scaled(theta, xs, n_hidden):
    W, V = theta[: n_hidden + 1], theta[n_hidden + 1 :].reshape(n_hidden, -1)
    return _features(V, xs) @ W  # (9)


def predict(model: NNModel, X: jax.Array) -> jax.Array:
    """Network output (9) for regressor rows ``X (K, n_in)`` in physical units."""
    xs = (X - model.x_mean) / model.x_scale
    return model.z_mean + model.z_scale * (_features(model.V, xs) @ model.W)


def _free_run(theta, xs0, r_cols, n_hidden, x_mean, x_scale):
    """Parallel simulation in scaled units: past *model* outputs feed the regressors."""
    W, V = theta[: n_hidden + 1], theta[n_hidden + 1 :].reshape(n_hidden, -1)

    def body(past, rk):
        x = (jnp.concatenate([past, rk]) - x_mean) / x_scale
        o = _features(V, x[None])[0] @ W
        return jnp.concatenate([o[None], past[:-1]]), o

    return jax.lax.scan(body, xs0, r_cols)[1]


# damping ladder of the safeguarded step: Q, 10 Q, ... (Q alone can overshoot, see train_narx)
# a numpy constant: a jnp one would start JAX's backend at import (every command line call)
_LADDER = 10.0 ** np.arange(0, 9)


@partial(jax.jit, static_argnames=("r_lags", "n_out", "n_hidden", "n_iter", "mode", "scaling"))
def _train(out, r, key, Q, r_lags, n_out, n_hidden, n_iter, mode, scaling):
    X = regressors(out, r, r_lags, n_out)
    z = out[PAD:]
    if scaling == "standard":
        x_mean, x_scale = jnp.mean(X, 0), jnp.std(X, 0) + 1e-12
        z_mean, z_scale = jnp.mean(z), jnp.std(z) + 1e-12
    else:
        x_mean, x_scale = jnp.zeros(X.shape[1], X.dtype), jnp.ones(X.shape[1], X.dtype)
        z_mean, z_scale = jnp.zeros((), X.dtype), jnp.ones((), X.dtype)
    xs, zs = (X - x_mean) / x_scale, (z - z_mean) / z_scale
    # hidden weights ~ N(0, 1) (Sec. V-A), output weights by least squares: (9) is linear in W
    V = jax.random.normal(key, (n_hidden, X.shape[1] + 1), X.dtype)
    F = _features(V, xs)
    W = jnp.linalg.solve(F.T @ F + Q * jnp.eye(n_hidden + 1), F.T @ zs)
    theta0 = jnp.concatenate([W, V.ravel()])
    # the model is trained on its scaled output; the free run feeds it back in those units
    sx_mean = x_mean.at[:n_out].set((x_mean[:n_out] - z_mean) / z_scale)
    sx_scale = x_scale.at[:n_out].set(x_scale[:n_out] / z_scale)
    init = (out[PAD - n_out : PAD][::-1] - z_mean) / z_scale
    r_cols = X[:, n_out:]

    def error(theta):  # E_j = Y_j - Y_d
        if mode == "series":
            return _predict_scaled(theta, xs, n_hidden) - zs
        return _free_run(theta, init, r_cols, n_hidden, sx_mean, sx_scale) - zs

    def ilc(theta, _):
        E = error(theta)
        Psi = jax.jacfwd(error)(theta)  # (15) (series) or its parallel-model analogue
        A, b = Psi.T @ Psi, Psi.T @ E
        eye = jnp.eye(theta.size)
        # (17) with R = I: U* = -(Psi^T Psi + Q)^-1 Psi^T E; the safeguard tries Q, 10 Q, ...
        # and keeps the increment of least error (none if every one makes it worse)
        steps = jax.vmap(lambda q: jnp.linalg.solve(A + q * Q * eye, b))(_LADDER)
        errs = jax.vmap(lambda s: jnp.linalg.norm(error(theta - s)))(steps)
        errs = jnp.where(jnp.isfinite(errs), errs, jnp.inf)
        best = jnp.argmin(errs)
        keep = errs[best] < jnp.linalg.norm(E)
        theta = jnp.where(keep, theta - steps[best], theta)  # (18)
        return theta, jnp.minimum(errs[best], jnp.linalg.norm(E))

    theta, hist = jax.lax.scan(ilc, theta0, None, length=n_iter)
    hist = jnp.concatenate([jnp.linalg.norm(error(theta0))[None], hist])
    W, V = theta[: n_hidden + 1], theta[n_hidden + 1 :].reshape(n_hidden, -1)
    return NNModel(W, V, x_mean, x_scale, z_mean, z_scale, r_lags, n_out), hist


def train_narx(
    out: ArrayLike,
    r: ArrayLike,
    key: jax.Array,
    *,
    r_lags: tuple = RY_LAGS,
    n_out: int = N_OUT_LAGS,
    n_hidden: int = 6,
    n_iter: int = 4,
    Q: float = 0.0005,
    mode: str = "series",
    scaling: str = "none",
) -> TrainingResult:
    """Identify a closed-loop map ``r -> out`` by the NN [R (9)] trained by ILC [R (12)–(18)].

    The norm-optimal ILC training of [1]_ Sec. III-B.

    The paper lists the constant 1 among the inputs as well as a hidden bias (5 parameters per
    neuron, 37 in all); here the bias alone carries it (4 per neuron, 31 in all), the same
    model with an initial bias of variance 1 instead of 2.

    Hidden weights are drawn from ``N(0, 1)`` ([R] Sec. V-A) and act on the regressors in their
    physical units (``scaling="none"``, the paper's setting: with signals of ~0.1 rad the
    neurons start in their near-linear range). ``W`` is initialized by least squares ([R]
    Sec. V-A) regularized with the same ``Q`` as the ILC, ``W_0 = (Phi^T Phi + Q I)^-1 Phi^T
    Y_d``: this is step [R (17)] from ``W = 0`` restricted to the output weights. Then
    ``n_iter`` ILC updates [R (17)–(18)] with ``R = I`` and ``Q = Q I``; each tries ``Q``,
    ``10 Q``, ... ``1e8 Q`` and keeps the increment of least error (a Levenberg–Marquardt
    safeguard of [R (17)]; none is kept if all increase the error).

    Why the regularized initialization: the nominal reference of [R] Sec. V-B is piecewise
    constant or a ramp, so the data barely constrain the model's derivative with respect to
    the reference, which is all that [R (8)] uses. The bare least-squares ``W`` on six nearly
    collinear tanh features reaches the same training error with large, cancelling weights
    whose sensitivity to the reference is arbitrary (the NN gradient of J1 pointed the wrong
    way for two of three seeds on the twin rotor); the ``Q`` penalty removes those weights.

    ``mode="series"`` (default) is the paper's series-parallel training: measured past
    outputs in the regressors, ``Psi`` is [R (15)]. ``mode="parallel"`` trains the model in
    free run as it is used in [R (8)]: ``Y_j`` the simulated output and ``Psi`` its Jacobian
    (the same [R (17)]).

    Parameters
    ----------
    out : array_like, shape (N + PAD,)
        Output record (``y`` or ``u``) with ``PAD = 6`` samples of rest first.
    r : array_like, shape (N + PAD,)
        Reference, padded the same way.
    key : jax.Array
        ``jax.random`` key of the hidden-weight initialization.
    r_lags : tuple of int, optional
        Reference lags among the regressors: ``RY_LAGS = (2,)`` (the default) for ``M_ry``,
        ``RU_LAGS = (0, 1)`` for ``M_ru`` (static).
    n_out : int, optional
        Number of past outputs among the regressors (paper: 2, the default; at most ``PAD``).
    n_hidden : int, optional
        Number of hidden neurons ``H`` (paper: 6). Default 6.
    n_iter : int, optional
        Number of ILC iterations. Default 4.
    Q : float, optional
        Weight of the increment penalty ``Q I`` in [R (12)] (paper: 0.0005, the default), also
        the ridge of the initial ``W``.
    mode : {"series", "parallel"}, optional
        ``"series"`` (the default) or ``"parallel"`` (see above).
    scaling : {"none", "standard"}, optional
        ``"none"`` (the default; physical units, the paper's) or ``"standard"`` (regressors
        and output scaled to zero mean and unit variance first; the neurons then start
        saturated-nonlinear and the sensitivities [R (8)] came out wrong, kept for comparison).

    Returns
    -------
    result : TrainingResult
        The trained :class:`NNModel` and the training-error norms ``||E_j||_2``,
        ``(n_iter + 1,)``, entry 0 after the least-squares start.

    See Also
    --------
    identify_closed_loop : trains ``M_ry`` and ``M_ru`` of one experiment with it.
    ClosedLoopModels : those two models and their training errors.
    NNModel : the trained network.
    TrainingResult : the result's fields.
    ARXModel : the linear, deterministic alternative.

    References
    ----------
    .. [1] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity."
       (9)–(18), Sec. V-A.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> from jaxhinf import tuning
    >>> r = jnp.concatenate([jnp.zeros(6), jnp.full(200, 0.1)])
    >>> y = jnp.concatenate([jnp.zeros(7), 0.1 * (1 - 0.8 ** jnp.arange(1, 200))])
    >>> res = tuning.train_narx(y, r, jax.random.PRNGKey(0))
    >>> res.error_history.shape, bool(res.error_history[-1] <= res.error_history[0])
    ((5,), True)
    """
    if mode not in ("parallel", "series"):
        raise InputError(f"mode must be 'parallel' or 'series', got {mode!r}")
    if scaling not in ("none", "standard"):
        raise InputError(f"scaling must be 'none' or 'standard', got {scaling!r}")
    if not (isinstance(Q, int | float) and Q > 0 and Q < float("inf")):
        raise InputError(f"Q must be a positive finite float, got {Q!r}")
    out, r = jnp.asarray(out, float), jnp.asarray(r, float)
    if out.ndim != 1 or out.shape != r.shape or out.shape[0] <= PAD + 2:
        raise InputError(
            f"out and r must be 1-D of the same length > {PAD + 2}, got {out.shape}, {r.shape}"
        )
    if not (0 < n_out <= PAD and all(0 <= lag <= PAD for lag in r_lags)):
        raise InputError(f"n_out and r_lags must lie in 1..{PAD}, got {n_out}, {r_lags}")
    model, hist = _train(out, r, key, Q, tuple(r_lags), n_out, n_hidden, n_iter, mode, scaling)
    return TrainingResult(model._replace(r_lags=tuple(r_lags), n_out=n_out), hist)


def simulate_model(model: NNModel, r: jax.Array, out_init: jax.Array) -> jax.Array:
    """Free-run filtering of a reference through the model (the ``y_bar``, ``u_bar`` of (8)).

    ``r`` is padded (``N + PAD``); ``out_init (PAD,)`` are the rest values before ``k = 0``.
    The model's own past outputs feed its regressors (parallel simulation).
    """
    n = r.shape[0] - PAD
    n_out = int(model.n_out)

    def body(past, k):
        x = jnp.concatenate([past, jnp.stack([r[PAD + k - lag] for lag in model.r_lags])])
        o = predict(model, x[None])[0]
        return jnp.concatenate([o[None], past[:-1]]), o

    return jax.lax.scan(body, out_init[PAD - n_out :][::-1], jnp.arange(n))[1]
