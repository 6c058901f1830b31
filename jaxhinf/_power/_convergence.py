"""Whether a power iteration has converged: the estimate and the dominant frequency over the
last iterations (the ``converged``, ``relative_change``, ``error_estimate`` and
``frequency_stable`` fields of :class:`~jaxhinf.PowerIterationResult`)."""

from __future__ import annotations

import jax

from . import _core as core

#: Iterations over which ``converged`` compares the estimate and the dominant frequency.
CONVERGENCE_WINDOW = 3
#: Largest estimated relative error (``error_estimate``) for ``converged``.
CONVERGENCE_RTOL = 1e-2


def _window(history: jax.Array, n: jax.Array) -> jax.Array:
    """The last ``CONVERGENCE_WINDOW`` entries before iteration ``n``, (..., W), newest first
    (``nan`` where there are fewer)."""
    xp = core.namespace(history, n)
    back = xp.asarray(n)[..., None] - 1 - xp.arange(CONVERGENCE_WINDOW)
    picked = xp.take_along_axis(history, xp.clip(back, 0, history.shape[-1] - 1), axis=-1)
    return xp.where(back >= 0, picked, xp.nan)


def convergence(state: core.State, cfg: core.Config):
    """``(converged, relative_change, error_estimate, frequency_stable)`` of a (batched) state."""
    xp = core.namespace(state.history, state.iteration)
    h = _window(state.history, state.iteration)  # newest first
    gamma = xp.abs(h[..., 0])
    scale = xp.maximum(gamma, xp.finfo(h.dtype).tiny)
    d = -xp.diff(h, axis=-1)  # d[..., 0] the last change, d[..., 1] the one before
    change = xp.max(xp.abs(d), axis=-1) / scale
    change = xp.where(xp.isnan(change), xp.inf, change)
    # Geometric extrapolation of the last two changes (Aitken): d q / (1 - q), q = d_n / d_n-1.
    # When singular values cluster at the peak (long records) the error falls more like 1/n,
    # for which the geometric tail is half the true one: twice the tail is the estimate.
    q = d[..., 0] / xp.where(d[..., 1] != 0, d[..., 1], xp.inf)
    contracting = (q > 0) & (q < 1)
    tail = 2 * xp.abs(d[..., 0]) * q / xp.where(contracting, 1 - q, 1.0)
    fluctuation = xp.max(xp.abs(d), axis=-1)  # q <= 0: the changes alternate (noise)
    error = xp.where(contracting, tail, xp.where(q <= 0, fluctuation, xp.inf)) / scale
    if cfg.method == "lanczos":
        # Restarts make its progress irregular (no geometric tail); the residual r of the top
        # Ritz pair bounds the distance |theta - lambda| to an eigenvalue of M (T_N Delta,
        # theta = gamma; or Delta^T Delta, theta = gamma^2, so |gamma - sigma| <~ r / 2 gamma).
        error = state.residual / (scale if cfg.symmetric else 2 * scale**2)
    error = xp.where(xp.isnan(error) | (state.iteration < CONVERGENCE_WINDOW), xp.inf, error)
    f = _window(state.frequency_history, state.iteration)
    spread = xp.max(f, axis=-1) - xp.min(f, axis=-1)
    stable = spread <= (2 * xp.pi / cfg.N) * (1 + 1e-6)  # nan (too few) compares False
    settled = (error <= CONVERGENCE_RTOL) & stable & (state.status != core.NONFINITE)
    return (state.status == core.CONVERGED) | settled, change, error, stable
