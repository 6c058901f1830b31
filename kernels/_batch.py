"""Broadcasting of system batches against signal batches.

Kernels are written for one system and a flat batch of signals (``(M, ...)``), which turns the
work into large matrix products. When the system itself carries batch dimensions, everything is
broadcast to a common batch shape and the core is ``vmap``-ed over systems instead.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp


def broadcast_apply(
    core: Callable,
    mats: Sequence[jax.Array],
    sigs: Sequence[jax.Array],
    sig_core_ndims: Sequence[int],
) -> jax.Array:
    """Apply ``core(*mats, *sigs_flat)`` with leading batch dimensions broadcast.

    ``mats`` are system matrices with two core dimensions; ``sigs`` are signal-like arrays with
    ``sig_core_ndims`` core dimensions each. ``core`` takes unbatched matrices and signals with
    one flat leading batch axis, and returns an array with that flat axis first.

    Returns
    -------
    out : jax.Array
        ``core``'s result with the flat axis unfolded into the broadcast batch shape (system
        batch and signal batch).

    See Also
    --------
    simulate : the kernel that runs its four algorithms through it.
    jaxhinf.simulate : the user-facing simulation, batched over systems and signals.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf.kernels import broadcast_apply
    >>> def core(A, x):  # one matrix, a flat batch of vectors (M, n) -> (M, n)
    ...     return x @ A.T
    >>> A = jnp.stack([jnp.eye(2), 2 * jnp.eye(2), 3 * jnp.eye(2)])  # 3 systems
    >>> x = jnp.ones((4, 1, 2))                                     # 4 x 1 signals
    >>> y = broadcast_apply(core, [A], [x], [1])                    # batch (4, 3)
    >>> y.shape, y[0, :, 0].tolist()
    ((4, 3, 2), [1.0, 2.0, 3.0])
    """
    sys_batch = jnp.broadcast_shapes(*(m.shape[:-2] for m in mats))
    sig_batch = jnp.broadcast_shapes(*(s.shape[: s.ndim - k] for s, k in zip(sigs, sig_core_ndims)))
    if sys_batch == ():
        flat = [
            jnp.broadcast_to(s, sig_batch + s.shape[s.ndim - k :]).reshape(
                (math.prod(sig_batch),) + s.shape[s.ndim - k :]
            )
            for s, k in zip(sigs, sig_core_ndims)
        ]
        out = core(*mats, *flat)
        return out.reshape(sig_batch + out.shape[1:])
    batch = jnp.broadcast_shapes(sys_batch, sig_batch)
    size = math.prod(batch)
    flat_mats = [
        jnp.broadcast_to(m, batch + m.shape[-2:]).reshape((size,) + m.shape[-2:]) for m in mats
    ]
    flat_sigs = [
        jnp.broadcast_to(s, batch + s.shape[s.ndim - k :]).reshape(
            (size, 1) + s.shape[s.ndim - k :]
        )
        for s, k in zip(sigs, sig_core_ndims)
    ]
    out = jax.vmap(core)(*flat_mats, *flat_sigs)
    return out.reshape(batch + out.shape[2:])
