"""``jaxhinf campaign``: a resumable measurement campaign on a lab rig, through files.

``init`` describes it, ``next`` writes the excitation of the experiment waited for, the rig
applies it and writes its record, ``tell`` validates the record and advances (or refuses it
with one line and changes nothing), ``status`` and ``report`` say where the estimate stands.
``simulate`` is a rig in software (for tests and rehearsal). Every command is safe to kill at
any point and to rerun; the state is the library's ``PowerIteration`` (``DIR/state.npz``).
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
from pathlib import Path

import numpy as np

from .._errors import InputError
from ._argtypes import int_list, line_range, positive_float, positive_int

_PLANTS = ("avis", "two_mass")

#: what Procedure 4 of a campaign estimates, named apart from the weighted Delta_o of
#: ``jaxhinf avis`` (the dual-Youla set with the loop-shaping weights W, V of Sec. II-C)
UNWEIGHTED = "the unweighted Delta_o (29): dual-Youla set of (P^, C) with W = V = I"


def _band(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected F_LOW:F_HIGH in Hz such as 1:200, got {text!r}") from None
    if not 0 < a < b:
        raise argparse.ArgumentTypeError(f"need 0 < F_LOW < F_HIGH, got {text!r}")
    return a, b


def _names(text: str) -> tuple[str, ...]:
    return tuple(n.strip() for n in text.split(","))


def add_campaign(subparsers):
    """``jaxhinf campaign {init,next,tell,status,report,simulate} DIR ...``."""
    p = subparsers.add_parser(
        "campaign",
        help="a resumable measurement campaign on a lab rig, through excitation/record files",
        description="Run Procedures 1, 2 and 4 of Oomen et al. (2014), or a multisine for local "
        "models, on a real set-up one experiment at a time: 'next' writes the excitation file "
        "the rig applies, 'tell' reads the record the rig wrote back. Safe to kill and resume.",
    )
    sub = p.add_subparsers(dest="action", required=True, metavar="ACTION")

    q = sub.add_parser("init", help="start a campaign in a new directory")
    q.add_argument("dir", metavar="DIR")
    kind = q.add_mutually_exclusive_group(required=True)
    kind.add_argument("--procedure", type=int, choices=(1, 2, 4),
                      help="1: SISO (17); 2: MIMO (22); 4: Delta_o through the closed loop (30)-(31)")
    kind.add_argument("--design", choices=("multisine",),
                      help="a multisine for local models (the report is that of 'jaxhinf estimate')")
    q.add_argument("--inputs", type=positive_int, required=True, metavar="Q", help="input channels")
    q.add_argument("--outputs", type=positive_int, required=True, metavar="P",
                   help="output channels")
    q.add_argument("--samples", type=positive_int, required=True, metavar="N",
                   help="samples per experiment (multisine: per period)")
    q.add_argument("--dt", type=positive_float, required=True, metavar="SECONDS",
                   help="sample time of the rig")
    q.add_argument("--format", choices=("csv", "mat", "npz"), default="csv",
                   help="excitation and record files (default csv)")
    q.add_argument("--range", type=positive_float, metavar="LEVEL", dest="output_range",
                   help="the rig's measurement range: a record reaching +-LEVEL is clipped and "
                   "refused")
    q.add_argument("--input-names", type=_names, metavar="NAMES",
                   help="excitation channel names (default u1,u2,...; r1,... for Procedure 4)")
    q.add_argument("--output-names", type=_names, metavar="NAMES",
                   help="record channel names (default y1,y2,...)")
    q.add_argument("--seed", type=int, default=0, help="the random initial input or phases")
    g = q.add_argument_group("power iterations (--procedure)")
    g.add_argument("--method", choices=("paper", "lanczos"), default="paper")
    g.add_argument("--iterations", type=positive_int, default=20, metavar="N_ITER",
                   help="iterations (default 20; each costs 1 + p q experiments for MIMO)")
    g.add_argument("--constraint", nargs="+", metavar=("KIND", "LEVEL"),
                   help="energy|rms|amplitude [LEVEL] of every input, (23) (default: energy of "
                   "the initial white noise)")
    g.add_argument("--controller", metavar="FILE", help="Procedure 4: the controller C on the "
                   "rig, a saved system (.npz/.mat with A, B, C, D, dt)")
    g.add_argument("--model", metavar="FILE", help="Procedure 4: the nominal model P^")
    g = q.add_argument_group("multisine (--design multisine)")
    g.add_argument("--lines", type=line_range, metavar="FIRST:LAST", help="excited DFT lines")
    g.add_argument("--band", type=_band, metavar="F_LOW:F_HIGH", help="excited band in Hz")
    g.add_argument("--periods", type=positive_int, default=2, metavar="P",
                   help="periods per record (default 2; the first is discarded as transient)")
    g.add_argument("--mimo", choices=("orthogonal", "zippered"), default="orthogonal",
                   help="MIMO design: q experiments (orthogonal) or one (zippered)")
    g.add_argument("--rms", type=positive_float, default=1.0, help="rms of every input")

    for name, text in (("next", "write the next experiment's excitation file"),
                       ("status", "print the estimate and write a convergence plot")):  # fmt: skip
        q = sub.add_parser(name, help=text)
        q.add_argument("dir", metavar="DIR")
    q = sub.choices["status"]
    q.add_argument("--plot", metavar="FILE", help="the convergence plot (default DIR/convergence.png)")
    q = sub.add_parser("tell", help="validate the rig's record and advance")
    q.add_argument("dir", metavar="DIR")
    q.add_argument("record", metavar="FILE")
    q = sub.add_parser("report", help="write the final report (markdown and JSON)")
    q.add_argument("dir", metavar="DIR")
    q.add_argument("--out", metavar="OUTDIR", help="where (default DIR)")
    q.add_argument("--window", type=positive_int, default=8, metavar="N_W",
                   help="multisine: local window half-width (as 'jaxhinf estimate')")
    q.add_argument("--orders", type=int_list, metavar="ORDERS", help="multisine: lrm orders")
    q.add_argument("--peak", choices=("fast", "grid", "lmi"), default="lmi",
                   help="multisine: the inter-grid peak (default lmi: certified)")
    q.add_argument("--reference-plant", metavar="NAME|FILE",
                   help=f"power campaigns: a model of the true plant ({' or '.join(_PLANTS)} or a "
                   "saved system): the report adds the norm of what was estimated (Procedure 4: "
                   "the unweighted Delta_o of this plant) by SLICOT AB13DD")
    _add_systems(sub)
    q = sub.add_parser("simulate", help="answer the waiting excitation with a simulated rig")
    q.add_argument("dir", metavar="DIR")
    q.add_argument("--plant", required=True, metavar="NAME|FILE",
                   help=f"{' or '.join(_PLANTS)} (AVIS: the 2x2 z/phi plant) or a saved system")
    q.add_argument("--noise", type=float, default=0.0, metavar="STD",
                   help="white measurement noise on every output")
    q.add_argument("--seed", type=int, default=0, help="the noise seed")
    q.add_argument("--clip", type=positive_float, metavar="LEVEL", help="clip outputs at +-LEVEL")
    q.add_argument("--drop", type=int, default=0, metavar="K", help="drop the last K samples")
    q = sub.add_parser("watch", help="one process: tell each record as the rig writes it and "
                       "write the next excitation at once, until the campaign finishes")
    q.add_argument("dir", metavar="DIR")
    q.add_argument("--timeout", type=positive_float, metavar="SECONDS",
                   help="give up (exit 3) when no record was accepted for SECONDS")
    q.add_argument("--poll", type=positive_float, default=0.02, metavar="SECONDS",
                   help="how often to look for the record (default 0.02)")
    q.add_argument("--settle", type=positive_float, default=0.05, metavar="SECONDS",
                   help="a record written in place is complete once unchanged this long "
                   "(default 0.05; a record renamed into place is taken after this too)")
    return p


def _add_systems(sub) -> None:
    q = sub.add_parser(
        "systems", help="Procedure 4: write the controller, model and plant files for init",
        description="Write OUTDIR/controller.npz and OUTDIR/model.npz (and OUTDIR/plant.npz "
        "with --plant) for 'init --procedure 4', from the built-in AVIS plant or from saved "
        "systems (.npz, or .mat with A, B, C, D and dt or Ts; --dt for a file without), check "
        "that the controller stabilizes the model (and the plant), and print the norm of the "
        "unweighted Delta_o (29) of the plant, the value Procedure 4 estimates.")
    q.add_argument("outdir", metavar="OUTDIR")
    q.add_argument("--plant", metavar="NAME|FILE",
                   help="avis (the 2x2 z/phi AVIS model, with its controller C_exp), two_mass, or "
                   "a saved system: the true plant, or the best model of it at hand")
    q.add_argument("--controller", metavar="FILE",
                   help="the controller C implemented on the rig (default with --plant avis: "
                   "C_exp of the set-up)")
    q.add_argument("--model", metavar="FILE", help="the nominal model P^ of the dual-Youla set")
    q.add_argument("--order", type=positive_int, metavar="K",
                   help="P^ = the balanced truncation (SLICOT AB09AD) of --plant to K states "
                   "(instead of --model)")
    q.add_argument("--dt", type=positive_float, metavar="SECONDS",
                   help="the sample time of files that hold only A, B, C, D (discrete-time)")


def run_campaign(args) -> int:
    if args.action == "watch":
        return _watch(args)
    return {"init": _init, "next": _next, "tell": _tell, "status": _status,
            "report": _report, "simulate": _simulate,
            "systems": _systems}[args.action](args)  # fmt: skip


# ----------------------------------------------------------------------------- actions


def _init(args) -> int:
    from .._campaign import Campaign, CampaignSpec

    common = dict(file_format=args.format, output_range=args.output_range, seed=args.seed)
    if args.input_names:
        common["excitation_channels"] = args.input_names
    if args.output_names:
        common["record_channels"] = args.output_names
    cid = Campaign.new_id()
    if args.design == "multisine":
        for opt in ("controller", "model", "constraint"):
            if getattr(args, opt) is not None:
                raise InputError(f"--{opt} is for power campaigns (--procedure), not --design multisine")
        bins = _multisine_lines(args)
        spec = CampaignSpec.multisine(cid, args.inputs, args.outputs, args.samples, args.dt, bins,
                                      args.periods, args.mimo, rms=args.rms, **common)  # fmt: skip
    else:
        if args.lines or args.band:
            raise InputError("--lines and --band are for --design multisine")
        kind, level = "energy", None
        if args.constraint:
            if len(args.constraint) > 2:
                raise InputError("--constraint takes KIND [LEVEL]")
            kind = args.constraint[0]
            if kind not in ("energy", "rms", "amplitude"):
                raise InputError(f"--constraint must be energy, rms or amplitude, got {kind!r}")
            if len(args.constraint) == 2:
                try:
                    level = float(args.constraint[1])
                except ValueError:
                    raise InputError(f"--constraint LEVEL must be a number, got "
                                     f"{args.constraint[1]!r}") from None  # fmt: skip
        spec = CampaignSpec.power(cid, args.procedure, args.inputs, args.outputs, args.samples,
                                  args.dt, method=args.method, n_iter=args.iterations,
                                  constraint={"rms": "power"}.get(kind, kind), level=level,
                                  **common)  # fmt: skip
    c = Campaign.create(args.dir, spec, controller=args.controller, model=args.model)
    what = (f"Procedure {spec.procedure} ({spec.method})" if spec.kind == "power"
            else f"multisine ({spec.design}, lines {spec.bins[0]}..{spec.bins[-1]}, "
                 f"{spec.periods} periods)")  # fmt: skip
    print(f"campaign {spec.id}: {what}, {spec.n_inputs} input(s), {spec.n_outputs} output(s), "
          f"N = {spec.N}, dt = {spec.dt:g} s, {spec.file_format} files, in {c.directory.path}")
    print(f"  next: jaxhinf campaign next {args.dir}")
    return 0


def _multisine_lines(args):
    if (args.lines is None) == (args.band is None):
        raise InputError("--design multisine needs --lines FIRST:LAST or --band F_LOW:F_HIGH")
    N = args.samples
    if args.lines is not None:
        a, b = args.lines
    else:
        df = 1.0 / (N * args.dt)  # line spacing in Hz
        a, b = int(np.ceil(args.band[0] / df - 1e-9)), int(np.floor(args.band[1] / df + 1e-9))
        if a > b:
            raise InputError(f"--band {args.band[0]:g}:{args.band[1]:g} Hz holds no DFT line "
                             f"(the lines are {df:g} Hz apart)")  # fmt: skip
        a = max(a, 1)
    if b > (N - 1) // 2:
        raise InputError(f"the excited lines {a}..{b} go past Nyquist (line {(N - 1) // 2} for "
                         f"--samples {N})")  # fmt: skip
    return range(a, b + 1)


def _next(args) -> int:
    from .._campaign import Campaign

    c = Campaign(args.dir)
    exc = c.next_excitation()
    s = c.spec
    per_iteration = 1 if s.n_inputs * s.n_outputs == 1 else 1 + s.n_inputs * s.n_outputs
    total = (f"of {s.n_multisine_experiments}" if s.kind == "multisine"
             else f"of at most {s.n_iter * per_iteration}")  # fmt: skip
    print(f"experiment {exc.sequence} ({total}): apply {exc.path}")
    print(f"  the rig must write {exc.record} with channels {','.join(exc.channels)}")
    print(f"  then: jaxhinf campaign tell {args.dir} {exc.record}")
    return 0


def _tell(args) -> int:
    from .._campaign import Campaign

    c = Campaign(args.dir)
    seq = c.tell(args.record)
    s = c.summary()
    if c.spec.kind == "power":
        state = (f"finished ({s['status']}: {s['stopped_by']})" if s["done"]
                 else f"next is experiment {seq + 1}")  # fmt: skip
        so_far = (f"estimate {s['gamma']:.6g} after {s['n_iterations']} iteration(s), "
                  + _verdict(s) if s["n_iterations"]
                  else "no estimate before the first iteration completes")  # fmt: skip
        print(f"experiment {seq} accepted; {so_far}; {state}")
    else:
        left = s["experiments_needed"] - s["n_experiments"]
        print(f"experiment {seq} accepted; "
              + (f"{left} more to measure" if left else "all measured: write the report"))
    return 0


def _watch(args) -> int:
    import signal
    import threading

    from .._campaign import Campaign
    from .._campaign._watch import LOG, watch

    stop, caught = threading.Event(), []

    def on_signal(signum, frame):  # between two steps: a step is never cut (nor need it be)
        caught.append(signum)
        stop.set()

    signals = (signal.SIGINT, signal.SIGTERM)
    main_thread = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, on_signal) for s in signals} if main_thread else {}
    try:
        r = watch(args.dir, poll=args.poll, settle=args.settle, timeout=args.timeout, stop=stop)
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
    if r.refused:
        print(f"jaxhinf campaign watch: {r.refused} record(s) refused (see "
              f"{Path(args.dir) / LOG})", file=sys.stderr)  # fmt: skip
    if r.finished:
        c = Campaign(args.dir)
        print(_format_status(c.summary(), c))
        return 0
    again = f"; run 'jaxhinf campaign watch {args.dir}' to go on"
    if r.stopped == "timeout":
        print(f"jaxhinf campaign watch: no record accepted for {args.timeout:g} s{again}",
              file=sys.stderr)  # fmt: skip
        return 3
    print(f"jaxhinf campaign watch: stopped by signal {caught[0] if caught else '?'}{again}",
          file=sys.stderr)  # fmt: skip
    return 128 + (caught[0] if caught else 0)


def _status(args) -> int:
    from .._campaign import Campaign

    c = Campaign(args.dir)
    s = c.summary()
    print(_format_status(s, c))
    if s["kind"] == "power":
        path = Path(args.plot) if args.plot else c.directory.file("convergence.png")
        with c.directory.locked():  # it writes into the directory: one writer at a time
            _plot_convergence(s, path)
        print(f"  wrote      {path}")
    return 0


def _format_status(s: dict, c) -> str:
    head = f"campaign {s['campaign']} in {c.directory.path}"
    if s["kind"] == "multisine":
        return "\n".join([
            head + f" (multisine, {s['design']}, lines {s['bins'][0]}..{s['bins'][1]}, "
            f"{s['periods']} periods of N = {s['N']})",
            f"  used       {s['n_experiments']} of {s['experiments_needed']} experiment(s), "
            f"{s['n_samples']} samples",
            "  status     " + ("all measured: jaxhinf campaign report" if s["done"]
                               else f"waits for experiment {s['n_experiments'] + 1}"),
        ])  # fmt: skip
    hist = ", ".join(f"{h:.6g}" for h in s["history"][-8:]) or "(no iteration yet)"
    if len(s["history"]) > 8:
        hist = "..., " + hist
    direction = lambda v: "[" + ", ".join(f"{x:.3f}" for x in v) + "]"  # noqa: E731
    settled = "" if s["frequency_stable"] else " (not settled: the peak of the current input)"
    lines = [
        head + f" (Procedure {s['procedure']}, {s['method']}, {s['n_outputs']}x{s['n_inputs']}, "
        f"N = {s['N']}, dt = {s['dt']:g} s)",
        f"  estimate   {s['gamma']:.6g} ("
        + (f"{s['dB']:.2f} dB" if s["dB"] is not None else "no estimate yet")
        + f") after {s['n_iterations']} of "
        f"{s['max_iterations']} iteration(s)",
        f"  converged  {_verdict(s)}",
        f"  history    {hist}",
        f"  dominant   {s['frequency_hz']:.6g} Hz{settled}; input direction "
        f"{direction(s['input_direction'])}, output direction {direction(s['output_direction'])}",
        f"  used       {s['n_experiments']} experiment(s), {s['n_samples']} samples",
        "  status     " + (f"finished ({s['status']}: {s['stopped_by']})" if s["done"]
                           else f"waits for experiment {s['n_experiments'] + 1}"),
    ]  # fmt: skip
    if s["procedure"] == 4:
        lines.insert(1, f"  estimates  {UNWEIGHTED}")
    if "reference" in s:
        lines.insert(2 if s["procedure"] == 4 else 1, "  reference  " + _reference_text(s))
    lines += [f"  warning    {w}" for w in s["warnings"]]
    return "\n".join(lines)


def _reference_text(s: dict) -> str:
    ref = s["reference"]
    norm = "||Delta_o||_inf" if s["procedure"] == 4 else "||P||_inf"
    ratio = ref["estimate_over_hinf_norm"]
    return (f"{norm} = {ref['hinf_norm']:.6g} at {ref['frequency_hz']:.4g} Hz ({ref['method']} "
            f"on --reference-plant {ref['plant']}), finite-time norm {ref['finite_time_norm']:.6g} "
            f"at N = {ref['N']}" + (f"; the estimate is {ratio:.4g} of it" if ratio else ""))


def _verdict(s: dict) -> str:
    """``yes``/``no`` and the estimated distance from the limit, the same words everywhere."""
    if not s["n_iterations"]:
        return "no (no iteration yet)"
    err = s["error_estimate"]
    how = f"estimated {err:.2%} from its limit" if err is not None else "no error estimate yet"
    return ("yes" if s["converged"] else "no") + f" ({how})"


def _plot_convergence(s: dict, path: Path) -> None:
    """The estimate over the iterations (and, for Procedure 1, the published (17))."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from .._atomic import atomic_write

    fig = Figure(figsize=(6, 3.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    h = s["history"]
    it = np.arange(1, len(h) + 1)
    ax.plot(it, h, "o-", ms=3, label="reported estimate")
    if "paper_history" in s:
        ax.plot(it, s["paper_history"], "x--", ms=3, lw=0.8, color="0.5",
                label="Rayleigh quotient (17), as published")  # fmt: skip
        ax.axhline(0.0, color="0.8", lw=0.5)
    ax.set_xlabel("iteration")
    ax.set_ylabel("estimate of ||Delta||")
    verdict = "converged" if s["converged"] else "not converged"
    ax.set_title(f"campaign {s['campaign']}: {s['gamma']:.5g} after {s['n_experiments']} "
                 f"experiments ({verdict})", fontsize=9)  # fmt: skip
    ax.grid(True, alpha=0.3)
    if len(h):
        ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=100))


def _power_report(c, s: dict, figure: str) -> str:
    """``report.md`` of a power campaign: the estimate and its verdict, warnings, the history
    table, the convergence figure and the campaign's settings."""
    spec = c.spec
    err = s["error_estimate"]
    lines = [
        f"Procedure {spec.procedure} ({spec.method}) on a {spec.n_outputs}x{spec.n_inputs} "
        f"system, N = {spec.N} samples per experiment, dt = {spec.dt:g} s. It estimates "
        + (f"{UNWEIGHTED} (not the weighted Delta_o of `jaxhinf avis`)." if spec.procedure == 4
           else "the norm of the rig's system from the excitation to the record."),
        "",
        "| | |",
        "|---|---|",
        f"| estimate of the finite-time norm | {s['gamma']:.6g}"
        + (f" ({s['dB']:.2f} dB)" if s["dB"] is not None else "") + " |",
        f"| converged | {'yes' if s['converged'] else '**no**'}"
        + (f" (estimated {err:.2%} from its limit)" if err is not None else "") + " |",
        f"| iterations | {s['n_iterations']} of {s['max_iterations']} |",
        f"| status | {s['status']}"
        + (f": {s['stopped_by']}" if s["stopped_by"] else "") + " |",
        f"| dominant frequency | {s['frequency_hz']:.6g} Hz"
        + ("" if s["frequency_stable"] else " (not settled)") + " |",
        f"| record length | estimated {s['shortfall']:.2%} below the H-infinity norm at N = "
        f"{spec.N} |",
        f"| experiments | {s['n_experiments']} ({s['n_samples']} samples) |",
    ]  # fmt: skip
    if "reference" in s:
        lines.append(f"| reference | {_reference_text(s)} |")
    lines.append("")
    lines += ["## Warnings", ""]
    lines += [f"- {w}" for w in s["warnings"]] or ["None."]
    lines += ["", "## History", ""]
    paper = s.get("paper_history")
    freq = s["frequency_history_hz"]
    if paper is not None:
        lines += ["| iteration | estimate | (17) as published | dominant Hz |", "|---|---|---|---|"]
        lines += [f"| {k + 1} | {h:.6g} | {p:.6g} | {f:.4g} |"
                  for k, (h, p, f) in enumerate(zip(s["history"], paper, freq))]  # fmt: skip
    else:
        lines += ["| iteration | estimate | dominant Hz |", "|---|---|---|"]
        lines += [f"| {k + 1} | {h:.6g} | {f:.4g} |"
                  for k, (h, f) in enumerate(zip(s["history"], freq))]  # fmt: skip
    lines += ["", f"![convergence]({figure})", "", "## Settings", ""]
    lines += [f"- `{k}`: {v}" for k, v in s["settings"].items()]
    return "\n".join(lines) + "\n"


def _report(args) -> int:
    from .._campaign import Campaign

    c = Campaign(args.dir)
    out = Path(args.out) if args.out else c.directory.path
    if not out.is_dir():
        raise InputError(f"--out {out}: no such directory")
    if args.reference_plant and c.spec.kind != "power":
        raise InputError("--reference-plant is for power campaigns (--procedure)")
    ref = _reference(c, args.reference_plant) if args.reference_plant else None
    from .._atomic import atomic_write

    with c.directory.locked():  # it writes into the directory: one writer at a time
        if c.spec.kind == "multisine":
            report, text = _multisine_report(c, args)
            md = f"# Campaign {c.spec.id}\n\n{text}\n"
            if report.get("warnings"):
                md += "\n" + "\n".join(f"- warning: {w}" for w in report["warnings"]) + "\n"
        else:
            report = c.summary()
            report["estimated"] = (UNWEIGHTED if c.spec.procedure == 4
                                   else "the rig's system, excitation to record")  # fmt: skip
            if ref is not None:
                g = report["gamma"]
                report["reference"] = ref | {
                    "estimate_over_hinf_norm": g / ref["hinf_norm"] if ref["hinf_norm"] else None,
                    "estimate_over_finite_time_norm": (g / ref["finite_time_norm"]
                                                       if ref["finite_time_norm"] else None)}  # fmt: skip
            multisine_only = ("id", "format", "bins", "periods", "design", "rms")
            report["settings"] = {k: v for k, v in json.loads(c.spec.to_json()).items()
                                  if k not in multisine_only}  # fmt: skip
            text = _format_status(report, c)
            figure = "convergence.png"
            _plot_convergence(report, out / figure)
            md = f"# Campaign {c.spec.id}\n\n" + _power_report(c, report, figure)
        atomic_write(out / "report.md", lambda f: f.write(md.encode()))
        atomic_write(out / "report.json",
                     lambda f: f.write((json.dumps(report, indent=2) + "\n").encode()))  # fmt: skip
    for w in report.get("warnings", ()):
        print(f"jaxhinf campaign: warning: {w}", file=sys.stderr)
    print(text.strip("`\n"))
    print(f"  wrote      {out / 'report.md'}, {out / 'report.json'}"
          + ("" if c.spec.kind == "multisine" else f", {out / 'convergence.png'}"))  # fmt: skip
    return 0


def _multisine_report(c, args):
    """LRM and the inter-grid peak of ``jaxhinf estimate`` on the accepted records (also
    written to ``DIR/records.npz``: ``jaxhinf estimate --data DIR/records.npz`` agrees)."""
    from .. import hinf_from_records
    from .._atomic import atomic_write
    from .._campaign._campaign import multisine_design
    from ._estimate import as_options, format_report

    s = c.spec
    if not c.done:
        raise InputError(f"{c.directory.path}: {s.n_multisine_experiments - c.sequence + 1} "
                         "multisine experiment(s) not measured yet; run next/tell first")  # fmt: skip
    data = c.directory.file("records.npz")
    u = np.asarray(multisine_design(s).u)
    y = c.accepted_records()
    atomic_write(data, lambda f: np.savez(f, u=u, y=y, dt=np.array(s.dt)))
    try:
        est = hinf_from_records(u, y, dt=s.dt, periods=s.periods, window=args.window,
                                orders=args.orders, peak=args.peak)  # fmt: skip
    except InputError as err:
        raise as_options(err) from err
    report = {"file": str(data), **est.as_dict(), "campaign": s.id}
    return report, "```\n" + format_report(report) + "\n```"


def _simulate(args) -> int:
    from .._campaign import Campaign, CampaignRig, load_system

    c = Campaign(args.dir)
    if args.drop < 0:
        raise InputError(f"--drop must be >= 0, got {args.drop}")
    plant = _plant(args.plant)
    if plant.shape != (c.spec.n_outputs, c.spec.n_inputs):
        raise InputError(f"--plant {args.plant} is {plant.shape[0]}x{plant.shape[1]}, the "
                         f"campaign {c.spec.n_outputs}x{c.spec.n_inputs} (outputs x inputs)")  # fmt: skip
    controller = load_system(c.directory.file("controller.npz")) if c.spec.procedure == 4 else None
    rig = CampaignRig(plant, noise_std=args.noise, seed=args.seed, clip=args.clip, drop=args.drop,
                      controller=controller)  # fmt: skip
    seq = c.waiting()
    if seq is None:
        raise InputError(f"{args.dir}: the campaign has finished; nothing to answer")
    exc = c.directory.excitation(seq, c.spec.file_format)
    if not exc.is_file():
        raise InputError(f"{exc}: no excitation for experiment {seq}; run 'jaxhinf campaign next' first")
    rec = c.directory.record(seq, c.spec.file_format)
    rig.answer(exc, rec)
    print(f"experiment {seq}: the simulated rig wrote {rec}")
    return 0


def _plant(name: str, dt=None):
    """``--plant``: a built-in plant by name, or a saved system."""
    from .._campaign import load_system

    return _builtin_plant(name) if name in _PLANTS else load_system(name, dt=dt)


@functools.cache
def _builtin_plant(name: str):
    """The AVIS model takes seconds to build: once per process (a StateSpace is immutable)."""
    from .. import plants

    return plants.avis(output="zphi") if name == "avis" else plants.two_mass()


def _systems(args) -> int:
    """Check and write the systems of a Procedure 4 campaign (nothing is written on a refusal)."""
    from .. import plants, robust
    from .._campaign import load_system, save_system
    from .._errors import UnstableSystemError
    from .._hinf import hinf_norm

    if (args.model is None) == (args.order is None):
        raise InputError("give --model FILE, or --order K for P^ = the balanced truncation of "
                         "--plant")  # fmt: skip
    if args.order is not None and args.plant is None:
        raise InputError("--order K reduces --plant: give --plant NAME|FILE")
    if args.controller is None and args.plant != "avis":
        raise InputError("--controller FILE is needed (only --plant avis has a built-in one)")
    plant = _plant(args.plant, args.dt) if args.plant else None
    C = (load_system(args.controller, dt=args.dt) if args.controller
         else plants.avis_controller("zphi"))  # fmt: skip
    if args.order is not None:
        P_hat = robust.balanced_truncation(plant, args.order)
        model = f"balanced truncation of --plant {args.plant} to {P_hat.n_states} states"
    else:
        P_hat = load_system(args.model, dt=args.dt)
        model = f"--model {args.model}"
    p, q = P_hat.shape
    named = [("--controller", C, (q, p))] + ([("--plant", plant, (p, q))] if plant else [])
    for what, sys_, shape in named:
        if sys_.shape != shape:
            raise InputError(f"{what} is {sys_.shape[0]}x{sys_.shape[1]}, but the model P^ is "
                             f"{p}x{q}: need {shape[0]}x{shape[1]}")  # fmt: skip
        if abs(sys_.dt - P_hat.dt) > 1e-9 * P_hat.dt:
            raise InputError(f"{what}: sample time {sys_.dt:g} s, the model's {P_hat.dt:g} s")
    try:
        model_set = robust.dual_youla(P_hat, C)
        delta = model_set.delta_from_plant(plant) if plant is not None else None
    except UnstableSystemError as err:
        raise InputError(f"Procedure 4 needs a controller that stabilizes the model and the "
                         f"plant: {err}") from None  # fmt: skip
    truth = hinf_norm(delta) if delta is not None else None
    out = Path(args.outdir)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: not a directory")
    out.mkdir(parents=True, exist_ok=True)
    files = [("controller.npz", C), ("model.npz", P_hat)] + ([("plant.npz", plant)] if plant else [])
    for name, sys_ in files:
        save_system(out / name, sys_)
    print(f"wrote {', '.join(str(out / n) for n, _ in files)}")
    print(f"  controller C: {C.n_states} states; model P^: {model}; {p} output(s), {q} input(s), "
          f"dt = {P_hat.dt:g} s")
    if truth is not None:
        print(f"  ||Delta_o||_inf = {float(truth.gamma):.6g} at {float(truth.frequency_hz):.4g} Hz "
              f"(SLICOT AB13DD), {UNWEIGHTED}")
    print(f"  next: jaxhinf campaign init DIR --procedure 4 --inputs {q} --outputs {p} --samples N "
          f"--dt {P_hat.dt:g} --controller {out / 'controller.npz'} --model {out / 'model.npz'}")
    return 0


def _reference(c, name: str) -> dict:
    """``report --reference-plant``: the norm of what the campaign estimates, from a model of
    the true plant (Procedure 4: the unweighted Delta_o of that plant, (29))."""
    from .. import robust
    from .._campaign import load_system
    from .._hinf import finite_time_norm, hinf_norm

    spec = c.spec
    plant = _plant(name)
    if plant.shape != (spec.n_outputs, spec.n_inputs):
        raise InputError(f"--reference-plant {name} is {plant.shape[0]}x{plant.shape[1]}, the "
                         f"campaign {spec.n_outputs}x{spec.n_inputs} (outputs x inputs)")  # fmt: skip
    if abs(plant.dt - spec.dt) > 1e-6 * spec.dt:
        raise InputError(f"--reference-plant {name}: sample time {plant.dt:g} s, the campaign's "
                         f"{spec.dt:g} s")  # fmt: skip
    if spec.procedure == 4:
        C = load_system(c.directory.file("controller.npz"))
        P_hat = load_system(c.directory.file("model.npz"))
        system = robust.dual_youla(P_hat, C).delta_from_plant(plant)
        what = UNWEIGHTED
    else:
        system, what = plant, "the plant (excitation to record)"
    truth = hinf_norm(system)
    ftn = finite_time_norm(system, spec.N)
    return {"system": what, "plant": name, "hinf_norm": float(truth.gamma),
            "frequency_hz": float(truth.frequency_hz), "method": "SLICOT AB13DD",
            "finite_time_norm": ftn, "N": spec.N}  # fmt: skip
