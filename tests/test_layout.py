"""The package's layout rules (the design page, docs/design.rst): kernels stand alone, no private name crosses a module
boundary, no import cycle (lazy imports inside functions included)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _modules() -> dict[str, Path]:
    """Dotted name -> file, for jaxhinf/ and kernels/ (installed as jaxhinf.kernels)."""
    out = {}
    for base, prefix in ((ROOT / "jaxhinf", "jaxhinf"), (ROOT / "kernels", "jaxhinf.kernels")):
        for f in base.rglob("*.py"):
            parts = [prefix, *f.relative_to(base).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = f
    return out


MODULES = _modules()


def _where(module: str, line: int) -> str:
    path = MODULES[module]
    return f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}:{line}"


def _package(name: str) -> str:
    return name if MODULES[name].name == "__init__.py" else name.rsplit(".", 1)[0]


def _imports(name: str):
    """``(lineno, target module, imported name or None)`` for every import in module ``name``."""
    tree = ast.parse(MODULES[name].read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name, None
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = _package(name).split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            else:
                base = node.module
            for a in node.names:
                if f"{base}.{a.name}" in MODULES:  # a submodule
                    yield node.lineno, f"{base}.{a.name}", None
                else:
                    yield node.lineno, base, a.name


def _defining_module(module: str, name: str, seen=()) -> str:
    """Follow package re-exports (``from ._x import n as n``) to the module that defines ``name``."""
    if MODULES.get(module) is None or MODULES[module].name != "__init__.py" or module in seen:
        return module
    for _, target, imported in _imports(module):
        if imported == name and target.startswith("jaxhinf"):
            return _defining_module(target, name, (*seen, module))
    return module


def test_kernels_import_nothing_from_the_rest_of_jaxhinf():
    bad = [
        f"{_where(m, line)} imports {target}"
        for m in MODULES
        if m.startswith("jaxhinf.kernels")
        for line, target, _ in _imports(m)
        if target.startswith("jaxhinf") and not target.startswith("jaxhinf.kernels")
    ]
    assert not bad, bad


def test_no_module_imports_another_modules_private_name():
    bad = []
    for m in MODULES:
        for line, target, name in _imports(m):
            if not target.startswith("jaxhinf") or name is None:
                continue
            if name.startswith("_") and not name.startswith("__"):
                bad.append(f"{_where(m, line)} takes {target}.{name}")
        tree = ast.parse(MODULES[m].read_text())
        aliases = {  # local names bound to jaxhinf modules
            a.asname or a.name
            for node in ast.walk(tree)
            if isinstance(node, ast.ImportFrom) and node.level
            for a in node.names
        }
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in aliases
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                bad.append(f"{_where(m, node.lineno)} takes {node.value.id}.{node.attr}")
    assert not bad, bad


def test_no_import_cycles_lazy_imports_included():
    graph = {m: set() for m in MODULES}
    for m in MODULES:
        for _, target, name in _imports(m):
            if not target.startswith("jaxhinf") or (name or "").startswith("__"):
                continue  # `from .. import __version__` reads the package, not a module
            dep = _defining_module(target, name) if name else target
            if dep in MODULES and dep != m and MODULES[dep].name != "__init__.py":
                graph[m].add(dep)
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == "open":
                cycles.append(" -> ".join([*stack[stack.index(d) :], d]))
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, cycles


FILE_LINES_MAX = 450  # lines of code in a file, docstrings left out: a file is one idea
FILE_TOTAL_MAX = 800  # lines in all: the docstrings (See also, References, figures) included
FUNCTION_LINES_MAX = 120  # lines of a function's code, its docstring left out
# Files and functions over the bounds that wait for their split (none left). The lists may only
# shrink: one that meets the bound must leave them (so they always say what is left).
LONG_FILES: set[str] = set()
LONG_FUNCTIONS: set[str] = set()


def _code_lines(node) -> int:
    body = node.body
    first = body[0]
    has_doc = isinstance(first, ast.Expr) and isinstance(
        getattr(first, "value", None), ast.Constant
    )
    start = first.end_lineno + 1 if has_doc and isinstance(first.value.value, str) else node.lineno
    return node.end_lineno - start + 1


def _docstring_lines(tree) -> int:
    """Lines of the module's, classes' and functions' docstrings (what the API pages show)."""
    n = 0
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            first = node.body[0] if node.body else None
            if (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
                    and isinstance(first.value.value, str)):  # fmt: skip
                n += first.end_lineno - first.lineno + 1
    return n


def test_files_and_functions_are_short():
    long_files, long_functions = set(), set()
    for path in MODULES.values():
        where = str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)
        text = path.read_text()
        tree = ast.parse(text)
        total = text.count("\n")
        if total - _docstring_lines(tree) > FILE_LINES_MAX or total > FILE_TOTAL_MAX:
            long_files.add(where)
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                if _code_lines(node) > FUNCTION_LINES_MAX:
                    long_functions.add(f"{where}:{node.name}")
    assert long_files <= LONG_FILES, (
        f"over {FILE_LINES_MAX} lines of code or {FILE_TOTAL_MAX} in all: "
        f"{sorted(long_files - LONG_FILES)}"
    )
    assert long_functions <= LONG_FUNCTIONS, (
        f"over {FUNCTION_LINES_MAX} lines: {sorted(long_functions - LONG_FUNCTIONS)}"
    )
    assert long_files == LONG_FILES, (
        f"now short, leave LONG_FILES: {sorted(LONG_FILES - long_files)}"
    )
    assert long_functions == LONG_FUNCTIONS, (
        f"now short, leave LONG_FUNCTIONS: {sorted(LONG_FUNCTIONS - long_functions)}"
    )


@pytest.mark.parametrize(
    "rule", ["kernels", "private", "cycles", "long file", "long documented file", "long function"]
)
def test_the_rules_catch_what_they_forbid(rule, tmp_path, monkeypatch):
    """Each rule fails on a planted violation (a rule that cannot fail checks nothing)."""
    planted = {
        "kernels": ("jaxhinf.kernels._planted", "from .. import _hinf\n"),
        "private": ("jaxhinf._planted", "from ._hinf import _AB13DD_WORKER\n"),
        "cycles": ("jaxhinf._planted", "def f():\n    from ._planted_b import g\n"),
        "long file": ("jaxhinf._planted", '"""Doc."""\n' + "x = 1\n" * (FILE_LINES_MAX + 1)),
        "long documented file": (
            "jaxhinf._planted",
            'def f():\n    """' + "Doc.\n" * FILE_TOTAL_MAX + '    """\n',
        ),
        "long function": (
            "jaxhinf._planted",
            'def f():\n    """Doc."""\n' + "    x = 1\n" * (FUNCTION_LINES_MAX + 1),
        ),
    }[rule]
    files = {planted[0]: planted[1]}
    if rule == "cycles":
        files["jaxhinf._planted_b"] = "from ._planted import f\ndef g():\n    pass\n"
    fake = dict(MODULES)
    for name, text in files.items():
        path = tmp_path / (name.rsplit(".", 1)[1] + ".py")
        path.write_text(text)
        fake[name] = path
    monkeypatch.setitem(globals(), "MODULES", fake)
    test = {
        "kernels": test_kernels_import_nothing_from_the_rest_of_jaxhinf,
        "private": test_no_module_imports_another_modules_private_name,
        "cycles": test_no_import_cycles_lazy_imports_included,
        "long file": test_files_and_functions_are_short,
        "long documented file": test_files_and_functions_are_short,
        "long function": test_files_and_functions_are_short,
    }[rule]
    with pytest.raises(AssertionError):
        test()


def test_every_package_is_installed():
    """A subpackage missing from pyproject's list works editable and breaks a regular install."""
    import tomllib

    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    found = {m for m, path in MODULES.items() if path.name == "__init__.py"}
    assert found == listed, (sorted(found - listed), sorted(listed - found))


@pytest.mark.parametrize(
    "package",
    [
        "jaxhinf",
        "jaxhinf.kernels",
        "jaxhinf.robust",
        "jaxhinf.plants",
        "jaxhinf.tuning",
        "jaxhinf.montecarlo",
    ],
)
def test_all_lists_exactly_the_public_names(package):
    """``__all__`` (what the API reference documents) is every public name the package has."""
    import importlib
    import inspect

    mod = importlib.import_module(package)
    public = {
        n
        for n in dir(mod)
        if not n.startswith("_") and (not inspect.ismodule(getattr(mod, n)) or n in mod.__all__)
    }
    assert sorted(mod.__all__) == sorted(public)
    assert len(set(mod.__all__)) == len(mod.__all__)


def _public_packages() -> tuple[str, ...]:
    """The packages whose ``__all__`` is the public API: the API reference's list."""
    import sys

    sys.path.insert(0, str(ROOT / "docs"))
    import _apigen

    return tuple(_apigen.PACKAGES)


#: the packages whose ``__all__`` is the public API (what the API reference documents)
PUBLIC_PACKAGES = _public_packages()


def _functions_of(name: str, obj: object) -> list[tuple[str, object]]:
    """The functions a public name stands for: a function (a wrapper such as a jitted function
    or a decorator's, unwrapped), or a class's own ``__init__`` (not a dataclass's generated
    one) and its public methods, class methods, static methods and property getters."""
    import inspect

    if inspect.isclass(obj):
        out = []
        init = vars(obj).get("__init__")
        if inspect.isfunction(init) and not getattr(obj, "__dataclass_fields__", None):
            out.append((f"{name}.__init__", init))
        for attr, value in vars(obj).items():
            if isinstance(value, classmethod | staticmethod):
                value = value.__func__
            elif isinstance(value, property):
                value = value.fget
            if not attr.startswith("_") and inspect.isfunction(value):
                out.append((f"{name}.{attr}", value))
        return out
    if inspect.isfunction(obj) or (callable(obj) and hasattr(obj, "__wrapped__")):
        return [(name, inspect.unwrap(obj))]
    return []


def _unannotated(objects: dict[str, object]) -> list[str]:
    """``name (what lacks an annotation)`` for every function of :func:`_functions_of` the
    ``objects`` (public name -> object) stand for with a parameter (``self``, ``cls``,
    ``*args`` and ``**kwargs`` aside) or a return (``__init__`` aside) left unannotated."""
    import inspect

    bad = []
    for name, obj in objects.items():
        for qualname, f in _functions_of(name, obj):
            sig = inspect.signature(f)  # follows __wrapped__ to the decorated function
            missing = [
                n
                for n, p in sig.parameters.items()
                if n not in ("self", "cls")
                and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
                and p.annotation is p.empty
            ]
            if sig.return_annotation is sig.empty and not qualname.endswith(".__init__"):
                missing.append("return")
            if missing:
                bad.append(f"{qualname} ({', '.join(missing)})")
    return bad


def test_every_public_function_is_annotated():
    """Every public function and every public method of a public class annotates its
    parameters and its return (``jax.Array``, ``ArrayLike``, ``StateSpace``, ...)."""
    import importlib

    objects = {}
    for package in PUBLIC_PACKAGES:
        mod = importlib.import_module(package)
        objects.update({f"{package}.{n}": getattr(mod, n) for n in mod.__all__})
    bad = _unannotated(objects)
    assert not bad, f"{len(bad)} public functions lack annotations: {'; '.join(bad)}"


def test_the_annotation_rule_catches_what_it_forbids():
    import functools

    def planted(x, y: int = 0, *args, **kwargs):
        return x

    def annotated(x: int, *args, **kwargs) -> int:
        return x

    class Planted:
        def __init__(self, a, b: int = 0):
            self.a = a

        def method(self, c: int):
            return c

        @classmethod
        def build(cls, d) -> Planted:
            return cls(d)

        @staticmethod
        def helper(e: int) -> int:
            return e

        @property
        def size(self):
            return 1

        def _private(self, f):
            return f

    wrapped = functools.wraps(planted)(lambda *a, **k: planted(*a, **k))
    assert _unannotated({"annotated": annotated}) == []
    assert _unannotated({"planted": planted, "Planted": Planted, "wrapped": wrapped}) == [
        "planted (x, return)",
        "Planted.__init__ (a)",
        "Planted.method (return)",
        "Planted.build (d)",
        "Planted.size (return)",
        "wrapped (x, return)",
    ]


# what a file outside the repository would be cited by (built so that this file cites nothing)
_OUTSIDE = ("DESIGN" + ".md", "../" + "shared/", "STYLE" + ".md")
_TEXT = {".py", ".rst", ".md", ".toml", ".txt", ".cfg", ".sh", ".yml", ".yaml"}
_SKIP = {"_build", "auto_examples", "generated", "_generated", "results", "__pycache__", "output"}


def _citations_outside(root: Path) -> list[str]:
    """``path:line: text`` for every line of the repository's own text files that cites a file
    outside it (the project's starting documents live beside the checkout, not in it)."""
    bad = []
    files = [f for f in (root / "README.md", root / "pyproject.toml") if f.is_file()]
    for top in ("jaxhinf", "kernels", "tests", "bench", "examples", "docs", ".ci"):
        files += [f for f in (root / top).rglob("*") if f.is_file()
                  and (f.suffix in _TEXT or f.parent.name == ".ci")
                  and not _SKIP & set(f.relative_to(root).parts)]  # fmt: skip
    for f in files:
        for i, line in enumerate(f.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if any(c in line for c in _OUTSIDE):
                bad.append(f"{f.relative_to(root)}:{i}: {line.strip()}")
    return bad


def test_nothing_cites_a_file_outside_the_repository(tmp_path):
    assert not _citations_outside(ROOT), _citations_outside(ROOT)
    # and the rule sees a planted citation
    (tmp_path / "docs").mkdir()
    (tmp_path / "README.md").write_text("ok\n")
    (tmp_path / "docs" / "page.rst").write_text("see " + _OUTSIDE[0] + " for the rules\n")
    assert _citations_outside(tmp_path) == [f"docs/page.rst:1: see {_OUTSIDE[0]} for the rules"]


def _bench_copies(bench: Path, reference: Path) -> list[str]:
    """Functions that a bench/ module defines under a name tests/_reference.py defines: the
    benchmarks import their references and random systems (bench/_references.py), never copy."""
    shared = {
        n.name for n in ast.parse(reference.read_text()).body if isinstance(n, ast.FunctionDef)
    }
    bad = []
    for f in sorted(bench.glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.FunctionDef) and node.name.lstrip("_") in shared:
                bad.append(f"{f.name}:{node.lineno} defines {node.name}")
    return bad


def test_bench_copies_no_reference_of_the_tests(tmp_path):
    assert not _bench_copies(ROOT / "bench", ROOT / "tests" / "_reference.py")
    (tmp_path / "planted.py").write_text("def _rel_err(a, b):\n    return 0.0\n")
    assert _bench_copies(tmp_path, ROOT / "tests" / "_reference.py") == [
        "planted.py:1 defines _rel_err"
    ]


#: what an algorithm needs and a command line does not: the numerical libraries and the kernels
NUMERICAL = ("scipy", "jax.numpy", "jax.lax", "jax.scipy", "jaxhinf.kernels")


def _cli_algorithms() -> list[str]:
    """Numerics under ``jaxhinf/_cli/``: an import of :data:`NUMERICAL` or a use of
    ``numpy.linalg`` / ``numpy.fft``. The command line parses, calls the library, formats."""
    bad = []
    for m, path in MODULES.items():
        if not m.startswith("jaxhinf._cli"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in ("linalg", "fft"):
                if isinstance(node.value, ast.Name) and node.value.id in ("np", "numpy"):
                    bad.append(f"{_where(m, node.lineno)} uses numpy.{node.attr}")
        for line, target, _ in _imports(m):
            if any(target == n or target.startswith(n + ".") for n in NUMERICAL):
                bad.append(f"{_where(m, line)} imports {target}")
    return bad


def test_the_command_line_defines_no_algorithm(tmp_path, monkeypatch):
    assert not _cli_algorithms(), _cli_algorithms()
    path = tmp_path / "_planted.py"
    path.write_text(
        "import numpy as np\nfrom scipy.signal import periodogram\n\n\n"
        "def f(G):\n    return np.linalg.svd(G)\n"
    )
    monkeypatch.setitem(globals(), "MODULES", {**MODULES, "jaxhinf._cli._planted": path})
    found = sorted(b.rsplit(" ", 1)[-1] for b in _cli_algorithms())
    assert found == ["numpy.linalg", "scipy.signal"], found


def _errors_outside_the_error_module() -> list[str]:
    """Exception classes defined anywhere but ``jaxhinf/_errors.py`` (the one hierarchy)."""
    bad = []
    for m, path in MODULES.items():
        if m == "jaxhinf._errors":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and any(
                (isinstance(b, ast.Name) and b.id.endswith(("Error", "Exception", "Locked")))
                or (isinstance(b, ast.Attribute) and b.attr.endswith(("Error", "Exception")))
                for b in node.bases
            ):
                bad.append(f"{_where(m, node.lineno)} defines {node.name}")
    return bad


def test_every_error_class_is_in_the_error_module(tmp_path, monkeypatch):
    assert not _errors_outside_the_error_module(), _errors_outside_the_error_module()
    path = tmp_path / "_planted.py"
    path.write_text("from ._errors import InputError\n\n\nclass PlantedError(InputError):\n"
                    "    pass\n")  # fmt: skip
    monkeypatch.setitem(globals(), "MODULES", {**MODULES, "jaxhinf._planted": path})
    assert [b.rsplit(" ", 1)[-1] for b in _errors_outside_the_error_module()] == ["PlantedError"]


def _status_codes_outside_the_table() -> list[str]:
    """Integer literals bound to status-like names (``STATUS_*``, or a status word in capitals
    such as ``CONVERGED``) anywhere but the one table, kernels/_status.py."""
    words = {w.upper().replace("-", "_") for w in _status_words()}
    bad = []
    for m, path in MODULES.items():
        if m == "jaxhinf.kernels._status":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.Constant):
                value = node.value.value
                if not isinstance(value, int) or isinstance(value, bool):
                    continue
                for t in node.targets:
                    if isinstance(t, ast.Name) and (t.id.startswith("STATUS_") or t.id in words):
                        bad.append(f"{_where(m, node.lineno)} sets {t.id} = {value}")
    return bad


def _status_words() -> tuple[str, ...]:
    tree = ast.parse(MODULES["jaxhinf.kernels._status"].read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and node.targets[0].id == "STATUS_WORDS":
            return ast.literal_eval(node.value)
    raise AssertionError("kernels/_status.py defines no STATUS_WORDS")


def test_status_codes_are_defined_once_in_the_kernels_table(tmp_path, monkeypatch):
    assert not _status_codes_outside_the_table(), _status_codes_outside_the_table()
    from jaxhinf import Status, kernels

    assert [s.code for s in Status] == [kernels.STATUS_WORDS.index(str(s)) for s in Status]
    assert sorted(map(str, Status)) == sorted(kernels.STATUS_WORDS)
    # a planted second numbering is caught
    path = tmp_path / "_planted.py"
    path.write_text("CONVERGED = 0\nSTATUS_DONE = 3\n")
    monkeypatch.setitem(globals(), "MODULES", {**MODULES, "jaxhinf._planted": path})
    assert [b.split(" sets ")[1] for b in _status_codes_outside_the_table()] == [
        "CONVERGED = 0",
        "STATUS_DONE = 3",
    ]
