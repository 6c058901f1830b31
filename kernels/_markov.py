"""Markov parameters and free responses of discrete-time state-space systems."""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from . import _dd


def matrix_powers(A: jax.Array, n: int) -> jax.Array:
    """``[A^0, A^1, ..., A^{n-1}]`` stacked on a new leading axis, shape ``(n, nx, nx)``.

    Returns
    -------
    powers : jax.Array, shape (n, nx, nx)
        ``powers[k] = A^k`` (ordinary rounding; :func:`markov` uses double-double products).

    See Also
    --------
    markov : the Markov parameters ``C A^{k-1} B``.
    jaxhinf.markov : the user-facing Markov parameters of a system.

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
    # h_{bL+t+1} = (C A^t)(A^{bL} B): one scan over blocks of L samples (not over all N samples)
    # and one product. Factors and product are double-double (see _dd): rounded once, h is as
    # accurate as the state recursion on non-normal systems.
    L = _block_length(N - 1, nx)
    nb = -(-(N - 1) // L)
    p, q = D.shape
    obs, _ = _dd.left_powers(C, A, L)  # C A^t, (L, p, n)
    G, _ = _dd.right_powers(_dd.power(A, L), B, nb)  # A^{bL} B, (nb, n, q)
    h = _dd.matmul(
        tuple(o.reshape(L * p, nx) for o in obs),
        tuple(jnp.moveaxis(g, 0, 1).reshape(nx, nb * q) for g in G),
    )  # (L p, nb q)
    h = jnp.transpose(_dd.rounded(h).reshape(L, p, nb, q), (2, 0, 1, 3))  # (nb, L, p, q)
    tail = h.reshape((nb * L,) + D.shape)[: N - 1]
    return jnp.concatenate([D[None], tail], axis=0)


def lifted_operators(A, B, C, D, L: int):
    """``O_L = [C A^t]``, ``[A^t B]``, ``[h_t]`` for ``t < L`` and ``A^L``, correctly rounded.

    Shapes ``(L, p, n)``, ``(L, n, q)``, ``(L, p, q)`` and ``(n, n)``; computed in double-double
    (they are reused in every block of the lifted recursion, where ordinary rounding errors
    would add up coherently).
    """
    obs, reach, h_tail = _dd.both_powers(C, A, B, L)  # h_tail: C A^t B, t < L
    h = jnp.concatenate([D[None], _dd.rounded(h_tail)], axis=0)[:L]
    return _dd.rounded(obs), _dd.rounded(reach), h, _dd.rounded(_dd.power(A, L))


@partial(jax.jit, static_argnames=("N",))
def markov(A: jax.Array, B: jax.Array, C: jax.Array, D: jax.Array, N: int) -> jax.Array:
    """Markov parameters ``h_0 = D, h_k = C A^{k-1} B`` for ``k < N``, shape ``(..., N, p, q)``.

    These are the entries of the lifted matrix of [O14 (13)] and [O14 (18)] [1]_.
    Batch dimensions of ``A, B, C, D`` lead and broadcast. Correctly rounded (double-double
    products), also for non-normal ``A`` with poles near the unit circle.

    Returns
    -------
    h : jax.Array, shape (..., N, p, q)
        The impulse response ``h_0 .. h_{N-1}``.

    See Also
    --------
    lifted_matrix : the lifted matrix of these parameters.
    toeplitz_matvec : its product with a signal, by FFT.
    jaxhinf.markov : the user-facing Markov parameters of a system.
    jaxhinf.lifted_matrix : the lifted matrix of a system.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (13), (18).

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

    Returns
    -------
    y : jax.Array, shape (M, p, N)
        The free response of each initial state (correctly rounded ``C A^t``, ``A^L``).

    See Also
    --------
    simulate : adds it to the forced response for a given ``x0``.
    markov : the forced (impulse) response.
    jaxhinf.simulate : the user-facing simulation from an initial state.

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
    obs = _dd.rounded(_dd.left_powers(C, A, L)[0])  # (L, p, n), correctly rounded
    AL = _dd.rounded(_dd.power(A, L))

    def step(x, _):
        return x @ AL.T, x

    _, X = jax.lax.scan(step, x0, None, length=nb)  # (nb, M, n)
    y = jnp.einsum("tpn,bmn->mpbt", obs, X)
    return y.reshape(y.shape[:2] + (nb * L,))[..., :N]
