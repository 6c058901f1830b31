"""The "How to cite" page's text, generated from ``CITATION.cff`` at build time.

``conf.py`` calls :func:`write`; ``docs/citing.rst`` includes what it writes, so the page and the
file that GitHub, Zenodo and reference managers read never disagree. Reads YAML with PyYAML
(installed with the docs extra, by myst-parser).
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _people(authors: list[dict]) -> list[str]:
    out = []
    for a in authors:
        if "name" in a:
            out.append(a["name"])
        else:
            initials = " ".join(part if part.endswith(".") else
                                "-".join(f"{x[0]}." for x in part.split("-"))
                                for part in a["given-names"].split())  # fmt: skip
            out.append(f"{initials} {a['family-names']}")
    return out


def _and(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def page(cff: dict) -> str:
    """reST: the software's reference and BibTeX entry, then every paper of ``references``."""
    lines = [" ".join(cff["message"].split()), "", "The software:", ""]
    year = cff.get("date-released", "")
    lines += [f"   {_and(_people(cff['authors']))}, *{cff['title']}*, version {cff['version']}"
              f"{', ' + str(year)[:4] if year else ''}, {cff['license']} licence.", ""]  # fmt: skip
    lines += [".. code-block:: bibtex", "", "   @software{jaxhinf,",
              f"     author  = {{{{{' and '.join(_people(cff['authors']))}}}}},",
              f"     title   = {{{cff['title']}}},",
              f"     version = {{{cff['version']}}},",
              f"     license = {{{cff['license']}}}}}", ""]  # fmt: skip
    lines += ["The papers (their venues, years and DOIs where the copies this project works from "
              "state them):", ""]  # fmt: skip
    for ref in cff.get("references", []):
        title = " ".join(ref["title"].split())
        text = f'{_and(_people(ref["authors"]))}, "{title},"'
        if "journal" in ref:
            text += f" *{ref['journal']}*"
        if "year" in ref:
            text += f", {ref['year']}"
        if "doi" in ref:
            text += f", doi:{ref['doi']}"
        text = text[:-2] + '."' if text.endswith(',"') else text + "."
        lines += [f"- {text}"]
    return "\n".join(lines) + "\n"


def write(outdir: Path, cff_path: Path = ROOT / "CITATION.cff") -> Path:
    import yaml

    cff = yaml.safe_load(cff_path.read_text(encoding="utf-8"))
    outdir.mkdir(parents=True, exist_ok=True)
    path = outdir / "citation.rst"
    text = page(cff)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return path
