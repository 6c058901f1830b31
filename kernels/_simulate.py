"""Exact simulation of discrete-time state-space systems from a given initial state.

Four algorithms with the same contract ``u (..., q, N), x0 (..., n) -> y (..., p, N)``:

* ``scan``: the state recursion ``x_{k+1} = A x_k + B u_k``, ``y_k = C x_k + D u_k``;
* ``lifted``: the block-lifted recursion over chunks of ``L`` samples,
  ``y_b = O_L x_b + T_L u_b`` and ``x_{b+1} = A^L x_b + R_L u_b``, so that almost all work is
  large matrix products (only an ``N/L``-step scan on the small state remains);
* ``fft``: the lifted (Toeplitz) product [O14 (13)]/[O14 (18)] by FFT from the Markov
  parameters, plus the free response;
* ``dense``: the lifted matrix times the stacked signal (small ``N``; a reference).

The operators the last three reuse (``O_L``, ``R_L``, ``A^L``, the Markov parameters) are
computed in double-double and rounded once (``kernels/_dd.py``), so on non-normal, lightly damped
systems every method is as accurate as the recursion (``tests/test_simulate.py``: within 1e-10
of an 80-bit recursion where ordinary rounding gave 1e-8).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from ._batch import broadcast_apply
from ._markov import free_response_core, lifted_operators, markov_core
from ._toeplitz import toeplitz_matvec


def _scan_core(A, B, C, D, u, x0):
    def step(x, uk):
        return x @ A.T + uk @ B.T, x @ C.T + uk @ D.T

    _, y = jax.lax.scan(step, x0, jnp.moveaxis(u, -1, 0))  # y: (N, M, p)
    return jnp.moveaxis(y, 0, -1)


def default_block_length(N: int, n_states: int, n_outputs: int = 1, n_inputs: int = 1) -> int:
    """Chunk length ``L`` of the lifted recursion.

    The products cost about ``p q L + (p + q) n + n^2 / L`` multiply-adds per time step, least
    at ``L = n / sqrt(p q)``; four times that keeps the matrix products efficient and the
    sequential scan over ``N / L`` block states short, within ``[32, 128]`` (and at most
    ``N``). The Toeplitz term ``p q L`` grows with the number of channels, so MIMO systems get
    shorter blocks. Measured medians, 2 cores, float64, 1000 experiments of 16384 samples:
    3x3 order 24 1354 ms at ``L = 32`` against 2135 ms at the former ``L = 4 n = 96``; 4x4 order
    16 1400 against 1871 ms (``L = 32``, 64); 2x2 order 16 536 against 568 ms; SISO order 8
    216 ms at 32 against 276 ms at 16 (``block_length`` given explicitly, one process, medians of
    9; the GEMM profile behind the rule is in ``bench/simulation.py``'s docstring).

    Parameters
    ----------
    N : int
        Number of samples.
    n_states : int
        State dimension ``n``.
    n_outputs, n_inputs : int, optional
        ``p`` and ``q`` (default 1, SISO).

    Returns
    -------
    L : int
        The chunk length, ``1 <= L <= max(N, 1)``.

    See Also
    --------
    simulate : the lifted recursion it sizes (``block_length`` default).
    jaxhinf.simulate : the user-facing simulation (``block_length`` there too).

    Examples
    --------
    >>> from jaxhinf.kernels import default_block_length
    >>> default_block_length(16384, 8), default_block_length(16384, 16, 2, 2)
    (32, 32)
    >>> default_block_length(16384, 32), default_block_length(100, 64)
    (128, 100)
    """
    L = round(4 * n_states / max(1, n_outputs * n_inputs) ** 0.5)
    return int(min(max(N, 1), max(32, min(128, L))))


# Below this state dimension the free response ``O_L x_b`` is added by an unrolled elementwise
# sum fused into the output pass; above it a matrix product is cheaper than the long fusion.
_FUSED_FREE_RESPONSE_MAX_STATES = 16


def _lifted_core(A, B, C, D, u, x0, L):
    M, q, N = u.shape
    p, nx = C.shape
    nb = -(-N // L)
    if nb * L != N:
        u = jnp.pad(u, ((0, 0), (0, 0), (0, nb * L - N)))
    # correctly rounded operators (kernels._dd): their errors would add up over the blocks
    obs_t, reach_t, h, AL = lifted_operators(A, B, C, D, L)
    obs = jnp.swapaxes(obs_t, 0, 1).reshape(p * L, nx)  # O_L, (p*L, n)
    # R_L stacked per input sample: column (j, s) is A^{L-1-s} B e_j.
    reach = jnp.transpose(reach_t[::-1], (2, 0, 1)).reshape(q * L, nx)
    lag = jnp.arange(L)[:, None] - jnp.arange(L)[None, :]
    T = jnp.where((lag >= 0)[..., None, None], h[jnp.clip(lag, 0, None)], 0)  # (t, s, p, q)
    T = jnp.transpose(T, (2, 0, 3, 1)).reshape(p * L, q * L)
    # Blocks as rows: (M, q, nb, L) -> (M, nb, q*L); a pure reshape in the SISO case.
    ub = jnp.swapaxes(u.reshape(M, q, nb, L), 1, 2).reshape(M, nb, q * L)
    # One pass over the input gives both the forced response inside each block (T_L u_b) and
    # the block input map (R_L u_b): G = u_b [T_L^T | R_L], shape (M, nb, p*L + n). Memory
    # traffic, not flops, dominates on CPUs, so reading u once matters more than the GEMM shape.
    G = ub @ jnp.concatenate([T.T, reach], axis=1)
    w = jnp.swapaxes(G[..., p * L :], 0, 1)  # (nb, M, n): R_L u_b for every block
    AL_T = AL.T

    def step(x, wb):
        return x @ AL_T + wb, x

    _, X = jax.lax.scan(step, x0, w)  # states at block starts, (nb, M, n)
    yT = G[..., : p * L]
    if nx <= _FUSED_FREE_RESPONSE_MAX_STATES:
        # y_b = T_L u_b + O_L x_b with the rank-n term as n broadcast multiply-adds: XLA fuses
        # them, the slice of G and the final layout change into a single output pass (no
        # (M, nb, p*L) temporary for O_L x_b and no separate add).
        if yT.dtype == jnp.float32:
            # XLA vectorizes the float32 reduction better than the chain (1000 x 16384,
            # 2 cores: SISO order 8 122 -> 105 ms, 2x2 order 16 355 -> 283 ms); in float64 the
            # chain is faster (194 against 325 ms).
            y = yT + jnp.sum(jnp.swapaxes(X, 0, 1)[:, :, None, :] * obs, axis=-1)
        else:
            y = yT
            for k in range(nx):
                y = y + jnp.swapaxes(X[:, :, k], 0, 1)[:, :, None] * obs[:, k]
    else:
        y = yT + jnp.einsum("bmn,ln->mbl", X, obs)
    y = jnp.swapaxes(y.reshape(M, nb, p, L), 1, 2).reshape(M, p, nb * L)
    return y[..., :N]


def _fft_core(A, B, C, D, u, x0, use_x0):
    h = markov_core(A, B, C, D, u.shape[-1])
    y = toeplitz_matvec(h, u, "fft")
    if use_x0:
        y = y + free_response_core(A, C, x0, u.shape[-1])
    return y


def _dense_core(A, B, C, D, u, x0, use_x0):
    h = markov_core(A, B, C, D, u.shape[-1])
    y = toeplitz_matvec(h, u, "dense")
    if use_x0:
        y = y + free_response_core(A, C, x0, u.shape[-1])
    return y


@partial(jax.jit, static_argnames=("method", "block_length"))
def simulate(
    A: jax.Array,
    B: jax.Array,
    C: jax.Array,
    D: jax.Array,
    u: jax.Array,
    x0: jax.Array | None = None,
    method: str = "lifted",
    block_length: int | None = None,
) -> jax.Array:
    """Response of ``x_{k+1} = A x_k + B u_k, y_k = C x_k + D u_k`` to ``u`` from ``x0``.

    Parameters
    ----------
    A, B, C, D : jax.Array
        System matrices with optional leading batch dimensions.
    u : jax.Array, shape (..., q, N)
        Input. Batch dimensions of the system, ``u`` and ``x0`` broadcast.
    x0 : jax.Array, shape (..., n), optional
        Initial state, or ``None`` (the default) for the system at rest (the finite-time
        operator of [O14 (13)]).
    method : str, optional
        One of ``"scan"``, ``"lifted"`` (the default), ``"fft"`` and ``"dense"``. ``"scan"``:
        the state recursion ``x_{k+1} = A x_k + B u_k``, ``y_k = C x_k + D u_k``; ``"lifted"``:
        the block-lifted recursion over chunks of ``L`` samples, ``y_b = O_L x_b + T_L u_b`` and
        ``x_{b+1} = A^L x_b + R_L u_b``, almost all large matrix products; ``"fft"``: the lifted
        (Toeplitz) product [O14 (13)]/[O14 (18)] by FFT from the Markov parameters, plus the
        free response; ``"dense"``: the lifted matrix times the stacked signal (small ``N``; a
        reference). The last three compute their operators in double-double and round once,
        so all are as accurate as the recursion.
    block_length : int or None, optional
        Chunk length ``L`` of the lifted recursion (default: ``default_block_length``).

    Returns
    -------
    y : jax.Array, shape (..., p, N)
        The output, with the broadcast batch shape of the system, ``u`` and ``x0``.

    See Also
    --------
    default_block_length : the chunk length of ``"lifted"``.
    toeplitz_matvec : the forced response from Markov parameters.
    jaxhinf.simulate : the user-facing simulation of a system.
    jaxhinf.Experiment : simulated experiments with noise, through this kernel.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf import kernels
    >>> A, B, C, D = (jnp.array([[0.5]]), jnp.array([[1.0]]), jnp.array([[1.0]]),
    ...               jnp.array([[0.0]]))  # y(k) = 0.5 y(k-1) + u(k-1)
    >>> u = jnp.array([[1.0, 0.0, 0.0, 0.0]])            # an impulse, (q, N)
    >>> kernels.simulate(A, B, C, D, u).tolist()          # the Markov parameters again
    [[0.0, 1.0, 0.5, 0.25]]
    >>> y = kernels.simulate(A, B, C, D, u, method="scan")
    >>> bool(jnp.allclose(y, kernels.simulate(A, B, C, D, u)))
    True
    """
    dtype = jnp.result_type(A, B, C, D, u)
    A, B, C, D, u = (jnp.asarray(X, dtype) for X in (A, B, C, D, u))
    use_x0 = x0 is not None
    x0 = jnp.zeros(A.shape[-1], dtype) if x0 is None else jnp.asarray(x0, dtype)
    if method == "scan":
        core = _scan_core
    elif method == "lifted":
        L = block_length or default_block_length(u.shape[-1], A.shape[-1], *D.shape[-2:])
        core = partial(_lifted_core, L=L)
    elif method == "fft":
        core = partial(_fft_core, use_x0=use_x0)
    elif method == "dense":
        core = partial(_dense_core, use_x0=use_x0)
    else:
        raise ValueError(f"method must be 'scan', 'lifted', 'fft' or 'dense', got {method!r}")
    return broadcast_apply(core, (A, B, C, D), (u, x0), (2, 1))
