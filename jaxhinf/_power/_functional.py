"""``power_iteration``: the functional driver of the time-reversal estimators (``_power``)."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._checks import check_finite, check_positive_int, is_concrete
from .._deprecation import keyword_only_after
from .._errors import InputError, InputTypeError, NonFiniteError, ShapeError
from .._experiment import Experiment
from .._serial import serialized
from . import _core as core
from ._result import PowerIterationResult, check_resolution, make_config, result_from_state

# Fields the result reports: a finished estimation keeps them while the rest of the batch runs
# on. Its scratch state (vectors, basis) may keep evolving; nothing reads it again, and not
# selecting it saves a copy of the whole basis per iteration.
_REPORTED = frozenset(
    (
        "gamma",
        "history",
        "paper_history",
        "frequency_history",
        "u_best",
        "y_best",
        "iteration",
        "n_experiments",
        "status",
        "oscillating",
        "residual",
    )
)


def _freeze(running, new: core.State, old: core.State) -> core.State:
    def pick(name):
        a, b = getattr(new, name), getattr(old, name)
        if name not in _REPORTED:
            return a
        return jnp.where(running.reshape(running.shape + (1,) * (a.ndim - 1)), a, b)

    return core.State(*(pick(f) for f in core.State._fields))


def _forward_step(state, Y0, n, cfg):
    new = jax.vmap(lambda s, y: core.after_forward(s, y, cfg, n))(state, Y0)
    return _freeze(state.status == core.RUNNING, new, state)


def _transposed_step(state, Y1, n, cfg):
    new = jax.vmap(lambda s, y: core.after_transposed(s, y, cfg, n))(state, Y1)
    return _freeze(state.status == core.RUNNING, new, state)


def _forward_inputs(state, cfg):
    return jax.vmap(lambda s: core.forward_input(s, cfg))(state)


def _transposed_inputs(state, cfg):
    return jax.vmap(lambda s: core.transposed_inputs(s, cfg))(state)


def _init(u0, level, cfg):
    return jax.vmap(lambda u, lv: core.init(u, lv, cfg))(u0, level)


@partial(jax.jit, static_argnames=("cfg",))
def _run_pure(u0, level, experiment, keys, cfg):
    """The whole batch in one compiled loop; the iteration counter ``n`` is shared.

    Keys: realization ``b`` draws the noise of its forward experiment in iteration ``n`` from
    ``fold_in(keys[b], 2 n)`` and of its transposed experiments (the output each one reads,
    ``experiment.measure``) from ``fold_in(keys[b], 2 n + 1)``.
    """

    def call(U, index):
        return jax.vmap(lambda u, k: experiment(u, jax.random.fold_in(k, index)))(U, keys)

    # experiment (i, j) of the transposed product reads output j only: do not draw the noise
    # of the other outputs (Experiment.measure; same distribution, fewer random numbers)
    read = jnp.tile(jnp.arange(cfg.n_outputs), cfg.n_inputs)

    def call_transposed(U, index):
        return jax.vmap(lambda u, k: experiment.measure(u, read, jax.random.fold_in(k, index)))(
            U, keys
        )

    def body(carry):
        state, n = carry
        state = _forward_step(state, call(_forward_inputs(state, cfg), 2 * n), n, cfg)
        if not cfg.symmetric:
            U1 = _transposed_inputs(state, cfg)
            state = _transposed_step(state, call_transposed(U1, 2 * n + 1), n, cfg)
        return state, n + 1

    state, _ = jax.lax.while_loop(
        lambda c: jnp.any(c[0].status == core.RUNNING), body, (_init(u0, level, cfg), jnp.int32(0))
    )
    return state


_jit = partial(jax.jit, static_argnames=("cfg",))


# What surrounds the loop, compiled too: run eagerly, its few dozen array operations (the
# constraint measure, the keys, the result's directions and convergence diagnostics) compiled
# one small program each, about 8 s on a 2-core machine against 0.1 s for the two programs.
@partial(jax.jit, static_argnames=("constraint",))
def _measure(flat, constraint):
    return jax.vmap(lambda u: core.constraint_measure(u, constraint))(flat)


@partial(jax.jit, static_argnames=("n",))
def _realization_keys(base, n):
    return jax.vmap(lambda b: jax.random.fold_in(base, b))(jnp.arange(n))


@partial(jax.jit, static_argnames=("cfg", "dt", "batch"))
def _finish(state, cfg, dt, batch):
    res = result_from_state(state, cfg, dt)
    return jax.tree_util.tree_map(lambda a: a.reshape(batch + a.shape[1:]), res)


_init_jit, _forward_inputs_jit, _transposed_inputs_jit = (
    _jit(_init),
    _jit(_forward_inputs),
    _jit(_transposed_inputs),
)
_forward_step_jit, _transposed_step_jit = _jit(_forward_step), _jit(_transposed_step)


def _check_output(y, batch, stack, p, N):
    y = jnp.asarray(y)
    expected = batch + (stack, p, N)
    if y.shape != expected:
        raise ShapeError(
            f"the experiment returned shape {y.shape} for inputs of shape {batch + (stack,)}"
            f"(..., q, {N}); expected {expected} (n_outputs={p})"
        )
    if not bool(jnp.all(jnp.isfinite(y))):
        raise NonFiniteError("the experiment returned NaN or Inf outputs")
    return y


def _run_python(u0, level, experiment, cfg, batch):
    """The same steps in a Python loop, for plain callables (hardware, external simulators)."""
    state = _init_jit(u0, level, cfg)
    q, p, N = cfg.n_inputs, cfg.n_outputs, cfg.N
    n = 0
    while bool(jnp.any(state.status == core.RUNNING)):
        U0 = _forward_inputs_jit(state, cfg)
        Y0 = _check_output(experiment(U0.reshape(batch + U0.shape[1:])), batch, 1, p, N)
        state = _forward_step_jit(state, Y0.reshape((-1, 1, p, N)), jnp.int32(n), cfg)
        if not cfg.symmetric:
            U1 = _transposed_inputs_jit(state, cfg)
            Y1 = _check_output(experiment(U1.reshape(batch + U1.shape[1:])), batch, q * p, p, N)
            state = _transposed_step_jit(state, Y1.reshape((-1, q * p, p, N)), jnp.int32(n), cfg)
        n += 1
    return state


@serialized
@keyword_only_after(2, ("n_iter", "method", "key", "n_outputs", "constraint", "level", "rtol",
                        "max_experiments", "max_samples", "krylov_dim", "resolution", "dt",
                        "throw"))  # the order before 0.1.0 made them keyword-only  # fmt: skip
def power_iteration(
    experiment: Experiment | Callable[[jax.Array], ArrayLike],
    u0: ArrayLike,
    *,
    n_iter: int = 40,
    method: str = "paper",
    key: jax.Array | None = None,
    n_outputs: int | None = None,
    constraint: str = "energy",
    level: ArrayLike | None = None,
    rtol: float = 0.0,
    max_experiments: int | None = None,
    max_samples: int | None = None,
    krylov_dim: int = 20,
    resolution: float | None = None,
    dt: float | None = None,
    throw: bool = True,
) -> PowerIterationResult:
    """Estimate ``||Delta||_i2`` (and so the H-infinity norm) from experiments only.

    The power iterations of [1]_: every iteration runs experiments on the system and applies
    the transposed system by time reversal, so no model is needed. ``experiment`` and ``u0`` go
    by position or keyword, the others by keyword, in the order of :class:`PowerIteration`
    (passing them by position still works, with a ``FutureWarning``).

    Parameters
    ----------
    experiment : Experiment or callable
        An :class:`Experiment` (pure: the whole estimation is jitted and vmapped over the batch
        of ``u0``), or any callable ``u (..., k, q, N) -> y (..., k, p, N)`` (run in a Python
        loop; real hardware, external simulators). Each call runs ``k`` experiments.
    u0 : array_like, shape (..., q, N)
        Initial inputs; leading dimensions are independent estimations.
    n_iter : int, optional
        Maximum number of iterations (operator products). Default 40.
    method : {"paper", "lanczos"}, optional
        ``"paper"`` (the default: [O14] Procedure 1 for SISO with estimator [O14 (17)], [O14]
        Procedure 2 for MIMO with estimator [O14 (22)], as published) or ``"lanczos"`` (Krylov
        acceleration on the same experiments; see Notes).
    key : jax.Array or None, optional
        ``jax.random`` key for the noise of a pure experiment; realization ``b`` of the batch
        uses ``fold_in(key, b)``, its experiments in iteration ``n`` ``fold_in(., 2n)`` and
        ``fold_in(., 2n + 1)``. ``None`` (the default) uses the experiment's own key (the same
        noise each call).
    n_outputs : int or None, optional
        Number of outputs ``p`` of a plain callable (an ``Experiment`` knows it).
    constraint : {"energy", "rms", "amplitude"}, optional
        ``"energy"`` (the default), ``"rms"`` (over samples; ``"power"`` is its former name) or
        ``"amplitude"``: every experiment's input is scaled by ``mu`` of [O14 (23)] to meet it
        and the outputs are divided by ``mu``, so the estimates do not depend on the scaling.
    level : array_like or None, optional
        The constraint's level, scalar or one per realization; default: the value of ``u0``
        itself (experiments keep the energy/rms/amplitude of the initial input).
    rtol : float, optional
        Stop when the relative change of the estimate between iterations is below it. Default
        0 (never).
    max_experiments, max_samples : int or None, optional
        Budgets; the iteration stops before exceeding them. Default ``None`` (no budget).
    krylov_dim : int, optional
        ``lanczos`` basis size before a thick restart. Default 20.
    resolution : float or None, optional
        Required frequency resolution (Hz when ``dt`` is known, else rad/sample); raises if
        ``N`` is too short for it. Default ``None`` (no requirement).
    dt : float or None, optional
        Sample time, for Hz (default: the experiment's system's ``dt``).
    throw : bool, optional
        Raise :class:`NonFiniteError` if an experiment returned NaN/Inf (else the status says
        so); default ``True``. It acts on concrete values only: under ``jit``/``vmap`` (a Monte
        Carlo study) nothing can be raised, so read ``status`` (:class:`jaxhinf.Status` codes)
        instead.

    Returns
    -------
    result : PowerIterationResult
        The estimate ``gamma`` of the finite-time norm [O14 (12)] at ``N`` (batch dimensions of
        ``u0`` lead), the estimate after every iteration (``history``), the worst-case input
        ``u`` and its output ``y``, the dominant frequency, the experiments and samples spent,
        and ``converged``, ``shortfall`` and ``warnings`` saying whether ``gamma`` can be
        trusted.

    See Also
    --------
    PowerIteration : the same iterations one experiment at a time (hardware, resumable).
    PowerIterationResult : the fields of the result, one by one.
    Experiment : the pure experiment on a model that the whole estimation compiles with.
    finite_time_norm, hinf_norm : the model-based values it approaches (at ``N``; as ``N`` grows).
    hinf_from_local_models : the estimate from local models of measured FRFs instead.

    Notes
    -----
    SISO ``paper`` ([O14] Procedure 1) runs the published experiments (one per iteration, on
    ``T_N Delta``) but reports the norm ratio ``||Delta u|| / ||u||`` of each, not the Rayleigh
    quotient [O14 (17)], which ``paper_history`` keeps. ``T_N Delta`` is symmetric [O14 (15)]
    with eigenvalues ``+-sigma_k`` (a lightly damped mode gives a pair of nearly equal
    magnitude); the normalized iterate keeps a share ``a`` of the ``+sigma`` and ``b`` of the
    ``-sigma`` eigenvector, and [O14 (17)] is ``sigma (a^2 - b^2)``, which alternates and need
    not approach ``sigma``, while ``||M v||^2 = sigma^2 (a^2 + b^2)`` is a Rayleigh quotient of
    ``M^2 = Delta^T Delta``: without noise the ratio rises monotonically to ``sigma_max`` and
    never exceeds it. With output noise
    ``e`` of energy ``epsilon ||u||^2`` per experiment (white noise of variance ``s^2`` on each
    of ``p`` outputs: ``epsilon = p N s^2 / ||u||^2``) the ratio is biased upward by at most
    the noise energy: in expectation ``sigma_N^2 <= E[gamma^2] <= sigma_N^2 + epsilon`` once
    converged (the noise adds ``epsilon`` to ``||y||^2``; the share of noise in the iterate lowers
    ``||Delta u||^2`` by at least as much as the noise share of the iterate can give back, since
    ``||Delta||_2`` over white inputs is at most ``sigma``), so ``sqrt(gamma^2 - epsilon)`` is a
    conservative correction, and the relative bias is below ``epsilon / (2 gamma^2)``, one over
    twice the output SNR at the worst-case input. MIMO ``paper`` [O14 (22)] and ``lanczos`` are
    Rayleigh quotients of the positive semidefinite ``Delta^T Delta`` (no cancelling signs); their
    bias under noise is small and of either sign (measured on ``two_mass``, N = 1024, SNR 10:
    ``lanczos`` +0.06 %, ``paper`` -0.64 % after 30 iterations, mostly not yet converged; the
    power-iteration concept page has the set-up). ``error_estimate`` and ``converged`` say how
    far the iteration is from its limit on the data, not how far the noise moved that limit.

    ``lanczos``: in exact arithmetic and without noise, every estimate is a Ritz value of the
    finite-time operator, hence a lower bound of ``||Delta||_i2`` that does not decrease from one
    iteration to the next; ``residual`` bounds the distance of that Ritz value to *an*
    eigenvalue. It needs the same experiments per iteration as ``paper`` and usually far fewer
    iterations. With noise the operator is perturbed in every experiment; the thick restart
    after ``krylov_dim`` products keeps that perturbation from accumulating in the basis.

    On a lightly damped resonance both methods rise towards the finite-time norm at ``N``
    (here 0.5 % below the H-infinity norm), ``lanczos`` settling in about 15 iterations while
    ``paper`` is still climbing after 25:

    .. plot::

       r, w0 = 0.97, 0.3  # a lightly damped resonance: poles r exp(+-j w0)
       g = jh.StateSpace([[2 * r * np.cos(w0), -r**2], [1.0, 0.0]], [[1.0], [0.0]],
                         [[0.0, 0.1]], [[0.0]])
       exp = jh.Experiment.from_system(g, 1024)
       u0 = np.random.default_rng(0).standard_normal((1, 1024))
       for method in ("paper", "lanczos"):
           res = jh.power_iteration(exp, u0, n_iter=25, method=method)
           plt.plot(np.arange(1, 26), res.history, "o-", ms=3, label=f'method="{method}"')
       plt.axhline(jh.hinf_norm(g).gamma, color="k", ls="--", label="hinf_norm(g) (the truth)")
       plt.ylim(4.0, 6.0)
       plt.xlabel("iteration")
       plt.ylabel("estimate of the H-infinity norm")
       plt.legend(loc="lower right")

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven H∞
       norm estimation of multivariable systems with application to robust active vibration
       isolation," IEEE Trans. Control Syst. Technol., 2014, doi:10.1109/TCST.2014.2303047.
       Procedures 1 and 2, (12)-(23).

    Examples
    --------
    >>> import jax, jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> exp = jh.Experiment.from_system(g, 512)
    >>> u0 = jax.random.normal(jax.random.PRNGKey(0), (1, 512))
    >>> res = jh.power_iteration(exp, u0, n_iter=60, method="lanczos")
    >>> round(float(res.gamma), 3)  # H-infinity norm 2 at w = 0; finite-time norm slightly below
    1.999
    """
    u0 = jnp.asarray(u0)
    if u0.ndim < 2:
        raise ShapeError(f"u0 must have shape (..., q, N), got shape {u0.shape}")
    check_finite("u0", u0)
    batch, (q, N) = u0.shape[:-2], u0.shape[-2:]
    pure = isinstance(experiment, Experiment)
    if pure:
        if (experiment.n_inputs, experiment.N) != (q, N):
            raise ShapeError(
                f"u0 has shape (..., {q}, {N}) but the experiment takes {experiment.n_inputs} inputs "
                f"of N = {experiment.N} samples"
            )
        if n_outputs is not None and n_outputs != experiment.n_outputs:
            raise ShapeError(
                f"n_outputs={n_outputs} but the experiment has {experiment.n_outputs} outputs"
            )
        p = experiment.n_outputs
        dt = experiment.system.dt if dt is None else dt
        # the iterates take the experiment's precision (a float32 u0 on a float64 plant)
        u0 = u0.astype(jnp.result_type(u0.dtype, experiment.system.A.dtype))
    else:
        if not callable(experiment):
            raise InputTypeError(
                f"experiment must be an Experiment or a callable u -> y, got {type(experiment).__name__}"
            )
        if n_outputs is None:
            raise InputError("n_outputs is required for a plain callable experiment")
        p = check_positive_int("n_outputs", n_outputs)
    check_resolution(N, resolution, dt)
    cfg = make_config(
        q, p, N, method, n_iter, krylov_dim, constraint, rtol, max_experiments, max_samples
    )
    flat = u0.reshape((-1, q, N))
    measure = _measure(flat, constraint)
    if is_concrete(measure) and bool(np.any(np.asarray(measure) == 0)):
        raise InputError("u0 must be nonzero in every realization (a zero input excites nothing)")
    if level is None:
        level = measure
    else:
        level = jnp.broadcast_to(jnp.asarray(level, u0.dtype), batch).reshape(-1)
        if is_concrete(level) and not bool(np.all(np.asarray(level) > 0)):
            raise InputError(f"level must be > 0, got {level}")
    if pure:
        base = (
            key
            if key is not None
            else (experiment.key if experiment.noisy else jax.random.PRNGKey(0))
        )
        keys = _realization_keys(base, flat.shape[0])
        state = _run_pure(flat, level, experiment, keys, cfg)
    else:
        state = _run_python(flat, level, experiment, cfg, batch)
    res = _finish(state, cfg, None if dt is None else float(dt), tuple(batch))
    if throw and is_concrete(res.status):
        if bool(np.any(np.asarray(res.status) == core.NONFINITE)):
            raise NonFiniteError(
                "an experiment returned NaN or Inf outputs; pass throw=False to get the partial result"
            )
    return res
