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
import numpy as np

from ._core import namespace

#: Shortfall above which results warn that ``N`` is too short for the peak (1 %).
SHORT_RECORD = 0.01

_TABLE_N = 4096  # record length of the tabulated one-pole model (the ratio depends on tau/N)


# The table of compute_one_pole_table() at 64 values of tau / N (10 significant digits; a test
# recomputes it). Kept as numbers so that a result needs no scipy import: campaign commands
# report the shortfall of every experiment and must start fast.
_X = np.geomspace(2e-4, 4.0, 64)
_LAG = np.array([
    1.0216918478e-04, 1.3282249522e-04, 1.6971572038e-04, 2.1378843468e-04, 2.6614870241e-04,
    3.2810373142e-04, 4.0119438471e-04, 4.8723473125e-04, 5.8835785523e-04, 7.0706922323e-04,
    8.4630903783e-04, 1.0095251848e-03, 1.2007586088e-03, 1.4247432294e-03, 1.6870228396e-03,
    1.9940878070e-03, 2.3535348360e-03, 2.7742535353e-03, 3.2666440666e-03, 3.8428707211e-03,
    4.5171568319e-03, 5.3061269530e-03, 6.2292026062e-03, 7.3090579780e-03, 8.5721414919e-03,
    1.0049267798e-02, 1.1776281835e-02, 1.3794791329e-02, 1.6152955144e-02, 1.8906300416e-02,
    2.2118519041e-02, 2.5862160698e-02, 3.0219091853e-02, 3.5280525307e-02, 4.1146342238e-02,
    4.7923333979e-02, 5.5721900707e-02, 6.4650694258e-02, 7.4808742672e-02, 8.6274828281e-02,
    9.9094395699e-02, 1.1326507830e-01, 1.2872295802e-01, 1.4533261141e-01, 1.6288434577e-01,
    1.8110128456e-01, 1.9965695706e-01, 2.1820126627e-01, 2.3639022356e-01, 2.5391376575e-01,
    2.7051678212e-01, 2.8601071051e-01, 3.0027565809e-01, 3.1325497443e-01, 3.2494510071e-01,
    3.3538344347e-01, 3.4463637228e-01, 3.5278863122e-01, 3.5993474565e-01, 3.6617251094e-01,
    3.7159836281e-01, 3.7630430463e-01, 3.8037604224e-01, 3.8389201010e-01,
])
_RATIO = np.array([
    9.9999982552e-01, 9.9999975310e-01, 9.9999965368e-01, 9.9999951732e-01, 9.9999933047e-01,
    9.9999907452e-01, 9.9999872400e-01, 9.9999824404e-01, 9.9999758690e-01, 9.9999668727e-01,
    9.9999545574e-01, 9.9999377001e-01, 9.9999146275e-01, 9.9998830509e-01, 9.9998398410e-01,
    9.9997807194e-01, 9.9996998389e-01, 9.9995892114e-01, 9.9994379276e-01, 9.9992310973e-01,
    9.9989484079e-01, 9.9985621694e-01, 9.9980346667e-01, 9.9973145808e-01, 9.9963321659e-01,
    9.9949927682e-01, 9.9931681535e-01, 9.9906849576e-01, 9.9873093978e-01, 9.9827271941e-01,
    9.9765174495e-01, 9.9681191003e-01, 9.9567885164e-01, 9.9415470634e-01, 9.9211181202e-01,
    9.8938544804e-01, 9.8576596149e-01, 9.8099103248e-01, 9.7473941065e-01, 9.6662817686e-01,
    9.5621632909e-01, 9.4301797002e-01, 9.2652815469e-01, 9.0626301999e-01, 8.8181286482e-01,
    8.5290265408e-01, 8.1945013520e-01, 7.8160922878e-01, 7.3978730074e-01, 6.9462981838e-01,
    6.4697338631e-01, 5.9777554170e-01, 5.4803431673e-01, 4.9871120899e-01, 4.5066829742e-01,
    4.0462546009e-01, 3.6113880118e-01, 3.2059774946e-01, 2.8323624818e-01, 2.4915295139e-01,
    2.1833582538e-01, 1.9068757952e-01, 1.6604948775e-01, 1.4422219869e-01,
])


def one_pole_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(tau / N, lag / N, sigma_N / ||G||_oo)`` of the one-pole model, increasing in ``tau``
    (the stored values of :func:`compute_one_pole_table`)."""
    return _X, _LAG, _RATIO


@functools.cache
def compute_one_pole_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(tau / N, lag / N, sigma_N / ||G||_oo)`` of the one-pole model, increasing in ``tau``.

    Exact for ``1 / (1 - rho z^-1)``, ``rho = exp(-1 / tau)``, at ``N = 4096``: the smallest
    eigenpair of the tridiagonal ``B B^T`` (diagonal ``1, 1 + rho^2, ...``, off-diagonal
    ``-rho``) gives ``sigma_N`` and the worst-case input, filtered to its output for the lag.
    """
    from scipy.linalg import eigh_tridiagonal
    from scipy.signal import lfilter

    N = _TABLE_N
    x = _X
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
    xp = namespace(s)
    e = xp.sum(s**2, axis=-2)
    t = xp.arange(s.shape[-1], dtype=e.dtype)
    return xp.sum(t * e, axis=-1) / xp.maximum(xp.sum(e, axis=-1), xp.finfo(e.dtype).tiny)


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
    xp = namespace(lag_n)
    value = 1.0 - xp.interp(lag_n, xp.asarray(lag, lag_n.dtype), xp.asarray(ratio, lag_n.dtype))
    return xp.where(lag_n > lag[0], value, 0.0)


def samples_needed(lag_fraction: float, N: int, threshold: float = SHORT_RECORD) -> int:
    """Record length at which the one-pole model's shortfall falls to ``threshold``, for the
    time constant the lag ``lag_fraction * N`` indicates."""
    x, lag, ratio = one_pole_table()
    tau = float(np.interp(lag_fraction, lag, x)) * N  # time constant, samples
    x_ok = float(np.interp(threshold, (1.0 - ratio), x))  # (1 - ratio) increases with x
    return int(np.ceil(tau / x_ok))
