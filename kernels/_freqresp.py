"""Frequency responses and their largest singular value, batched over systems and points."""

from __future__ import annotations

import jax
import jax.numpy as jnp


@jax.jit
def freqresp(A: jax.Array, B: jax.Array, C: jax.Array, D: jax.Array, s: jax.Array) -> jax.Array:
    """``G(s) = C (s I - A)^{-1} B + D`` at complex points ``s`` (..., K) -> (..., K, p, q).

    For a discrete-time system pass ``s = exp(1j * w)`` (``w`` in rad/sample); for a
    continuous-time one ``s = 1j * w``. Batch dimensions of the matrices and of ``s`` broadcast.

    Returns
    -------
    G : jax.Array, complex, shape (..., K, p, q)
        The frequency response at each point.

    See Also
    --------
    sigma_max : its largest singular value per point.
    peak_gain : the peak of that over frequency.
    jaxhinf.freqresp : the user-facing frequency response of a system on ``w``.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf.kernels import freqresp
    >>> A, B, C, D = (jnp.array([[0.5]]), jnp.array([[1.0]]), jnp.array([[1.0]]),
    ...               jnp.array([[0.0]]))
    >>> G = freqresp(A, B, C, D, jnp.exp(1j * jnp.array([0.0, jnp.pi])))  # z = 1 and z = -1
    >>> G.shape, jnp.round(G[:, 0, 0].real, 6).tolist()  # 1 / (z - 0.5)
    ((2, 1, 1), [2.0, -0.666667])
    """
    ctype = jnp.result_type(A, B, C, D, s, jnp.complex64)
    A, B, C, D, s = (jnp.asarray(X, ctype) for X in (A, B, C, D, s))
    n = A.shape[-1]
    if n == 0:
        return jnp.broadcast_to(D[..., None, :, :], s.shape + D.shape[-2:])
    resolvent = s[..., None, None] * jnp.eye(n, dtype=ctype) - A[..., None, :, :]
    X = jnp.linalg.solve(
        resolvent, jnp.broadcast_to(B[..., None, :, :], resolvent.shape[:-1] + B.shape[-1:])
    )
    return C[..., None, :, :] @ X + D[..., None, :, :]


@jax.jit
def sigma_max(G: jax.Array) -> jax.Array:
    """Largest singular value of each matrix of a frequency response ``(..., K, p, q)``.

    Returns
    -------
    sigma : jax.Array, shape (..., K)
        ``sigma_max(G[..., k, :, :])``, the gain at each point (the 2-norm for a row or column).

    See Also
    --------
    freqresp : the response ``G`` it takes.
    peak_gain : the peak of the gain over frequency.
    jaxhinf.sigma_max : the user-facing gain of a system on ``w``.
    jaxhinf.local_peak : the inter-grid peak of local models, evaluated with it.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf.kernels import sigma_max
    >>> G = jnp.array([[[3.0, 0.0], [0.0, 4.0]], [[1.0, 1.0], [1.0, 1.0]]])  # (K, p, q)
    >>> jnp.round(sigma_max(G), 12).tolist()
    [4.0, 2.0]
    """
    if G.shape[-1] == 1 or G.shape[-2] == 1:
        return jnp.sqrt(jnp.sum(jnp.abs(G) ** 2, axis=(-2, -1)))
    return jnp.linalg.svd(G, compute_uv=False)[..., 0]
