"""The closed loop of [R] Sec. V: discrete PI controller around a sampled plant, the reference.

Plant protocol: any hashable object with ``x0`` (initial state), ``u0`` (control that holds it),
``Ts`` (sample time), ``step(x, u) -> x_next`` and ``output(x) -> y`` (pure JAX functions), for
instance :func:`jaxhinf.plants.trms_vertical`.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._checks import check_finite
from .._deprecation import keyword_only_after
from .._errors import InputError, ShapeError


class Plant(Protocol):
    """The plant protocol, for annotations (it must also be hashable).

    ``x0`` (initial state), ``u0`` (control that holds it), ``Ts`` (sample time),
    ``step(x, u) -> x_next`` and ``output(x) -> y`` (pure JAX functions).
    """

    @property
    def x0(self) -> jax.Array: ...

    @property
    def u0(self) -> jax.Array: ...

    @property
    def Ts(self) -> float: ...

    def step(self, x: jax.Array, u: jax.Array) -> jax.Array: ...

    def output(self, x: jax.Array) -> jax.Array: ...


class ClosedLoopData(NamedTuple):
    """What one closed-loop experiment measures (every field ``(N,)`` unless noted).

    Attributes
    ----------
    r : jax.Array, shape (N,)
        Reference applied.
    y : jax.Array, shape (N,)
        Measured output (with noise).
    u : jax.Array, shape (N,)
        Control signal of the PI controller.
    du : jax.Array, shape (N,)
        Control rate ``(u(k) - u(k-1)) / Ts``, the ``Delta u`` of [R (28)–(32)] (with
        [R (32)]'s ``1/delta t``), ``u(-1) = u_init``.
    e : jax.Array, shape (N,)
        Control error ``r - y``.
    u_init : jax.Array, shape ()
        Control before the experiment (the integrator's initial state).

    See Also
    --------
    run_closed_loop : the simulated experiment that returns it.
    IDDA : ``tell`` takes one per experiment (a rig's measurement in this form).
    identify_closed_loop : the models fitted to one.
    cost_and_gradient : the cost and gradient estimated from one.

    Examples
    --------
    >>> from jaxhinf import plants, tuning
    >>> d = tuning.run_closed_loop(plants.trms_vertical(), [0.012, 0.001], tuning.paper_reference())
    >>> isinstance(d, tuning.ClosedLoopData), d.r.shape, d.y.shape, d.u.shape, d.e.shape
    (True, (900,), (900,), (900,), (900,))
    """

    r: jax.Array
    y: jax.Array
    u: jax.Array
    du: jax.Array
    e: jax.Array
    u_init: jax.Array


@keyword_only_after(1, ("amplitude", "step_duration", "ramp_duration", "zero_duration"))
def paper_reference(
    Ts: float = 0.1,
    *,
    amplitude: float = 0.1,
    step_duration: float = 35.0,
    ramp_duration: float = 20.0,
    zero_duration: float = 35.0,
) -> jax.Array:
    """The 90 s reference of [R] Sec. V-B: step, ramp, zero.

    Step of ``amplitude`` (0.1 rad) for 35 s, a ramp for 20 s and zero for 35 s. The paper does
    not say where the ramp goes; we read it as the ramp from the step level down to zero (the
    reference is then continuous after the initial step).

    Parameters
    ----------
    Ts : float, optional
        Sample time (s). Default 0.1.
    amplitude : float, optional
        Step level (rad). Default 0.1.
    step_duration : float, optional
        Length of the step (s). Default 35.
    ramp_duration : float, optional
        Length of the ramp (s). Default 20.
    zero_duration : float, optional
        Length of the final zero part (s). Default 35.

    Returns
    -------
    r : jax.Array, shape (N,)
        The reference [rad], ``N = round(90 / Ts)`` samples for the defaults (900 at
        ``Ts = 0.1``).

    See Also
    --------
    run_closed_loop : one experiment with this reference.
    idda : uses it when ``r`` is None.
    jaxhinf.plants.trms_vertical : the twin-rotor plant it was written for.

    Examples
    --------
    >>> from jaxhinf import tuning
    >>> r = tuning.paper_reference()
    >>> r.shape, float(r[0]), float(r[449]), float(r[-1])
    ((900,), 0.1, 0.05, 0.0)
    """
    if not Ts > 0:
        raise InputError(f"Ts must be positive, got {Ts!r}")
    n1, n2, n3 = (round(d / Ts) for d in (step_duration, ramp_duration, zero_duration))
    ramp = amplitude * (1 - np.arange(1, n2 + 1) / n2)
    return jnp.asarray(np.concatenate([np.full(n1, amplitude), ramp, np.zeros(n3)]))


@partial(jax.jit, static_argnames=("plant",))
def simulate_loop(plant, rho, r, noise):
    u_init = jnp.asarray(plant.u0, r.dtype)

    def body(carry, inputs):
        x, u_prev, e_prev = carry
        rk, vk = inputs
        y = plant.output(x) + vk
        e = rk - y
        u = u_prev + rho[0] * e + rho[1] * e_prev
        return (plant.step(x, u), u, e), (y, u, e)

    carry0 = (jnp.asarray(plant.x0, r.dtype), u_init, jnp.zeros((), r.dtype))
    _, (y, u, e) = jax.lax.scan(body, carry0, (r, noise))
    du = jnp.diff(u, prepend=u_init[None]) / plant.Ts
    return ClosedLoopData(r=r, y=y, u=u, du=du, e=e, u_init=u_init)


def check_rho(rho) -> jax.Array:
    """``rho`` as a float (2,) array; shape checked in Python."""
    rho = jnp.asarray(rho, dtype=float)
    if rho.shape != (2,):
        raise ShapeError(f"rho must have shape (2,) = [rho1, rho2], got shape {rho.shape}")
    check_finite("rho", rho)
    return rho


def run_closed_loop(
    plant: Plant,
    rho: ArrayLike,
    r: ArrayLike,
    key: jax.Array | None = None,
    noise_std: float = 0.0,
) -> ClosedLoopData:
    """One experiment: the PI loop ``u(k) = u(k-1) + rho1 e(k) + rho2 e(k-1)`` around ``plant``.

    ``e(k) = r(k) - y(k)`` with ``y(k) = output(x(k)) + v(k)``; the plant then holds ``u(k)``
    for one sample. The loop starts at rest at the plant's trim (``x0``, ``u(-1) = u0``,
    ``e(-1) = 0``). Pure and differentiable with respect to ``rho`` and ``r``.

    Parameters
    ----------
    plant : object
        A hashable plant of the closed-loop protocol: ``x0`` (initial state), ``u0`` (the
        control that holds it), ``Ts`` (sample time), ``step(x, u) -> x_next`` and
        ``output(x) -> y`` (pure JAX functions), e.g. :func:`jaxhinf.plants.trms_vertical`.
    rho : array_like, shape (2,)
        Controller parameters ``[rho1, rho2]`` of ``H(q^-1)``.
    r : array_like, shape (N,)
        Reference.
    key : jax.Array or None, optional
        ``jax.random`` key of the output noise ``v``; ``None`` (the default) for none.
    noise_std : float, optional
        Standard deviation of ``v``. Default 0.

    Returns
    -------
    data : ClosedLoopData
        The ``(N,)`` signals ``r``, ``y`` (with noise), ``u``, ``du``, ``e`` and the initial
        control ``u_init``.

    See Also
    --------
    ClosedLoopData : the result's fields.
    paper_reference : the reference of the paper's experiments.
    idda : runs it once per iterate (and per rejected step).
    IDDA : the driver whose experiments a rig runs instead.
    jaxhinf.plants.trms_vertical : a plant of the protocol.

    Examples
    --------
    >>> from jaxhinf import plants, tuning
    >>> r = tuning.paper_reference()
    >>> d = tuning.run_closed_loop(plants.trms_vertical(), [0.012, 0.001], r)
    >>> d.y.shape, round(float(d.du[0]), 6)
    ((900,), 0.012)
    """
    rho = check_rho(rho)
    r = jnp.asarray(r, dtype=float)
    if r.ndim != 1 or r.shape[0] < 3:
        raise ShapeError(f"r must have shape (N,) with N >= 3, got shape {r.shape}")
    check_finite("r", r)
    if not (noise_std >= 0 and np.isfinite(noise_std)):
        raise InputError(f"noise_std must be a finite float >= 0, got {noise_std!r}")
    if key is None:
        noise = jnp.zeros_like(r)
    else:
        noise = noise_std * jax.random.normal(key, r.shape, r.dtype)
    return simulate_loop(plant, rho, r, noise)


def looks_unstable(data: ClosedLoopData, y_limit: float) -> bool:
    """Data-based instability test of one experiment (Python side, on measured data).

    Unstable when a measurement is non-finite or beyond ``y_limit`` (the beam leaves its
    working range), or when the loop has not settled by the end: the peak error over the last
    tenth of the experiment exceeds half the peak of ``|r|``. Used to reject an initial
    controller and to backtrack iterates.
    """
    y = np.asarray(data.y)
    if not np.all(np.isfinite(y)) or np.max(np.abs(y)) > y_limit:
        return True
    e = np.abs(np.asarray(data.e))
    tail = max(len(e) // 10, 1)
    return bool(np.max(e[-tail:]) > 0.5 * np.max(np.abs(np.asarray(data.r))))
