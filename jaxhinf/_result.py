"""One convention for what estimators return: frozen dataclasses registered as pytrees.

Array fields are leaves, so a result goes through ``jit``, ``vmap``, ``tree_map`` and the Monte
Carlo harness as it is; fields named ``static`` (a method's name, a status word, a count fixed
by the configuration) are metadata of the tree, never leaves, so no ``tree_map`` over a result
needs a special case for a string.
"""

from __future__ import annotations

import dataclasses

import jax


def result(cls=None, *, static: tuple[str, ...] = ()):
    """Make ``cls`` a frozen dataclass and register it as a pytree with ``static`` metadata.

    The class gains ``replace(**changes)`` (a copy with some fields changed).

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> @result(static=("method",))
    ... class R:
    ...     gamma: jax.Array
    ...     method: str
    >>> r = jax.tree_util.tree_map(lambda x: 2 * x, R(jnp.ones(2), "paper"))
    >>> r.gamma.tolist(), r.method, r.replace(method="lanczos").method
    ([2.0, 2.0], 'paper', 'lanczos')
    """

    def wrap(cls):
        cls = dataclasses.dataclass(frozen=True)(cls)
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = set(static) - set(names)
        if unknown:
            raise TypeError(f"{cls.__name__}: static names no field: {sorted(unknown)}")
        jax.tree_util.register_dataclass(
            cls, data_fields=[n for n in names if n not in static], meta_fields=list(static)
        )
        cls.replace = lambda self, **changes: dataclasses.replace(self, **changes)
        return cls

    return wrap if cls is None else wrap(cls)
