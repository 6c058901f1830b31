"""Is a multi-period record periodic? A test for period-to-period drift beyond the noise.

Local models of periodic data (Tacx & Oomen, [TO] Sec. IV) average the periods and assume they
repeat: the steady-state response to a periodic input is periodic, and what differs between
periods is noise. A slow drift (a sensor offset creeping, a temperature change) breaks that: the
DFT lines of consecutive periods then follow a smooth trend over the periods instead of
scattering about their mean. The test here fits a low-degree polynomial in the period index to
every tested DFT line and compares the variation the polynomial explains with the scatter it
leaves, line by line, so that each line's own period-to-period noise is its reference (no
assumption on the noise spectrum across frequency).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from jax.typing import ArrayLike

from .._checks import check_finite, check_positive_int
from .._errors import InputError, ShapeError
from .._result import result

#: A trend is only reported above this fraction of the record's rms (per channel): below it the
#: "drift" is rounding, and the verdict must not depend on it.
DRIFT_FLOOR = 1e-9


@result(static=("alpha", "degree", "lines", "n_tests"))
class PeriodicityResult:
    """Period-to-period drift test of a record (returned by :func:`periodicity_test`).

    Attributes
    ----------
    periodic : numpy.bool
        ``True`` unless some tested line drifts significantly (``p_value < alpha``).
    p_value : numpy.float64
        The smallest per-line p-value times the number of tests (Bonferroni), at most 1.
    statistic : numpy.ndarray, shape (..., channels, L)
        Per line: the F statistic of the polynomial trend over the periods.
    p_values : numpy.ndarray, shape (..., channels, L)
        Per line, unadjusted (1 where the trend is below the rounding floor).
    drift : numpy.ndarray, shape (..., channels, L)
        RMS over the periods of the fitted trend (its constant part removed), in the units of
        the signal: for line 0 the drift of the per-period mean.
    noise : numpy.ndarray, shape (..., channels, L)
        Standard deviation of one period's line about the trend, in the same units.
    period_means : numpy.ndarray, shape (..., P, channels)
        The mean of every period (``P = n_periods``).
    alpha : float
        The false-alarm rate the test is designed for (for the whole record).
    degree : int
        Degree of the polynomial trend.
    lines : tuple of int
        The DFT lines tested (line ``l`` of a period of ``N`` samples is ``l / N`` cycles per
        sample).
    n_tests : int
        Number of lines x channels x records tested.

    See Also
    --------
    periodicity_test : which returns it.
    hinf_from_records : which runs the test and reports it (``report["periodicity"]``).

    Examples
    --------
    >>> import numpy as np
    >>> import jaxhinf as jh
    >>> x = np.tile(np.sin(2 * np.pi * np.arange(64) / 16), 5)      # 5 periods of 64 samples
    >>> x = x + 1e-3 * np.random.default_rng(1).standard_normal(x.size)
    >>> r = jh.periodicity_test(x[None], 5, lines=(0, 4))           # the mean and line 4
    >>> r.p_values.shape, r.period_means.shape, r.n_tests, bool(r.periodic)
    ((1, 2), (5, 1), 2, True)
    """

    _summary = ("periodic", "p_value", "n_tests", "lines")

    periodic: np.ndarray
    p_value: np.ndarray
    statistic: np.ndarray
    p_values: np.ndarray
    drift: np.ndarray
    noise: np.ndarray
    period_means: np.ndarray
    alpha: float
    degree: int
    lines: tuple
    n_tests: int


def periodicity_test(
    x: ArrayLike,
    n_periods: int,
    *,
    lines: Sequence[int] = (0,),
    degree: int = 2,
    alpha: float = 0.01,
) -> PeriodicityResult:
    """Test a record of ``P`` periods for period-to-period drift beyond its noise.

    Every period is transformed (DFT, ``1/sqrt(N)`` scaling); at each tested line the values of
    the ``P`` periods are fitted by a polynomial of degree ``d`` in the period index. Under the
    null hypothesis (a periodic signal plus noise that is independent from period to period,
    Gaussian at the line) the ratio

    ``F = (trend sum of squares / (c d)) / (residual sum of squares / (c (P - d - 1)))``

    is ``F(c d, c (P - d - 1))``-distributed, ``c = 2`` for a complex line and ``1`` for the
    real lines 0 and ``N / 2``. A drift concentrates in the lowest lines (line 0 is the
    per-period mean); a change of the system over time shows at the excited lines. The record
    is declared non-periodic when the smallest p-value, times the number of lines and channels
    tested (Bonferroni), is below ``alpha``: the false-alarm rate on periodic records with such
    noise is at most ``alpha`` (1 % by default). A trend whose rms is below ``1e-9`` of the
    channel's rms is never significant, so rounding errors cannot raise the alarm.

    Parameters
    ----------
    x : array_like, shape (..., channels, P * N)
        The records, real (time along the last axis).
    n_periods : int
        ``P >= 3``: the number of periods in the record. Leave out a transient period first
        (a transient decays over the first periods and is a trend too).
    lines : sequence of int, optional
        DFT lines ``0 .. N // 2`` of one period to test (default: line 0, the per-period mean).
    degree : int, optional
        Degree ``d`` of the trend (default 2: linear and quadratic drift); lowered to
        ``P - 2`` when there are fewer periods.
    alpha : float, optional
        False-alarm rate of the whole test, ``0 < alpha < 1`` (default 0.01).

    Returns
    -------
    result : PeriodicityResult
        The verdict ``periodic`` and its Bonferroni ``p_value``, and per line the F statistic,
        p-value, drift and noise (in the signal's units), and every period's mean.

    See Also
    --------
    PeriodicityResult : what it returns.
    detect_periods : the number of periods, when it is not known.
    detect_lines, band_edge_warning : the record's other checks: the lines it excites, and
        whether a peak lies inside them.
    hinf_from_records : which runs this test on every channel before trusting the estimate.

    Examples
    --------
    >>> import numpy as np
    >>> import jaxhinf as jh
    >>> rng = np.random.default_rng(0)
    >>> period = rng.standard_normal(200)
    >>> x = np.tile(period, 10) + 0.01 * rng.standard_normal(2000)
    >>> bool(jh.periodicity_test(x[None], 10).periodic)
    True
    >>> drifting = x + 0.005 * np.arange(2000) / 2000        # a creep of half the noise
    >>> r = jh.periodicity_test(drifting[None], 10)           # ... and 7 times its mean's
    >>> bool(r.periodic), round(float(r.p_value), 4)
    (False, 0.0022)
    """
    x = np.asarray(x)
    if x.ndim < 2:
        raise ShapeError(f"x must have shape (..., channels, n_periods * N), got {x.shape}")
    if not np.issubdtype(x.dtype, np.floating) and not np.issubdtype(x.dtype, np.integer):
        raise InputError(f"x must be a real array, got dtype {x.dtype}")
    x = x.astype(float)
    check_finite("x", x)
    P = check_positive_int("n_periods", n_periods)
    if P < 3:
        raise InputError(
            f"n_periods must be >= 3 to separate a drift from the noise, got {n_periods}"
        )
    if x.shape[-1] % P:
        raise ShapeError(
            f"the record length {x.shape[-1]} of x is not a multiple of n_periods = {P}"
        )
    d = min(check_positive_int("degree", degree), P - 2)
    if not 0 < alpha < 1:
        raise InputError(f"alpha must lie strictly between 0 and 1, got {alpha!r}")
    N = x.shape[-1] // P
    ls = np.atleast_1d(np.asarray(lines))
    if ls.ndim != 1 or ls.size == 0 or not np.issubdtype(ls.dtype, np.integer):
        raise ShapeError(f"lines must be a non-empty sequence of integers, got {lines!r}")
    if ls.min() < 0 or ls.max() > N // 2:
        raise InputError(
            f"lines must lie in 0 .. {N // 2} (N // 2 for periods of N = {N} samples), got "
            f"{ls.min()} .. {ls.max()}"
        )

    periods = x.reshape(*x.shape[:-1], P, N)  # (..., c, P, N)
    X = np.fft.fft(periods, axis=-1)[..., ls] / np.sqrt(N)  # (..., c, P, L)
    t = (np.arange(P) - (P - 1) / 2) / P
    Q, _ = np.linalg.qr(np.vander(t, d + 1, increasing=True))  # (P, d + 1) orthonormal
    coef = np.einsum("pj,...pl->...jl", Q, X)
    resid = X - np.einsum("pj,...jl->...pl", Q, coef)
    trend_ss = np.sum(np.abs(coef[..., 1:, :]) ** 2, axis=-2)  # (..., c, L)
    resid_ss = np.sum(np.abs(resid) ** 2, axis=-2)
    real = (ls == 0) | (2 * ls == N)
    c = np.where(real, 1, 2)
    dof1, dof2 = c * d, c * (P - d - 1)
    rms = np.sqrt(np.mean(x**2, axis=-1))[..., None]  # (..., c, 1)
    drift = np.sqrt(trend_ss / P / N)
    noise = np.sqrt(resid_ss / (P - d - 1) / N)
    visible = drift > DRIFT_FLOOR * rms
    with np.errstate(divide="ignore", invalid="ignore"):
        F = np.where(resid_ss > 0, (trend_ss / dof1) / (resid_ss / dof2), np.inf)
    F = np.where(visible, F, 0.0)
    from scipy.special import fdtrc  # the F survival function; scipy.stats costs 0.5 s to import

    p = np.where(visible, fdtrc(dof1, dof2, np.where(np.isfinite(F), F, 0.0)), 1.0)
    p = np.where(np.isinf(F), 0.0, p)
    n_tests = int(p.size)
    p_value = min(1.0, float(p.min()) * n_tests)
    return PeriodicityResult(
        periodic=np.bool_(p_value >= alpha), p_value=np.float64(p_value), statistic=F,
        p_values=p, drift=drift, noise=noise,
        period_means=np.moveaxis(periods.mean(axis=-1), -1, -2), alpha=float(alpha),
        degree=int(d), lines=tuple(int(v) for v in ls), n_tests=n_tests,
    )  # fmt: skip
