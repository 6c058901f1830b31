"""Zero-order-hold discretization by one matrix exponential (differentiable)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.scipy.linalg import expm


@jax.jit
def c2d_zoh(A: jax.Array, B: jax.Array, dt: jax.Array) -> tuple[jax.Array, jax.Array]:
    """ZOH discretization: ``expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]``.

    Batch dimensions of ``A`` and ``B`` broadcast; ``C`` and ``D`` are unchanged by ZOH.

    Returns
    -------
    Ad, Bd : jax.Array
        The discrete-time ``A`` and ``B``, ``(..., n, n)`` and ``(..., n, m)``.

    See Also
    --------
    jaxhinf.c2d : the user-facing discretization of a :class:`jaxhinf.StateSpace`.
    simulate : simulates the discrete-time result.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf.kernels import c2d_zoh
    >>> Ad, Bd = c2d_zoh(jnp.array([[-1.0]]), jnp.array([[1.0]]), 0.5)  # dx/dt = -x + u
    >>> round(float(Ad[0, 0]), 6), round(float(Bd[0, 0]), 6)  # exp(-0.5), 1 - exp(-0.5)
    (0.606531, 0.393469)
    """
    batch = jnp.broadcast_shapes(A.shape[:-2], B.shape[:-2])
    n, m = A.shape[-1], B.shape[-1]
    A = jnp.broadcast_to(A, batch + (n, n))
    B = jnp.broadcast_to(B, batch + (n, m))
    top = jnp.concatenate([A, B], axis=-1)
    M = jnp.concatenate([top, jnp.zeros(batch + (m, n + m), top.dtype)], axis=-2)
    E = expm(M * dt)
    return E[..., :n, :n], E[..., :n, n:]
