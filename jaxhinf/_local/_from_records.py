"""The H-infinity norm from measured input/output records, with what the number rests on.

:func:`hinf_from_records` is the whole data path of Tacx & Oomen ([TO] Sec. IV) on raw records,
as ``jaxhinf estimate`` runs it: the periods found and averaged in the frequency domain, the
excited lines found, local rational [TO (8)-(13)] or polynomial models at every line, the
inter-grid peak [TO (5)] of those models next to the at-grid peak and the measured ETFE, and the
checks that say whether the number can be trusted: the record periodic (no drift beyond the
noise, :func:`periodicity_test`), the peak inside the measured band
(:func:`band_edge_warning`), and the peak independent of the local-model choice
(:func:`model_sensitivity`). Each failed check is a warning sentence in the result.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence

import numpy as np
from jax.typing import ArrayLike

from .._checks import check_choice, check_positive_int
from .._errors import InputError, NonFiniteError, ShapeError
from .._result import result
from .._signals import dft, split_periods
from ._fit import lpm, lrm
from ._frf import etfe
from ._global import LocalHinfResult, hinf_from_local_models
from ._models import LocalModels
from ._record_checks import (
    band_edge_warning,
    detect_lines,
    detect_periods,
    frequency_and_unit,
    periodicity_check,
    sensitivity_check,
)


@result(static=("warnings", "report"))
class RecordsEstimate:
    """The H-infinity norm of measured records (returned by :func:`hinf_from_records`).

    Attributes
    ----------
    gamma : float
        The inter-grid estimate: the peak [TO (5)] of the local models between the lines (for
        ``peak="lmi"`` a certified upper bound of the models' peak).
    frequency : float
        Where, rad/sample.
    frequency_hz : float or None
        Where, in Hz (``None`` without a sample time).
    gamma_at_grid : float
        The at-grid estimate: the largest ``sigma_max`` of the local models at the lines.
    certified : bool
        Whether ``gamma`` carries a verified KYP certificate (``peak="lmi"``). It certifies
        the local models' peak, not the system's norm, which also rests on the models.
    periodic : bool or None
        The periodicity test's verdict (``None`` when not tested: fewer than 3 periods).
    model_dependent : bool or None
        Whether the peak spreads over the local-model choices beyond its noise (``None`` when
        not checked).
    warnings : tuple of str
        One sentence per failed check: what could make ``gamma`` wrong, and what to do.
    models : LocalModels
        The local models fitted.
    local : LocalHinfResult
        The global estimate of ``models`` (per-model peaks, statuses, certificates).
    report : dict
        Everything above and the choices made (periods, lines, orders, the checks' figures,
        timings) as JSON-ready values: what ``jaxhinf estimate --json`` writes, less the file.
    time : float
        Wall-clock seconds.

    See Also
    --------
    hinf_from_records : which returns it (its example prints one).
    LocalHinfResult : the estimate of the models alone.
    read_io_data, IOData : the records of a ``.npz``, ``.mat`` or ``.csv`` file.

    Examples
    --------
    >>> import dataclasses
    >>> import jaxhinf as jh
    >>> [f.name for f in dataclasses.fields(jh.RecordsEstimate)][:6]
    ['gamma', 'frequency', 'frequency_hz', 'gamma_at_grid', 'certified', 'periodic']
    """

    _summary = ("gamma", "frequency", "certified", "periodic", "model_dependent", "warnings")

    gamma: float
    frequency: float
    frequency_hz: float | None
    gamma_at_grid: float
    certified: bool
    periodic: bool | None
    model_dependent: bool | None
    warnings: tuple
    models: LocalModels
    local: LocalHinfResult
    report: dict
    time: float

    def as_dict(self) -> dict:
        """The report: JSON-ready values (a copy)."""
        return copy.deepcopy(self.report)


def _records(name, x):
    """``x`` as float (E, channels, n): (n,), (channels, n) or (E, channels, n)."""
    x = np.asarray(x)
    if x.dtype.kind not in "biuf":
        raise InputError(f"{name} must be real numbers, got dtype {x.dtype}")
    if x.ndim not in (1, 2, 3) or x.shape[-1] == 0:
        raise ShapeError(
            f"{name} must be (n,), (channels, n) or (n_experiments, channels, n), got {x.shape}"
        )
    x = x.astype(float).reshape((1,) * (3 - x.ndim) + x.shape)
    if not np.all(np.isfinite(x)):
        raise NonFiniteError(f"{name} has non-finite samples (nan or inf)")
    return x


def _orders(method, orders):
    if method == "lrm":
        orders = (2, 2, 2) if orders is None else tuple(int(o) for o in np.atleast_1d(orders))
        if len(orders) != 3:
            raise InputError(
                f"orders= for lrm takes (numerator, denominator, transient) such as (2, 2, 2), "
                f"got {orders}"
            )
        return orders
    orders = (2,) if orders is None else tuple(int(o) for o in np.atleast_1d(orders))
    if len(orders) not in (1, 2):
        raise InputError(
            f"orders= for lpm takes order or (order, transient) such as 2 or (2, 1), got {orders}"
        )
    return orders if len(orders) == 2 else (orders[0], orders[0])


def _names(names, default):
    if names is None:
        return (default,)
    names = (names,) if isinstance(names, str) else tuple(str(s) for s in names)
    return names if names else (default,)


def _measured_at_grid(U, Y, w, dt):
    """The ETFE's (averaged ``Y U^-1``) peak at the lines, or ``None`` when the experiments do
    not determine it (fewer experiments than inputs, singular)."""
    try:
        G = np.asarray(etfe(U, Y).frf)
    except InputError:
        return None
    s = np.linalg.svd(G, compute_uv=False)[..., 0]
    k = int(np.argmax(s))
    return {
        "gamma": float(s[k]),
        "dB": _db(s[k]),
        "frequency": frequency_and_unit(w[k], dt)[0],
        "frequency_rad_per_sample": float(w[k]),
        "what": "sigma_max of the ETFE (averaged Y U^-1) at the lines: the measured FRF",
    }


def _db(g):
    return float(20 * np.log10(g)) if g > 0 else float("-inf")


def _lines(bins, top, N):
    bins = np.asarray(bins)
    if bins.ndim != 1 or bins.size == 0 or bins.dtype.kind not in "iu":
        raise InputError(f"bins= must be a non-empty sequence of integer DFT lines, got {bins!r}")
    if np.any(np.diff(bins) <= 0) or bins[0] < 1:
        raise InputError(f"bins= must be increasing lines from 1 up, got {bins[0]}..{bins[-1]}")
    if bins[-1] > top:
        raise InputError(
            f"bins= {bins[0]}:{bins[-1]} goes past the last line below Nyquist, {top}, of a period "
            f"of N = {N} samples"
        )
    return bins


def _report(est, models, bins, choices, measured, periodicity, sens, warnings, times):
    """The JSON-ready report: the choices made, the three estimates, the checks."""
    k = int(est.bin)
    dt = choices["dt"]
    gamma, gamma_grid = float(est.gamma), float(est.gamma_at_grid)
    return {
        **choices,
        "frequency_unit": "Hz" if dt is not None else "rad/sample",
        "at_grid": {
            "gamma": gamma_grid,
            "dB": _db(gamma_grid),
            "frequency": frequency_and_unit(est.frequency_at_grid, dt)[0],
            "frequency_rad_per_sample": float(est.frequency_at_grid),
            "what": "sigma_max of the local models at the lines: the models' value, not the "
            "measured FRF",
        },
        "measured_at_grid": measured,
        "inter_grid": {
            "gamma": gamma,
            "gamma_lower": float(est.gamma_lower),
            "dB": _db(gamma),
            "frequency": frequency_and_unit(est.frequency, dt)[0],
            "frequency_rad_per_sample": float(est.frequency),
            "line": int(bins[k]),
            "what": "the peak (5) of the local models between the lines",
        },
        "certified": bool(est.certified[k]),
        "certifies": "an upper bound on the local models' peak (5), by KYP LMIs; not on the "
        "system's H-infinity norm, which also depends on the models being right",
        "status": str(est.status_name[k]),
        "n_certified": int(est.n_certified),
        "periodicity": periodicity,
        "model_sensitivity": sens,
        "warnings": list(warnings),
        "time_s": times,
    }


def hinf_from_records(
    u: ArrayLike,
    y: ArrayLike,
    *,
    dt: float | None = None,
    periods: int | None = None,
    keep_transient: bool = False,
    bins: Sequence[int] | ArrayLike | None = None,
    threshold_db: float = 60.0,
    method: str = "lrm",
    window: int = 8,
    orders: int | Sequence[int] | None = None,
    peak: str = "fast",
    sensitivity: bool = True,
    input_names: str | Sequence[str] | None = None,
    output_names: str | Sequence[str] | None = None,
) -> RecordsEstimate:
    """The H-infinity norm of a system from measured input/output records, with its checks.

    What ``jaxhinf estimate`` computes, on arrays: the records cut into periods and averaged
    in the frequency domain, local models [TO (8)-(13)] [1]_ at the excited lines, the
    inter-grid peak [TO (5)] between the lines, the at-grid peak and the measured ETFE at them, and
    three checks, each a warning sentence when it fails: the record periodic
    (:func:`periodicity_test`, level 0.01), the peak inside the measured
    band (:func:`band_edge_warning`), the peak independent of the local-model choice
    (:func:`model_sensitivity`).

    Parameters
    ----------
    u, y : array_like
        Input and output records, ``(n,)``, ``(channels, n)`` or ``(n_experiments, channels,
        n)``, recorded together (the same experiments and samples).
    dt : float, optional
        Sample time in seconds (frequencies then also in Hz).
    periods : int, optional
        Periods ``P`` of the periodic excitation in each record; detected from ``u`` when
        ``None`` (:func:`detect_periods`).
    keep_transient : bool, optional
        Average all ``P`` periods (default False: the first is dropped as a transient, for
        ``P > 1``).
    bins : sequence of int, optional
        The DFT lines of a period to model (increasing, ``1 .. (N - 1) // 2``); by default
        the lines ``u`` excites (:func:`detect_lines` with ``threshold_db``).
    threshold_db : float, optional
        Detection threshold of the excited lines, in decibels (default 60).
    method : {"lrm", "lpm"}, optional
        Local rational (:func:`lrm`, default) or polynomial (:func:`lpm`) models.
    window : int, optional
        Half-width ``N_W``: ``2 N_W + 1`` lines per local model (default 8).
    orders : int or sequence of int, optional
        ``lrm``: ``(numerator, denominator, transient)``, default ``(2, 2, 2)``; ``lpm``:
        ``order`` or ``(order, transient)``, default 2.
    peak : {"fast", "grid", "lmi"}, optional
        How the peak between the lines is found (:func:`hinf_from_local_models`; default
        ``"fast"``); ``"lmi"`` certifies it by KYP LMIs.
    sensitivity : bool, optional
        Run the model-sensitivity check (default True; refits of the alternative models: their
        compilation is most of a first run's time); when False the result says it was not
        checked.
    input_names, output_names : str or sequence of str, optional
        Names of the channels for the report and the warnings (default ``u``, ``y``).

    Returns
    -------
    estimate : RecordsEstimate
        ``gamma``, where (rad/sample, and Hz with ``dt``), the at-grid value, the certificate,
        the checks' verdicts and their ``warnings``, the models, and the JSON-ready ``report``.

    Raises
    ------
    InputError
        Records that are not real and finite or of different lengths, ``periods`` not
        dividing them, a period shorter than 8 samples, no excited line, ``bins`` outside the
        band, a ``window`` wider than the lines, ``orders`` of the wrong length, models that
        cannot be fitted (too few degrees of freedom). Each names the argument.

    See Also
    --------
    read_io_data, IOData : the records of a ``.npz``, ``.mat`` or ``.csv`` file.
    RecordsEstimate : what it returns.
    hinf_from_local_models : the estimate of local models already fitted.
    periodicity_test, model_sensitivity, band_edge_warning : its checks, one by one.
    hinf_norm, power_iteration : the model-based truth; the time-domain data-driven estimate.

    References
    ----------
    .. [1] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of
       local parametric models." Sec. IV, (5)-(13).

    Examples
    --------
    >>> import jax, numpy as np
    >>> import jaxhinf as jh
    >>> sys = jh.StateSpace([[1.6, -0.9], [1.0, 0.0]], [[1.0], [0.0]], [[0.1, 0.05]], [[0.0]],
    ...                     dt=0.001)  # a resonance: 2.6926 at 89.91 Hz (jh.hinf_norm)
    >>> ms = jh.multisine(256, np.arange(1, 128), n_periods=6, key=jax.random.key(0))
    >>> y = jh.simulate(sys, ms.u) + 1e-4 * jax.random.normal(jax.random.key(1), ms.u.shape)
    >>> est = jh.hinf_from_records(ms.u, y, dt=0.001, sensitivity=False)
    >>> est.report["n_periods"], round(est.gamma, 4), round(est.frequency_hz, 2)
    (6, 2.6926, 89.91)
    >>> est.periodic, est.model_dependent, est.warnings  # periodic; sensitivity not checked
    (True, None, ())
    """
    start = time.perf_counter()
    u, y = _records("u", u), _records("y", y)
    if u.shape[0] != y.shape[0] or u.shape[-1] != y.shape[-1]:
        raise ShapeError(
            f"u has {u.shape[0]} experiment(s) of {u.shape[-1]} samples but y has {y.shape[0]} "
            f"of {y.shape[-1]}; input and output must be recorded together"
        )
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise InputError(f"dt= must be a positive number of seconds, got {dt!r}")
    method = check_choice("method", method, ("lrm", "lpm"))
    peak = check_choice("peak", peak, ("fast", "grid", "lmi"))
    window = check_positive_int("window", window)
    orders = _orders(method, orders)
    names_u, names_y = _names(input_names, "u"), _names(output_names, "y")
    E, q, n_total = u.shape
    P, periods_source = periods, "given"
    if P is None:
        P, periods_source = detect_periods(u), "detected from the input"
    P = check_positive_int("periods", P)
    if n_total % P:
        raise InputError(
            f"periods={P} does not divide the record length {n_total}; the records must hold a "
            "whole number of periods"
        )
    N = n_total // P
    if N < 8:
        raise InputError(f"a period of {N} samples is too short (need at least 8)")
    drop = 1 if P > 1 and not keep_transient else 0
    # (E, P, channels, N): average the steady-state periods in the frequency domain
    U = np.asarray(dft(split_periods(u, P)))[:, drop:]
    Y = np.asarray(dft(split_periods(y, P)))[:, drop:]
    for what, X, x in (("input", U, u), ("output", Y, y)):
        if not np.all(np.isfinite(X)):  # finite samples whose spectrum overflows float64
            raise InputError(
                f"the {what} spectrum overflows (the largest |sample| is "
                f"{np.max(np.abs(x)):.3g}); rescale the records"
            )
    top = (N - 1) // 2
    if bins is not None:
        bins, source = _lines(bins, top, N), "given"
    else:
        bins, source = detect_lines(U, threshold_db), "detected from the input spectrum"
        if bins.size == 0:
            raise InputError(f"the input {','.join(names_u)} is zero: no excited line")
    Up, Yp = U[..., bins], Y[..., bins]  # (E, periods, channels, K)
    U, Y = Up.mean(axis=1), Yp.mean(axis=1)  # (E, channels, K)
    K = bins.size
    if 2 * window + 1 > K:
        raise InputError(
            f"window={window} needs 2 N_W + 1 = {2 * window + 1} lines per local model but the "
            f"data have {K} line(s) ({bins[0]}..{bins[-1]}); lower window"
        )
    w = 2 * np.pi * bins / N
    t_fit = time.perf_counter()
    try:
        if method == "lrm":
            models = lrm(U, Y, window, orders, frequency=w, dt=dt)
        else:
            models = lpm(U, Y, window, orders[0], transient_order=orders[1], frequency=w, dt=dt)
    except InputError as err:
        raise InputError(f"the local {method} models cannot be fitted: {err}") from err
    t_peak = time.perf_counter()
    est = hinf_from_local_models(models, method=peak)
    t_checks = time.perf_counter()
    periodicity, warn_p = periodicity_check(u, y, names_u, names_y, P, drop, N, bins, dt)
    if sensitivity:
        sens, warn_s = sensitivity_check(Up, Yp, window, method, orders, w, dt)
    else:
        sens, warn_s = {"tested": False, "reason": "not asked for (sensitivity=False)"}, []
    measured = _measured_at_grid(U, Y, w, dt)
    end = time.perf_counter()

    k = int(est.bin)
    edge = band_edge_warning(bins, N, k, float(est.frequency), dt)
    warnings = tuple(([edge] if edge else []) + warn_p + warn_s)
    report = _report(
        est, models, bins, dict(input=list(names_u), output=list(names_y), n_inputs=q,
        n_outputs=y.shape[1], n_experiments=E, samples=n_total, N=N, n_periods=P,
        periods_source=periods_source, periods_used=P - drop, transient_discarded=bool(drop),
        dt=dt, bins=bins.tolist(), bins_source=source, method=method, orders=list(orders),
        window=window, dof=int(models.dof), peak_method=peak),
        measured, periodicity, sens, warnings,
        {"prepare": t_fit - start, "fit": t_peak - t_fit, "peak": t_checks - t_peak,
         "checks": end - t_checks, "total": end - start},
    )  # fmt: skip
    gamma, gamma_grid = report["inter_grid"]["gamma"], report["at_grid"]["gamma"]
    return RecordsEstimate(
        gamma=gamma,
        frequency=float(est.frequency),
        frequency_hz=None if dt is None else float(est.frequency) / (2 * np.pi * dt),
        gamma_at_grid=gamma_grid,
        certified=bool(est.certified[k]),
        periodic=periodicity["periodic"] if periodicity["tested"] else None,
        model_dependent=bool(sens["sensitive"]) if sens["tested"] else None,
        warnings=warnings,
        models=models,
        local=est,
        report=report,
        time=end - start,
    )
