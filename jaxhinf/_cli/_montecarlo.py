"""``jaxhinf montecarlo CONFIG`` (a Monte Carlo study file) and ``jaxhinf avis`` (the AVIS study)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._argtypes import nonnegative_int, positive_float, positive_int


def _host_port(text: str) -> str:
    import argparse

    from .._errors import InputError
    from ..montecarlo._distributed import parse_host_port

    try:
        parse_host_port(text)
    except InputError:
        raise argparse.ArgumentTypeError(
            f"expected HOST:PORT (the address of process 0 and a free port in 1..65535, e.g. "
            f"node017:12345), got {text!r}"
        ) from None
    return text.strip()


def add_montecarlo(subparsers):
    p = subparsers.add_parser(
        "montecarlo",
        help="run a Monte Carlo noise study described by a JSON/TOML file",
        description="Run the study of CONFIG (a .json or .toml file; keys: study = "
        "'power_iteration' | 'lrm_peak', system, n, N, noise_std | snr, n_iter, method, "
        "n_window, orders, truth, seed, batch_size, chunk_size, checkpoint, distributed, "
        "distributed_timeout; each is described on the documentation's command-line "
        "reference, and examples/study.toml is one) with jaxhinf.montecarlo.run, print its summary and write "
        "summary.md, summary.json, results.npz and figures to --out. With --distributed or "
        "--coordinator/--num-processes/--process-id, one process of a job over several hosts: "
        "only process 0 prints, writes --out and the checkpoint (a directory all processes "
        "must share); a lost process ends the others after --timeout, and rerunning the same "
        "commands resumes from the checkpoint.",
    )
    p.add_argument("config", help="the study file (.json or .toml)")
    p.add_argument("--out", help="directory for the summary, results and figures")
    p.add_argument("--n", type=positive_int, help="number of realizations (overrides the file)")
    p.add_argument("--checkpoint", help="checkpoint directory (overrides the file; resumes)")
    p.add_argument("--bootstrap", type=positive_int, default=1000, help="bootstrap resamples")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    g = p.add_argument_group("several processes and hosts (jax.distributed)")
    g.add_argument(
        "--distributed", action="store_true",
        help="join the SLURM (srun) or Open MPI (mpirun) job this process runs in",
    )  # fmt: skip
    g.add_argument("--coordinator", type=_host_port, metavar="HOST:PORT",
                   help="address of process 0 and a free port (with the next two options)")
    g.add_argument("--num-processes", type=positive_int, metavar="K",
                   help="number of processes of the job")
    g.add_argument("--process-id", type=nonnegative_int, metavar="I",
                   help="this process's id, 0..K-1 (process 0 hosts the coordinator)")
    g.add_argument(
        "--timeout", type=positive_float, metavar="SECONDS",
        help="a process silent this long counts as lost and the job ends with a non-zero "
        "status (default 60)",
    )  # fmt: skip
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
    from ..montecarlo import load_config, run_config
    from ..montecarlo._config import distributed_options
    from ..montecarlo._distributed import initialize, leave_job

    config = load_config(args.config)
    # the job is joined before anything touches a device (run_config computes the truth)
    options = distributed_options(config)
    multi = initialize(
        distributed=args.distributed or options["distributed"],
        coordinator=args.coordinator, num_processes=args.num_processes,
        process_id=args.process_id,
        timeout=args.timeout if args.timeout is not None else options["timeout"],
    )  # fmt: skip
    try:
        res, summary, field = run_config(
            config, base_dir=Path(args.config).parent, progress=not args.no_progress, n=args.n,
            checkpoint=args.checkpoint, n_bootstrap=args.bootstrap,
        )  # fmt: skip
    except Exception as err:
        if not multi or args.debug:
            raise
        leave_job(err)  # at once: the others may be waiting for this process in a collective
    import jax

    if jax.process_index() != 0:  # process 0 reports and writes for the whole job
        return 0
    print(summary.to_markdown())
    print(
        f"\n{res.n} realizations ({res.n_resumed} from the checkpoint) on {res.n_devices} "
        f"device(s)"
        + (f" of {res.n_processes} processes" if res.n_processes > 1 else "")
        + f", {res.throughput:.0f} realizations/s, {res.elapsed:.1f} s"
    )
    if args.out:
        _write(args.out, res, summary, field)
        print(f"wrote {args.out}/summary.md, summary.json, results.npz, montecarlo.png")
    return 0
