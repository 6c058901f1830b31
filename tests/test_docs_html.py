"""tests/check_docs_html.py (CI runs it on the built site): each rule fails on a planted site.

The pages planted here are written as Sphinx + numpydoc + sphinx-gallery write them (the markup
of a See also, a Returns field list, a gallery figure), so the checker reads what CI's build
writes; the build itself is CI's docs step.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from check_docs_html import check, cli_options

SEE = ('<div class="admonition seealso"><p class="admonition-title">See also</p>'
       '<dl class="simple"><dt><a href="x.html">other</a></dt><dd><p>why</p></dd></dl></div>')
RETURNS_OK = ('<dl class="field-list"><dt class="field-odd">Returns<span class="colon">:</span></dt>'
              '<dd class="field-odd"><dl class="simple"><dt><strong>r</strong> : int</dt>'
              '<dd><p>the count.</p></dd><dt><a href="T.html">T</a></dt><dd></dd></dl></dd></dl>')
RETURNS_BARE = ('<dl class="field-list"><dt class="field-odd">Returns<span class="colon">:</span>'
                '</dt><dd class="field-odd"><dl class="simple"><dt>LocalModels</dt><dd></dd></dl>'
                '</dd></dl>')


def _site(tmp_path: Path, n_api=5, n_see=5, returns=RETURNS_OK, figure=True, option="--quick"):
    site, examples = tmp_path / "html", tmp_path / "examples"
    (site / "api" / "generated").mkdir(parents=True)
    (site / "auto_examples").mkdir()
    examples.mkdir()
    for i in range(n_api):
        body = (SEE if i < n_see else "") + returns
        (site / "api" / "generated" / f"jaxhinf.f{i}.html").write_text(f"<html><body>{body}</body></html>")
    (examples / "study.py").write_text("print(1)\n")
    img = '<img src="../_images/sphx_glr_study_001.png" alt="">' if figure else ""
    (site / "auto_examples" / "study.html").write_text(f"<html><body>{img}</body></html>")
    (site / "cli_reference.html").write_text(f"<html><body><code>{option}</code></body></html>")
    return site, examples


OPTIONS = [("jaxhinf avis", "--quick")]


def test_a_site_that_holds_passes(tmp_path):
    site, examples = _site(tmp_path)
    assert check(site, examples, OPTIONS) == []


def test_see_also_share_below_60_percent_fails(tmp_path):
    site, examples = _site(tmp_path, n_api=5, n_see=2)
    failures = check(site, examples, OPTIONS)
    assert failures == ["only 2 of 5 API pages (40%) have a See also (at least 60% required)"]
    site, examples = _site(tmp_path / "b", n_api=5, n_see=3)  # 60 % holds
    assert check(site, examples, OPTIONS) == []


def test_a_bare_unlinked_return_fails(tmp_path):
    site, examples = _site(tmp_path, returns=RETURNS_BARE)
    failures = check(site, examples, OPTIONS)
    assert len(failures) == 5 and all("Returns entry 'LocalModels'" in f for f in failures)


def test_an_example_without_page_or_figure_fails(tmp_path):
    site, examples = _site(tmp_path, figure=False)
    assert check(site, examples, OPTIONS) == [
        "examples/study.py: its gallery page shows no figure of its own"]
    (site / "auto_examples" / "study.html").unlink()
    assert check(site, examples, OPTIONS) == ["examples/study.py: no gallery page (study.html)"]


def test_an_option_missing_from_the_site_fails(tmp_path):
    site, examples = _site(tmp_path, option="--slow")
    assert check(site, examples, OPTIONS) == [
        "jaxhinf avis --quick: the option appears nowhere on the site"]


def test_a_page_loading_from_a_cdn_fails(tmp_path):
    site, examples = _site(tmp_path)
    (site / "times.html").write_text(
        '<html><head><script src="https://cdn.datatables.net/x.js"></script>'
        '<link rel="stylesheet" href="//cdnjs.example/b.css"><link rel="canonical" '
        'href="https://example.org/"></head><body><script src="_static/local.js"></script>'
        "</body></html>")  # fmt: skip
    assert check(site, examples, OPTIONS) == [
        "times.html: loads https://cdn.datatables.net/x.js from another site",
        "times.html: loads //cdnjs.example/b.css from another site"]


def test_every_subcommand_option_is_enumerated():
    """The checker sees the parser's options, nested campaign actions included."""
    options = cli_options()
    programs = {p for p, _ in options}
    assert {"jaxhinf estimate", "jaxhinf campaign init", "jaxhinf campaign watch"} <= programs
    assert ("jaxhinf estimate", "--peak") in options
    assert ("jaxhinf campaign watch", "--timeout") in options
    assert all(o.startswith("-") for _, o in options) and "--help" not in {o for _, o in options}


def test_no_api_pages_fails(tmp_path):
    (tmp_path / "html").mkdir()
    assert check(tmp_path / "html", tmp_path, OPTIONS)[0].endswith("no API pages (api/generated/*.html)")


@pytest.mark.parametrize("argv", [[], ["a", "b"]])
def test_usage(argv, capsys):
    from check_docs_html import main

    assert main(argv) == 2
    assert "usage:" in capsys.readouterr().err


def test_every_montecarlo_key_is_on_the_reference_page():
    """The study keys the config reader accepts are the ones the reference page describes."""
    import re

    from jaxhinf.montecarlo._config import STUDY_KEYS

    page = (Path(__file__).resolve().parents[1] / "docs" / "cli_reference.rst").read_text()
    section = page[page.index(".. _montecarlo-keys:"):]
    described = set(re.findall(r"^``(\w+)``|, ``(\w+)``|or ``(\w+)``", section, re.M))
    described = {k for t in described for k in t if k}
    accepted = set().union(*STUDY_KEYS.values())
    assert accepted <= described, accepted - described


def test_citation_cff_names_this_version():
    """CITATION.cff (from which the citing page is generated) states the package's version."""
    import re

    import jaxhinf

    cff = (Path(__file__).resolve().parents[1] / "CITATION.cff").read_text()
    assert re.search(r"^cff-version: 1\.2\.0$", cff, re.M)
    assert re.search(rf"^version: {re.escape(jaxhinf.__version__)}$", cff, re.M)
