"""The design page's import diagram (docs/_design_graph.py): the graph it draws is the one the
code has. Checked on a planted package whose imports are known, on the repository against its
folders, and on the layering of a graph with a cycle."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))
import _design_graph as dg  # noqa: E402


def _plant(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_a_planted_package_gives_exactly_its_imports(tmp_path):
    _plant(tmp_path, {
        "jaxhinf/__init__.py": "from ._top import f as f\nfrom .sub import g as g\n",
        "jaxhinf/_errors.py": "class E(Exception):\n    pass\n",
        # imports only _errors and kernels: base; its lazy import of sub makes it core instead
        "jaxhinf/_top.py": "from ._errors import E\nfrom .kernels import k\n"
                           "def f():\n    from .sub._x import h\n    return h\n",
        "jaxhinf/sub/__init__.py": "from ._x import g as g\n",
        "jaxhinf/sub/_x.py": "import numpy\nfrom .._errors import E\ndef g():\n    pass\n"
                             "def h():\n    pass\n",
        "jaxhinf/__main__.py": "from .sub import g\n",
        "kernels/__init__.py": "from ._k import k as k\n",
        "kernels/_k.py": "import jax\ndef k():\n    pass\n",
    })  # fmt: skip
    graph = dg.import_graph(tmp_path)
    assert graph == {
        "api": {"core", "sub"},
        "base": set(),
        "core": {"base", "kernels", "sub"},
        "sub": {"base"},
        "_cli": {"sub"},  # __main__ is the command line's
        "kernels": set(),
    }
    assert dg.MEMBERS["base"] == ["jaxhinf._errors"] and dg.MEMBERS["core"] == ["jaxhinf._top"]
    rows = dg.layers(graph)
    assert rows["kernels"] == rows["base"] == 0 and rows["sub"] == 1 and rows["core"] == 2
    assert rows["api"] == 3


def test_parts_that_import_each_other_share_a_row():
    graph = {"a": {"b"}, "b": {"a", "c"}, "c": set(), "d": {"a"}}
    assert dg.layers(graph) == {"a": 1, "b": 1, "c": 0, "d": 2}


def test_the_repository_diagram_and_table(tmp_path):
    graph = dg.write(ROOT, tmp_path)
    folders = {p.name for p in (ROOT / "jaxhinf").iterdir() if (p / "__init__.py").is_file()}
    assert set(graph) == folders | {"api", "base", "core", "kernels"}
    assert graph["kernels"] == set()  # the rule tests/test_layout.py enforces, seen here too
    assert "_cli" not in set().union(*(graph[p] for p in graph if p != "_cli"))
    svg = (tmp_path / "imports.svg").read_text()
    assert svg.startswith("<?xml") and all(f">{p}<" in svg or p in svg for p in graph)
    table = (tmp_path / "imports_table.rst").read_text()
    assert all(f"* - ``{p}``" in table for p in graph)
    assert "every part but ``kernels`` imports it" in table  # the arrows left out, said


@pytest.mark.parametrize(
    ("line", "imports"),
    [
        ("import numpy, scipy.linalg\nfrom jax import numpy as jnp\n", set()),  # other libraries
        ("import jaxhinf.nothing_here\n", {"api"}),  # imports the package: its __init__
        ("from . import _missing\n", {"api"}),  # the same, by a relative import
    ],
)
def test_other_libraries_are_left_out_and_the_package_itself_is_api(tmp_path, line, imports):
    _plant(tmp_path, {"jaxhinf/__init__.py": "", "jaxhinf/_a.py": line, "kernels/__init__.py": ""})
    graph = dg.import_graph(tmp_path)
    part = next(k for k, members in dg.MEMBERS.items() if "jaxhinf._a" in members)
    assert part == ("base" if not imports else "core") and graph[part] == imports
