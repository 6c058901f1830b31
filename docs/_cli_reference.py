"""The command-line reference, generated from the ``jaxhinf`` parser at build time.

``conf.py`` calls :func:`write` before Sphinx reads the sources; the page
``docs/cli_reference.rst`` includes what it writes. Every subcommand (and every ``campaign``
action) gets a section with its usage, its description and one ``.. option::`` entry per
argument, so the reference is always the parser's and ``:option:`` roles can point at an option.
``tests/test_docs_html.py`` checks that every option string of every subcommand is on the site.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

_SPECIAL = re.compile(r"([\\`*|])")


def _text(s: str) -> str:
    """Argparse prose as reST text: the characters reST reads as markup are escaped."""
    s = " ".join(s.split())
    s = _SPECIAL.sub(r"\\\1", s)
    return re.sub(r"(\w)_(\s|$|[,.;:)])", r"\1\\_\2", s)  # a trailing _ would be a reference


def _subparsers(parser: argparse.ArgumentParser) -> list[tuple[str, argparse.ArgumentParser]]:
    for action in parser._actions:  # argparse exposes no public walk over subparsers
        if isinstance(action, argparse._SubParsersAction):
            return list(action.choices.items())
    return []


def walk(parser: argparse.ArgumentParser, prefix: str = "jaxhinf"):
    """``(program, parser)`` of every (sub)command below ``parser``, depth first, in order."""
    out = []
    for name, sub in _subparsers(parser):
        program = f"{prefix} {name}"
        out.append((program, sub))
        out.extend(walk(sub, program))
    return out


def option_strings(parser: argparse.ArgumentParser) -> list[str]:
    """The option strings (``--peak``, ``-o``) of one parser's own arguments, ``--help`` left out."""
    return [
        s
        for a in parser._actions
        if not isinstance(a, argparse._HelpAction)
        for s in a.option_strings
    ]


def _usage(parser: argparse.ArgumentParser, width: int = 78) -> str:
    """The usage as argparse writes it, wrapped to ``width`` (the page's code column)."""
    formatter = argparse.HelpFormatter(parser.prog, width=width)
    formatter.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups)
    return formatter.format_help().rstrip()


def _option_entry(parser: argparse.ArgumentParser, action: argparse.Action) -> list[str]:
    formatter = parser._get_formatter()
    if action.option_strings:
        if action.nargs == 0:
            names = ", ".join(action.option_strings)
        else:
            metavar = formatter._format_args(action, formatter._get_default_metavar_for_optional(action))
            names = ", ".join(f"{s} {metavar}" for s in action.option_strings)
    else:
        names = formatter._format_args(action, formatter._get_default_metavar_for_positional(action))
    help_text = formatter._expand_help(action) if action.help else ""
    lines = [f".. option:: {names}", ""]
    body = _text(help_text) if help_text else "(no description)"
    if body[-1] not in ".!?)":
        body += "."
    if action.choices is not None and not isinstance(action, argparse._SubParsersAction):
        choices = ", ".join(f"``{c}``" for c in action.choices)
        body += f" Choices: {choices}."
    default = action.default
    if (
        action.option_strings
        and action.nargs != 0
        and default not in (None, argparse.SUPPRESS)
        and "default" not in help_text
    ):
        body += f" Default: ``{default}``."
    lines += [f"   {body}", ""]
    return lines


def page(parser: argparse.ArgumentParser) -> str:
    """The reference as reST: one section per (sub)command."""
    lines: list[str] = []
    for program, sub in [("jaxhinf", parser), *walk(parser)]:
        depth = max(program.count(" "), 1)
        title = program  # plain text: headings carry no markup
        lines += [title, ("-" if depth == 1 else "~") * len(title), ""]
        lines += [".. code-block:: text", ""]
        lines += [f"   {line}" for line in _usage(sub).splitlines()] + [""]
        if sub.description:
            lines += [_text(sub.description), ""]
        lines += [f".. program:: {program}", ""]
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            if isinstance(action, argparse._SubParsersAction):
                names = ", ".join(f"``{n}``" for n in action.choices)
                kind = "Commands" if sub is parser else "Actions"
                lines += [f"{kind}: {names} (each below).", ""]
                continue
            lines += _option_entry(sub, action)
    return "\n".join(lines) + "\n"


def write(outdir: Path) -> Path:
    """Write ``outdir/cli_reference.rst`` from :func:`jaxhinf._cli._main.build_parser`."""
    from jaxhinf._cli._main import build_parser

    outdir.mkdir(parents=True, exist_ok=True)
    path = outdir / "cli_reference.rst"
    text = page(build_parser())
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return path
