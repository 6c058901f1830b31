"""Lifted (block Toeplitz) representation of finite-time LTI operators.

Conventions ([O14 (13)] and [O14 (18)], Oomen et al. 2014): a signal is ``(..., channels, N)``;
stacking its channels one after another gives the paper's vector. The lifted matrix is block
lower-triangular Toeplitz in that channel-major layout: block ``(i, j)`` is the ``N x N`` Toeplitz
matrix of the impulse response ``h[:, i, j]``.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp


@partial(jax.jit, static_argnames=("N",))
def lifted_matrix(h: jax.Array, N: int) -> jax.Array:
    """Block lower-triangular Toeplitz matrix of Markov parameters ``h`` (..., Nh, p, q).

    The lifted matrix of [O14 (13)] (SISO) and [O14 (18)] (MIMO) [1]_, channel-major.

    Returns
    -------
    T : jax.Array, shape (..., p*N, q*N)
        Entry ``[i*N + t, j*N + s] = h[t - s, i, j]`` for ``t >= s`` and zero otherwise
        (Markov parameters beyond ``Nh`` are taken as zero).

    See Also
    --------
    markov : the Markov parameters ``h`` of a state-space system.
    toeplitz_matvec : its product with a signal without forming it.
    jaxhinf.lifted_matrix : the user-facing lifted matrix of a system.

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
    >>> h = kernels.markov(A, B, C, D, 4)         # (4, 1, 1): 0, 1, 0.5, 0.25
    >>> kernels.lifted_matrix(h, 4)[:, :].tolist()   # the lower-triangular Toeplitz [O14 (13)]
    [[0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.5, 1.0, 0.0, 0.0], [0.25, 0.5, 1.0, 0.0]]
    """
    Nh = h.shape[-3]
    if Nh < N:
        pad = [(0, 0)] * (h.ndim - 3) + [(0, N - Nh), (0, 0), (0, 0)]
        h = jnp.pad(h, pad)
    lag = jnp.arange(N)[:, None] - jnp.arange(N)[None, :]
    blocks = jnp.where((lag >= 0)[..., None, None], h[..., jnp.clip(lag, 0, None), :, :], 0)
    # (..., N_t, N_s, p, q) -> (..., p, N_t, q, N_s)
    blocks = jnp.moveaxis(blocks, (-4, -3, -2, -1), (-3, -1, -4, -2))
    p, q = blocks.shape[-4], blocks.shape[-2]
    return blocks.reshape(blocks.shape[:-4] + (p * N, q * N))


def _fft_length(n: int) -> int:
    return 1 << max(0, (n - 1).bit_length())


@partial(jax.jit, static_argnames=("method",))
def toeplitz_matvec(h: jax.Array, u: jax.Array, method: str = "fft") -> jax.Array:
    """Finite-time response ``y = T(h) u`` of the lifted operator [O14 (13)]/[O14 (18)].

    Zero initial state; the experiment step of [O14] Procedures 1 and 2 [1]_ on a model.

    Parameters
    ----------
    h : jax.Array, shape (..., Nh, p, q)
        Markov parameters (computed or measured impulse responses).
    u : jax.Array, shape (..., q, N)
        Input signals. Batch dimensions of ``h`` and ``u`` broadcast.
    method : {"fft", "dense"}, optional
        ``"fft"`` (exact linear convolution by zero-padded FFT, O(N log N)) or ``"dense"`` (the
        lifted matrix times the stacked signal, O(N^2); a reference). Default ``"fft"``.

    Returns
    -------
    y : jax.Array, shape (..., p, N)
        The output of the finite-time operator, the first ``N`` samples of ``h * u``.

    See Also
    --------
    toeplitz_rmatvec : the transposed product.
    lifted_matrix : the matrix ``T(h)`` itself (``method="dense"``).
    jaxhinf.toeplitz_matvec : the user-facing product for a system or measured ``h``.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (13), (18), Procedures 1–2.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf import kernels
    >>> A, B, C, D = (jnp.array([[0.5]]), jnp.array([[1.0]]), jnp.array([[1.0]]),
    ...               jnp.array([[0.0]]))  # y(k) = 0.5 y(k-1) + u(k-1)
    >>> h = kernels.markov(A, B, C, D, 4)
    >>> u = jnp.array([[1.0, 2.0, 0.0, 0.0]])
    >>> y = kernels.toeplitz_matvec(h, u)                 # T(h) u, [O14 (13)]
    >>> (jnp.round(y, 12) + 0.0).tolist(), bool(jnp.allclose(y[0], kernels.lifted_matrix(h, 4) @ u[0]))
    ([[0.0, 1.0, 2.5, 1.25]], True)
    """
    dtype = jnp.result_type(h, u, float)  # integer data are filtered in floating point
    h, u = h.astype(dtype), u.astype(dtype)
    N = u.shape[-1]
    if h.shape[-3] > N:
        h = h[..., :N, :, :]
    Nh = h.shape[-3]
    if method == "dense":
        T = lifted_matrix(h, N)
        q = u.shape[-2]
        y = jnp.einsum("...ab,...b->...a", T, u.reshape(u.shape[:-2] + (q * N,)))
        return y.reshape(y.shape[:-1] + (T.shape[-2] // N, N))
    if method != "fft":
        raise ValueError(f"method must be 'fft' or 'dense', got {method!r}")
    nfft = _fft_length(N + Nh - 1)
    real = not (jnp.iscomplexobj(h) or jnp.iscomplexobj(u))
    fwd, inv = (jnp.fft.rfft, jnp.fft.irfft) if real else (jnp.fft.fft, jnp.fft.ifft)
    Hf = fwd(h, n=nfft, axis=-3)  # (..., K, p, q)
    Uf = fwd(u, n=nfft, axis=-1)  # (..., q, K)
    Yf = jnp.einsum("...kij,...jk->...ik", Hf, Uf)
    y = inv(Yf, n=nfft, axis=-1)[..., :N]
    return y.astype(dtype)


@partial(jax.jit, static_argnames=("method",))
def toeplitz_rmatvec(h: jax.Array, y: jax.Array, method: str = "fft") -> jax.Array:
    """Transposed finite-time operator ``x = T(h)^T y`` by time reversal.

    Implements [O14 (15)] and [O14 (19)–(21)] [1]_: ``T^T = T_qN T(h~) T_pN`` where
    ``T_N`` reverses time and ``h~`` is the impulse response of the transposed system
    (``h~[k] = h[k]^T``). The transpose is thus one forward product on reversed data.

    Parameters
    ----------
    h : jax.Array, shape (..., Nh, p, q)
        Markov parameters.
    y : jax.Array, shape (..., p, N)
        Signals in the output space.
    method : {"fft", "dense"}, optional
        The forward product's method, as in :func:`toeplitz_matvec`. Default ``"fft"``.

    Returns
    -------
    x : jax.Array, shape (..., q, N)
        ``T(h)^T y``, the signal in the input space (the next input of a power iteration).

    See Also
    --------
    toeplitz_matvec : the forward product.
    jaxhinf.toeplitz_rmatvec : the user-facing transposed product.
    jaxhinf.power_iteration : the iteration that alternates the two.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (15), (19)–(21), Procedure 2.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf import kernels
    >>> A, B, C, D = (jnp.array([[0.5]]), jnp.array([[1.0]]), jnp.array([[1.0]]),
    ...               jnp.array([[0.0]]))  # y(k) = 0.5 y(k-1) + u(k-1)
    >>> h = kernels.markov(A, B, C, D, 4)
    >>> y = jnp.array([[0.0, 0.0, 0.0, 1.0]])
    >>> x = kernels.toeplitz_rmatvec(h, y)                # T(h)^T y by time reversal, [O14 (15)]
    >>> (jnp.round(x, 12) + 0.0).tolist(), bool(jnp.allclose(x[0], kernels.lifted_matrix(h, 4).T @ y[0]))
    ([[0.25, 0.5, 1.0, 0.0]], True)
    """
    return jnp.flip(toeplitz_matvec(jnp.swapaxes(h, -1, -2), jnp.flip(y, -1), method), -1)
