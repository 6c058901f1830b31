"""``jaxhinf avis``: the AVIS study of Oomen et al. (2014), its report and figures."""

from __future__ import annotations

from pathlib import Path

from .._errors import InputError
from ._argtypes import positive_int

# ----------------------------------------------------------------------------- avis


def add_avis(subparsers):
    p = subparsers.add_parser(
        "avis",
        help="the AVIS uncertainty-modelling study of Oomen et al. (2014)",
        description="The study of Oomen et al. (2014), Secs. II-VI, on the differentiable AVIS "
        "model (jaxhinf.plants.avis, 2x2 z/phi): nominal model P^ of order 8, the dual-Youla "
        "uncertainty Delta_o (29) with the experimental controller, its H-infinity norm by "
        "SLICOT, and the data-driven estimates through the noisy closed loop of Procedure 4: "
        "FRF grid, Procedure 2 (paper) and Lanczos, local rational models + KYP peak. Prints "
        "one table (estimate, error, experiments, samples, time).",
    )
    p.add_argument("--quick", action="store_true", help="small sizes (for a smoke test)")
    p.add_argument("--N", type=positive_int, help="samples per power-iteration experiment (4096)")
    p.add_argument("--iterations", type=positive_int, help="power iterations (40, as the paper)")
    p.add_argument("--snr", type=float, default=1e4, help="closed-loop output SNR (power ratio)")
    p.add_argument(
        "--fit",
        choices=("control_relevant", "balanced"),
        default="control_relevant",
        help="nominal model: control-relevant fit (25) or balanced truncation",
    )
    p.add_argument("--no-lmi", action="store_true", help="skip the KYP certificates")
    p.add_argument(
        "--samples",
        type=positive_int,
        default=100,
        help="boundary Delta sampled for J_WC in Table I (default 100)",
    )
    p.add_argument(
        "--out",
        default="avis-report",
        help="directory for the report: avis.md, avis.json (Table I) and the figures "
        "(default: ./avis-report)",
    )
    p.add_argument("--no-report", action="store_true", help="print the table only, write nothing")
    return p


def run_avis(args) -> int:
    from ..robust import avis_study, write_avis_report
    from ..robust._avis_study._setup import QUICK_LINE

    if not args.snr > 0:
        raise InputError(f"--snr must be > 0, got {args.snr}")
    out = None if args.no_report else Path(args.out)
    if out is not None:
        if out.exists() and not out.is_dir():
            raise InputError(f"--out {out}: exists and is not a directory")
        print(f"jaxhinf avis: the report goes to {out.resolve()}", flush=True)
    if args.quick:
        print(f"{QUICK_LINE}.", flush=True)
    r = avis_study(quick=args.quick, N=args.N, n_iter=args.iterations, snr=args.snr,
                   fit=args.fit, lmi=not args.no_lmi, log=lambda m: print(m, flush=True))  # fmt: skip
    print("\n| method | estimate | error | vs ||Delta_o,N|| | frequency [Hz] | experiments | "
          "samples | time [s] | converged |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for row in r["rows"]:
        f, e = row.get("frequency_hz"), row.get("error_finite_time")
        print(f"| {row['method']} | {row['estimate']:.6g} | {row['error']:+.2%} | "
              f"{'' if e is None else f'{e:+.3%}'} | {'' if f is None else f'{f:.2f}'} | "
              f"{row['experiments']} | {row['samples']} | {row['seconds']:.1f} | "
              f"{row['convergence']} |")  # fmt: skip
    ftn = r["finite_time_norm"]
    print(f"||Delta_o,N||_i2 = {ftn['value']:.6g} at N = {ftn['N']}, "
          f"{ftn['below_hinf_percent']:.3g} % below ||Delta_o||_inf = {r['gamma']:.6g}")  # fmt: skip
    print(f"total {r['seconds']:.1f} s")
    if out is None:
        return 0
    rp = dict(n_iter=1, n_grid=80, n_samples=10) if args.quick else None
    doc = write_avis_report(r, out, n_samples=args.samples, rp_options=rp,
                       log=lambda m: print(m, flush=True))  # fmt: skip
    print("\n" + doc["markdown"].split("## Table I", 1)[1])
    print(f"wrote {out}/avis.md, avis.json and figures (Figs. 4, 10-13)"
          + (f"; {QUICK_LINE.lower()}" if args.quick else ""))  # fmt: skip
    return 0
