"""Argument checks run in plain Python before tracing (the first tier of errors)."""

from __future__ import annotations

import jax
import numpy as np

from ._errors import NonFiniteError, ShapeError


def is_concrete(x) -> bool:
    """True when ``x`` holds values (not a tracer inside jit/vmap/grad)."""
    return not isinstance(x, jax.core.Tracer)


def check_finite(name: str, x) -> None:
    if is_concrete(x) and not np.all(np.isfinite(np.asarray(x))):
        raise NonFiniteError(f"{name} must be finite; it contains NaN or Inf")


def check_ndim(name: str, x, ndim: int, what: str) -> None:
    if x.ndim < ndim:
        raise ShapeError(f"{name} must have shape {what}, got shape {tuple(x.shape)}")


def check_positive_int(name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_choice(name: str, value, choices) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {sorted(choices)}, got {value!r}")
    return value
