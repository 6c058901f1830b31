"""The API reference, generated from every package's ``__all__`` at build time.

``conf.py`` calls :func:`write_pages` before Sphinx reads the sources, so a name added to an
``__all__`` gets its page without a hand edit. ``tests/test_docs.py`` uses :func:`public_names`
and :func:`docstring` to check that every one of those names has a numpydoc docstring with an
``Examples`` section. Nothing here imports Sphinx (the test suite runs without the docs extra).
"""

from __future__ import annotations

import ast
import importlib
import inspect
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: the packages whose ``__all__`` is the public surface, in the reference's order
PACKAGES = (
    "jaxhinf",
    "jaxhinf.kernels",
    "jaxhinf.plants",
    "jaxhinf.robust",
    "jaxhinf.tuning",
    "jaxhinf.montecarlo",
)

#: the API index by task: ``(task, what it is for, names)``; a name is ``package.name`` or a
#: whole package (every name of its ``__all__``). Every public name belongs to exactly one task
#: (``tests/test_docs.py`` checks it).
TASKS = (
    ("Systems", "state-space models, conversions, interconnections, frequency responses",
     "jaxhinf.StateSpace jaxhinf.as_statespace jaxhinf.c2d jaxhinf.is_stable jaxhinf.series "
     "jaxhinf.parallel jaxhinf.feedback jaxhinf.lft jaxhinf.append jaxhinf.freqresp "
     "jaxhinf.sigma_max jaxhinf.hinf_norm jaxhinf.HinfResult"),
    ("Simulation", "lifted (Toeplitz) simulation, exact and batched",
     "jaxhinf.simulate jaxhinf.lifted_matrix jaxhinf.markov jaxhinf.toeplitz_matvec "
     "jaxhinf.toeplitz_rmatvec jaxhinf.aligned_empty"),
    ("Estimation from experiments", "power iterations and Lanczos on time-reversal experiments",
     "jaxhinf.Experiment jaxhinf.power_iteration jaxhinf.PowerIteration "
     "jaxhinf.PowerIterationResult jaxhinf.finite_time_norm jaxhinf.Status "
     "jaxhinf.STATUS_MESSAGES"),
    ("Local models and KYP", "FRFs, local rational and polynomial models, certified peaks",
     "jaxhinf.multisine jaxhinf.Multisine jaxhinf.excited_bins jaxhinf.dft jaxhinf.split_periods "
     "jaxhinf.etfe jaxhinf.h1 jaxhinf.FrfEstimate jaxhinf.lrm jaxhinf.lpm jaxhinf.LocalModels "
     "jaxhinf.Descriptor jaxhinf.local_peak jaxhinf.LocalPeakResult "
     "jaxhinf.finite_frequency_linf jaxhinf.LinfResult jaxhinf.hinf_from_local_models "
     "jaxhinf.LocalHinfResult jaxhinf.model_sensitivity jaxhinf.ModelSensitivity "
     "jaxhinf.periodicity_test jaxhinf.PeriodicityResult"),
    ("Measured records (I/O)", "reading measurement files and estimating from them",
     "jaxhinf.read_io_data jaxhinf.IOData jaxhinf.hinf_from_records jaxhinf.RecordsEstimate "
     "jaxhinf.detect_periods jaxhinf.detect_lines jaxhinf.band_edge_warning "
     "jaxhinf.load_system jaxhinf.save_system"),
    ("Campaigns", "experiments on a lab rig through excitation and record files",
     "jaxhinf.Campaign jaxhinf.CampaignSpec jaxhinf.CampaignRig"),
    ("Robust control", "dual-Youla model sets, four-block criteria, synthesis, the AVIS study",
     "jaxhinf.robust"),
    ("Plants", "the AVIS, twin-rotor and two-mass models", "jaxhinf.plants"),
    ("Controller tuning", "IDDA with NN gradient estimates and actuator constraints, baselines",
     "jaxhinf.tuning"),
    ("Monte Carlo", "noise studies over many realizations, summaries, plots",
     "jaxhinf.montecarlo"),
    ("Errors", "what jaxhinf raises",
     "jaxhinf.JaxhinfError jaxhinf.InputError jaxhinf.InputTypeError jaxhinf.ShapeError "
     "jaxhinf.SampleTimeError jaxhinf.OrderError jaxhinf.UnstableSystemError "
     "jaxhinf.IllPosedError jaxhinf.NumericalError jaxhinf.NonFiniteError jaxhinf.SolverError"),
    ("Kernels", "the JAX kernels under the library (they import nothing from jaxhinf)",
     "jaxhinf.kernels"),
)


def task_of() -> dict[str, str]:
    """``package.name`` -> its task in :data:`TASKS` (subpackage modules themselves left out)."""
    out: dict[str, str] = {}
    for package, name, obj in public_names():
        if kind(obj) == "module":
            continue
        full = f"{package}.{name}"
        for task, _, names in TASKS:
            for entry in names.split():
                if entry == full or (entry == package and entry != "jaxhinf"):
                    if full in out:
                        raise ValueError(f"{full} is in two tasks: {out[full]!r}, {task!r}")
                    out[full] = task
    return out


def _by_task_page() -> str:
    where = task_of()
    objects = {f"{p}.{n}": (p, n, o) for p, n, o in public_names()}
    lines = [".. _api-by-task:", "", "The API by task", "===============", "",
             "Every public name once, grouped by what it is for; the package pages list the same "
             "names by kind.", ""]  # fmt: skip
    for task, blurb, names in TASKS:
        rows = []
        for entry in names.split():  # the order written in TASKS, a package's in its __all__
            members = [f for f in where if f == entry or f.rsplit(".", 1)[0] == entry]
            for full in members if entry != "jaxhinf" else []:
                package, name, obj = objects[full]
                rows.append((f":{_ROLE[kind(obj)]}:`~{full}`",
                             _summary(docstring(package, name, obj))))  # fmt: skip
        # a task's names are of one package: the short names in their summaries resolve there
        package = objects[next(f for f, t in where.items() if t == task)][0]
        lines += [task, "-" * len(task), "", f".. currentmodule:: {package}", ""]
        lines += [blurb[0].upper() + blurb[1:] + ".", ""]
        lines += _table(rows)
    return "\n".join(lines) + "\n"


#: the packages' source folders (``kernels/`` installs as ``jaxhinf.kernels``)
SOURCE = {
    "jaxhinf": ROOT / "jaxhinf",
    "jaxhinf.kernels": ROOT / "kernels",
}


def _source_file(module: str) -> Path | None:
    """The file of a jaxhinf module (``jaxhinf._power._result`` -> its path), or None."""
    for prefix in ("jaxhinf.kernels", "jaxhinf"):
        if module == prefix or module.startswith(prefix + "."):
            rest = module[len(prefix) :].lstrip(".").split(".") if module != prefix else []
            base = SOURCE[prefix].joinpath(*rest) if rest else SOURCE[prefix]
            if (base / "__init__.py").exists():
                return base / "__init__.py"
            if base.with_suffix(".py").exists():
                return base.with_suffix(".py")
    return None


def public_names() -> list[tuple[str, str, object]]:
    """``(package, name, object)`` for every name in every package's ``__all__``."""
    out = []
    for package in PACKAGES:
        mod = importlib.import_module(package)
        out.extend((package, name, getattr(mod, name)) for name in mod.__all__)
    return out


def kind(obj: object) -> str:
    """``module``, ``exception``, ``class``, ``function`` or ``data``."""
    if inspect.ismodule(obj):
        return "module"
    if isinstance(obj, type):
        return "exception" if issubclass(obj, BaseException) else "class"
    if callable(obj):
        return "function"
    return "data"


def attribute_docstring(module: str, name: str, seen: tuple = ()) -> str | None:
    """The string literal that follows ``name = ...`` (PEP 257's attribute docstring).

    Re-exports (``from ._x import name as name``) are followed to the module that assigns it.
    """
    path = _source_file(module)
    if path is None or module in seen:
        return None
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    body = tree.body
    for i, node in enumerate(body):
        targets = []
        if isinstance(node, ast.Assign):
            targets = [t.id for t in node.targets if isinstance(t, ast.Name)]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            targets = [node.target.id]
        if name in targets and i + 1 < len(body):
            nxt = body[i + 1]
            if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
                if isinstance(nxt.value.value, str):
                    return inspect.cleandoc(nxt.value.value)
    for node in body:
        if isinstance(node, ast.ImportFrom) and any(
            (a.asname or a.name) == name for a in node.names
        ):
            source = next(a.name for a in node.names if (a.asname or a.name) == name)
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                target = ".".join(parts + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            return attribute_docstring(target, source, (*seen, module))
    return None


def docstring(package: str, name: str, obj: object) -> str | None:
    """The docstring a reader sees for ``package.name`` (the attribute docstring for data)."""
    if kind(obj) == "data":
        return attribute_docstring(package, name)
    return inspect.getdoc(obj)


def type_aliases() -> dict[str, str]:
    """numpydoc's ``numpydoc_xref_aliases``: every public class by its short and full name.

    A ``Returns`` or ``Parameters`` type written ``HinfResult`` links to its page. A short name
    two packages export (none today) keeps the first package's, in :data:`PACKAGES`' order.
    """
    out: dict[str, str] = {}
    for package, name, obj in public_names():
        if kind(obj) in ("class", "exception"):
            out.setdefault(name, f"{package}.{name}")
            out[f"{package}.{name}"] = f"{package}.{name}"
    return out


def has_example(doc: str | None) -> bool:
    """A numpydoc ``Examples`` section with at least one ``>>>`` line."""
    if not doc:
        return False
    m = re.search(r"^Examples\n-{8,}\n(.*?)(?=^\S[^\n]*\n-{3,}\n|\Z)", doc, re.M | re.S)
    return bool(m and re.search(r"^\s*>>> ", m.group(1), re.M))


def _summary(doc: str | None) -> str:
    """The first paragraph, on one line, without citations (``[1]_`` has no target in a table)."""
    first = (doc or "").strip().split("\n\n")[0]
    return re.sub(r"\s*\[\w+\]_", "", " ".join(first.split()))


_ROLE = {"function": "func", "class": "class", "exception": "exc", "data": "data", "module": "mod"}
_DIRECTIVE = {
    "function": "autofunction",
    "class": "autoclass",
    "exception": "autoexception",
}


def _page(package: str, name: str, obj: object) -> str:
    full = f"{package}.{name}"
    k = kind(obj)
    lines = [full, "=" * len(full), "", f".. currentmodule:: {package}", ""]
    if k == "data":
        doc = docstring(package, name, obj) or ""
        # numpydoc does not process py:data; its section titles become rubrics
        doc = re.sub(r"^(\w[\w ]*)\n-{3,}$", r".. rubric:: \1\n", doc, flags=re.M)
        lines += [f".. py:data:: {name}", ""]
        lines += [("   " + ln).rstrip() for ln in doc.splitlines()]
    else:
        lines.append(f".. {_DIRECTIVE[k]}:: {name}")
        if k == "class":
            lines += ["   :members:", "   :show-inheritance:"]
    return "\n".join(lines) + "\n"


def _table(rows: list[tuple[str, str]]) -> list[str]:
    out = [".. list-table::", "   :widths: 35 65", ""]
    for ref, summary in rows:
        out += [f"   * - {ref}", f"     - {summary}"]
    return [*out, ""]


def write_pages(outdir: Path) -> list[Path]:
    """Write ``outdir/<package>.rst`` (a table of its names) and one page per name.

    Returns the files written; files of names no longer public are removed.
    """
    outdir.mkdir(parents=True, exist_ok=True)
    (outdir / "generated").mkdir(exist_ok=True)
    written = []
    by_package: dict[str, list] = {p: [] for p in PACKAGES}
    for package, name, obj in public_names():
        by_package[package].append((name, obj))
    for package in PACKAGES:
        mod = importlib.import_module(package)
        title = package
        lines = [f".. _api-{package}:", "", title, "=" * len(title), ""]
        lines += [f".. py:module:: {package}", "", inspect.getdoc(mod) or "", ""]
        groups: dict[str, list] = {}
        for name, obj in by_package[package]:
            groups.setdefault(kind(obj), []).append((name, obj))
        toc = []
        for k, heading in (
            ("function", "Functions"),
            ("class", "Classes"),
            ("exception", "Exceptions"),
            ("data", "Constants"),
            ("module", "Subpackages"),
        ):
            if k not in groups:
                continue
            lines += [heading, "-" * len(heading), ""]
            rows = []
            for name, obj in sorted(groups[k], key=lambda t: t[0].lower()):
                full = f"{package}.{name}"
                if k == "module":
                    rows.append((f":mod:`{full}`", _summary(inspect.getdoc(obj))))
                    continue
                page = outdir / "generated" / f"{full}.rst"
                text = _page(package, name, obj)
                if not page.exists() or page.read_text() != text:
                    page.write_text(text)
                written.append(page)
                toc.append(f"generated/{full}")
                rows.append((f":{_ROLE[k]}:`~{full}`", _summary(docstring(package, name, obj))))
            lines += _table(rows)
        lines += [".. toctree::", "   :hidden:", "", *[f"   {t}" for t in toc], ""]
        index = outdir / f"{package}.rst"
        text = "\n".join(lines)
        if not index.exists() or index.read_text() != text:
            index.write_text(text)
        written.append(index)
    by_task = outdir / "by_task.rst"
    text = _by_task_page()
    if not by_task.exists() or by_task.read_text() != text:
        by_task.write_text(text)
    written.append(by_task)
    for stale in (outdir / "generated").glob("*.rst"):
        if stale not in written:
            stale.unlink()
    return written
