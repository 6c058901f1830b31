"""``jaxhinf campaign``: a resumable measurement campaign on a lab rig, through files.

``init`` describes it, ``next`` writes the excitation of the experiment waited for, the rig
applies it and writes its record, ``tell`` validates the record and advances (or refuses it
with one line and changes nothing), ``status`` and ``report`` say where the estimate stands.
``simulate`` is a rig in software (for tests and rehearsal). Every command is safe to kill at
any point and to rerun; the state is the library's ``PowerIteration`` (``DIR/state.npz``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .._errors import InputError
from ._argtypes import int_list, line_range, positive_float, positive_int
from ._campaign_systems import PLANTS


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
                   help=f"power campaigns: a model of the true plant ({' or '.join(PLANTS)} or a "
                   "saved system): the report adds the norm of what was estimated (Procedure 4: "
                   "the unweighted Delta_o of this plant) by SLICOT AB13DD")
    _add_systems(sub)
    q = sub.add_parser("simulate", help="answer the waiting excitation with a simulated rig")
    q.add_argument("dir", metavar="DIR")
    q.add_argument("--plant", required=True, metavar="NAME|FILE",
                   help=f"{' or '.join(PLANTS)} (AVIS: the 2x2 z/phi plant) or a saved system")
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
    from ._campaign_report import report, status
    from ._campaign_systems import simulate, systems

    return {"init": _init, "next": _next, "tell": _tell, "status": status, "report": report,
            "simulate": simulate, "systems": systems}[args.action](args)  # fmt: skip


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
                                  constraint=kind, level=level,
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
    from ._campaign_report import verdict

    seq = c.tell(args.record)
    s = c.summary()
    if c.spec.kind == "power":
        state = (f"finished ({s['status']}: {s['stopped_by']})" if s["done"]
                 else f"next is experiment {seq + 1}")  # fmt: skip
        so_far = (f"estimate {s['gamma']:.6g} after {s['n_iterations']} iteration(s), "
                  + verdict(s) if s["n_iterations"]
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
        from ._campaign_report import format_status

        print(format_status(c.summary(), c))
        return 0
    again = f"; run 'jaxhinf campaign watch {args.dir}' to go on"
    if r.stopped == "timeout":
        print(f"jaxhinf campaign watch: no record accepted for {args.timeout:g} s{again}",
              file=sys.stderr)  # fmt: skip
        return 3
    print(f"jaxhinf campaign watch: stopped by signal {caught[0] if caught else '?'}{again}",
          file=sys.stderr)  # fmt: skip
    return 128 + (caught[0] if caught else 0)
