"""The keys of a Monte Carlo study: realization ``i`` gets ``fold_in(key, i)`` or ``keys[i]``."""

from __future__ import annotations

import functools
import hashlib

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import check_positive_int
from .._errors import InputError, InputTypeError


def realization_keys(n_or_keys, key):
    """``(n, base key or None, key data (n, ...) or None, typed?)``."""
    if isinstance(n_or_keys, (int, np.integer)) and not isinstance(n_or_keys, bool):
        n = check_positive_int("n", int(n_or_keys))
        if key is None:
            raise InputError("run(study, n) needs key= (a jax.random key); or pass the keys")
        typed = jax.dtypes.issubdtype(jnp.asarray(key).dtype, jax.dtypes.prng_key)
        if not typed and (jnp.asarray(key).dtype != jnp.uint32 or jnp.ndim(key) != 1):
            raise InputTypeError(
                f"key must be a jax.random key (jax.random.key or PRNGKey), got {key!r}"
            )
        if typed and jnp.ndim(key) != 0:
            raise InputError(f"key must be a single key, got shape {jnp.shape(key)}")
        return n, key, None, typed
    if key is not None:
        raise InputError("give either n and key= or an array of keys, not both")
    keys = n_or_keys
    try:
        dtype = jnp.asarray(keys).dtype
    except TypeError as err:
        raise InputTypeError(
            f"the second argument must be n (int) or an array of keys, got {keys!r}"
        ) from err
    typed = jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key)
    if typed:
        if jnp.ndim(keys) != 1:
            raise InputError(f"keys must be a 1-d array of keys, got shape {jnp.shape(keys)}")
        data = np.asarray(jax.random.key_data(keys))
    else:
        data = np.asarray(keys)
        if data.dtype != np.uint32 or data.ndim != 2:
            raise InputTypeError(
                "keys must be typed keys of shape (n,) (jax.random.split(key, n)) or raw "
                f"uint32 key data of shape (n, k), got dtype {data.dtype} and shape {data.shape}"
            )
    if data.shape[0] == 0:
        raise InputError("keys is empty: nothing to run")
    return data.shape[0], (keys[0] if typed else None), data, typed


def keys_fingerprint(base, data, typed) -> str:
    h = hashlib.sha256()
    if data is not None:
        h.update(b"keys")
        h.update(np.ascontiguousarray(data).tobytes())
    else:
        h.update(b"fold_in")
        h.update(np.asarray(jax.random.key_data(base) if typed else base).tobytes())
    if typed:
        h.update(str(jax.random.key_impl(base)).encode())
    return h.hexdigest()[:32]


@functools.partial(jax.jit, static_argnums=0)
def fold_in_keys(impl, base_data, idx):
    """Raw data of the keys ``fold_in(base, i)`` for the indices ``idx``."""
    base = jax.random.wrap_key_data(base_data, impl=impl) if impl is not None else base_data
    keys = jax.vmap(lambda i: jax.random.fold_in(base, i))(idx)
    return jax.random.key_data(keys) if impl is not None else keys
