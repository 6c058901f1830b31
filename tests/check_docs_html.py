"""Checks over the built documentation site (CI runs it after the docs build).

    python tests/check_docs_html.py docs/_build/html

- at least 60 % of the API pages (``api/generated/*.html``) have a "See also";
- every entry of every Returns section names a linked type or is described;
- every script of ``examples/`` has a gallery page with at least one figure of its own;
- every option of every ``jaxhinf`` subcommand appears on the site;
- no page loads a script, stylesheet or image from another site (nothing from a CDN).

Exit status 0 when all hold, 1 with one line per failure otherwise. Only the standard library
and jaxhinf's parser are used (the HTML is parsed with :mod:`html.parser`).
"""

from __future__ import annotations

import sys
from html.parser import HTMLParser
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SEE_ALSO_SHARE = 0.6


class Node:
    """An element of the page: tag, attributes, children (nodes and text)."""

    def __init__(self, tag: str, attrs: dict[str, str], parent: Node | None):
        self.tag, self.attrs, self.parent, self.children = tag, attrs, parent, []

    def text(self) -> str:
        return "".join(c if isinstance(c, str) else c.text() for c in self.children)

    def iter(self):
        yield self
        for c in self.children:
            if isinstance(c, Node):
                yield from c.iter()

    def classes(self) -> set[str]:
        return set(self.attrs.get("class", "").split())


_VOID = {"br", "img", "hr", "meta", "link", "input", "col", "area", "base", "source", "wbr"}


class _Builder(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.root = Node("root", {}, None)
        self.cur = self.root

    def handle_starttag(self, tag, attrs):
        node = Node(tag, {k: v or "" for k, v in attrs}, self.cur)
        self.cur.children.append(node)
        if tag not in _VOID:
            self.cur = node

    def handle_endtag(self, tag):
        n = self.cur
        while n is not self.root and n.tag != tag:
            n = n.parent
        if n is not self.root:
            self.cur = n.parent

    def handle_data(self, data):
        self.cur.children.append(data)


def parse(html: str) -> Node:
    b = _Builder()
    b.feed(html)
    b.close()
    return b.root


def has_see_also(page: Node) -> bool:
    """numpydoc's See Also: an admonition ``seealso`` (or a rubric) titled "See also"."""
    for n in page.iter():
        if "seealso" in n.classes():
            return True
        if "admonition-title" in n.classes() and n.text().strip().lower() == "see also":
            return True
    return False


def returns_problems(page: Node) -> list[str]:
    """The Returns entries (``dt`` of the field list) that are neither linked nor described."""
    bad = []
    for n in page.iter():
        if n.tag != "dt" or not any(c.startswith("field-") for c in n.classes()):
            continue
        if n.text().strip().rstrip(":").strip() not in ("Returns", "Yields"):
            continue
        dd = n.parent.children[n.parent.children.index(n) + 1 :]
        body = next((c for c in dd if isinstance(c, Node) and c.tag == "dd"), None)
        if body is None:
            continue
        for entry in body.iter():
            if entry.tag != "dt":
                continue
            linked = any(x.tag == "a" for x in entry.iter())
            sib = entry.parent.children
            desc = next((c for c in sib[sib.index(entry) + 1 :] if isinstance(c, Node)), None)
            described = desc is not None and desc.tag == "dd" and desc.text().strip() != ""
            if not (linked or described):
                bad.append(" ".join(entry.text().split()))
    return bad


def own_figures(page: Node, name: str) -> int:
    """Images of the page that the gallery made for this example (``sphx_glr_<name>_NNN``)."""
    return sum(
        1
        for n in page.iter()
        if n.tag == "img" and f"sphx_glr_{name}_" in n.attrs.get("src", "")
        and "thumb" not in n.attrs.get("src", "")
    )


def external_resources(page: Node) -> list[str]:
    """``src``/``href`` of scripts, stylesheets and images that point to another site."""
    out = []
    for n in page.iter():
        url = {"script": n.attrs.get("src", ""), "img": n.attrs.get("src", ""),
               "link": n.attrs.get("href", "")}.get(n.tag, "")  # fmt: skip
        if n.tag == "link" and "stylesheet" not in n.attrs.get("rel", "") and "preload" not in n.attrs.get("rel", ""):
            continue
        if url.startswith(("http://", "https://", "//")):
            out.append(url)
    return out


def cli_options() -> list[tuple[str, str]]:
    """``(program, option)`` of every option of every ``jaxhinf`` (sub)command."""
    sys.path.insert(0, str(ROOT / "docs"))
    import _cli_reference

    from jaxhinf._cli._main import build_parser

    return [(program, opt) for program, p in _cli_reference.walk(build_parser())
            for opt in _cli_reference.option_strings(p)]  # fmt: skip


def check(site: Path, examples: Path = ROOT / "examples", options=None) -> list[str]:
    """Every failure, one line each (empty when the site passes)."""
    failures = []
    api = sorted((site / "api" / "generated").glob("*.html"))
    if not api:
        return [f"{site}: no API pages (api/generated/*.html)"]
    with_see_also = 0
    for f in api:
        page = parse(f.read_text(encoding="utf-8"))
        with_see_also += has_see_also(page)
        failures += [f"{f.name}: Returns entry {e!r} is neither linked nor described"
                     for e in returns_problems(page)]  # fmt: skip
    share = with_see_also / len(api)
    if share < SEE_ALSO_SHARE:
        failures.append(f"only {with_see_also} of {len(api)} API pages ({share:.0%}) have a "
                        f"See also (at least {SEE_ALSO_SHARE:.0%} required)")  # fmt: skip
    for script in sorted(examples.glob("*.py")):
        page_file = site / "auto_examples" / f"{script.stem}.html"
        if not page_file.is_file():
            failures.append(f"examples/{script.name}: no gallery page ({page_file.name})")
            continue
        if own_figures(parse(page_file.read_text(encoding="utf-8")), script.stem) == 0:
            failures.append(f"examples/{script.name}: its gallery page shows no figure of its own")
    texts = []
    for f in sorted(site.rglob("*.html")):
        page = parse(f.read_text(encoding="utf-8"))
        failures += [f"{f.relative_to(site)}: loads {url} from another site"
                     for url in external_resources(page)]  # fmt: skip
        if "_modules" not in f.parts:
            texts.append(page.text())
    text = "\n".join(texts)
    for program, opt in options if options is not None else cli_options():
        if opt not in text:
            failures.append(f"{program} {opt}: the option appears nowhere on the site")
    return failures


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python tests/check_docs_html.py SITE_DIR", file=sys.stderr)
        return 2
    failures = check(Path(argv[0]))
    for line in failures:
        print(line)
    api = len(list((Path(argv[0]) / "api" / "generated").glob("*.html")))
    print(f"docs site: {api} API pages; {len(failures)} failure(s)")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
