"""``jaxhinf montecarlo CONFIG`` (a Monte Carlo study file) and ``jaxhinf avis`` (the AVIS study)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._cli_estimate import _positive_int
from ._errors import InputError


def add_montecarlo(subparsers):
    p = subparsers.add_parser(
        "montecarlo",
        help="run a Monte Carlo noise study described by a JSON/TOML file",
        description="Run the study of CONFIG (a .json or .toml file; keys: study = "
        "'power_iteration' | 'lrm_peak', system, n, N, noise_std | snr, n_iter, method, "
        "n_window, orders, truth, seed, batch_size, chunk_size, checkpoint; see "
        "jaxhinf.montecarlo._config) with jaxhinf.montecarlo.run, print its summary and write "
        "summary.md, summary.json, results.npz and figures to --out.",
    )
    p.add_argument("config", help="the study file (.json or .toml)")
    p.add_argument("--out", help="directory for the summary, results and figures")
    p.add_argument("--n", type=_positive_int, help="number of realizations (overrides the file)")
    p.add_argument("--checkpoint", help="checkpoint directory (overrides the file; resumes)")
    p.add_argument("--bootstrap", type=_positive_int, default=1000, help="bootstrap resamples")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _write(out, res, summary, field, truth_line=None):
    from .montecarlo import plot_convergence, plot_histogram

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.md").write_text(summary.to_markdown() + "\n")
    summary.to_json(out / "summary.json")
    flat = {}
    for path, leaf in _leaves(res.results):
        flat[path] = leaf
    np.savez(out / "results.npz", **flat)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    truth = summary.fields[field].truth
    plot_histogram(res.results[field], truth=truth, ax=axes[0], label=field)
    plot_convergence(res.results[field], truth=truth, ax=axes[1])
    fig.tight_layout()
    fig.savefig(out / "montecarlo.png", dpi=120)
    plt.close(fig)


def _leaves(tree, prefix=""):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _leaves(v, f"{prefix}{k}.")
    else:
        yield prefix[:-1] or "value", np.asarray(tree)


def run_montecarlo(args) -> int:
    from .montecarlo import run_config

    res, summary, field = run_config(
        args.config, progress=not args.no_progress, n=args.n, checkpoint=args.checkpoint,
        n_bootstrap=args.bootstrap,
    )  # fmt: skip
    print(summary.to_markdown())
    print(
        f"\n{res.n} realizations ({res.n_resumed} from the checkpoint) on {res.n_devices} "
        f"device(s), {res.throughput:.0f} realizations/s, {res.elapsed:.1f} s"
    )
    if args.out:
        _write(args.out, res, summary, field)
        print(f"wrote {args.out}/summary.md, summary.json, results.npz, montecarlo.png")
    return 0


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
    p.add_argument("--N", type=_positive_int, help="samples per power-iteration experiment (4096)")
    p.add_argument("--iterations", type=_positive_int, help="power iterations (40, as the paper)")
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
        type=_positive_int,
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
    from ._avis_study import run_study, write_report

    if not args.snr > 0:
        raise InputError(f"--snr must be > 0, got {args.snr}")
    out = None if args.no_report else Path(args.out)
    if out is not None:
        if out.exists() and not out.is_dir():
            raise InputError(f"--out {out}: exists and is not a directory")
        print(f"jaxhinf avis: the report goes to {out.resolve()}", flush=True)
    quick = dict(N=1024, n_iter=10, n_ms=512, periods=3) if args.quick else {}
    opts = {**dict(N=4096, n_iter=40, n_ms=2048, periods=4), **quick}
    if args.N:
        opts["N"] = args.N
    if args.iterations:
        opts["n_iter"] = args.iterations
    r = run_study(**opts, snr=args.snr, fit=args.fit, lmi=not args.no_lmi,
                  log=lambda m: print(m, flush=True))  # fmt: skip
    print("\n| method | estimate | error | frequency [Hz] | experiments | samples | time [s] |")
    print("|---|---|---|---|---|---|---|")
    for row in r["rows"]:
        f = row.get("frequency_hz")
        print(f"| {row['method']} | {row['estimate']:.6g} | {row['error']:+.2%} | "
              f"{'' if f is None else f'{f:.2f}'} | {row['experiments']} | {row['samples']} | "
              f"{row['seconds']:.1f} |")  # fmt: skip
    print(f"total {r['seconds']:.1f} s")
    if out is None:
        return 0
    rp = dict(n_iter=1, n_grid=80, n_samples=10) if args.quick else None
    doc = write_report(r, out, n_samples=args.samples, rp_options=rp,
                       log=lambda m: print(m, flush=True))  # fmt: skip
    print("\n" + doc["markdown"].split("## Table I", 1)[1])
    print(f"wrote {out}/avis.md, avis.json and figures (Figs. 4, 10-13)")
    return 0
