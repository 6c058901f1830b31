"""The design page's diagram of jaxhinf's packages and their imports, drawn from the code.

``conf.py`` calls :func:`write` before Sphinx reads the sources, so the figure and the table
beside it are those of the checkout being built and cannot drift from the code. The unit of
the diagram is a *part* of the package: ``kernels`` (installed as ``jaxhinf.kernels``), each
subpackage of ``jaxhinf/`` (``_power``, ``robust``, ...; ``__main__`` joins ``_cli``), the
top-level modules of ``jaxhinf/`` in two groups (``base``: those whose imports stay among
top-level modules and kernels all the way down, computed; ``core``: the others) and the
re-exporting ``jaxhinf/__init__.py`` as ``api``. Every
``import`` and ``from ... import`` counts, the ones inside functions too (the package imports
heavy or optional dependencies lazily); imports of other libraries are left out.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

#: what each part is, for the table beside the figure
ROLE = {
    "api": "the public names (``import jaxhinf as jh``), re-exported from the parts",
    "kernels": "pure jitted array kernels: arrays in, arrays out, nothing from the rest",
    "base": "the top-level modules that import no part but kernels: errors, results, "
    "statuses, argument checks, signals, files",
    "core": "the top-level modules built on systems: simulation, norms, experiments",
    "_system": "``StateSpace``, interconnections, frequency responses, lifted matrices",
    "_power": "time-reversal power iterations and Lanczos (Procedures 1, 2, 4)",
    "_local": "local rational / polynomial models, the KYP certificate, the global estimate",
    "_campaign": "measurement campaigns driven through files",
    "_cli": "the command line: parse, call, format",
    "robust": "the dual-Youla model set, H-infinity and robust synthesis",
    "plants": "the AVIS and twin-rotor models",
    "tuning": "IDDA, data-driven controller tuning",
    "montecarlo": "Monte Carlo studies on devices and hosts",
}


def _modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file for ``root/jaxhinf`` and ``root/kernels``."""
    out = {}
    for base, prefix in ((root / "jaxhinf", "jaxhinf"), (root / "kernels", "jaxhinf.kernels")):
        for f in sorted(base.rglob("*.py")):
            parts = [prefix, *f.relative_to(base).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = f
    return out


def _targets(name: str, path: Path, modules: dict[str, Path]) -> Iterable[str]:
    """The jaxhinf modules that module ``name`` imports (lazy imports included)."""
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            bases = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            bases = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                     for a in node.names]  # fmt: skip
        else:
            continue
        for b in bases:
            while b and b not in modules:  # jaxhinf.robust._nominal.fit -> the module
                b = b.rpartition(".")[0]
            if b:
                yield b


def import_graph(root: Path) -> dict[str, set[str]]:
    """Part -> the parts it imports (itself left out), from the sources under ``root``."""
    modules = _modules(root)
    targets = {name: set(_targets(name, path, modules)) - {name} for name, path in modules.items()}
    top = {n for n, p in modules.items() if n.count(".") == 1 and p.name != "__init__.py"
           and n != "jaxhinf.__main__"}  # fmt: skip
    # base: the top-level modules whose imports stay among top-level modules and kernels, all
    # the way down (computed, so that the split follows the code)
    base = set(top)
    changed = True
    while changed:
        keep = {n for n in base if all(t in base or t.startswith("jaxhinf.kernels")
                                       for t in targets[n])}  # fmt: skip
        changed, base = keep != base, keep

    def part(name: str) -> str:
        if name == "jaxhinf":
            return "api"
        if name in base:
            return "base"
        if name in top:
            return "core"
        if name == "jaxhinf.__main__":
            return "_cli"
        return name.split(".")[1]

    graph: dict[str, set[str]] = {}
    MEMBERS.clear()
    for name in modules:
        src = part(name)
        MEMBERS.setdefault(src, []).append(name)
        graph.setdefault(src, set()).update(part(t) for t in targets[name])
        graph[src].discard(src)
    return graph


#: part -> its modules, as the last :func:`import_graph` found them
MEMBERS: dict[str, list[str]] = {}


def layers(graph: dict[str, set[str]]) -> dict[str, int]:
    """Each part's row: 0 for parts that import no other part, else one above the highest
    part it imports. Parts that import each other (allowed between packages, never between
    modules: ``tests/test_layout.py``) share a row: the rows are those of the graph's strongly
    connected components (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    comp: dict[str, int] = {}
    comps: list[list[str]] = []

    def strong(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            members = []
            while True:
                w = stack.pop()
                comp[w] = len(comps)
                members.append(w)
                if w == v:
                    break
            comps.append(members)

    for v in sorted(graph):
        if v not in index:
            strong(v)
    # Tarjan emits a component after every component it reaches: one pass sets the rows
    crow: list[int] = []
    for k, members in enumerate(comps):
        below = [crow[comp[w]] for v in members for w in graph.get(v, ()) if comp[w] != k]
        crow.append(1 + max(below, default=-1))
    return {v: crow[comp[v]] for v in graph}


def draw(graph: dict[str, set[str]], out: Path) -> None:
    """The layered diagram (SVG or PNG by the suffix of ``out``): a row per layer, an arrow
    per import."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch

    row = layers(graph)
    by_row: dict[int, list[str]] = {}
    for node in sorted(row, key=lambda n: (row[n], n)):
        by_row.setdefault(row[node], []).append(node)
    width = max(len(v) for v in by_row.values())
    pos = {}
    for r, nodes in by_row.items():
        for i, node in enumerate(nodes):
            pos[node] = ((i + 0.5) * width / len(nodes), 1.6 * r)
    fig, ax = plt.subplots(figsize=(1.7 * width + 1, 1.25 * len(by_row) + 0.6))
    hidden = _shared_by_all(graph)
    for src, dsts in graph.items():
        for dst in dsts - hidden:
            up = row[dst] >= row[src]  # an import within a row or upwards: a cycle's back edge
            ax.add_patch(FancyArrowPatch(
                pos[src], pos[dst], arrowstyle="-|>", mutation_scale=11, shrinkA=17, shrinkB=17,
                color="tab:red" if up else "0.45", lw=0.9, alpha=0.8,
                connectionstyle="arc3,rad=0.25" if up else "arc3,rad=0.0",
            ))  # fmt: skip
    for node, (x, y) in pos.items():
        ax.text(x, y, node, ha="center", va="center", fontsize=10, family="monospace",
                bbox={"boxstyle": "round,pad=0.4", "fc": "#eef3fb" if node != "kernels" else
                      "#fbeee6", "ec": "0.3"})  # fmt: skip
    ax.set_xlim(-0.2, width + 0.2)
    ax.set_ylim(-0.8, 1.6 * (len(by_row) - 1) + 0.8)
    ax.axis("off")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(
        out, format=out.suffix[1:], **({"metadata": {"Date": None}} if out.suffix == ".svg" else {})
    )
    plt.close(fig)


def _shared_by_all(graph: dict[str, set[str]]) -> set[str]:
    """The parts every other part imports (kernels aside): their arrows are not drawn."""
    others = [v for v in graph if v != "kernels"]
    return {v for v in others if all(v in graph[u] for u in others if u != v)}


def table(graph: dict[str, set[str]]) -> str:
    """The same graph as an RST list table: part, role, what it imports."""
    row = layers(graph)
    lines = [".. list-table::", "   :header-rows: 1", "   :widths: 14 50 36", "",
             "   * - part", "     - what it is", "     - imports"]  # fmt: skip
    for node in sorted(row, key=lambda n: (-row[n], n)):
        deps = ", ".join(f"``{d}``" for d in sorted(graph.get(node, ()), key=lambda d: -row[d]))
        mods = ", ".join(f"``{m.removeprefix('jaxhinf.')}``" for m in MEMBERS.get(node, ())
                         if m.count(".") == 1 and node in ("base", "core"))  # fmt: skip
        role = ROLE.get(node, "") + (f" ({mods})" if mods else "")
        lines += [f"   * - ``{node}``", f"     - {role}", f"     - {deps or '(none)'}"]
    hidden = sorted(_shared_by_all(graph))
    note = (f"\nThe figure leaves out the arrows into {', '.join(f'``{h}``' for h in hidden)}: "
            "every part but ``kernels`` imports it.\n" if hidden else "")  # fmt: skip
    return "\n".join(lines) + "\n" + note


def write(root: Path, out_dir: Path) -> dict[str, set[str]]:
    """Write ``imports.svg`` and ``imports_table.rst`` into ``out_dir``; returns the graph."""
    graph = import_graph(root)
    draw(graph, out_dir / "imports.svg")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "imports_table.rst").write_text(table(graph), encoding="utf-8")
    return graph
