"""``jaxhinf montecarlo CONFIG`` (a Monte Carlo study file) and ``jaxhinf avis`` (the AVIS study)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._argtypes import positive_int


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
    p.add_argument("--n", type=positive_int, help="number of realizations (overrides the file)")
    p.add_argument("--checkpoint", help="checkpoint directory (overrides the file; resumes)")
    p.add_argument("--bootstrap", type=positive_int, default=1000, help="bootstrap resamples")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _write(out, res, summary, field, truth_line=None):
    from ..montecarlo import plot_convergence, plot_histogram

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
    from ..montecarlo import run_config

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
