"""The ``jaxhinf`` command line: parser, subcommand registry and error reporting.

Adding a subcommand
-------------------
Write two functions, usually in their own module ``jaxhinf/_cli/_<name>.py``:

- ``add_<name>(subparsers) -> argparse.ArgumentParser``: create the subparser with
  ``subparsers.add_parser("<name>", help=..., description=...)``, add its arguments, return it;
- ``run_<name>(args) -> int``: do the work, return the exit status.

then append one tuple ``("<name>", add_<name>, run_<name>)`` to :data:`COMMANDS`.

Errors
------
A user mistake is reported as one line ``jaxhinf <name>: error: <message>`` on stderr with exit
status 2, both by the parser (unknown options, bad option values: raise
``argparse.ArgumentTypeError`` in a ``type=`` function) and while running: ``run_<name>`` lets
:class:`jaxhinf.InputError` (what the library and the commands raise when an argument or a file
is not what was expected) and ``OSError`` (a file that cannot be opened or written) propagate,
and :func:`main` turns them into that line. Anything else, a :class:`jaxhinf.NumericalError`
or any other exception, is an internal failure: one line that names the stage (the innermost
``with jaxhinf._errors.stage(...)`` it was raised in) and the reason, the versions for a bug
report, a pointer to ``--debug`` (which shows the traceback), and exit status 1.
"""

from __future__ import annotations

import argparse
import sys

from .._errors import InputError, stage_of
from ._avis import add_avis, run_avis
from ._bench import add_bench, run_bench
from ._campaign import add_campaign, run_campaign
from ._demo import add_demo, run_demo
from ._estimate import add_estimate, run_estimate
from ._montecarlo import add_montecarlo, run_montecarlo
from ._parser import Parser

# ----------------------------------------------------------------------------- registry

#: ``(name, add, run)`` of every subcommand, in the order ``--help`` lists them.
COMMANDS = [
    ("demo", add_demo, run_demo),
    ("estimate", add_estimate, run_estimate),
    ("bench", add_bench, run_bench),
    ("montecarlo", add_montecarlo, run_montecarlo),
    ("avis", add_avis, run_avis),
    ("campaign", add_campaign, run_campaign),
]


def build_parser() -> argparse.ArgumentParser:
    """The ``jaxhinf`` parser with every subcommand of :data:`COMMANDS`."""
    from .. import __version__

    parser = Parser(
        prog="jaxhinf",
        description="Data-driven H-infinity norm estimation and control (jaxhinf). "
        "Run 'jaxhinf COMMAND --help' for the options of a command.",
    )
    parser.add_argument("--version", action="version", version=f"jaxhinf {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, add, run in COMMANDS:
        p = add(sub)
        if not (isinstance(p, argparse.ArgumentParser) and p.prog.endswith(f" {name}")):
            raise RuntimeError(f"add function of {name!r} must return the subparser {name!r}")
        p.add_argument(
            "--debug", action="store_true", help="show the traceback of any error (for reports)"
        )
        p.set_defaults(_run=run, _parser=p)
    return parser


def _message(err: BaseException) -> str:
    if isinstance(err, OSError) and err.filename is not None:
        return f"{err.filename}: {err.strerror or err}"
    return " ".join(str(err).split()) or type(err).__name__


def _versions() -> str:
    from importlib.metadata import PackageNotFoundError, version

    from .. import __version__

    parts = [f"jaxhinf {__version__}", f"python {sys.version.split()[0]}"]
    for name in ("jax", "numpy", "scipy", "control", "slycot", "cvxpy", "clarabel"):
        try:
            parts.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            parts.append(f"{name} missing")
    return ", ".join(parts)


def main(argv=None) -> int:
    """Run the command line; returns the exit status.

    0 success, 2 a user mistake (a bad option, argument or file), 1 an internal failure.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (``sys.argv[1:]`` by default).
    """
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # name the subcommand in the message, as its own errors do
            args._parser.error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as stop:  # --help, --version and parse errors: status, already printed
        return stop.code if isinstance(stop.code, int) else int(stop.code is not None)
    import warnings

    from .._compile_cache import enable_compilation_cache

    with warnings.catch_warnings(record=True) as seen:  # one line each, not a source excerpt
        warnings.simplefilter("always")
        enable_compilation_cache()  # compiled kernels kept between commands (JAXHINF_NO_...=1: off)
    for w in seen:
        print(f"jaxhinf: warning: {w.message}", file=sys.stderr)
    try:
        return args._run(args)
    except (InputError, OSError) as err:
        if args.debug:
            raise
        # the verdict of an argument or file check: the user's to fix
        print(f"jaxhinf {args.command}: error: {_message(err)}", file=sys.stderr)
        return 2
    except Exception as err:
        if args.debug:
            raise
        where = stage_of(err)
        print(
            f"jaxhinf {args.command}: internal failure"
            + (f" in stage '{where}'" if where else "")
            + f": {type(err).__name__}: {_message(err)}\n"
            f"  This is not a mistake in your input; please report it with this message and "
            f"the versions ({_versions()}).\n"
            f"  Run 'jaxhinf {args.command} ... --debug' for the traceback.",
            file=sys.stderr,
        )
        return 1
