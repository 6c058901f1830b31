"""Plain frequency-response estimates at the bins: ETFE and H1 (for comparison with local models)."""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .. import kernels
from .._checks import check_finite
from .._errors import InputError, ShapeError
from .._result import result


@result(static=("n_averages",))
class FrfEstimate:
    """A frequency-response estimate at the bins (returned by :func:`etfe` and :func:`h1`).

    Attributes
    ----------
    frf : jax.Array, shape (..., K, p, q)
        Complex: the estimate at every bin.
    noise_cov : jax.Array or None, shape (..., K, p, p)
        Complex output-noise covariance ``E[V V^H]`` of one DFT line from the residual
        (``None`` when no degrees of freedom are left).
    frf_cov : jax.Array or None
        Complex covariance of ``vec(frf)`` (row-major), shape ``(..., K, p q, p q)``
        (``None`` with ``noise_cov``).
    n_averages : int
        Number of records (periods x experiments) that each bin averages.

    See Also
    --------
    etfe, h1 : which return it.
    lrm : local models: the FRF with the transient removed, and between the lines.
    LocalModels : what the local models return, with the same ``frf`` and covariances.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> import jaxhinf as jh
    >>> U = jnp.ones((1, 8, 1, 3), complex)  # 1 experiment, 8 periods, 1 input, 3 lines
    >>> V = 0.1 * jax.random.normal(jax.random.key(0), (1, 8, 1, 3))
    >>> est = jh.h1(U, 2 * U + V)
    >>> est.frf.shape, est.n_averages, est.noise_cov.shape
    ((3, 1, 1), 8, (3, 1, 1))
    """

    _summary = ("frf", "n_averages")

    frf: jax.Array
    noise_cov: jax.Array | None
    frf_cov: jax.Array | None
    n_averages: int


@partial(jax.jit, static_argnames=("n_rec",))  # one program, not one per operation
def _solve(U, Y, n_rec):
    """``G`` minimizing ``sum_records ||Y - G U||^2`` per bin; records on axis -3 of U, Y."""
    A = jnp.moveaxis(U, -1, -3)  # (..., K, records, q)
    b = jnp.moveaxis(Y, -1, -3)  # (..., K, records, p)
    G_t, gram_inv, full_rank = kernels.lstsq(A, b)
    q = U.shape[-2]
    if n_rec > q:
        r = b - A @ G_t
        C = jnp.swapaxes(r, -1, -2) @ jnp.conj(r) / (n_rec - q)
        out = C[..., :, None, :, None] * gram_inv[..., None, :, None, :]
        cov = out.reshape(*out.shape[:-4], C.shape[-1] * q, C.shape[-1] * q)
    else:
        C = cov = None
    return jnp.swapaxes(G_t, -1, -2), C, cov, full_rank


def _check_pair(U, Y, what):
    U, Y = jnp.asarray(U), jnp.asarray(Y)
    nd = len(what.split(","))
    if U.ndim < nd or Y.ndim < nd or U.shape[-1] != Y.shape[-1] or U.shape[-3] != Y.shape[-3]:
        raise ShapeError(
            f"U must be ({what}, q, K) and Y ({what}, p, K) with the same records and K, got "
            f"U {U.shape} and Y {Y.shape}"
        )
    check_finite("U", U)
    check_finite("Y", Y)
    return U, Y


def etfe(U: ArrayLike, Y: ArrayLike) -> FrfEstimate:
    """Empirical transfer-function estimate ``G = Y U^{-1}`` at every bin.

    Parameters
    ----------
    U : array_like
        Input DFT lines of ``n_experiments >= q`` experiments (``Y / U`` for SISO), complex,
        shape ``(..., n_experiments, q, K)``.
    Y : array_like
        Output DFT lines, complex, shape ``(..., n_experiments, p, K)``.

    Returns
    -------
    estimate : FrfEstimate
        ``frf`` ``(..., K, p, q)`` at the bins; with more experiments than inputs, the
        least-squares fit over the experiments and its residual noise estimate (else
        ``noise_cov`` and ``frf_cov`` are ``None``).

    See Also
    --------
    h1 : the same averaged over periods, with a noise estimate from them.
    FrfEstimate : what it returns.
    lrm, lpm : local models, which remove the transient and fill in between the lines.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> import jaxhinf as jh
    >>> U = jnp.array([[[1.0 + 1j, 2.0]]])           # one experiment, one input, two lines
    >>> jnp.round(jh.etfe(U, 3 * U).frf[:, 0, 0], 12).tolist()
    [(3+0j), (3+0j)]
    """
    U, Y = _check_pair(U, Y, "..., n_experiments")
    n_exp, q = U.shape[-3], U.shape[-2]
    if n_exp < q:
        raise InputError(
            f"a {Y.shape[-2]}x{q} ETFE needs at least q = {q} experiments with independent "
            f"inputs, got {n_exp}; use an orthogonal multisine design or lpm/lrm"
        )
    G, C, cov, full_rank = _solve(U, Y, n_exp)
    if not bool(np.all(np.asarray(full_rank))):
        raise InputError(
            "the input matrix of some bin is singular: the experiments' inputs are not independent"
        )
    return FrfEstimate(G, C, cov, n_exp)


def h1(U: ArrayLike, Y: ArrayLike) -> FrfEstimate:
    """H1 estimate ``S_YU S_UU^{-1}`` averaged over periods and experiments.

    Parameters
    ----------
    U : array_like
        Input DFT lines of every period, complex, shape
        ``(..., n_experiments, n_periods, q, K)``: ``dft(split_periods(u, P), bins)`` of records
        ``u`` shaped ``(n_experiments, q, P N)``.
    Y : array_like
        Output DFT lines, complex, shape ``(..., n_experiments, n_periods, p, K)``.

    Returns
    -------
    estimate : FrfEstimate
        ``frf`` ``(..., K, p, q)`` at the bins, ``noise_cov`` from the period-to-period
        residual (the sample covariance over periods for a periodic input), ``frf_cov`` its
        first-order FRF covariance, ``n_averages`` the records averaged.

    See Also
    --------
    etfe : one record per experiment, no averaging over periods.
    FrfEstimate : what it returns.
    lrm, lpm : local models, which remove the transient and fill in between the lines.
    split_periods : the periods of a record, to transform with :func:`dft`.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> import jaxhinf as jh
    >>> U = jnp.ones((1, 20, 1, 3), complex)                 # 1 experiment, 20 periods
    >>> V = 0.1 * jax.random.normal(jax.random.key(0), (1, 20, 1, 3))
    >>> est = jh.h1(U, 2 * U + V)
    >>> bool(jnp.allclose(est.frf[..., 0, 0], 2 + jnp.mean(V, axis=1)[0, 0]))
    True
    """
    U, Y = _check_pair(U, Y, "..., n_experiments, n_periods")
    if U.shape[-4] != Y.shape[-4]:
        raise ShapeError(
            f"U and Y must have the same number of periods, got {U.shape} and {Y.shape}"
        )
    q = U.shape[-2]
    n_rec = U.shape[-4] * U.shape[-3]
    if n_rec < q:
        raise InputError(f"H1 of a system with q = {q} inputs needs >= {q} records, got {n_rec}")
    flat = lambda X: X.reshape(*X.shape[:-4], n_rec, *X.shape[-2:])  # noqa: E731
    G, C, cov, full_rank = _solve(flat(U), flat(Y), n_rec)
    if not bool(np.all(np.asarray(full_rank))):
        raise InputError("S_UU is singular at some bin: the records do not excite every input")
    return FrfEstimate(G, C, cov, n_rec)
