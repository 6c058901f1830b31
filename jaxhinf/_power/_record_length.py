"""How far the finite-time norm at ``N`` samples lies below the H-infinity norm.

The estimators converge to ``||Delta||_i2 = sigma_max`` of the lifted matrix at the record
length ``N`` (12), which approaches ``||G||_oo`` from below as ``N -> oo`` (14). How fast
depends on how sharp the peak is against the resolution ``2 pi / N``: a mode of time constant
``tau`` samples (``tau = 1 / (zeta omega_n)`` with ``omega_n`` in rad/sample) needs records of
many ``tau`` before the worst-case input, a windowed sinusoid, concentrates its energy inside
the half-power band.

The model behind the numbers is one lightly damped peak. Near it a mode is a complex one-pole
``1 / (1 - rho e^{i w0} z^-1)`` with ``rho = e^{-1/tau}``; multiplying the signals by
``e^{i w0 t}`` (a diagonal unitary) turns it into the real low-pass ``1 / (1 - rho z^-1)``,
so both have the same finite-time ratio ``sigma_N / ||G||_oo``, a function of ``tau / N``
only. Its lifted matrix is the inverse of the bidiagonal ``B = I - rho S``, so ``sigma_N =
lambda_min(B B^T)^{-1/2}`` with ``B B^T`` tridiagonal, computed exactly below. For
``tau / N`` small the shortfall is ``1 - sigma_N / ||G||_oo ~ (pi tau / N)^2 / 2``:
1 % at ``N ~ 22 tau``, 5 % at ``N ~ 10 tau``.

The data give ``tau`` through the lag of the output's energy behind the input's: for the
worst-case input the energy centroid of ``y = Delta u`` trails that of ``u`` by the group delay
at the peak, ``~ tau`` (exactly tabulated for the one-pole model). The estimate is therefore
read from the records alone (``u`` and ``y`` of the best iterate), with two known biases:
a pure delay adds to the lag without sharpening the peak (the warning is then conservative),
and output noise spread evenly over the record pulls the lag towards zero (the shortfall is
then underestimated; at an output SNR of 10 by roughly 10 %).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

#: Shortfall above which results warn that ``N`` is too short for the peak (1 %).
SHORT_RECORD = 0.01

_TABLE_N = 4096  # record length of the tabulated one-pole model (the ratio depends on tau/N)


@functools.cache
def one_pole_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(tau / N, lag / N, sigma_N / ||G||_oo)`` of the one-pole model, increasing in ``tau``.

    Exact for ``1 / (1 - rho z^-1)``, ``rho = exp(-1 / tau)``, at ``N = 4096``: the smallest
    eigenpair of the tridiagonal ``B B^T`` (diagonal ``1, 1 + rho^2, ...``, off-diagonal
    ``-rho``) gives ``sigma_N`` and the worst-case input, filtered to its output for the lag.
    """
    from scipy.linalg import eigh_tridiagonal
    from scipy.signal import lfilter

    N = _TABLE_N
    x = np.geomspace(2e-4, 4.0, 64)
    t = np.arange(N)
    lag, ratio = np.empty_like(x), np.empty_like(x)
    for k, xk in enumerate(x):
        rho = np.exp(-1.0 / (xk * N))
        d = np.full(N, 1.0 + rho**2)
        d[0] = 1.0
        w, V = eigh_tridiagonal(d, np.full(N - 1, -rho), select="i", select_range=(0, 0))
        u = V[:, 0]
        y = lfilter([1.0], [1.0, -rho], u)
        ratio[k] = (1.0 - rho) / np.sqrt(w[0])
        lag[k] = (t @ y**2 / (y @ y) - t @ u**2 / (u @ u)) / N
    return x, lag, ratio


def _centroid(s: jax.Array) -> jax.Array:
    """Energy centroid of ``s`` (..., k, N) in samples, over time, summed over channels."""
    e = jnp.sum(s**2, axis=-2)
    t = jnp.arange(s.shape[-1], dtype=e.dtype)
    return jnp.sum(t * e, axis=-1) / jnp.maximum(jnp.sum(e, axis=-1), jnp.finfo(e.dtype).tiny)


def record_lag(u: jax.Array, y: jax.Array) -> jax.Array:
    """Lag of the energy centroid of ``y`` behind that of ``u``, as a fraction of ``N``."""
    return (_centroid(y) - _centroid(u)) / u.shape[-1]


def shortfall(u: jax.Array, y: jax.Array) -> jax.Array:
    """Estimated ``1 - sigma_N / ||G||_oo`` from a worst-case input ``u`` and its output ``y``.

    The one-pole model's shortfall at the measured lag (:func:`one_pole_table`); 0 for a
    non-positive lag, the table's last value (56 %, a lower bound) beyond it.
    """
    _, lag, ratio = one_pole_table()
    lag_n = record_lag(u, y)
    value = 1.0 - jnp.interp(lag_n, jnp.asarray(lag, lag_n.dtype), jnp.asarray(ratio, lag_n.dtype))
    return jnp.where(lag_n > lag[0], value, 0.0)


def samples_needed(lag_fraction: float, N: int, threshold: float = SHORT_RECORD) -> int:
    """Record length at which the one-pole model's shortfall falls to ``threshold``, for the
    time constant the lag ``lag_fraction * N`` indicates."""
    x, lag, ratio = one_pole_table()
    tau = float(np.interp(lag_fraction, lag, x)) * N  # time constant, samples
    x_ok = float(np.interp(threshold, (1.0 - ratio), x))  # (1 - ratio) increases with x
    return int(np.ceil(tau / x_ok))
