"""``jaxhinf estimate``: the H-infinity norm from measured input/output records.

Local rational (or polynomial) models at every excited DFT line (Tacx & Oomen, Sec. IV), then
the inter-grid peak (5) of those models over their validity ranges, next to the traditional
at-grid peak (the models' value at the lines) and the measured ETFE at the lines. What the
number rests on is checked and said: whether the record is periodic (no period-to-period drift
beyond the noise, :func:`jaxhinf.periodicity_test`) and how much the peak depends on the choice
of local model (:func:`jaxhinf.model_sensitivity`); either failing is a warning.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from .._errors import InputError
from ._argtypes import int_list, line_range, positive_float, positive_int
from ._data_io import FORMATS, DataError, load_io_data


def add_estimate(subparsers):
    """``jaxhinf estimate --data FILE [options]``."""
    p = subparsers.add_parser(
        "estimate",
        help="H-infinity norm from measured input/output data (local models)",
        description="Estimate the H-infinity norm of a system from measured input/output "
        "records: local rational (lrm) or polynomial (lpm) models at every excited DFT line "
        "(Tacx & Oomen), then the peak of the models between the lines (the inter-grid "
        "estimate) next to the peak at the lines (the at-grid estimate). Data: "
        f"{', '.join(FORMATS)} files; a variable is one record (N,), (channels, N), "
        "(N, channels) or (n_experiments, channels, N); csv files have a header row of "
        "column names, one signal per column.",
    )
    g = p.add_argument_group("data")
    g.add_argument("--data", required=True, metavar="FILE", help="the .npz, .mat or .csv file")
    g.add_argument(
        "--input",
        metavar="NAMES",
        help="variable(s) holding the input, comma-separated for several (default: u)",
    )
    g.add_argument(
        "--output",
        metavar="NAMES",
        help="variable(s) holding the output, comma-separated for several (default: y)",
    )
    g.add_argument(
        "--dt",
        type=positive_float,
        metavar="SECONDS",
        help="sample time (default: variable dt or Ts, or 1/fs, of the file; without any, "
        "frequencies are in rad/sample)",
    )
    g.add_argument(
        "--periods",
        type=positive_int,
        metavar="P",
        help="the records hold P periods of a periodic excitation; the periods are averaged "
        "(default: detected from the input, the most periods into which it splits into equal "
        "parts; 1 when it does not repeat)",
    )
    g.add_argument(
        "--keep-transient",
        action="store_true",
        help="average all P periods (default: discard the first one as a transient)",
    )
    g.add_argument(
        "--bins",
        type=line_range,
        metavar="FIRST:LAST",
        help="use the DFT lines FIRST..LAST (both included) of a period (default: the lines "
        "the input excites, detected from its spectrum)",
    )
    g.add_argument(
        "--threshold",
        type=positive_float,
        default=60.0,
        metavar="DB",
        help="detection: a line is excited when its input power is within DB decibels of the "
        "strongest line of its channel (default 60)",
    )
    g = p.add_argument_group("local models")
    g.add_argument(
        "--method",
        choices=("lrm", "lpm"),
        default="lrm",
        help="local rational (default) or polynomial models",
    )
    g.add_argument(
        "--window",
        type=positive_int,
        default=8,
        metavar="N_W",
        help="half-width of the local window: 2 N_W + 1 lines per model (default 8)",
    )
    g.add_argument(
        "--orders",
        type=int_list,
        metavar="ORDERS",
        help="lrm: numerator,denominator,transient (default 2,2,2); lpm: order[,transient] "
        "(default 2)",
    )
    g = p.add_argument_group("peak and output")
    g.add_argument(
        "--peak",
        choices=("fast", "grid", "lmi"),
        default="fast",
        help="the peak between the lines: level sets (fast, default), a sub-grid (grid), or "
        "level sets certified by verified KYP LMIs (lmi)",
    )
    g.add_argument(
        "--no-sensitivity",
        action="store_true",
        help="skip the model-sensitivity check (the refits of the alternative local models: "
        "transient term off, orders one lower and higher, the other family), which costs "
        "their compilation on a first run; the report then says it was not checked",
    )
    g.add_argument("--json", metavar="OUT", help="also write the report as JSON to OUT")
    g.add_argument(
        "--plot",
        metavar="OUT",
        help="save a figure (png, pdf, svg): sigma_max at the lines, the local models over "
        "their validity ranges, the peaks",
    )
    g.add_argument("--quiet", action="store_true", help="print nothing (errors still go to stderr)")
    return p


def _orders(method, orders):
    if method == "lrm":
        orders = (2, 2, 2) if orders is None else orders
        if len(orders) != 3:
            raise DataError(
                f"--orders for lrm takes numerator,denominator,transient such as 2,2,2, got "
                f"{','.join(map(str, orders))}"
            )
        return orders
    orders = (2,) if orders is None else orders
    if len(orders) not in (1, 2):
        raise DataError(
            f"--orders for lpm takes order[,transient] such as 2 or 2,1, got "
            f"{','.join(map(str, orders))}"
        )
    return orders if len(orders) == 2 else (orders[0], orders[0])


def _detect_bins(U, threshold_db):
    """Lines whose power is within ``threshold_db`` of the strongest of their input channel.

    ``U`` is ``(n_experiments, n_periods, q, N)``; a line counts when any channel of any
    experiment excites it (zippered designs excite different lines per input).
    """
    N = U.shape[-1]
    power = np.mean(np.abs(U[..., 1 : (N - 1) // 2 + 1]) ** 2, axis=1)  # (E, q, lines)
    peak = power.max(axis=-1, keepdims=True)
    excited = (power > peak * 10 ** (-threshold_db / 10)) & (peak > 0)
    return 1 + np.flatnonzero(excited.any(axis=(0, 1)))


#: relative rms difference between periods below which an input counts as periodic: measured
#: periodic inputs repeat to their noise (well below 5 %), a non-periodic one differs by ~140 %
PERIODIC_RTOL = 0.05


def detect_periods(u, min_period: int = 8) -> int:
    """The number of periods ``P`` of records ``u`` (..., n): the largest ``P`` dividing ``n``
    whose periods of ``n / P >= min_period`` samples agree to :data:`PERIODIC_RTOL` (relative
    rms); 1 when the record does not repeat.

    Examples
    --------
    >>> import numpy as np
    >>> from jaxhinf._cli._estimate import detect_periods
    >>> one = np.random.default_rng(0).standard_normal(100)
    >>> detect_periods(np.tile(one, 20)), detect_periods(one)
    (20, 1)
    """
    u = np.asarray(u, float)
    n = u.shape[-1]
    peak = np.max(np.abs(u)) if u.size else 0.0
    if not np.isfinite(peak) or not peak > 0:
        return 1
    u = u / peak  # squares of samples near 1e308 would overflow
    scale = np.sqrt(np.mean(u**2))
    if not scale > 0:
        return 1
    for P in sorted((P for P in range(2, n // min_period + 1) if n % P == 0), reverse=True):
        periods = u.reshape(*u.shape[:-1], P, n // P)
        diff = periods - periods.mean(axis=-2, keepdims=True)
        if np.sqrt(np.mean(diff**2)) < PERIODIC_RTOL * scale:
            return P
    return 1


def band_edge_warning(bins, N, k: int, w_peak: float, dt) -> str | None:
    """A warning when the peak found sits at the first or last excited line, or outside the
    excited band: the maximum may then lie outside the measured band (the models only describe
    the system where it was excited)."""
    w_first, w_last = 2 * np.pi * bins[0] / N, 2 * np.pi * bins[-1] / N
    outside = w_peak < w_first * (1 - 1e-9) or w_peak > w_last * (1 + 1e-9)
    if not (outside or k in (0, len(bins) - 1)):
        return None
    f, unit = _freq(w_peak, dt)
    (f0, _), (f1, _) = _freq(w_first, dt), _freq(w_last, dt)
    where = ("below the first excited line" if w_peak < w_first * (1 - 1e-9)
             else "above the last excited line" if outside
             else "at the edge of the excited band")  # fmt: skip
    return (f"the peak at {f:.6g} {unit} lies {where} (lines {bins[0]}..{bins[-1]}, "
            f"{f0:.6g} .. {f1:.6g} {unit}): the maximum may lie outside the measured band; "
            "excite a wider band (--bins or a new measurement)")  # fmt: skip


#: False-alarm rate of the periodicity check on a periodic record with independent noise: half
#: for the drift of the period means (line 0), half for changes at the excited lines.
PERIODICITY_ALPHA = 0.01


def _channel_names(names, n):
    """One name per channel: the variable names when each gave one channel."""
    if len(names) == n:
        return list(names)
    return [f"{','.join(names)}[{i}]" for i in range(n)]


def check_periodicity(d, P, drop, N, bins, alpha=PERIODICITY_ALPHA):
    """``(report entry, warnings)``: the drift test of the periods that are averaged.

    Every output and input channel is tested (:func:`jaxhinf.periodicity_test`) at line 0 (the
    period mean: a drift) at level ``alpha / 2`` and at the excited lines (the system or the
    excitation changing over the periods) at ``alpha / 2``. Needs three periods.
    """
    import jaxhinf as jh

    used = P - drop
    if used < 3:
        why = "one period" if P == 1 else f"{used} steady-state period(s)"
        return {"tested": False, "reason": f"{why}; the test needs at least 3"}, []
    x = np.concatenate([d.y, d.u], axis=1)[..., drop * N :]
    chans = [("output", n) for n in _channel_names(d.output, d.y.shape[1])]
    chans += [("input", n) for n in _channel_names(d.input, d.u.shape[1])]
    drift = jh.periodicity_test(x, used, lines=(0,), alpha=alpha / 2)
    change = jh.periodicity_test(x, used, lines=tuple(int(b) for b in bins), alpha=alpha / 2)
    means = np.asarray(drift.period_means)  # (E, used, channels)
    unit = "Hz" if d.dt is not None else "rad/sample"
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
                "drift_p_value": min(
                    1.0, float(np.min(np.asarray(drift.p_values)[..., c, :])) * 2 * drift.n_tests
                ),
                "change_p_value": min(
                    1.0, float(np.min(np.asarray(change.p_values)[..., c, :])) * 2 * change.n_tests
                ),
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
        exp = f" of experiment {e + 1}" if d.u.shape[0] > 1 else ""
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
            f, _ = _freq(2 * np.pi * line / N, d.dt)
            warnings.append(
                f"the record is not periodic: the {what} {name}{exp} at line {line} "
                f"({f:.6g} {unit}) changes from period to period beyond its noise (trend rms "
                f"{tr:.3g} against {nz:.3g} per period, p = {p_adj:.2g} < {alpha:g}): the system "
                "or its excitation is not the same in every period, and the models of the "
                "averaged periods describe neither"
            )
    return entry, warnings


def check_sensitivity(Up, Yp, args, orders, w, dt):
    """``(report entry, warnings)``: the spread of the peak over the local-model choices."""
    import jaxhinf as jh

    if args.no_sensitivity:
        return {"tested": False, "reason": "--no-sensitivity"}, []
    s = jh.model_sensitivity(
        Up, Yp, args.window, frequency=w, method=args.method, orders=tuple(orders), dt=dt
    )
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
        "data fix: widen the excited band, add periods, or compare --method and --orders"
    ]


def measured_at_grid(U, Y):
    """``(gamma, line index)`` of the ETFE (averaged ``Y U^-1``) at the lines, or ``None``
    when the experiments do not determine it (fewer experiments than inputs, singular)."""
    import jaxhinf as jh

    try:
        G = np.asarray(jh.etfe(U, Y).frf)
    except InputError:
        return None
    s = np.linalg.svd(G, compute_uv=False)[..., 0]
    k = int(np.argmax(s))
    return float(s[k]), k


def _freq(w, dt):
    """rad/sample -> (value, unit) for the report."""
    return (float(w) / (2 * np.pi * dt), "Hz") if dt is not None else (float(w), "rad/sample")


def _db(g):
    return float(20 * np.log10(g)) if g > 0 else float("-inf")


def _check_outputs(args):
    """Fail before the computation, not after it, on output paths that cannot be written."""
    for option, path in (("--json", args.json), ("--plot", args.plot)):
        if path is None:
            continue
        parent = Path(path).parent
        if not parent.is_dir():
            raise DataError(f"{option} {path}: the directory {parent} does not exist")
        if Path(path).is_dir():
            raise DataError(f"{option} {path}: is a directory; expected a file name")
    if args.plot is not None:
        from matplotlib.backend_bases import FigureCanvasBase

        kinds = FigureCanvasBase.get_supported_filetypes()
        ext = Path(args.plot).suffix.lower().lstrip(".")
        if ext not in kinds:
            raise DataError(
                f"--plot {args.plot}: unknown figure format {ext or '(no extension)'!r}; "
                f"expected one of {', '.join(sorted(kinds))}"
            )


def estimate(args) -> tuple[dict, object, object]:
    """Run the estimate for parsed ``args``; returns the report, the models and the result."""
    import jaxhinf as jh

    start = time.perf_counter()
    _check_outputs(args)
    d = load_io_data(args.data, args.input, args.output, args.dt)
    E, q, n_total = d.u.shape
    p = d.y.shape[1]
    P, periods_source = args.periods, "given"
    if P is None:
        P, periods_source = detect_periods(d.u), "detected from the input"
    if n_total % P:
        raise DataError(
            f"--periods {P} does not divide the record length {n_total}; the records must "
            "hold a whole number of periods"
        )
    N = n_total // P
    if N < 8:
        raise DataError(f"a period of {N} samples is too short (need at least 8)")
    drop = 1 if P > 1 and not args.keep_transient else 0
    # (E, P, channels, N): average the steady-state periods in the frequency domain
    U = np.asarray(jh.dft(jh.split_periods(d.u, P)))[:, drop:]
    Y = np.asarray(jh.dft(jh.split_periods(d.y, P)))[:, drop:]
    for what, X, x in (("input", U, d.u), ("output", Y, d.y)):
        if not np.all(np.isfinite(X)):  # finite samples whose spectrum overflows float64
            raise DataError(
                f"{d.path}: the {what} spectrum overflows (the largest |sample| is "
                f"{np.max(np.abs(x)):.3g}); rescale the records"
            )
    top = (N - 1) // 2
    if args.bins is not None:
        a, b = args.bins
        if b > top:
            raise DataError(
                f"--bins {a}:{b} goes past the last line below Nyquist, {top}, of a period of "
                f"N = {N} samples"
            )
        bins, source = np.arange(a, b + 1), "given"
    else:
        bins, source = _detect_bins(U, args.threshold), "detected from the input spectrum"
        if bins.size == 0:
            raise DataError(f"the input {','.join(d.input)} is zero: no excited line")
    Up, Yp = U[..., bins], Y[..., bins]  # (E, periods, channels, K)
    U, Y = Up.mean(axis=1), Yp.mean(axis=1)  # (E, channels, K)
    K = bins.size
    width = 2 * args.window + 1
    if width > K:
        raise DataError(
            f"--window {args.window} needs 2 N_W + 1 = {width} lines per local model but the "
            f"data have {K} line(s) ({bins[0]}..{bins[-1]}); lower --window"
        )
    orders = _orders(args.method, args.orders)
    w = 2 * np.pi * bins / N
    t_fit = time.perf_counter()
    try:
        if args.method == "lrm":
            models = jh.lrm(U, Y, args.window, orders, frequency=w, dt=d.dt)
        else:
            models = jh.lpm(
                U, Y, args.window, orders[0], transient_order=orders[1], frequency=w, dt=d.dt
            )
    except InputError as err:  # name the command-line knobs, not the library's arguments
        raise DataError(f"the local {args.method} models cannot be fitted: {err}") from err
    t_peak = time.perf_counter()
    est = jh.hinf_from_local_models(models, method=args.peak)
    t_checks = time.perf_counter()
    periodicity, warn_p = check_periodicity(d, P, drop, N, bins)
    sensitivity, warn_s = check_sensitivity(Up, Yp, args, orders, w, d.dt)
    measured = measured_at_grid(U, Y)
    end = time.perf_counter()

    k = int(est.bin)
    gamma, gamma_grid = float(est.gamma), float(est.gamma_at_grid)
    edge = band_edge_warning(bins, N, k, float(est.frequency), d.dt)
    warnings = ([edge] if edge else []) + warn_p + warn_s
    if measured is not None:
        g_m, k_m = measured
        measured = {
            "gamma": g_m,
            "dB": _db(g_m),
            "frequency": _freq(w[k_m], d.dt)[0],
            "frequency_rad_per_sample": float(w[k_m]),
            "what": "sigma_max of the ETFE (averaged Y U^-1) at the lines: the measured FRF",
        }
    unit = "Hz" if d.dt is not None else "rad/sample"
    report = {
        "file": d.path,
        "input": list(d.input),
        "output": list(d.output),
        "n_inputs": q,
        "n_outputs": p,
        "n_experiments": E,
        "samples": n_total,
        "N": N,
        "n_periods": P,
        "periods_source": periods_source,
        "periods_used": P - drop,
        "transient_discarded": bool(drop),
        "dt": d.dt,
        "bins": bins.tolist(),
        "bins_source": source,
        "method": args.method,
        "orders": list(orders),
        "window": args.window,
        "dof": int(models.dof),
        "peak_method": args.peak,
        "frequency_unit": unit,
        "at_grid": {
            "gamma": gamma_grid,
            "dB": _db(gamma_grid),
            "frequency": _freq(est.frequency_at_grid, d.dt)[0],
            "frequency_rad_per_sample": float(est.frequency_at_grid),
            "what": "sigma_max of the local models at the lines: the models' value, not the "
            "measured FRF",
        },
        "measured_at_grid": measured,
        "inter_grid": {
            "gamma": gamma,
            "gamma_lower": float(est.gamma_lower),
            "dB": _db(gamma),
            "frequency": _freq(est.frequency, d.dt)[0],
            "frequency_rad_per_sample": float(est.frequency),
            "line": int(bins[k]),
            "what": "the peak (5) of the local models between the lines",
        },
        "certified": bool(est.certified[k]),
        "certifies": "an upper bound on the local models' peak (5), by KYP LMIs; not on the "
        "system's H-infinity norm, which also depends on the models being right",
        "status": str(est.status[k]),
        "n_certified": int(est.n_certified),
        "periodicity": periodicity,
        "model_sensitivity": sensitivity,
        "warnings": warnings,
        "time_s": {
            "read": t_fit - start,
            "fit": t_peak - t_fit,
            "peak": t_checks - t_peak,
            "checks": end - t_checks,
            "total": end - start,
        },
    }
    return report, models, est


def format_report(r: dict) -> str:
    """The human-readable report of :func:`estimate`."""
    unit = r["frequency_unit"]
    dt = r["dt"]
    bins = r["bins"]
    contiguous = len(bins) == bins[-1] - bins[0] + 1
    ch = lambda n: f"{n} channel{'s' * (n != 1)}"  # noqa: E731
    periods = f"{r['n_periods']} period(s) of N = {r['N']} samples ({r['periods_source']})"
    if r["n_periods"] > 1:
        periods += f", {r['periods_used']} averaged" + (
            " (first discarded as transient)" if r["transient_discarded"] else ""
        )
    lines_hz = ""
    if dt is not None:
        lines_hz = f", {bins[0] / (r['N'] * dt):.6g} .. {bins[-1] / (r['N'] * dt):.6g} Hz"
    peak_how = {"fast": "level sets", "grid": "sub-grid", "lmi": "level sets + KYP LMIs"}
    if r["peak_method"] == "lmi":
        cert = (
            f"{'yes' if r['certified'] else 'no'}, the local models' peak (status {r['status']}; "
            f"{r['n_certified']} model(s) certified)"
        )
    else:
        cert = f"no (status {r['status']}; --peak lmi certifies the local models' peak)"
    ag, ig, me = r["at_grid"], r["inter_grid"], r["measured_at_grid"]
    measured = []
    if me is not None:
        measured = [
            f"  measured   {me['gamma']:.6g} ({me['dB']:.2f} dB) at {me['frequency']:.6g} {unit}: "
            "the ETFE at the lines"
        ]
    pe = r["periodicity"]
    if not pe["tested"]:
        periodic = f"not tested ({pe['reason']})"
    elif pe["periodic"]:
        periodic = (
            f"yes: no drift beyond the noise over {pe['periods']} periods (p = {pe['p_value']:.2g})"
        )
    else:
        periodic = f"no: drift beyond the noise (p = {pe['p_value']:.2g} < {pe['alpha']:g})"
    se = r["model_sensitivity"]
    if not se["tested"]:
        sens = f"not checked ({se['reason']})"
    else:
        n = len(se["counted"])
        sens = (
            f"spread {se['spread']:.3g} ({100 * se['relative_spread']:.0f} %) over {n} "
            f"model{'s' * (n != 1)}, noise-level sd {se['noise_uncertainty']:.3g}: "
            + ("model-dependent" if se["sensitive"] else "within the noise")
        )
    return "\n".join(
        [
            f"jaxhinf estimate: {r['file']}",
            f"  data       input {','.join(r['input'])} ({ch(r['n_inputs'])}), output "
            f"{','.join(r['output'])} ({ch(r['n_outputs'])}), {r['n_experiments']} experiment(s)",
            f"             {periods}",
            "             "
            + (f"dt = {dt:.6g} s ({1 / dt:.6g} Hz)" if dt is not None else "dt unknown"),
            f"             {len(bins)} lines {bins[0]}..{bins[-1]}"
            + ("" if contiguous else " (not all)")
            + f"{lines_hz}, {r['bins_source']}",
            f"  model      {r['method']}, orders {tuple(r['orders'])}, window {r['window']} "
            f"({2 * r['window'] + 1} lines), {r['dof']} residual degrees of freedom",
            f"  at grid    {ag['gamma']:.6g} ({ag['dB']:.2f} dB) at {ag['frequency']:.6g} {unit}: "
            "the local models at the lines",
            *measured,
            f"  inter-grid {ig['gamma']:.6g} ({ig['dB']:.2f} dB) at {ig['frequency']:.6g} {unit}"
            f" ({peak_how[r['peak_method']]}): the local models' peak",
            f"  certified  {cert}",
            f"  periodic   {periodic}",
            f"  models     {sens}",
            f"  time       {r['time_s']['total']:.2f} s (fit {r['time_s']['fit']:.2f} s, peak "
            f"{r['time_s']['peak']:.2f} s, checks {r['time_s']['checks']:.2f} s)",
            *(f"  warning    {w}" for w in r["warnings"]),
        ]
    )


def plot_estimate(report, models, est, path) -> None:
    """Save the figure: the models at the lines, every local model over its range, the peaks."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # no pyplot: nothing global changes, and the Agg canvas needs no display
    dt = report["dt"]
    scale = 1 / (2 * np.pi * dt) if dt is not None else 1.0
    grid = np.asarray(models.validity_grid(9))  # (K, 9)
    gain = np.linalg.svd(np.asarray(models.evaluate(grid)), compute_uv=False)[..., 0]
    at = np.linalg.svd(np.asarray(models.frf), compute_uv=False)[..., 0]
    # one line object for all K segments: NaN separators break it between the models
    sep = np.full((grid.shape[0], 1), np.nan)
    x = np.concatenate([grid * scale, sep], axis=1).ravel()
    yv = np.concatenate([20 * np.log10(gain), sep], axis=1).ravel()

    fig = Figure(figsize=(8, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(x, yv, color="tab:blue", lw=1, label="local models (validity ranges)")
    ax.plot(
        np.asarray(models.frequency) * scale,
        20 * np.log10(at),
        ".",
        ms=3,
        color="k",
        label="local models at the lines (at grid)",
    )
    ag, ig = report["at_grid"], report["inter_grid"]
    ax.plot(ag["frequency"], ag["dB"], "o", mfc="none", color="tab:green", label="at-grid peak")
    ax.plot(ig["frequency"], ig["dB"], "*", ms=12, color="tab:red", label="inter-grid peak")
    ax.set_xscale("log")
    ax.set_xlabel(f"frequency [{report['frequency_unit']}]")
    ax.set_ylabel("sigma_max [dB]")
    ax.set_title(
        f"{report['file']}: {report['method']} {tuple(report['orders'])}, "
        f"inter-grid {ig['gamma']:.4g} ({ig['dB']:.2f} dB)",
        fontsize=9,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def run_estimate(args) -> int:
    report, models, est = estimate(args)
    for w in report["warnings"]:  # also when --quiet: a number that may be wrong is not quiet
        print(f"jaxhinf estimate: warning: {w}", file=sys.stderr)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
            f.write("\n")
    if args.plot:
        plot_estimate(report, models, est, args.plot)
    if not args.quiet:
        print(format_report(report))
        for what, path in (("report", args.json), ("figure", args.plot)):
            if path:
                print(f"  wrote {what} {path}")
    return 0
