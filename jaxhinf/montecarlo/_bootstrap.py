"""Bootstrap confidence intervals of a statistic of a 1-d sample, fast for a million values.

:func:`bootstrap_ci` gives the percentile and the BCa (bias-corrected and accelerated) bootstrap
intervals; the replicate machinery below is shared with the summaries of :mod:`._summary`.

Everything here is numpy (float64) on the host; it never touches JAX.

How the resampling stays fast for a million realizations
--------------------------------------------------------
A plain bootstrap of ``n`` values with ``B`` resamples draws ``n * B`` indices: for
``n = 10**6`` and ``B = 1000`` that is 10^9 gathers (about 25 s and, unblocked, 8 GB). So:

* **quantiles and the median** are resampled *exactly* and in O(B) after one sort. The k-th
  smallest value of a resample is ``sorted_x[floor(n U_(k))]`` where ``U_(k)`` is the k-th
  smallest of ``n`` uniforms, which is Beta(k, n - k + 1); the next one follows from
  ``U_(k+1) = U_(k) + (1 - U_(k)) Beta(1, n - k)``. Two order statistics are all that numpy's
  linearly interpolated quantile needs.
* **mean, std and var** resample exactly with blocked index draws while ``n * B`` is at most
  ``_EXACT_LIMIT`` (2e7). Beyond that the sorted sample is cut into ``_N_GROUPS`` (2048)
  groups of equal count; the number of draws falling in each group is drawn exactly (a
  multinomial), and the sum and sum of squares of the draws *within* a group, whose first two
  moments are known in closed form, are drawn from the bivariate normal with those moments.
  Because the groups are narrow slices of the sorted data, the within-group part is a tiny
  share of the resampling variance and the approximation is not visible next to the Monte
  Carlo error of ``B`` resamples (the tests compare it with the exact bootstrap).
* **any other statistic** (a callable) is resampled exactly in blocks of at most ``BLOCK``
  values, so memory stays bounded; the time is O(n B).

The BCa acceleration comes from the jackknife. For the mean, the variance and the quantiles the
leave-one-out values have closed forms (O(n)); for a callable the jackknife runs on a random
subsample of ``JACKKNIFE_MAX`` (2000, in ``_jackknife``) values and the acceleration is rescaled by
``sqrt(m / n)``, since for a smooth statistic it falls off as ``1 / sqrt(n)`` (Efron 1987,
Sec. 7).

References
----------
Efron, B. (1987). Better bootstrap confidence intervals. *Journal of the American Statistical
Association* 82(397), 171-185.

Efron, B. & Tibshirani, R. J. (1993). *An Introduction to the Bootstrap*. Chapman & Hall,
chapters 13 (percentile interval) and 14 (BCa, jackknife acceleration, eq. 14.15).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from jax.typing import ArrayLike
from scipy import special

from .._deprecation import keyword_only_after
from .._errors import InputError, InputTypeError, NonFiniteError, ShapeError
from ._jackknife import BLOCK, call_statistic, jackknife_acceleration, quantile_position

_METHODS = ("percentile", "bca")
_NAMED_STATISTICS = ("mean", "std", "var", "median")
_EXACT_LIMIT = 20_000_000  # resampled values (n * B) up to which mean/std resample exactly
_N_GROUPS = 2048  # groups of the sorted sample in the grouped mean/std bootstrap


class ConfidenceInterval(NamedTuple):  # a (low, high) pair: unpacks, indexes, serializes
    """A confidence interval ``(low, high)``; unpacks like a tuple.

    What :func:`bootstrap_ci` returns, and every interval of a :class:`FieldSummary`.

    See Also
    --------
    bootstrap_ci : the function that returns it.
    FieldSummary : its ``mean_ci``, ``std_ci``, ``quantile_cis`` and ``bias_ci``.
    plot_histogram : the sample whose mean and spread the interval describes, drawn.

    Examples
    --------
    >>> import numpy as np
    >>> from jaxhinf.montecarlo import ConfidenceInterval, bootstrap_ci
    >>> x = np.random.default_rng(0).standard_normal(400)
    >>> ci = bootstrap_ci(x, n_bootstrap=200)
    >>> isinstance(ci, ConfidenceInterval), bool(ci.low < x.mean() < ci.high)
    (True, True)
    >>> round(ci.low, 3), round(ci.high, 3)  # 95 % percentile interval of the mean
    (-0.148, 0.059)
    """

    low: float
    high: float


# --------------------------------------------------------------------------------------------
# argument checks


def check_confidence(confidence) -> float:
    if isinstance(confidence, bool) or not isinstance(confidence, int | float | np.floating):
        raise InputTypeError(f"confidence must be a number in (0, 1), got {confidence!r}")
    if not 0.0 < float(confidence) < 1.0:
        raise InputError(f"confidence must be in (0, 1) (e.g. 0.95), got {confidence!r}")
    return float(confidence)


def check_n_bootstrap(n_bootstrap) -> int:
    if isinstance(n_bootstrap, bool) or not isinstance(n_bootstrap, int | np.integer):
        raise InputTypeError(f"n_bootstrap must be an integer >= 1, got {n_bootstrap!r}")
    if n_bootstrap < 1:
        raise InputError(f"n_bootstrap must be an integer >= 1, got {n_bootstrap!r}")
    return int(n_bootstrap)


def check_method(method) -> str:
    if method not in _METHODS:
        raise InputError(f"method must be one of {list(_METHODS)}, got {method!r}")
    return method


def check_level(name: str, q) -> float:
    if isinstance(q, bool) or not isinstance(q, int | float | np.integer | np.floating):
        raise InputTypeError(f"{name} must be a number in [0, 1], got {q!r}")
    if not 0.0 <= float(q) <= 1.0:
        raise InputError(f"{name} must be in [0, 1], got {q!r}")
    return float(q)


def _as_sample(x, name: str = "x") -> np.ndarray:
    """``x`` as a non-empty, finite, 1-d float64 array (the contract of :func:`bootstrap_ci`)."""
    arr = np.asarray(x)
    if arr.dtype.kind not in "biuf":
        raise InputTypeError(f"{name} must hold real numbers, got an array of dtype {arr.dtype}")
    if arr.ndim != 1:
        raise ShapeError(f"{name} must be a 1-d sample, got shape {arr.shape}")
    if arr.size == 0:
        raise InputError(f"{name} must hold at least one value, got an empty array")
    arr = arr.astype(np.float64, copy=False)
    bad = arr.size - np.count_nonzero(np.isfinite(arr))
    if bad:
        raise NonFiniteError(
            f"{name} holds {bad} NaN/Inf value(s) out of {arr.size}; drop them first "
            "(summarize excludes and counts them)"
        )
    return arr


# --------------------------------------------------------------------------------------------
# statistics: what to resample and how to jackknife it


@dataclass(frozen=True)
class Statistic:
    kind: str  # "mean", "std", "var", "quantile" or "callable"
    q: float = 0.5
    func: Callable | None = None


def _parse_statistic(statistic) -> Statistic:
    if isinstance(statistic, str):
        if statistic not in _NAMED_STATISTICS:
            raise InputError(
                f"statistic must be one of {list(_NAMED_STATISTICS)}, a quantile level in "
                f"[0, 1] or a callable f(samples, axis=-1); got {statistic!r}"
            )
        if statistic == "median":
            return Statistic("quantile", 0.5)
        return Statistic(statistic)
    if isinstance(statistic, int | float | np.integer | np.floating) and not isinstance(
        statistic, bool
    ):
        return Statistic("quantile", check_level("statistic (a quantile level)", statistic))
    if callable(statistic):
        return Statistic("callable", func=statistic)
    raise InputTypeError(
        f"statistic must be 'mean', 'std', 'var', 'median', a quantile level in [0, 1] or a "
        f"callable f(samples, axis=-1); got {statistic!r}"
    )


def sorted_quantile(xs: np.ndarray, q: float) -> float:
    lo, frac = quantile_position(xs.size, q)
    if frac == 0.0:
        return float(xs[lo])
    return float(xs[lo] + frac * (xs[lo + 1] - xs[lo]))


def _estimate(x: np.ndarray, xs: np.ndarray, stat: Statistic) -> float:
    if stat.kind == "mean":
        return float(x.mean())
    if stat.kind in ("std", "var"):
        var = float(x.var(ddof=1))
        return math.sqrt(var) if stat.kind == "std" else var
    if stat.kind == "quantile":
        return sorted_quantile(xs, stat.q)
    return float(call_statistic(stat.func, x[np.newaxis])[0])


# --------------------------------------------------------------------------------------------
# bootstrap replicates


def _blocks(n_bootstrap: int, per_block: int):
    for start in range(0, n_bootstrap, per_block):
        yield min(per_block, n_bootstrap - start)


def _exact_moments(x: np.ndarray, n_bootstrap: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """Resampled mean and variance (ddof=1) from blocked index draws."""
    n = x.size
    center = x.mean()
    xc = x - center  # sums of centered values keep the variance free of cancellation
    means, variances = [], []
    for k in _blocks(n_bootstrap, max(1, BLOCK // n)):
        y = xc[rng.integers(0, n, size=(k, n))]
        s1 = y.sum(axis=1)
        s2 = np.einsum("ij,ij->i", y, y)
        means.append(center + s1 / n)
        variances.append((s2 - s1 * s1 / n) / (n - 1) if n > 1 else np.full(k, np.nan))
    return np.concatenate(means), np.concatenate(variances)


def _grouped_moments(x: np.ndarray, n_bootstrap: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """Resampled mean and variance (ddof=1), groups of the sorted sample (module docstring).

    Group g holds ``m_g`` sorted values with mean ``mu_g`` and central moments ``v, m3, m4``.
    A resample puts ``N_g`` draws in it (multinomial, exact); of those draws' deviations ``e``
    from ``mu_g``, ``E1 = sum e`` and ``E2 = sum e^2`` have means ``0, N v``, variances
    ``N v, N (m4 - v^2)`` and covariance ``N m3``: they are drawn from that bivariate normal.
    """
    n = x.size
    center = x.mean()
    xs = np.sort(x - center)
    n_groups = max(1, min(_N_GROUPS, n // 32))
    starts = np.linspace(0, n, n_groups + 1).astype(np.int64)
    sizes = np.diff(starts)
    mu = np.add.reduceat(xs, starts[:-1]) / sizes
    e = xs - np.repeat(mu, sizes)
    v = np.add.reduceat(e * e, starts[:-1]) / sizes
    m3 = np.add.reduceat(e**3, starts[:-1]) / sizes
    m4 = np.add.reduceat(e**4, starts[:-1]) / sizes
    positive = v > 0
    safe_v = np.where(positive, v, 1.0)
    slope = np.where(positive, m3 / np.sqrt(safe_v), 0.0)  # E2's loading on E1's normal
    resid = np.where(positive, np.maximum(m4 - v * v - m3 * m3 / safe_v, 0.0), 0.0)
    p = sizes / n
    means, variances = [], []
    for k in _blocks(n_bootstrap, 256):
        counts = rng.multinomial(n, p, size=k).astype(np.float64)
        z1, z2 = rng.standard_normal((2, k, n_groups))
        root = np.sqrt(counts)
        e1 = root * np.sqrt(v) * z1
        e2 = counts * v + root * (slope * z1 + np.sqrt(resid) * z2)
        s1 = counts @ mu + e1.sum(axis=1)
        s2 = counts @ (mu * mu) + 2.0 * (e1 @ mu) + e2.sum(axis=1)
        means.append(center + s1 / n)
        variances.append((s2 - s1 * s1 / n) / (n - 1) if n > 1 else np.full(k, np.nan))
    return np.concatenate(means), np.concatenate(variances)


def moment_replicates(x: np.ndarray, n_bootstrap: int, rng) -> tuple[np.ndarray, np.ndarray]:
    if x.size * n_bootstrap <= _EXACT_LIMIT:
        return _exact_moments(x, n_bootstrap, rng)
    return _grouped_moments(x, n_bootstrap, rng)


def quantile_replicates(xs: np.ndarray, q: float, n_bootstrap: int, rng) -> np.ndarray:
    """Exact bootstrap replicates of the q-quantile from the sorted sample ``xs``."""
    n = xs.size
    lo, frac = quantile_position(n, q)
    k = lo + 1  # 1-based rank of the lower order statistic
    u_k = rng.beta(k, n - k + 1, size=n_bootstrap)
    # floor(n U) is a uniform index; min() guards U rounding up to 1.0
    low = xs[np.minimum((n * u_k).astype(np.int64), n - 1)]
    if frac == 0.0:
        return low
    u_next = u_k + (1.0 - u_k) * rng.beta(1, n - k, size=n_bootstrap)
    high = xs[np.minimum((n * u_next).astype(np.int64), n - 1)]
    return low + frac * (high - low)


def _callable_replicates(x: np.ndarray, func: Callable, n_bootstrap: int, rng) -> np.ndarray:
    n = x.size
    out = [
        call_statistic(func, x[rng.integers(0, n, size=(k, n))])
        for k in _blocks(n_bootstrap, max(1, BLOCK // n))
    ]
    return np.concatenate(out)


def _replicates(x, xs, stat: Statistic, n_bootstrap: int, rng) -> np.ndarray:
    if stat.kind == "mean":
        return moment_replicates(x, n_bootstrap, rng)[0]
    if stat.kind in ("std", "var"):
        var = moment_replicates(x, n_bootstrap, rng)[1]
        return np.sqrt(var) if stat.kind == "std" else var
    if stat.kind == "quantile":
        return quantile_replicates(xs, stat.q, n_bootstrap, rng)
    return _callable_replicates(x, stat.func, n_bootstrap, rng)


# --------------------------------------------------------------------------------------------
# intervals


def interval(
    reps: np.ndarray, estimate: float, confidence: float, method: str, acceleration
) -> ConfidenceInterval:
    """Percentile or BCa interval from the replicates; ``acceleration`` is called for BCa only."""
    alpha = 1.0 - confidence
    levels = np.array([alpha / 2, 1.0 - alpha / 2])
    if method == "bca":
        b = reps.size
        below = np.count_nonzero(reps < estimate) + 0.5 * np.count_nonzero(reps == estimate)
        # mid-rank, kept off 0 and 1 so that z0 stays finite when every replicate is on one side
        z0 = special.ndtri(np.clip(below / b, 0.5 / b, 1.0 - 0.5 / b))
        a = acceleration()
        zs = z0 + special.ndtri(levels)
        denom = 1.0 - a * zs
        # past the pole of Efron's formula the level saturates at 0 or 1
        levels = np.where(
            denom > 0,
            special.ndtr(z0 + zs / np.where(denom > 0, denom, 1.0)),
            (zs > 0).astype(float),
        )
    low, high = np.quantile(reps, levels)
    return ConfidenceInterval(float(low), float(high))


@keyword_only_after(2, ("n_bootstrap", "confidence", "seed", "method"))
def bootstrap_ci(
    x: ArrayLike,
    statistic: str | float | Callable[..., ArrayLike] = "mean",
    *,
    n_bootstrap: int = 1000,
    confidence: float = 0.95,
    seed: int | np.random.Generator | None = 0,
    method: str = "percentile",
) -> ConfidenceInterval:
    """Bootstrap confidence interval of a statistic of a 1-d sample.

    Parameters
    ----------
    x : array_like of real numbers, shape (n,)
        The sample (finite; drop NaN/Inf first).
    statistic : str, float or callable, optional
        ``"mean"`` (the default), ``"std"``, ``"var"`` or ``"median"``, a float in [0, 1] or a
        callable. ``"std"`` and ``"var"`` use ``ddof=1``; a float ``q`` is the q-quantile
        (numpy's linear interpolation); a callable is called as ``statistic(samples, axis=-1)`` on a
        ``(k, n)`` block of resamples and must return ``k`` values (``np.mean``,
        ``np.median`` and ``np.std`` do).
    n_bootstrap : int, optional
        Number of resamples ``B``. Default 1000.
    confidence : float, optional
        Confidence level of the interval, in (0, 1). Default 0.95.
    seed : int, Generator or None, optional
        An integer seed, a ``numpy.random.Generator`` or ``None``; the interval is
        deterministic for a given integer seed. Default 0.
    method : {"percentile", "bca"}, optional
        ``"percentile"`` (the default): the ``alpha/2`` and ``1 - alpha/2`` quantiles of the
        replicates (Efron & Tibshirani 1993, ch. 13). ``"bca"``: bias-corrected and
        accelerated (Efron 1987; Efron & Tibshirani 1993, ch. 14) with ``z0`` from the
        mid-rank of the estimate among the replicates and the jackknife acceleration.

    Returns
    -------
    ci : ConfidenceInterval
        ``(low, high)``, in the units of ``x``.

    See Also
    --------
    ConfidenceInterval : the result's type.
    summarize : intervals of the mean, std and quantiles of every field at once.
    FieldSummary : where those intervals are kept.

    Notes
    -----
    The resampling is exact for quantiles (drawn from the order-statistic distribution, O(B)
    after a sort) and for a callable (blocked index draws, O(n B) time, bounded memory). For
    the mean, std and var it is exact up to ``n * B = 2e7`` and beyond uses grouped
    multinomial counts with a moment-matched normal within groups: the sorted sample is cut
    into up to 2048 groups of equal count (32 values at least), the number of draws in each
    group is drawn exactly (a multinomial), and the sum and sum of squares of the draws within
    a group, whose first two moments are known in closed form, are drawn from the bivariate
    normal with those moments; the approximation is not visible next to the Monte Carlo error
    of ``B`` resamples.
    For a callable with ``n > 2000`` the acceleration comes from a jackknife of a 2000-value
    subsample scaled by ``sqrt(2000 / n)``.

    References
    ----------
    Efron, B. (1987). Better bootstrap confidence intervals. JASA 82(397), 171-185.
    Efron, B. & Tibshirani, R. J. (1993). An Introduction to the Bootstrap. Chapman & Hall.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(1).normal(10.0, 2.0, size=400)
    >>> low, high = bootstrap_ci(x, "mean", n_bootstrap=2000, seed=0)
    >>> round(low, 2), round(high, 2), round(high - low, 1)
    (9.66, 10.01, 0.4)
    >>> low, high = bootstrap_ci(x, 0.5, method="bca")  # the median, BCa
    >>> round(low, 2), round(high, 2)
    (9.67, 10.06)
    """
    confidence = check_confidence(confidence)
    n_bootstrap = check_n_bootstrap(n_bootstrap)
    method = check_method(method)
    stat = _parse_statistic(statistic)
    x = _as_sample(x)
    if stat.kind in ("std", "var") and x.size < 2:
        raise InputError(f"statistic {statistic!r} needs at least 2 values in x, got {x.size}")
    rng = np.random.default_rng(seed)
    xs = np.sort(x) if stat.kind == "quantile" else x
    estimate = _estimate(x, xs, stat)
    reps = _replicates(x, xs, stat, n_bootstrap, rng)
    return interval(
        reps, estimate, confidence, method, lambda: jackknife_acceleration(x, xs, stat, rng)
    )
