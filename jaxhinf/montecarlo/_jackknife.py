"""The jackknife acceleration of the BCa bootstrap interval (Efron & Tibshirani 1993, eq.
14.15), and the order-statistic and statistic-call helpers it shares with :mod:`._bootstrap`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .._errors import InputTypeError

BLOCK = 1 << 22  # values per resampling block: 32 MiB of float64 (plus the indices)
JACKKNIFE_MAX = 2000  # subsample size for the jackknife of a callable statistic


def quantile_position(n: int, q: float) -> tuple[int, float]:
    """0-based lower index and weight of numpy's default (linear) quantile of ``n`` values."""
    h = q * (n - 1)
    lo = min(math.floor(h), n - 1)
    return lo, h - lo


def call_statistic(func: Callable, samples: np.ndarray) -> np.ndarray:
    """One value of ``func`` per row of ``samples`` (checked, so a wrong contract is loud)."""
    out = np.asarray(func(samples, axis=-1), dtype=np.float64)
    if out.shape != samples.shape[:1]:
        raise InputTypeError(
            f"statistic must reduce samples of shape {samples.shape} along axis=-1 to shape "
            f"{samples.shape[:1]}, it returned shape {out.shape}"
        )
    return out


def _acceleration(loo: np.ndarray) -> float:
    """Efron & Tibshirani (1993) eq. 14.15 from the leave-one-out values."""
    d = loo.mean() - loo
    denom = 6.0 * np.sum(d * d) ** 1.5
    return float(np.sum(d**3) / denom) if denom > 0 else 0.0


def _loo_var(x: np.ndarray) -> np.ndarray:
    """Leave-one-out variances (ddof=1) in O(n): with y centered, dropping y_i leaves mean
    ``-y_i / (n-1)`` and sum of squares ``S2 - y_i^2 - y_i^2 / (n-1)``."""
    n = x.size
    y = x - x.mean()
    return (np.sum(y * y) - y * y * (1.0 + 1.0 / (n - 1))) / (n - 2)


def _loo_quantile(xs: np.ndarray, q: float) -> np.ndarray:
    """Leave-one-out q-quantiles of the sorted ``xs`` in O(n): dropping the j-th value shifts
    the order statistics at or above j down by one."""
    n = xs.size
    lo, frac = quantile_position(n - 1, q)
    j = np.arange(n)
    i_lo = lo + (j <= lo)
    i_hi = np.minimum(lo + 1 + (j <= lo + 1), n - 1)
    return xs[i_lo] + frac * (xs[i_hi] - xs[i_lo])


def _loo_callable(x: np.ndarray, func: Callable, rng) -> tuple[np.ndarray, int]:
    m = min(x.size, JACKKNIFE_MAX)
    sub = x if m == x.size else rng.choice(x, size=m, replace=False)
    cols = np.arange(m - 1)
    out = []
    rows_per_block = max(1, BLOCK // m)
    for start in range(0, m, rows_per_block):
        rows = np.arange(start, min(m, start + rows_per_block))
        # row i lists every index but i
        out.append(call_statistic(func, sub[cols[np.newaxis] + (cols[np.newaxis] >= rows[:, None])]))
    return np.concatenate(out), m


def jackknife_acceleration(x: np.ndarray, xs: np.ndarray, stat, rng) -> float:
    """BCa's acceleration ``a`` for ``stat`` (a ``Statistic`` of ``_bootstrap``): exact
    leave-one-out values in O(n) for the mean, var, std and quantiles, a jackknife of a
    ``JACKKNIFE_MAX`` subsample (rescaled) for a callable."""
    n = x.size
    if n < 3:  # too few values for a leave-one-out spread (and var's needs n - 2 > 0)
        return 0.0
    if stat.kind == "mean":
        return _acceleration(-x)  # the leave-one-out means are a decreasing affine map of x
    if stat.kind == "var":
        return _acceleration(_loo_var(x))
    if stat.kind == "std":
        return _acceleration(np.sqrt(_loo_var(x)))
    if stat.kind == "quantile":
        return _acceleration(_loo_quantile(xs, stat.q))
    loo, m = _loo_callable(x, stat.func, rng)
    return _acceleration(loo) * math.sqrt(m / n)
