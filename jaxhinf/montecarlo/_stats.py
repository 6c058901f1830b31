"""Statistics of Monte Carlo results: bootstrap confidence intervals and summaries.

:func:`bootstrap_ci` gives the percentile and the BCa (bias-corrected and accelerated) bootstrap
intervals of a statistic of a 1-d sample; :func:`summarize` reports every field of a results
pytree (mean, standard deviation, quantiles, each with an interval; bias and RMSE against a
truth; counts of integer codes) as a :class:`Summary` that renders as markdown or JSON.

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
* **any other statistic** (a callable) is resampled exactly in blocks of at most ``_BLOCK``
  values, so memory stays bounded; the time is O(n B).

The BCa acceleration comes from the jackknife. For the mean, the variance and the quantiles the
leave-one-out values have closed forms (O(n)); for a callable the jackknife runs on a random
subsample of ``_JACKKNIFE_MAX`` (2000) values and the acceleration is rescaled by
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

import dataclasses
import itertools
import json
import math
import warnings
import zlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from scipy import special

from .._errors import InputError, InputTypeError, NonFiniteError, ShapeError

_METHODS = ("percentile", "bca")
_NAMED_STATISTICS = ("mean", "std", "var", "median")
_EXACT_LIMIT = 20_000_000  # resampled values (n * B) up to which mean/std resample exactly
_BLOCK = 1 << 22  # values per resampling block: 32 MiB of float64 (plus the indices)
_N_GROUPS = 2048  # groups of the sorted sample in the grouped mean/std bootstrap
_JACKKNIFE_MAX = 2000  # subsample size for the jackknife of a callable statistic
_MAX_ELEMENTS = 16  # trailing elements up to which a leaf is summarized element by element


class ConfidenceInterval(NamedTuple):
    """A confidence interval ``(low, high)``; unpacks like a tuple."""

    low: float
    high: float


# --------------------------------------------------------------------------------------------
# argument checks


def _check_confidence(confidence) -> float:
    if isinstance(confidence, bool) or not isinstance(confidence, int | float | np.floating):
        raise InputTypeError(f"confidence must be a number in (0, 1), got {confidence!r}")
    if not 0.0 < float(confidence) < 1.0:
        raise InputError(f"confidence must be in (0, 1) (e.g. 0.95), got {confidence!r}")
    return float(confidence)


def _check_n_bootstrap(n_bootstrap) -> int:
    if isinstance(n_bootstrap, bool) or not isinstance(n_bootstrap, int | np.integer):
        raise InputTypeError(f"n_bootstrap must be an integer >= 1, got {n_bootstrap!r}")
    if n_bootstrap < 1:
        raise InputError(f"n_bootstrap must be an integer >= 1, got {n_bootstrap!r}")
    return int(n_bootstrap)


def _check_method(method) -> str:
    if method not in _METHODS:
        raise InputError(f"method must be one of {list(_METHODS)}, got {method!r}")
    return method


def _check_level(name: str, q) -> float:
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
class _Statistic:
    kind: str  # "mean", "std", "var", "quantile" or "callable"
    q: float = 0.5
    func: Callable | None = None


def _parse_statistic(statistic) -> _Statistic:
    if isinstance(statistic, str):
        if statistic not in _NAMED_STATISTICS:
            raise InputError(
                f"statistic must be one of {list(_NAMED_STATISTICS)}, a quantile level in "
                f"[0, 1] or a callable f(samples, axis=-1); got {statistic!r}"
            )
        if statistic == "median":
            return _Statistic("quantile", 0.5)
        return _Statistic(statistic)
    if isinstance(statistic, int | float | np.integer | np.floating) and not isinstance(
        statistic, bool
    ):
        return _Statistic("quantile", _check_level("statistic (a quantile level)", statistic))
    if callable(statistic):
        return _Statistic("callable", func=statistic)
    raise InputTypeError(
        f"statistic must be 'mean', 'std', 'var', 'median', a quantile level in [0, 1] or a "
        f"callable f(samples, axis=-1); got {statistic!r}"
    )


def _quantile_position(n: int, q: float) -> tuple[int, float]:
    """0-based lower index and weight of numpy's default (linear) quantile of ``n`` values."""
    h = q * (n - 1)
    lo = min(math.floor(h), n - 1)
    return lo, h - lo


def _sorted_quantile(xs: np.ndarray, q: float) -> float:
    lo, frac = _quantile_position(xs.size, q)
    if frac == 0.0:
        return float(xs[lo])
    return float(xs[lo] + frac * (xs[lo + 1] - xs[lo]))


def _call(func: Callable, samples: np.ndarray) -> np.ndarray:
    """One value of ``func`` per row of ``samples`` (checked, so a wrong contract is loud)."""
    out = np.asarray(func(samples, axis=-1), dtype=np.float64)
    if out.shape != samples.shape[:1]:
        raise InputTypeError(
            f"statistic must reduce samples of shape {samples.shape} along axis=-1 to shape "
            f"{samples.shape[:1]}, it returned shape {out.shape}"
        )
    return out


def _estimate(x: np.ndarray, xs: np.ndarray, stat: _Statistic) -> float:
    if stat.kind == "mean":
        return float(x.mean())
    if stat.kind in ("std", "var"):
        var = float(x.var(ddof=1))
        return math.sqrt(var) if stat.kind == "std" else var
    if stat.kind == "quantile":
        return _sorted_quantile(xs, stat.q)
    return float(_call(stat.func, x[np.newaxis])[0])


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
    for k in _blocks(n_bootstrap, max(1, _BLOCK // n)):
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


def _moment_replicates(x: np.ndarray, n_bootstrap: int, rng) -> tuple[np.ndarray, np.ndarray]:
    if x.size * n_bootstrap <= _EXACT_LIMIT:
        return _exact_moments(x, n_bootstrap, rng)
    return _grouped_moments(x, n_bootstrap, rng)


def _quantile_replicates(xs: np.ndarray, q: float, n_bootstrap: int, rng) -> np.ndarray:
    """Exact bootstrap replicates of the q-quantile from the sorted sample ``xs``."""
    n = xs.size
    lo, frac = _quantile_position(n, q)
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
        _call(func, x[rng.integers(0, n, size=(k, n))])
        for k in _blocks(n_bootstrap, max(1, _BLOCK // n))
    ]
    return np.concatenate(out)


def _replicates(x, xs, stat: _Statistic, n_bootstrap: int, rng) -> np.ndarray:
    if stat.kind == "mean":
        return _moment_replicates(x, n_bootstrap, rng)[0]
    if stat.kind in ("std", "var"):
        var = _moment_replicates(x, n_bootstrap, rng)[1]
        return np.sqrt(var) if stat.kind == "std" else var
    if stat.kind == "quantile":
        return _quantile_replicates(xs, stat.q, n_bootstrap, rng)
    return _callable_replicates(x, stat.func, n_bootstrap, rng)


# --------------------------------------------------------------------------------------------
# jackknife acceleration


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
    lo, frac = _quantile_position(n - 1, q)
    j = np.arange(n)
    i_lo = lo + (j <= lo)
    i_hi = np.minimum(lo + 1 + (j <= lo + 1), n - 1)
    return xs[i_lo] + frac * (xs[i_hi] - xs[i_lo])


def _loo_callable(x: np.ndarray, func: Callable, rng) -> tuple[np.ndarray, int]:
    m = min(x.size, _JACKKNIFE_MAX)
    sub = x if m == x.size else rng.choice(x, size=m, replace=False)
    cols = np.arange(m - 1)
    out = []
    rows_per_block = max(1, _BLOCK // m)
    for start in range(0, m, rows_per_block):
        rows = np.arange(start, min(m, start + rows_per_block))
        # row i lists every index but i
        out.append(_call(func, sub[cols[np.newaxis] + (cols[np.newaxis] >= rows[:, None])]))
    return np.concatenate(out), m


def _jackknife_acceleration(x: np.ndarray, xs: np.ndarray, stat: _Statistic, rng) -> float:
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


# --------------------------------------------------------------------------------------------
# intervals


def _interval(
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


def bootstrap_ci(
    x,
    statistic="mean",
    n_bootstrap: int = 1000,
    confidence: float = 0.95,
    seed=0,
    method: str = "percentile",
) -> ConfidenceInterval:
    """Bootstrap confidence interval of a statistic of a 1-d sample.

    Parameters
    ----------
    x : (n,) array_like of real numbers
        The sample (finite; drop NaN/Inf first).
    statistic : {"mean", "std", "var", "median"}, float in [0, 1] or callable, default "mean"
        ``"std"`` and ``"var"`` use ``ddof=1``; a float ``q`` is the q-quantile (numpy's
        linear interpolation); a callable is called as ``statistic(samples, axis=-1)`` on a
        ``(k, n)`` block of resamples and must return ``k`` values (``np.mean``,
        ``np.median`` and ``np.std`` do).
    n_bootstrap : int, default 1000
        Number of resamples ``B``.
    confidence : float in (0, 1), default 0.95
    seed : int, numpy Generator or None, default 0
        The interval is deterministic for a given integer seed.
    method : {"percentile", "bca"}, default "percentile"
        ``"percentile"``: the ``alpha/2`` and ``1 - alpha/2`` quantiles of the replicates
        (Efron & Tibshirani 1993, ch. 13). ``"bca"``: bias-corrected and accelerated
        (Efron 1987; Efron & Tibshirani 1993, ch. 14) with ``z0`` from the mid-rank of the
        estimate among the replicates and the jackknife acceleration.

    Returns
    -------
    ConfidenceInterval
        ``(low, high)``.

    Notes
    -----
    The resampling is exact for quantiles (drawn from the order-statistic distribution, O(B)
    after a sort) and for a callable (blocked index draws, O(n B) time, bounded memory). For
    the mean, std and var it is exact up to ``n * B = 2e7`` and beyond uses grouped
    multinomial counts with a moment-matched normal within groups; see the module docstring.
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
    >>> bool(low < 10.0 < high), round(high - low, 1)
    (True, 0.4)
    >>> low, high = bootstrap_ci(x, 0.5, method="bca")  # the median, BCa
    >>> bool(low < 10.0 < high)
    True
    """
    confidence = _check_confidence(confidence)
    n_bootstrap = _check_n_bootstrap(n_bootstrap)
    method = _check_method(method)
    stat = _parse_statistic(statistic)
    x = _as_sample(x)
    if stat.kind in ("std", "var") and x.size < 2:
        raise InputError(f"statistic {statistic!r} needs at least 2 values in x, got {x.size}")
    rng = np.random.default_rng(seed)
    xs = np.sort(x) if stat.kind == "quantile" else x
    estimate = _estimate(x, xs, stat)
    reps = _replicates(x, xs, stat, n_bootstrap, rng)
    return _interval(
        reps, estimate, confidence, method, lambda: _jackknife_acceleration(x, xs, stat, rng)
    )


# --------------------------------------------------------------------------------------------
# summaries


def _jsonable(value):
    """Plain JSON types; NaN becomes None so that the JSON is strict and round-trips."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


@dataclass(frozen=True)
class FieldSummary:
    """Statistics of one floating field over its finite realizations.

    Attributes
    ----------
    name : field name (``"a.b"`` for nested dicts, ``"u[1]"`` for an element).
    n : number of finite realizations; ``n_nonfinite`` NaN/Inf ones were excluded.
    mean, mean_ci, mean_ci_bootstrap : the mean, its t-interval (from the standard error) and
        its bootstrap interval.
    std, std_ci : the sample standard deviation (``ddof=1``) and its bootstrap interval.
    sem : the standard error of the mean, ``std / sqrt(n)``.
    quantiles, quantile_cis : level -> value and level -> bootstrap interval.
    min, max : extremes of the finite values.
    truth, bias, bias_ci, relative_bias, rmse : with a truth, ``bias = mean - truth`` (its
        interval is the t-interval of the mean shifted by the truth),
        ``relative_bias = bias / |truth|`` (NaN for a zero truth) and
        ``rmse = sqrt(mean((x - truth)^2))``; otherwise None.
    """

    name: str
    n: int
    n_nonfinite: int
    mean: float
    mean_ci: ConfidenceInterval
    mean_ci_bootstrap: ConfidenceInterval
    std: float
    std_ci: ConfidenceInterval
    sem: float
    quantiles: dict[float, float]
    quantile_cis: dict[float, ConfidenceInterval]
    min: float
    max: float
    truth: float | None = None
    bias: float | None = None
    bias_ci: ConfidenceInterval | None = None
    relative_bias: float | None = None
    rmse: float | None = None

    def to_dict(self) -> dict:
        """Plain JSON types (NaN as None); quantiles keyed by ``str(level)``."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["quantiles"] = {
            str(q): {"value": v, "ci": self.quantile_cis[q]} for q, v in self.quantiles.items()
        }
        del out["quantile_cis"]
        return _jsonable(out)


@dataclass(frozen=True)
class CountSummary:
    """Counts of the values of an integer (or boolean) field, e.g. status codes.

    ``labels`` names the values (a status code's meaning) where the study says what they are.
    """

    name: str
    n: int
    counts: dict[int, int]
    labels: dict[int, str] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return _jsonable({"name": self.name, "n": self.n, "counts": self.counts,
                          "labels": self.labels})  # fmt: skip

    def to_markdown(self) -> str:
        parts = [f"{k} ({self.labels[k]}): {v}" if k in self.labels else f"{k}: {v}"
                 for k, v in self.counts.items()]  # fmt: skip
        return f"- `{self.name}` (n={self.n}) counts: {', '.join(parts)}"


def _fmt(value, digits: int = 4) -> str:
    if value is None:
        return ""
    return f"{value:.{digits}g}"


def _digits(*values) -> int:
    """Significant digits (4 to 15) that tell apart every two of ``values`` that differ."""
    finite = [float(v) for v in values if v is not None and np.isfinite(v)]
    for d in range(4, 16):
        shown = [f"{v:.{d}g}" for v in finite]
        if all(
            a != b or x == y for (a, x), (b, y) in itertools.combinations(zip(shown, finite), 2)
        ):
            return d
    return 16


def _fmt_ci(value, ci) -> str:
    d = _digits(value, *ci)
    return f"{_fmt(value, d)} [{_fmt(ci[0], d)}, {_fmt(ci[1], d)}]"


def _fmt_pm(value, half) -> str:
    """``value ± half`` with the value to the half-width's resolution (two digits of it)."""
    d = 4
    if value is not None and half is not None and np.isfinite(value) and half > 0 and value:
        d = int(np.clip(np.floor(np.log10(abs(value))) - np.floor(np.log10(half)) + 2, 4, 15))
    return f"{_fmt(value, d)} ± {_fmt(half, 2 if half and np.isfinite(half) else 4)}"


@dataclass(frozen=True)
class Summary:
    """What :func:`summarize` returns; ``str()`` gives the markdown report.

    Attributes
    ----------
    fields : dict of name -> :class:`FieldSummary` (floating fields).
    counts : dict of name -> :class:`CountSummary` (integer and boolean fields).
    notes : leaves that were skipped, and why.
    confidence, n_bootstrap, method, quantile_levels : the settings used.
    """

    fields: dict[str, FieldSummary]
    counts: dict[str, CountSummary] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    confidence: float = 0.95
    n_bootstrap: int = 1000
    method: str = "percentile"
    quantile_levels: tuple[float, ...] = (0.05, 0.5, 0.95)

    def to_dict(self) -> dict:
        """Plain JSON-serializable types (NaN as None)."""
        return {
            "confidence": self.confidence,
            "n_bootstrap": self.n_bootstrap,
            "method": self.method,
            "quantile_levels": list(self.quantile_levels),
            "fields": {k: v.to_dict() for k, v in self.fields.items()},
            "counts": {k: v.to_dict() for k, v in self.counts.items()},
            "notes": list(self.notes),
        }

    def to_json(self, path=None, indent: int | None = 2) -> str:
        """The summary as strict JSON (NaN written as null); also written to ``path`` if given."""
        text = json.dumps(self.to_dict(), indent=indent, allow_nan=False)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text

    def to_markdown(self) -> str:
        """One table of the floating fields, then a line per integer field and per note."""
        level = f"{self.confidence:.0%}"
        with_truth = any(f.truth is not None for f in self.fields.values())
        head = ["field", "n", "non-finite", f"mean ± {level} CI", "std [CI]"]
        if with_truth:
            head += ["bias [CI]", "RMSE"]
        head += [f"q{q:g} [CI]" for q in self.quantile_levels]
        lines = [
            f"Monte Carlo summary: {level} intervals (t for the mean; {self.method} bootstrap, "
            f"{self.n_bootstrap} resamples, otherwise)",
            "",
        ]
        if self.fields:
            lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for f in self.fields.values():
            half = (f.mean_ci[1] - f.mean_ci[0]) / 2
            row = [f"`{f.name}`", str(f.n), str(f.n_nonfinite), _fmt_pm(f.mean, half)]
            row.append(_fmt_ci(f.std, f.std_ci))
            if with_truth:
                has = f.truth is not None
                row += [_fmt_ci(f.bias, f.bias_ci) if has else "", _fmt(f.rmse)]
            row += [_fmt_ci(f.quantiles[q], f.quantile_cis[q]) for q in self.quantile_levels]
            lines.append("| " + " | ".join(row) + " |")
        if self.counts:
            lines.append("")
        lines += [c.to_markdown() for c in self.counts.values()]
        if self.notes:
            lines.append("")
        lines += [f"- note: {note}" for note in self.notes]
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.to_markdown()


def _flatten(tree, prefix: str = "") -> Iterable[tuple[str, Any]]:
    """(name, leaf) pairs: dict keys joined by ``.``, sequence items by index."""

    def join(key) -> str:
        return f"{prefix}.{key}" if prefix else str(key)

    if isinstance(tree, Mapping):
        for key, value in tree.items():
            yield from _flatten(value, join(key))
    elif isinstance(tree, tuple) and hasattr(tree, "_fields"):  # NamedTuple
        for key, value in zip(tree._fields, tree):
            yield from _flatten(value, join(key))
    elif dataclasses.is_dataclass(tree) and not isinstance(tree, type):
        for f in dataclasses.fields(tree):
            yield from _flatten(getattr(tree, f.name), join(f.name))
    elif isinstance(tree, list | tuple):
        for i, value in enumerate(tree):
            yield from _flatten(value, join(i))
    else:
        yield (prefix or "value"), tree


def _flatten_mapping(tree, prefix: str = "") -> Iterable[tuple[str, Any]]:
    """Like :func:`_flatten` but only dicts nest (a list is one array-valued truth)."""
    for key, value in tree.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            yield from _flatten_mapping(value, name)
        else:
            yield name, value


def _element_name(name: str, index: tuple[int, ...]) -> str:
    return f"{name}[{','.join(map(str, index))}]"


def _field_rng(seed, name: str):
    # one stream per field name: adding or removing a field leaves the others' intervals alone
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng([int(seed), zlib.crc32(name.encode())])


def _nan_ci() -> ConfidenceInterval:
    return ConfidenceInterval(math.nan, math.nan)


def _summarize_field(name, values, truth, levels, confidence, n_bootstrap, method, rng):
    finite = np.isfinite(values)
    x = values[finite].astype(np.float64)
    n = x.size
    n_nonfinite = values.size - n
    nan = math.nan
    out = dict(name=name, n=n, n_nonfinite=n_nonfinite)
    if n < 2:
        warnings.warn(
            f"field {name!r}: {n} finite value(s) among {values.size} realizations; its "
            "std and intervals need at least 2 and are NaN",
            RuntimeWarning,
            stacklevel=3,
        )
        only = float(x[0]) if n == 1 else nan
        out.update(
            mean=only,
            mean_ci=_nan_ci(),
            mean_ci_bootstrap=_nan_ci(),
            std=nan,
            std_ci=_nan_ci(),
            sem=nan,
            quantiles={q: only for q in levels},
            quantile_cis={q: _nan_ci() for q in levels},
            min=only,
            max=only,
        )
        if truth is not None:
            out.update(truth=truth, bias=only - truth, bias_ci=_nan_ci(), rmse=abs(only - truth))
            out["relative_bias"] = (only - truth) / abs(truth) if truth != 0 else nan
        return FieldSummary(**out)

    xs = np.sort(x)
    mean = float(x.mean())
    std = float(x.std(ddof=1))
    sem = std / math.sqrt(n)
    t = float(special.stdtrit(n - 1, 0.5 + confidence / 2))
    mean_ci = ConfidenceInterval(mean - t * sem, mean + t * sem)
    rep_mean, rep_var = _moment_replicates(x, n_bootstrap, rng)

    def ci(reps, estimate, stat):
        return _interval(
            reps, estimate, confidence, method, lambda: _jackknife_acceleration(x, xs, stat, rng)
        )

    quantiles, quantile_cis = {}, {}
    for q in levels:
        quantiles[q] = _sorted_quantile(xs, q)
        reps = _quantile_replicates(xs, q, n_bootstrap, rng)
        quantile_cis[q] = ci(reps, quantiles[q], _Statistic("quantile", q))
    out.update(
        mean=mean,
        mean_ci=mean_ci,
        mean_ci_bootstrap=ci(rep_mean, mean, _Statistic("mean")),
        std=std,
        std_ci=ci(np.sqrt(rep_var), std, _Statistic("std")),
        sem=sem,
        quantiles=quantiles,
        quantile_cis=quantile_cis,
        min=float(xs[0]),
        max=float(xs[-1]),
    )
    if truth is not None:
        bias = mean - truth
        out.update(
            truth=truth,
            bias=bias,
            bias_ci=ConfidenceInterval(mean_ci[0] - truth, mean_ci[1] - truth),
            relative_bias=bias / abs(truth) if truth != 0 else nan,
            rmse=float(np.sqrt(np.mean((x - truth) ** 2))),
        )
    return FieldSummary(**out)


def _unwrap(results):
    """The results pytree of a :class:`MonteCarloResult`, or ``results`` itself."""
    from ._run import MonteCarloResult

    return results.results if isinstance(results, MonteCarloResult) else results


def _select(leaves: dict, fields) -> dict:
    if fields is None:
        return leaves
    wanted = [fields] if isinstance(fields, str) else list(fields)
    chosen = {}
    for f in wanted:
        if not isinstance(f, str):
            raise InputTypeError(f"fields must be field names (str), got {f!r}")
        hit = {k: v for k, v in leaves.items() if k == f or k.startswith(f + ".")}
        if not hit:
            raise InputError(
                f"fields names {f!r}, which is not in results; fields are {list(leaves)}"
            )
        chosen.update(hit)
    return chosen


def _truth_per_element(truth, floats: dict, integers: set, all_names: set) -> dict:
    """Map element name -> truth value from a scalar or a (nested) dict of truths."""
    if truth is None:
        return {}
    if not isinstance(truth, Mapping):
        if len(floats) != 1:
            raise InputError(
                f"truth is a single value but results have {len(floats)} floating fields "
                f"{list(floats)}; pass a dict field -> value"
            )
        truth = {next(iter(floats)): truth}
    elements = {}
    for key, value in _flatten_mapping(truth):
        try:
            value = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputTypeError(f"truth[{key!r}] must be a real number, got {value!r}") from None
        if not np.all(np.isfinite(value)):
            raise InputError(f"truth[{key!r}] must be finite, got {value}")
        if key in floats:
            trailing = floats[key]
            try:
                value = np.broadcast_to(value, trailing)
            except ValueError:
                raise InputError(
                    f"truth[{key!r}] has shape {value.shape}, which does not broadcast to the "
                    f"field's trailing shape {trailing}"
                ) from None
            for index in np.ndindex(trailing):
                elem = _element_name(key, index) if trailing else key
                elements[elem] = float(value[index])
        elif key in integers:
            raise InputError(f"truth names {key!r}, an integer field (it gets counts, no bias)")
        elif key in all_names:
            continue  # a field left out by `fields`, or skipped (too large): nothing to compare
        else:
            if value.ndim:
                raise InputError(f"truth[{key!r}] for an element must be a scalar, got {value}")
            elements[key] = float(value)  # checked against the element names by the caller
    return elements


def summarize(
    results,
    truth=None,
    quantiles=(0.05, 0.5, 0.95),
    confidence: float = 0.95,
    n_bootstrap: int = 1000,
    seed: int | None = 0,
    fields=None,
    method: str = "percentile",
    labels=None,
) -> Summary:
    """Statistics of every field of a Monte Carlo results pytree.

    Parameters
    ----------
    results : pytree (dict, nested dict, list, tuple, dataclass) of arrays, or a MonteCarloResult
        Every leaf has the realizations on its leading axis. Floating leaves of shape ``(n,)``
        become one field; leaves ``(n, *trailing)`` with at most 16 trailing elements become one
        field per element (``"u[0,1]"``); larger ones are skipped with a note. Integer and
        boolean leaves get counts per value. Nested dict keys are joined as ``"a.b"``.
    truth : float or dict, optional
        A value for the single floating field, or a dict (may be nested) of field -> value
        (a scalar, or an array broadcasting to the field's trailing shape; element names such as
        ``"u[1]"`` work too). Names of fields left out by ``fields`` or skipped are ignored;
        names not in ``results`` are an error.
    quantiles : sequence of float in [0, 1], default (0.05, 0.5, 0.95)
    confidence : float in (0, 1), default 0.95
    n_bootstrap : int, default 1000
    seed : int or None, default 0
        Each field's resampling is seeded from ``(seed, field name)``, so results are
        deterministic and a field's intervals do not change when other fields come or go.
    fields : str or sequence of str, optional
        Only these fields (a name also selects the leaves nested below it).
    method : {"percentile", "bca"}, default "percentile"
        Bootstrap interval for the mean, std and quantiles (see :func:`bootstrap_ci`).
    labels : dict, optional
        Names of integer values per field, ``{"status": {2: "max_iter", ...}}``, shown beside
        the counts (the studies of :mod:`jaxhinf.montecarlo` give theirs to
        :meth:`MonteCarloResult.summary`).

    Returns
    -------
    Summary

    Notes
    -----
    NaN and Inf realizations are excluded from every statistic and counted in ``n_nonfinite``.
    A field with fewer than 2 finite values warns (``RuntimeWarning``); its std, standard error
    and intervals are NaN, its mean, extremes and quantiles are its one value (NaN if none).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> gamma = 2.0 + 0.1 * rng.standard_normal(1000)
    >>> gamma[:3] = np.nan  # failed realizations
    >>> results = {"gamma": gamma, "status": np.r_[np.ones(3, int), np.zeros(997, int)]}
    >>> s = summarize(results, truth={"gamma": 2.0}, n_bootstrap=200)
    >>> g = s.fields["gamma"]
    >>> g.n, g.n_nonfinite, round(g.mean, 2), round(g.std, 2), round(g.rmse, 2)
    (997, 3, 2.0, 0.1, 0.1)
    >>> s.counts["status"].counts
    {0: 997, 1: 3}
    >>> print(s.to_markdown().splitlines()[2])
    | field | n | non-finite | mean ± 95% CI | std [CI] | bias [CI] | RMSE | q0.05 [CI] | q0.5 [CI] | q0.95 [CI] |
    """
    confidence = _check_confidence(confidence)
    n_bootstrap = _check_n_bootstrap(n_bootstrap)
    method = _check_method(method)
    if isinstance(quantiles, int | float | np.integer | np.floating):
        quantiles = (quantiles,)
    levels = tuple(_check_level("quantiles", q) for q in quantiles)
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0
    ):
        raise InputTypeError(f"seed must be a non-negative integer or None, got {seed!r}")

    leaves = {}
    for name, leaf in _flatten(_unwrap(results)):
        if name in leaves:
            raise InputError(f"results has two leaves named {name!r}")
        leaves[name] = leaf
    all_names = set(leaves)
    leaves = _select(leaves, fields)

    notes: list[str] = []
    floats: dict[str, tuple[int, ...]] = {}  # name -> trailing shape
    integers: set[str] = set()
    arrays = {}
    for name, leaf in leaves.items():
        arr = np.asarray(leaf)
        trailing = arr.shape[1:]
        if arr.ndim == 0:
            notes.append(f"skipped `{name}`: a scalar, no realization axis")
        elif arr.dtype.kind not in "biuf":
            notes.append(f"skipped `{name}`: dtype {arr.dtype} is not real numbers")
        elif math.prod(trailing) > _MAX_ELEMENTS:
            notes.append(
                f"skipped `{name}`: trailing shape {trailing} has {math.prod(trailing)} elements "
                f"per realization (> {_MAX_ELEMENTS})"
            )
        else:
            arrays[name] = arr
            if arr.dtype.kind == "f":
                floats[name] = trailing
            else:
                integers.add(name)

    truths = _truth_per_element(truth, floats, integers, all_names)
    element_names = {
        (_element_name(name, i) if floats[name] else name)
        for name in floats
        for i in np.ndindex(floats[name])
    }
    unknown = sorted(set(truths) - element_names)
    if unknown:
        raise InputError(
            f"truth names {unknown}, not fields of results; floating fields are "
            f"{sorted(element_names)}"
        )

    summaries: dict[str, FieldSummary] = {}
    counts: dict[str, CountSummary] = {}
    for name, arr in arrays.items():
        for index in np.ndindex(arr.shape[1:]):
            elem = _element_name(name, index) if arr.ndim > 1 else name
            column = arr[(slice(None), *index)]
            if name in integers:
                values, freq = np.unique(column, return_counts=True)
                names = (labels or {}).get(elem) or (labels or {}).get(name) or {}
                counts[elem] = CountSummary(
                    elem, int(column.size), {int(v): int(c) for v, c in zip(values, freq)},
                    {int(k): str(v) for k, v in names.items()},
                )  # fmt: skip
            else:
                summaries[elem] = _summarize_field(
                    elem,
                    column,
                    truths.get(elem),
                    levels,
                    confidence,
                    n_bootstrap,
                    method,
                    _field_rng(seed, elem),
                )
    return Summary(
        fields=summaries,
        counts=counts,
        notes=tuple(notes),
        confidence=confidence,
        n_bootstrap=n_bootstrap,
        method=method,
        quantile_levels=levels,
    )
