"""What a measured record allows: its periods, its excited lines, and whether a peak found
lies inside the band the record measured.

These decide what :func:`jaxhinf.hinf_from_records` fits (the periods it averages, the lines
it models) and what it warns about; they are public so that a user reading a record in
Python can ask the same questions before fitting.
"""

from __future__ import annotations

import numpy as np
from jax.typing import ArrayLike

from .._checks import check_finite, check_positive_int
from .._errors import InputError, ShapeError
from ._periodicity import periodicity_test
from ._sensitivity import model_sensitivity

#: Relative rms difference between periods below which a record counts as periodic: measured
#: periodic inputs repeat to their noise (well below 5 %), a non-periodic one differs by ~140 %.
PERIODIC_RTOL = 0.05

#: False-alarm rate of the periodicity check on a periodic record with independent noise: half
#: for the drift of the period means (line 0), half for changes at the excited lines.
PERIODICITY_ALPHA = 0.01


def detect_periods(u: ArrayLike, min_period: int = 8) -> int:
    """The number of periods ``P`` of records ``u`` (..., n).

    The largest ``P`` dividing ``n`` whose periods of ``n / P >= min_period`` samples agree to
    ``PERIODIC_RTOL`` (5 %) (relative rms over all channels and records); 1 when the record does
    not repeat (or is zero).

    Parameters
    ----------
    u : array_like, shape (..., n)
        Real records, time along the last axis (for an input: what the excitation repeats).
    min_period : int, optional
        The shortest period considered, in samples (default 8).

    Returns
    -------
    n_periods : int
        The number of periods, 1 when the record does not repeat.

    See Also
    --------
    split_periods : the periods as an array.
    periodicity_test : whether the periods agree to their noise (a statistical test).
    detect_lines, band_edge_warning : the lines the record excites, and whether a peak lies
        inside them.
    hinf_from_records : which calls it when ``periods`` is not given.

    Examples
    --------
    >>> import numpy as np
    >>> import jaxhinf as jh
    >>> one = np.random.default_rng(0).standard_normal(100)
    >>> jh.detect_periods(np.tile(one, 20)), jh.detect_periods(one)
    (20, 1)
    """
    u = np.asarray(u)
    if u.ndim < 1 or u.dtype.kind not in "biuf":
        raise ShapeError(f"u must be a real (..., n) record, got dtype {u.dtype} shape {u.shape}")
    min_period = check_positive_int("min_period", min_period)
    u = u.astype(float)
    check_finite("u", u)
    n = u.shape[-1]
    peak = np.max(np.abs(u)) if u.size else 0.0
    if not peak > 0:
        return 1
    u = u / peak  # squares of samples near 1e308 would overflow
    scale = np.sqrt(np.mean(u**2))
    for P in sorted((P for P in range(2, n // min_period + 1) if n % P == 0), reverse=True):
        periods = u.reshape(*u.shape[:-1], P, n // P)
        diff = periods - periods.mean(axis=-2, keepdims=True)
        if np.sqrt(np.mean(diff**2)) < PERIODIC_RTOL * scale:
            return P
    return 1


def detect_lines(U: ArrayLike, threshold_db: float = 60.0) -> np.ndarray:
    """The DFT lines an input excites: within ``threshold_db`` of the strongest of its channel.

    Parameters
    ----------
    U : array_like, shape (..., q, N)
        DFT of the input over one period (every line ``0 .. N - 1``), e.g.
        ``jaxhinf.dft(jaxhinf.split_periods(u, P))``; the leading dimensions (experiments,
        periods) are averaged in power.
    threshold_db : float, optional
        A line counts when its power is within this many decibels (default 60) of the
        strongest line of its channel, in some channel of some experiment (zippered designs
        excite different lines per input).

    Returns
    -------
    lines : numpy.ndarray of int, shape (K,)
        The excited lines ``1 .. (N - 1) // 2`` (DC and Nyquist left out), increasing; empty
        when the input is zero.

    See Also
    --------
    excited_bins : the lines of a band, to design an excitation.
    multisine : an excitation of chosen lines.
    detect_periods, periodicity_test : the periods of the record, and whether they agree.
    band_edge_warning : whether a peak found lies inside the excited lines.

    Examples
    --------
    >>> import jax, numpy as np
    >>> import jaxhinf as jh
    >>> ms = jh.multisine(64, [3, 5, 9], key=jax.random.key(0))
    >>> jh.detect_lines(jh.dft(ms.u)).tolist()
    [3, 5, 9]
    """
    U = np.asarray(U)
    if U.ndim < 2:
        raise ShapeError(f"U must be (..., q, N) spectra, got shape {U.shape}")
    threshold_db = float(threshold_db)
    if not (np.isfinite(threshold_db) and threshold_db > 0):
        raise InputError(f"threshold_db must be a positive number of decibels, got {threshold_db}")
    check_finite("U", U)
    N = U.shape[-1]
    power = np.abs(U[..., 1 : (N - 1) // 2 + 1]) ** 2
    power = power.reshape(-1, *power.shape[-2:])  # (experiments x periods, q, lines)
    peak = power.max(axis=-1, keepdims=True)
    excited = (power > peak * 10 ** (-threshold_db / 10)) & (peak > 0)
    return 1 + np.flatnonzero(excited.any(axis=(0, 1)))


def frequency_and_unit(w, dt):
    """rad/sample -> (value, unit)."""
    return (float(w) / (2 * np.pi * dt), "Hz") if dt is not None else (float(w), "rad/sample")


def band_edge_warning(
    bins: ArrayLike, N: int, k: int, w_peak: float, dt: float | None = None
) -> str | None:
    """A warning when a peak lies at the first or last measured line, or outside them.

    The local models describe the system only where it was excited: a peak found at an edge
    of the band (or beyond it) may be the edge of a larger maximum outside it.

    Parameters
    ----------
    bins : array_like of int, shape (K,)
        The lines modelled, increasing.
    N : int
        Samples per period (line ``b`` is at ``2 pi b / N`` rad/sample).
    k : int
        Index in ``bins`` of the line whose model holds the peak.
    w_peak : float
        Where the peak lies, rad/sample.
    dt : float, optional
        Sample time in seconds (the message then speaks Hz).

    Returns
    -------
    warning : str or None
        The warning, or ``None`` when the peak lies inside the band.

    See Also
    --------
    hinf_from_records : which adds this warning to its result.
    detect_lines : the excited lines, the band this checks against.
    detect_periods, periodicity_test : the record's other checks.

    Examples
    --------
    >>> import numpy as np
    >>> import jaxhinf as jh
    >>> bins = np.arange(5, 41)
    >>> jh.band_edge_warning(bins, 256, 10, 2 * np.pi * 15.3 / 256) is None
    True
    >>> jh.band_edge_warning(bins, 256, 35, 2 * np.pi * 40 / 256, dt=0.001)[:53]
    'the peak at 156.25 Hz lies at the edge of the excited'
    """
    bins = np.asarray(bins)
    if bins.ndim != 1 or bins.size == 0:
        raise ShapeError(f"bins must be a non-empty (K,) array of lines, got shape {bins.shape}")
    N = check_positive_int("N", N)
    if not 0 <= int(k) < bins.size:
        raise InputError(f"k must index bins (0 .. {bins.size - 1}), got {k}")
    w_first, w_last = 2 * np.pi * bins[0] / N, 2 * np.pi * bins[-1] / N
    below = w_peak < w_first * (1 - 1e-9)
    outside = below or w_peak > w_last * (1 + 1e-9)
    if not (outside or int(k) in (0, bins.size - 1)):
        return None
    f, unit = frequency_and_unit(w_peak, dt)
    (f0, _), (f1, _) = frequency_and_unit(w_first, dt), frequency_and_unit(w_last, dt)
    where = ("below the first excited line" if below
             else "above the last excited line" if outside
             else "at the edge of the excited band")  # fmt: skip
    return (f"the peak at {f:.6g} {unit} lies {where} (lines {bins[0]}..{bins[-1]}, "
            f"{f0:.6g} .. {f1:.6g} {unit}): the maximum may lie outside the measured band; "
            "excite a wider band (or model more of the lines measured)")  # fmt: skip


def _channel_names(names, n):
    """One name per channel: the variable names when each gave one channel."""
    if len(names) == n:
        return list(names)
    return [f"{','.join(names)}[{i}]" for i in range(n)]


def periodicity_check(u, y, names_u, names_y, P, drop, N, bins, dt, alpha=None):
    """``(report entry, warnings)``: the drift test of the periods that are averaged.

    Every output and input channel is tested (:func:`periodicity_test`) at line 0 (the period
    mean: a drift) at level ``alpha / 2`` and at the excited lines (the system or the
    excitation changing over the periods) at ``alpha / 2`` (default
    ``PERIODICITY_ALPHA``). Needs three periods.
    """
    alpha = PERIODICITY_ALPHA if alpha is None else alpha
    used = P - drop
    if used < 3:
        why = "one period" if P == 1 else f"{used} steady-state period(s)"
        return {"tested": False, "reason": f"{why}; the test needs at least 3"}, []
    x = np.concatenate([y, u], axis=1)[..., drop * N :]
    chans = [("output", n) for n in _channel_names(names_y, y.shape[1])]
    chans += [("input", n) for n in _channel_names(names_u, u.shape[1])]
    drift = periodicity_test(x, used, lines=(0,), alpha=alpha / 2)
    change = periodicity_test(x, used, lines=tuple(int(b) for b in bins), alpha=alpha / 2)
    means = np.asarray(drift.period_means)  # (E, used, channels)
    unit = "Hz" if dt is not None else "rad/sample"
    p_min = lambda r, c: min(  # noqa: E731  (Bonferroni over the tests of one channel)
        1.0, float(np.min(np.asarray(r.p_values)[..., c, :])) * 2 * r.n_tests
    )
    entry = {
        "tested": True,
        "periods": used,
        "alpha": alpha,
        "degree": drift.degree,
        "periodic": bool(drift.periodic and change.periodic),
        "p_value": min(1.0, 2 * min(float(drift.p_value), float(change.p_value))),
        "drift_p_value": min(1.0, 2 * float(drift.p_value)),
        "change_p_value": min(1.0, 2 * float(change.p_value)),
        "channels": {
            name: {
                "signal": what,
                "period_mean_min": float(means[..., c].min()),
                "period_mean_max": float(means[..., c].max()),
                "drift": float(np.max(np.asarray(drift.drift)[..., c, 0])),
                "noise": float(np.max(np.asarray(drift.noise)[..., c, 0])),
                "drift_p_value": p_min(drift, c),
                "change_p_value": p_min(change, c),
            }
            for c, (what, name) in enumerate(chans)
        },
    }
    warnings = []
    for r, kind in ((drift, "drift"), (change, "change")):
        if bool(r.periodic):
            continue
        pv = np.asarray(r.p_values)
        e, c, j = np.unravel_index(int(np.argmin(pv)), pv.shape)
        what, name = chans[c]
        tr, nz = float(np.asarray(r.drift)[e, c, j]), float(np.asarray(r.noise)[e, c, j])
        p_adj = entry[f"{kind}_p_value"]
        exp = f" of experiment {e + 1}" if u.shape[0] > 1 else ""
        if kind == "drift":
            m = means[e, :, c]
            warnings.append(
                f"the record is not periodic: the period mean of the {what} {name}{exp} drifts "
                f"from {m[0]:.6g} to {m[-1]:.6g} over the {used} periods averaged (range "
                f"{m.min():.6g} .. {m.max():.6g}; trend rms {tr:.3g} against a noise of {nz:.3g} "
                f"per period, p = {p_adj:.2g} < {alpha:g}); the local models assume a periodic "
                "steady state, so the drift leaks into the lines and the estimate may be off: "
                "remove the drift (let the set-up settle, or detrend the record) or measure again"
            )
        else:
            line = r.lines[j]
            f, _ = frequency_and_unit(2 * np.pi * line / N, dt)
            warnings.append(
                f"the record is not periodic: the {what} {name}{exp} at line {line} "
                f"({f:.6g} {unit}) changes from period to period beyond its noise (trend rms "
                f"{tr:.3g} against {nz:.3g} per period, p = {p_adj:.2g} < {alpha:g}): the system "
                "or its excitation is not the same in every period, and the models of the "
                "averaged periods describe neither"
            )
    return entry, warnings


def sensitivity_check(Up, Yp, window, method, orders, w, dt):
    """``(report entry, warnings)``: the spread of the peak over the local-model choices."""
    s = model_sensitivity(Up, Yp, window, frequency=w, method=method, orders=tuple(orders), dt=dt)
    entry = {"tested": True, **s.as_dict()}
    if not bool(s.sensitive):
        return entry, []
    peaks = ", ".join(
        f"{n} {g:.4g}" for n, g, c in zip(s.names, s.estimates, s.counted, strict=True) if c
    )
    fit = ""
    if not bool(s.fits_noise):
        r = np.asarray(s.residual_ratio)
        fit = (
            f"; no model fits the lines at its peak to the {s.reference} (residual variance "
            f"{r.min():.3g} to {r.max():.3g} times it: nonlinear distortion, drift or orders too "
            "low), so all of them count"
        )
    return entry, [
        f"the estimate depends on the choice of local model: the peaks {peaks} spread by "
        f"{float(s.spread):.3g} ({100 * float(s.relative_spread):.0f} % of the estimate), more "
        f"than {s.threshold:g} times the noise-level standard deviation of the peak, "
        f"{float(s.noise_uncertainty):.3g}{fit}; the number is this model's peak, not one the "
        "data fix: widen the excited band, add periods, or compare other methods and orders"
    ]
