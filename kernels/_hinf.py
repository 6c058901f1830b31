"""Batched peak of the largest singular value over frequency: grid, then golden-section refine."""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from ._freqresp import freqresp, sigma_max
from ._golden import golden_section_max


def _gain(A, B, C, D, w, discrete):
    s = jnp.exp(1j * w) if discrete else 1j * w
    return sigma_max(freqresp(A, B, C, D, s))


def _peak_core(A, B, C, D, w, discrete, n_candidates, n_refine, chunk):
    w = jnp.sort(w)
    K = w.shape[0]
    if chunk is None or chunk >= K:
        f = _gain(A, B, C, D, w, discrete)
    else:  # one chunk of frequencies at a time: memory chunk n^2 instead of K n^2
        pad = -K % chunk
        wc = jnp.concatenate([w, jnp.broadcast_to(w[-1:], (pad,))]).reshape(-1, chunk)
        f = jax.lax.map(lambda x: _gain(A, B, C, D, x, discrete), wc).reshape(-1)[:K]
    left = jnp.concatenate([f[:1], f[:-1]])
    right = jnp.concatenate([f[1:], f[-1:]])
    score = jnp.where((f >= left) & (f >= right), f, -jnp.inf)
    _, idx = jax.lax.top_k(score, min(n_candidates, K))
    # Each local maximum of the samples brackets a local maximum of the gain between its
    # neighbours (unimodal there once the grid resolves every resonance; the caller's grid
    # contains the pole frequencies for that reason).
    a = w[jnp.clip(idx - 1, 0, K - 1)]
    b = w[jnp.clip(idx + 1, 0, K - 1)]
    c, fc = golden_section_max(lambda x: _gain(A, B, C, D, x, discrete), a, b, n_refine)
    cand_w = jnp.concatenate([w, c])
    cand_f = jnp.concatenate([f, fc])
    best = jnp.argmax(cand_f)
    return cand_f[best], cand_w[best]


@partial(jax.jit, static_argnames=("discrete", "n_candidates", "n_refine", "chunk"))
def peak_gain(
    A: jax.Array,
    B: jax.Array,
    C: jax.Array,
    D: jax.Array,
    w: jax.Array,
    discrete: bool = True,
    n_candidates: int = 8,
    n_refine: int = 80,
    chunk: int | None = None,
) -> tuple[jax.Array, jax.Array]:
    """Largest ``sigma_max(G)`` over frequency, starting from the grid ``w`` (..., K).

    The ``n_candidates`` largest local maxima of the sampled gain are refined by golden-section
    search between their neighbouring grid points (``n_refine`` steps shrink each bracket by
    ``0.618^n_refine``). ``chunk`` evaluates the grid that many frequencies at a time (memory
    ``chunk n^2`` per system instead of ``K n^2``; the result is the same).

    Returns
    -------
    gamma : jax.Array, shape (...)
        The largest gain found, a lower bound of the H-infinity norm (the norm when the grid
        resolves every resonance).
    w_peak : jax.Array, shape (...)
        The frequency where it is attained (rad/sample for ``discrete``, else rad/s).

    See Also
    --------
    freqresp, sigma_max : the gain it maximizes.
    golden_section_max : the refinement between grid points.
    jaxhinf.hinf_norm : the H-infinity norm of a system, on a pole-adapted grid through it.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf.kernels import peak_gain
    >>> A, B, C, D = (jnp.array([[0.5]]), jnp.array([[1.0]]), jnp.array([[1.0]]),
    ...               jnp.array([[0.0]]))
    >>> gamma, w = peak_gain(A, B, C, D, jnp.linspace(0, jnp.pi, 64))
    >>> round(float(gamma), 9), round(float(w), 9)  # 1 / (z - 0.5): 2 at w = 0
    (2.0, 0.0)
    """
    batch = jnp.broadcast_shapes(
        A.shape[:-2], B.shape[:-2], C.shape[:-2], D.shape[:-2], w.shape[:-1]
    )
    core = partial(_peak_core, discrete=discrete, n_candidates=n_candidates, n_refine=n_refine,
                   chunk=chunk)  # fmt: skip
    args = [jnp.broadcast_to(M, batch + M.shape[-2:]) for M in (A, B, C, D)]
    args.append(jnp.broadcast_to(w, batch + w.shape[-1:]))
    for _ in batch:
        core = jax.vmap(core)
    return core(*args)
