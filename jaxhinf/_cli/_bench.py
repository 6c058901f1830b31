"""``jaxhinf bench``: the benchmark harness of a source checkout."""

from __future__ import annotations

import os
import pkgutil
import subprocess
import sys
from pathlib import Path

from .._errors import UsageError

_NO_CHECKOUT = (
    "the benchmark harness lives in bench/ of a source checkout; run from a checkout of jaxhinf"
)


def find_checkout(package_dir=None, cwd=None) -> Path:
    """The source checkout whose ``bench/`` harness ``jaxhinf bench`` runs.

    Parameters
    ----------
    package_dir : path, optional
        The ``jaxhinf`` package directory (this package's by default); its parent is the
        checkout of an editable install.
    cwd : path, optional
        The current directory (the default), tried second.

    Returns
    -------
    Path
        The first of ``package_dir/..`` and ``cwd`` that holds ``bench/__main__.py``.

    Raises
    ------
    UsageError
        When neither does (an installed wheel carries no harness).
    """
    package_dir = Path(package_dir) if package_dir is not None else Path(__file__).parents[1]
    for root in (package_dir.resolve().parent, Path(cwd or os.getcwd()).resolve()):
        if (root / "bench" / "__main__.py").is_file():
            return root
    raise UsageError(_NO_CHECKOUT)


def bench_names(root) -> list[str]:
    """The benchmarks of the harness in ``root/bench`` (its public modules, as it lists them)."""
    return sorted(
        m.name for m in pkgutil.iter_modules([str(Path(root) / "bench")]) if m.name[0] != "_"
    )


def add_bench(subparsers):
    """``jaxhinf bench``: forward to ``python -m bench`` in the source checkout."""
    p = subparsers.add_parser(
        "bench",
        help="run the benchmark harness of a source checkout (python -m bench)",
        description="Run benchmarks against the peer libraries with `python -m bench` in the "
        "source checkout (the parent of the installed jaxhinf package, else the current "
        "directory). Results go to bench/results/*.json and bench/RESULTS.md (with --quick: "
        "bench/results/quick/). The exit status is the harness's.",
    )
    p.add_argument("names", nargs="*", metavar="NAME", help="benchmarks to run (default: all)")
    p.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    p.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    return p


def run_bench(args) -> int:
    root = find_checkout()
    if not args.list:
        # checked here, before a subprocess starts, so the error names this command
        available = bench_names(root)
        unknown = [n for n in args.names if n not in available]
        if unknown:
            raise UsageError(
                f"unknown benchmark(s) {', '.join(unknown)}; available: {', '.join(available)}"
            )
    cmd = [sys.executable, "-m", "bench", *args.names]
    cmd += ["--quick"] * args.quick + ["--list"] * args.list
    sys.stdout.flush()  # keep our output ahead of the child's
    return subprocess.run(cmd, cwd=root).returncode
