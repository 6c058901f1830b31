"""Argument checks run in plain Python before tracing (the first tier of errors)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ._errors import InputError, NonFiniteError, ShapeError


def is_concrete(x) -> bool:
    """True when ``x`` holds values (not a tracer inside jit/vmap/grad)."""
    return not isinstance(x, jax.core.Tracer)


@jax.jit
def _all_finite(x) -> jax.Array:
    # A sum is finite exactly when every entry is, unless it overflows; only then pay for the
    # elementwise test. The sum is a plain streaming reduction (several times faster).
    return jax.lax.cond(
        jnp.isfinite(jnp.sum(x)), lambda: jnp.bool_(True), lambda: jnp.all(jnp.isfinite(x))
    )


def check_finite(name: str, x) -> None:
    """Raise :class:`NonFiniteError` if a concrete ``x`` holds NaN or Inf.

    The reduction runs where the data lives (one boolean comes back), so checking a large
    signal on every experiment costs one pass over it, not a copy to the host.
    """
    if not is_concrete(x):
        return
    # small arrays (system matrices) are cheaper to check on the host than to compile for
    large = isinstance(x, jax.Array) and x.size > 1 << 16
    if large:
        # now, on the value: inside a user's jit (x closed over by the traced function) a plain
        # call would be staged into their program and hand back a tracer
        with jax.ensure_compile_time_eval():
            ok = _all_finite(x)
    else:
        ok = np.all(np.isfinite(np.asarray(x)))
    if not bool(ok):
        raise NonFiniteError(f"{name} must be finite; it contains NaN or Inf")


def check_ndim(name: str, x, ndim: int, what: str) -> None:
    if x.ndim < ndim:
        raise ShapeError(f"{name} must have shape {what}, got shape {tuple(x.shape)}")


def check_positive_int(name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_positive_float(name: str, value, *, zero: bool = False) -> float:
    """``value`` as a float if it is a finite real number > 0 (``>= 0`` with ``zero``)."""
    ok = isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)
    if not ok or not np.isfinite(value) or value < 0 or (value == 0 and not zero):
        what = "a finite float >= 0" if zero else "a positive finite float"
        raise InputError(f"{name} must be {what}, got {value!r}")
    return float(value)


def check_choice(name: str, value, choices) -> str:
    if value not in choices:
        raise InputError(f"{name} must be one of {sorted(choices)}, got {value!r}")
    return value
