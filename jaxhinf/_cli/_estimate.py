"""``jaxhinf estimate``: the H-infinity norm from measured input/output records.

The command reads the file (:func:`jaxhinf.read_io_data`), runs
:func:`jaxhinf.hinf_from_records` (local models at every excited line, the inter-grid peak (5)
of Tacx & Oomen, and the checks of periodicity, band edges and model sensitivity) and prints,
writes and plots its report; every warning of the result goes to stderr.
"""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

import numpy as np

from .._errors import InputError, RecordError, UsageError
from .._records import FORMATS
from ._argtypes import int_list, line_range, nonnegative_int, positive_float, positive_int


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
        help="lrm: numerator,denominator,transient, as lrm(orders=) (default 2,2,2); lpm: "
        "order[,transient] (lpm's --order and --transient-order, in the former spelling)",
    )
    g.add_argument(
        "--order",
        type=nonnegative_int,
        metavar="N",
        help="lpm: the polynomial order, as lpm(order=) (default 2)",
    )
    g.add_argument(
        "--transient-order",
        type=nonnegative_int,
        metavar="N",
        help="lpm: the order of the transient polynomial, as lpm(transient_order=) (default: "
        "--order)",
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


_OPTIONS = re.compile(r"\b(periods|window|orders|bins)= ?")


def as_options(err: InputError, path=None) -> InputError:
    """The library's error with its argument names (``window=``) as the options (``--window``),
    after the data file's name."""
    text = _OPTIONS.sub(lambda m: f"--{m[1]} ", str(err))
    return InputError(text if path is None else f"{path}: {text}")


def _check_outputs(args):
    """Fail before the computation, not after it, on output paths that cannot be written."""
    for option, path in (("--json", args.json), ("--plot", args.plot)):
        if path is None:
            continue
        parent = Path(path).parent
        if not parent.is_dir():
            raise RecordError(f"{option} {path}: the directory {parent} does not exist")
        if Path(path).is_dir():
            raise RecordError(f"{option} {path}: is a directory; expected a file name")
    if args.plot is not None:
        from matplotlib.backend_bases import FigureCanvasBase

        kinds = FigureCanvasBase.get_supported_filetypes()
        ext = Path(args.plot).suffix.lower().lstrip(".")
        if ext not in kinds:
            raise RecordError(
                f"--plot {args.plot}: unknown figure format {ext or '(no extension)'!r}; "
                f"expected one of {', '.join(sorted(kinds))}"
            )


def _orders(args):
    """The ``orders=`` of :func:`jaxhinf.hinf_from_records` from ``--orders``, ``--order`` and
    ``--transient-order`` (lpm's names; ``--orders`` is lrm's, and lpm's former spelling)."""
    lpm_options = [o for o, v in (("--order", args.order),
                                  ("--transient-order", args.transient_order)) if v is not None]  # fmt: skip
    if args.method == "lrm":
        if lpm_options:
            raise UsageError(f"{lpm_options[0]} is for --method lpm; lrm takes --orders "
                             "NUMERATOR,DENOMINATOR,TRANSIENT")  # fmt: skip
        return args.orders
    if args.orders is not None:
        if lpm_options:
            raise UsageError(f"give --orders or {' and '.join(lpm_options)}, not both")
        return args.orders
    if not lpm_options:
        return None
    order = 2 if args.order is None else args.order
    return (order, order if args.transient_order is None else args.transient_order)


def estimate(args):
    """Read the file of parsed ``args`` and run :func:`jaxhinf.hinf_from_records` on it;
    returns the report (the result's, with the file and the reading time) and the result."""
    import jaxhinf as jh

    start = time.perf_counter()
    _check_outputs(args)
    d = jh.read_io_data(args.data, input=args.input, output=args.output, dt=args.dt)
    read = time.perf_counter() - start
    bins = None if args.bins is None else np.arange(args.bins[0], args.bins[1] + 1)
    try:
        est = jh.hinf_from_records(
            d.u, d.y, dt=d.dt, periods=args.periods, keep_transient=args.keep_transient,
            bins=bins, threshold_db=args.threshold, method=args.method, window=args.window,
            orders=_orders(args), peak=args.peak, sensitivity=not args.no_sensitivity,
            input_names=d.input, output_names=d.output,
        )  # fmt: skip
    except InputError as err:  # name the file and this command's options
        raise as_options(err, d.path) from err
    report = {"file": d.path, **est.as_dict()}
    if args.no_sensitivity:
        report["model_sensitivity"]["reason"] = "--no-sensitivity"
    times = report["time_s"]
    times["read"] = read
    times["total"] += read
    return report, est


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


def plot_estimate(report, models, path) -> None:
    """Save the figure: the models at the lines, every local model over its range, the peaks."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    # no pyplot: nothing global changes, and the Agg canvas needs no display
    dt = report["dt"]
    scale = 1 / (2 * np.pi * dt) if dt is not None else 1.0
    grid = np.asarray(models.validity_grid(9))  # (K, 9)
    gain = np.asarray(models.sigma_max(grid))
    at = np.asarray(models.sigma_max(models.frequency[:, None]))[:, 0]  # the models at the lines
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
    report, est = estimate(args)
    for w in report["warnings"]:  # also when --quiet: a number that may be wrong is not quiet
        print(f"jaxhinf estimate: warning: {w}", file=sys.stderr)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
            f.write("\n")
    if args.plot:
        plot_estimate(report, est.models, args.plot)
    if not args.quiet:
        print(format_report(report))
        for what, path in (("report", args.json), ("figure", args.plot)):
            if path:
                print(f"  wrote {what} {path}")
    return 0
