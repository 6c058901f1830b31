"""The documentation: every public name has a numpydoc docstring with an example that runs, and
the concept pages' snippets run.

The names are those of every package's ``__all__`` (``docs/_apigen.py`` lists them; the API
reference is generated from the same list). The docstrings' examples themselves run under
``--doctest-modules`` (pyproject's ``testpaths``); here each public name is checked to have one
that doctest collects from a module under ``jaxhinf/`` or ``kernels/``.
"""

from __future__ import annotations

import doctest
import inspect
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))
import _apigen  # noqa: E402

NAMES = _apigen.public_names()
IDS = [f"{package}.{name}" for package, name, _ in NAMES]


def test_the_names_were_found():
    assert len(NAMES) >= 160
    assert {p for p, _, _ in NAMES} == set(_apigen.PACKAGES)


def test_every_public_name_is_in_one_task_of_the_api_index(monkeypatch):
    where = _apigen.task_of()
    public = {f"{p}.{n}" for p, n, o in NAMES if _apigen.kind(o) != "module"}
    assert set(where) == public, public ^ set(where)
    # a name written into two tasks is refused
    tasks = (*_apigen.TASKS, ("Twice", "planted", "jaxhinf.lrm"))
    monkeypatch.setattr(_apigen, "TASKS", tasks)
    with pytest.raises(ValueError, match=r"jaxhinf.lrm is in two tasks"):
        _apigen.task_of()


@pytest.mark.parametrize(("package", "name", "obj"), NAMES, ids=IDS)
def test_every_public_name_has_a_numpydoc_docstring_with_an_example(package, name, obj):
    doc = _apigen.docstring(package, name, obj)
    assert doc and doc.strip(), f"{package}.{name} has no docstring"
    if _apigen.kind(obj) == "module":
        return  # a subpackage is documented on its reference page, from its docstring
    assert _apigen.has_example(doc), f"{package}.{name}: no Examples section with >>> lines"
    if _apigen.kind(obj) == "data":
        return  # an attribute docstring; tests below run it
    # doctest collects the example from the module that defines the object (--doctest-modules)
    module = inspect.getmodule(inspect.unwrap(obj))
    assert module is not None and module.__name__.startswith("jaxhinf"), (name, module)
    found = doctest.DocTestFinder(recurse=False).find(inspect.unwrap(obj), name, module=module)
    assert any(t.examples for t in found), f"{package}.{name}: doctest finds no example"


def numpydoc_problems(doc: str) -> list[str]:
    """What a docstring lacks for a numpydoc page: ``name : type`` entries with a description
    (a type line of prose is read as the type), and a See Also section."""
    from numpydoc.docscrape import NumpyDocString

    d = NumpyDocString(doc)
    out = []
    for section in ("Parameters", "Other Parameters", "Attributes", "Returns"):
        for p in d[section]:
            label = p.name or p.type
            if not "".join(p.desc).strip() and section != "Returns":
                out.append(f"{section} {label}: no description")
            if len(p.type) > TYPE_LINE:
                out.append(f"{section} {label}: the type line is prose ({len(p.type)} characters)")
    if not d["See Also"]:
        out.append("no See Also")
    return out


TYPE_LINE = 60  # characters: "jax.Array or None, shape (..., q, N), optional" fits
DOCUMENTED = [(p, n, o) for p, n, o in NAMES if _apigen.kind(o) in ("function", "class", "exception")]


@pytest.mark.parametrize(("package", "name", "obj"), DOCUMENTED,
                         ids=[f"{p}.{n}" for p, n, _ in DOCUMENTED])  # fmt: skip
def test_every_docstring_is_numpydoc_with_see_also(package, name, obj):
    """numpydoc's ``name : type`` everywhere (types short, descriptions indented) and a See
    Also on every function and class page (issue 31: API pages like scipy's)."""
    problems = numpydoc_problems(_apigen.docstring(package, name, obj) or "")
    assert not problems, f"{package}.{name}: {problems}"


def test_the_numpydoc_check_fails_on_prose_types_and_missing_see_also():
    prose = "Sum.\n\nParameters\n----------\nx : the first input, any array of the samples\n"
    assert numpydoc_problems(prose) == ["Parameters x: no description", "no See Also"]
    long = "Sum.\n\nParameters\n----------\nx : " + "a" * 61 + "\n    Text.\n"
    assert "Parameters x: the type line is prose (61 characters)" in numpydoc_problems(long)
    good = ("Sum.\n\nParameters\n----------\nx : int\n    The input.\n\nReturns\n-------\n"
            "y : int\n    Twice x.\n\nSee Also\n--------\nabs : other\n")
    assert numpydoc_problems(good) == []


DATA = [(p, n, o) for p, n, o in NAMES if _apigen.kind(o) == "data"]


@pytest.mark.parametrize(("package", "name", "obj"), DATA, ids=[f"{p}.{n}" for p, n, _ in DATA])
def test_the_examples_of_constants_run(package, name, obj):
    """A constant's docstring is a string after its assignment: doctest does not see it."""
    doc = _apigen.docstring(package, name, obj)
    test = doctest.DocTestParser().get_doctest(doc, {}, f"{package}.{name}", None, 0)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    runner.run(test)
    assert runner.failures == 0 and runner.tries > 0


def test_the_check_fails_without_an_example():
    """The rule can fail: a docstring without Examples, and one whose Examples has no >>>."""
    assert not _apigen.has_example("Summary.\n\nParameters\n----------\nx : int\n")
    assert not _apigen.has_example("Summary.\n\nExamples\n--------\nNone here.\n")
    assert _apigen.has_example("Summary.\n\nExamples\n--------\n>>> 1 + 1\n2\n")


PAGES = sorted((ROOT / "docs").rglob("*.rst"))
PAGES = [p for p in PAGES if "_build" not in p.parts and "api" not in p.parts
         and "auto_examples" not in p.parts and ">>> " in p.read_text()]  # fmt: skip


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_the_pages_snippets_run(page):
    """Every ``>>>`` snippet of a hand-written page (getting started, concepts) runs."""
    failures, tries = doctest.testfile(
        str(page),
        module_relative=False,
        optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE,
        verbose=False,
        report=True,
    )
    assert tries > 0 and failures == 0, f"{page}: {failures} of {tries} examples failed"
