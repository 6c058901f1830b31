"""Per-bin peaks of local models on a grid of their windows (no certificate)."""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .. import kernels
from .._checks import check_positive_int
from .._deprecation import keyword_only_after
from .._errors import InputTypeError
from .._result import result
from ._models import LocalModels, to_variable


@result
class LocalPeakResult:
    """Peak of the local models over their validity ranges (returned by :func:`local_peak`).

    Attributes
    ----------
    gamma : jax.Array, shape (...)
        Inter-grid estimate ``max_k gamma_k`` [TO (5)] of the H-infinity norm.
    frequency : jax.Array, shape (...)
        Where it is attained, rad/sample.
    frequency_hz : jax.Array or None, shape (...)
        The same in Hz when the models know their sample time.
    bin : jax.Array of int, shape (...)
        Index of the model (into ``models.frequency``) that attains it.
    gamma_k : jax.Array, shape (..., K)
        Finite-frequency peak [TO (4)] of every local model over its validity range.
    frequency_k : jax.Array, shape (..., K)
        Where each ``gamma_k`` is attained.
    gamma_at_grid : jax.Array, shape (...)
        ``max_k sigma_max(frf_k)``: the traditional at-grid estimate.
    frequency_at_grid : jax.Array, shape (...)
        The bin frequency of the at-grid maximum.

    See Also
    --------
    local_peak : which returns it.
    LocalHinfResult : the same from :func:`hinf_from_local_models`, with bounds and
        certificates.

    Examples
    --------
    >>> import jax, numpy as np
    >>> import jaxhinf as jh
    >>> sys = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> ms = jh.multisine(128, np.arange(1, 64), key=jax.random.key(0))
    >>> U, Y = jh.dft(ms.u, ms.bins), jh.dft(jh.simulate(sys, ms.u), ms.bins)
    >>> pk = jh.local_peak(jh.lrm(U, Y, 3, (1, 1, 1), frequency=2 * np.pi * ms.bins / 128))
    >>> round(float(pk.gamma), 4), round(float(pk.gamma_at_grid), 4), pk.gamma_k.shape
    (1.9988, 1.9952, (63,))
    """

    _summary = ("gamma", "frequency", "frequency_hz", "gamma_at_grid")

    gamma: jax.Array
    frequency: jax.Array
    frequency_hz: jax.Array | None
    bin: jax.Array
    gamma_k: jax.Array
    frequency_k: jax.Array
    gamma_at_grid: jax.Array
    frequency_at_grid: jax.Array


def _gain(models, omega):
    """``sigma_max`` of model ``k`` at ``omega[..., k, :]`` (batch dimensions may differ)."""
    xi = to_variable(omega, models.frequency[:, None], models.spacing[:, None], models.variable)
    return kernels.sigma_max(kernels.local_frf(models.num, models.den, xi / models.scale[:, None]))


@partial(jax.jit, static_argnames=("n_grid", "n_refine"))
def _peaks(models, n_grid, n_refine):
    grid = models.validity_grid(n_grid)
    f = _gain(models, grid)  # (..., K, n_grid)
    best = jnp.argmax(f, axis=-1)
    step = (models.upper - models.lower) / (n_grid - 1)
    wbest = jnp.take_along_axis(jnp.broadcast_to(grid, f.shape), best[..., None], -1)[..., 0]
    a = jnp.maximum(wbest - step, models.lower)
    b = jnp.minimum(wbest + step, models.upper)

    def g1(omega):  # (..., K) -> (..., K)
        return _gain(models, omega[..., None])[..., 0]

    wref, fref = kernels.golden_section_max(g1, a, b, n_refine)
    fgrid = jnp.max(f, axis=-1)
    gamma_k = jnp.maximum(fgrid, fref)
    freq_k = jnp.where(fref > fgrid, wref, wbest)
    k = jnp.argmax(gamma_k, axis=-1)
    at_grid = kernels.sigma_max(models.frf)
    kg = jnp.argmax(at_grid, axis=-1)
    return (
        jnp.take_along_axis(gamma_k, k[..., None], -1)[..., 0],
        jnp.take_along_axis(freq_k, k[..., None], -1)[..., 0],
        k,
        gamma_k,
        freq_k,
        jnp.max(at_grid, axis=-1),
        models.frequency[kg],
    )


@keyword_only_after(1, ("n_grid", "n_refine"))
def local_peak(models: LocalModels, *, n_grid: int = 32, n_refine: int = 40) -> LocalPeakResult:
    """Inter-grid and at-grid peaks of local models ([TO (4)-(5)], by gridding).

    Every model is sampled at ``n_grid`` points of its validity range [TO (13)]; the best
    sample is refined by golden-section search on its neighbouring interval. This finds the
    global maximum over the range whenever the sub-grid separates the local maxima (the models
    are smooth over one line; a certified bound is :func:`hinf_from_local_models` with
    ``method="lmi"``). The at-grid estimate is the maximum of ``sigma_max`` at the bins only:
    the traditional estimate that [1]_ shows to miss a resonance between the lines.

    Parameters
    ----------
    models : LocalModels
        From :func:`lpm` or :func:`lrm` (may be batched).
    n_grid : int, optional
        Sub-grid points per validity range (default 32).
    n_refine : int, optional
        Golden-section steps (each shrinks the bracket by 0.618; default 40).

    Returns
    -------
    result : LocalPeakResult
        The inter-grid peak ``gamma`` [TO (5)], where (rad/sample, and Hz with ``dt``) and in
        which bin's model, every model's peak ``gamma_k`` [TO (4)], and the at-grid peak.

    See Also
    --------
    LocalPeakResult : what it returns.
    hinf_from_local_models : the same peak by level sets (default) or certified LMIs.
    finite_frequency_linf : one model's peak [TO (4)], with bounds.
    lrm, lpm : the local models.
    hinf_norm : the model-based truth, for a system known in state space.

    References
    ----------
    .. [1] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of
       local parametric models." (2)-(5), (13).

    Examples
    --------
    >>> import jax, numpy as np
    >>> import jaxhinf as jh
    >>> w0, zeta = 2 * np.pi * 27.5 / 256, 0.01    # a resonance between lines 27 and 28
    >>> csys = jh.StateSpace([[0, 1], [-w0**2, -2 * zeta * w0]], [[0], [w0**2]], [[1, 0]],
    ...                      [[0]], dt=None)
    >>> sys = jh.c2d(csys, 1.0)
    >>> ms = jh.multisine(256, np.arange(1, 128), key=jax.random.key(0))
    >>> y = jh.simulate(sys, ms.u)
    >>> w = 2 * np.pi * ms.bins / 256
    >>> m = jh.lrm(jh.dft(ms.u, ms.bins), jh.dft(y, ms.bins), 4, (2, 2, 2), frequency=w)
    >>> pk = jh.local_peak(m)
    >>> true = jh.hinf_norm(sys).gamma
    >>> bool(abs(pk.gamma / true - 1) < 1e-6), bool(pk.gamma_at_grid < 0.8 * true)
    (True, True)
    >>> round(float(pk.gamma), 3), round(float(true), 3), round(float(pk.gamma_at_grid), 2)
    (49.059, 49.059, 23.93)
    """
    if not isinstance(models, LocalModels):
        raise InputTypeError(
            f"models must be LocalModels (from lpm or lrm), got {type(models).__name__}"
        )
    n_grid = check_positive_int("n_grid", n_grid, 2)
    n_refine = check_positive_int("n_refine", n_refine, 0)
    g, f, k, gk, fk, gg, fg = _peaks(models, n_grid, n_refine)
    hz = None if models.dt is None else f / (2 * np.pi * models.dt)
    return LocalPeakResult(g, f, hz, k, gk, fk, gg, fg)
