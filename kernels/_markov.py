"""Markov parameters and free responses of discrete-time state-space systems."""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp


def matrix_powers(A: jax.Array, n: int) -> jax.Array:
    """``[A^0, A^1, ..., A^{n-1}]`` stacked on a new leading axis, shape ``(n, nx, nx)``.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf.kernels import matrix_powers
    >>> matrix_powers(jnp.array([[2.0]]), 4)[:, 0, 0].tolist()
    [1.0, 2.0, 4.0, 8.0]
    """
    eye = jnp.eye(A.shape[-1], dtype=A.dtype)

    def step(P, _):
        return A @ P, P

    _, powers = jax.lax.scan(step, eye, None, length=n)
    return powers


def _block_length(N: int, n_states: int) -> int:
    # Blocks of about sqrt(N) samples keep both the sequential scan and the block products short.
    return max(1, min(N, max(8, int(N**0.5), n_states)))


def markov_core(A, B, C, D, N):
    nx = A.shape[-1]
    if N == 1 or nx == 0:
        h = jnp.zeros((N,) + D.shape, dtype=jnp.result_type(A, B, C, D))
        return h.at[0].set(D)
    # h_{bL+t+1} = C A^t (A^{bL} B): one scan over blocks of L samples and one batched product,
    # instead of a scan over all N samples.
    L = _block_length(N - 1, nx)
    nb = -(-(N - 1) // L)
    obs = jnp.einsum("pn,tnm->tpm", C, matrix_powers(A, L))  # C A^t, (L, p, n)
    AL = jnp.linalg.matrix_power(A, L)

    def step(G, _):
        return AL @ G, G

    _, G = jax.lax.scan(step, B, None, length=nb)  # A^{bL} B, (nb, n, q)
    tail = jnp.einsum("tpn,bnq->btpq", obs, G).reshape((nb * L,) + D.shape)[: N - 1]
    return jnp.concatenate([D[None], tail], axis=0)


@partial(jax.jit, static_argnames=("N",))
def markov(A: jax.Array, B: jax.Array, C: jax.Array, D: jax.Array, N: int) -> jax.Array:
    """Markov parameters ``h_0 = D, h_k = C A^{k-1} B`` for ``k < N``, shape ``(..., N, p, q)``.

    These are the entries of the lifted matrix of (13) and (18) of Oomen et al. (2014).
    Batch dimensions of ``A, B, C, D`` lead and broadcast.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf import kernels
    >>> A, B, C, D = (jnp.array([[0.5]]), jnp.array([[1.0]]), jnp.array([[1.0]]),
    ...               jnp.array([[0.0]]))  # y(k) = 0.5 y(k-1) + u(k-1)
    >>> kernels.markov(A, B, C, D, 5)[:, 0, 0].tolist()  # D, CB, CAB, ...
    [0.0, 1.0, 0.5, 0.25, 0.125]
    """
    batch = jnp.broadcast_shapes(A.shape[:-2], B.shape[:-2], C.shape[:-2], D.shape[:-2])
    if batch == ():
        return markov_core(A, B, C, D, N)
    mats = [jnp.broadcast_to(M, batch + M.shape[-2:]) for M in (A, B, C, D)]
    core = partial(markov_core, N=N)
    for _ in batch:
        core = jax.vmap(core)
    return core(*mats)


def free_response_core(A: jax.Array, C: jax.Array, x0: jax.Array, N: int) -> jax.Array:
    """``y_k = C A^k x0`` for a flat batch ``x0`` of shape ``(M, n)``; returns ``(M, p, N)``.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf.kernels import free_response_core
    >>> A, C = jnp.array([[0.5]]), jnp.array([[1.0]])
    >>> free_response_core(A, C, jnp.ones((1, 1)), 4).tolist()  # y_k = 0.5^k
    [[[1.0, 0.5, 0.25, 0.125]]]
    """
    nx = A.shape[-1]
    L = _block_length(N, nx)
    nb = -(-N // L)
    obs = jnp.einsum("pn,tnm->tpm", C, matrix_powers(A, L))  # (L, p, n)
    AL = jnp.linalg.matrix_power(A, L)

    def step(x, _):
        return x @ AL.T, x

    _, X = jax.lax.scan(step, x0, None, length=nb)  # (nb, M, n)
    y = jnp.einsum("tpn,bmn->mpbt", obs, X)
    return y.reshape(y.shape[:2] + (nb * L,))[..., :N]
