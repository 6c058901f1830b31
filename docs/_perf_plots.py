"""The figures of docs/performance.rst, drawn from one benchmark run: bench/results/simulation.json.

The plot directive runs this file with the docs directory as the working directory and calls
one of the functions below (``.. plot:: _perf_plots.py simulation_times``). Every figure names
the run it shows (date, machine) in its title, from the JSON itself, so a new run of
``python -m bench simulation`` redraws the figures and their titles together.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

_HERE = Path(sys.argv[0]).resolve().parent if sys.argv and sys.argv[0] else Path.cwd()
RESULTS = (_HERE if (_HERE / "conf.py").exists() else Path.cwd()).parent / "bench" / "results"

# (key in the JSON, label): jaxhinf's rows; "user/" is jh.simulate (numpy in and out), the
# others kernels.simulate on device arrays
JAXHINF_ROWS = [
    ("user/lifted/float64", "jh.simulate, float64"),
    ("user/aligned/float64", "jh.simulate, float64, aligned input"),
    ("user/lifted/float64/hugetlb", "jh.simulate, float64, glibc huge pages"),
    ("user/lifted/float32", "jh.simulate, float32"),
    ("lifted/float64", "kernels.simulate lifted, float64"),
    ("scan/float64", "kernels.simulate scan, float64"),
    ("fft/float64", "kernels.simulate fft, float64"),
    ("lifted/float32", "kernels.simulate lifted, float32"),
]
PEER_ROWS = [
    ("control.forced_response loop", "control.forced_response"),
    ("scipy.signal.dlsim loop", "scipy.signal.dlsim"),
    ("scipy.signal.lfilter loop", "scipy.signal.lfilter, loop"),
    ("scipy.signal.lfilter, batch axis", "scipy.signal.lfilter, batch axis"),
    ("scipy.signal.sosfilt, batch axis", "scipy.signal.sosfilt, batch axis"),
]
CASES = [("siso", "SISO, order 8"), ("mimo", "2x2, order 16")]
JAX_COLOR, PEER_COLOR, FLOOR_COLOR = "#1f77b4", "#7f7f7f", "#c7c7c7"


def load(name: str = "simulation") -> dict:
    """A full (not ``--quick``) run's JSON from bench/results."""
    data = json.loads((RESULTS / f"{name}.json").read_text())
    if data["quick"]:
        raise ValueError(f"{name}.json is a --quick run; the page shows full runs only")
    return data


def run_label(data: dict) -> str:
    m = data["machine"]
    hugetlb = "on" if m["glibc_hugetlb"] else "off"
    return (
        f"run of {m['date']}: {m['cpu']}, {m['cores']} cores, jax {m['jax']} ({m['platform']}), "
        f"glibc huge pages {hugetlb}"
    )


def _case_title(data: dict, key: str, label: str) -> str:
    c = data["cases"][key]
    return f"{label}: batch {c['batch']} x N = {c['N']}"


def simulation_times() -> None:
    """Milliseconds per experiment of every method, both system sizes (log scale)."""
    data = load()
    fig, axes = plt.subplots(1, 2, figsize=(9.6, 6.4), sharey=True)
    for ax, (key, label) in zip(axes, CASES):
        c = data["cases"][key]
        rows = [(lab, c["peers"][k]["ms_per_experiment"], PEER_COLOR) for k, lab in PEER_ROWS]
        rows += [(lab, c["methods"][k]["ms_per_experiment"], JAX_COLOR)
                 for k, lab in JAXHINF_ROWS if k in c["methods"]]  # fmt: skip
        rows += [
            ("floor: memory (read u, write y)", c["floors"]["memory_ms_per_experiment"], FLOOR_COLOR),
            ("floor: arithmetic, float64", c["floors"]["arithmetic_ms_per_experiment/float64"],
             FLOOR_COLOR),
        ]  # fmt: skip
        labels, ms, colors = zip(*rows)
        y = np.arange(len(rows))[::-1]
        ax.barh(y, ms, color=colors)
        for yi, v in zip(y, ms):
            ax.text(v * 1.15, yi, f"{v:.3g}", va="center", fontsize=9.8)
        ax.set_xscale("log")
        ax.set_xlim(0.01, 3000)
        ax.set_yticks(y, labels, fontsize=11.2)
        ax.set_xlabel("ms per experiment (log scale)")
        ax.set_title(_case_title(data, key, label), fontsize=12.6)
        ax.grid(axis="x", which="major", alpha=0.3)
    fig.suptitle(f"Simulation from rest, median of 5 runs; {run_label(data)}", fontsize=11.2)
    fig.tight_layout()


def speedup() -> None:
    """jaxhinf's rows against the faster scipy lfilter and against control.forced_response."""
    data = load()
    fig, axes = plt.subplots(1, 2, figsize=(9.6, 5.6), sharey=True)
    width = 0.38
    for ax, ref, ref_label in ((axes[0], "lfilter", "the faster scipy.signal.lfilter"),
                               (axes[1], "forced_response", "control.forced_response")):  # fmt: skip
        keys = [k for k, _ in JAXHINF_ROWS]
        y = np.arange(len(keys))[::-1]
        for i, (case, label) in enumerate(CASES):
            c = data["cases"][case]
            base = c[ref]["ms_per_experiment"]
            s = [base / c["methods"][k]["ms_per_experiment"] for k in keys]
            bars = ax.barh(y + (0.5 - i) * width, s, height=width, label=label,
                           color=JAX_COLOR if i == 0 else "#ff7f0e")  # fmt: skip
            for b, v in zip(bars, s):
                ax.text(
                    v * 1.05,
                    b.get_y() + b.get_height() / 2,
                    f"{v:.0f}x" if v >= 100 else f"{v:.3g}x",
                    va="center",
                    fontsize=9.1,
                )
        ax.axvline(1.0, color="k", lw=0.8)
        ax.set_yticks(y, [lab for _, lab in JAXHINF_ROWS], fontsize=11.2)
        ax.set_xscale("log")
        ax.set_xlabel(f"speed-up against {ref_label} (log scale)", fontsize=11.2)
        ax.grid(axis="x", which="major", alpha=0.3)
    axes[0].set_xlim(0.2, 20)
    axes[1].set_xlim(50, 5000)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.suptitle(f"Speed-up per experiment, batch 1000 x N = 16384; {run_label(data)}", fontsize=11.2)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    fig.legend(handles, labels, fontsize=11.2, ncol=2, loc="upper center", bbox_to_anchor=(0.5, 0.95))


def exactness() -> None:
    """Relative error of each method against a longdouble state recursion."""
    data = load()
    errors = data["exactness"]["errors"]
    cases = list(errors)
    methods = list(errors[cases[0]])
    fig, ax = plt.subplots(figsize=(8.0, 3.6))
    width = 0.8 / len(methods)
    x = np.arange(len(cases))
    peers = iter(("#d9d9d9", "#7f7f7f"))
    ours = iter(("#9ecae1", "#4292c6", "#08519c"))
    for i, m in enumerate(methods):
        v = [errors[c][m] for c in cases]
        color = next(ours) if m.startswith("jaxhinf") else next(peers)
        ax.bar(x + (i - (len(methods) - 1) / 2) * width, v, width, label=m, color=color,
               edgecolor="k", linewidth=0.4)  # fmt: skip
    ax.set_yscale("log")
    ax.set_xticks(x, [c.replace(", eigenvector", ",\neigenvector").replace(" (w", "\n(w")
                      for c in cases], fontsize=9.8)  # fmt: skip
    ax.set_ylabel("max rel. error vs longdouble")
    ax.legend(fontsize=9.8, ncol=5, loc="upper left")
    ax.set_ylim(1e-16, 1e-1)
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(f"N = {data['config']['exact_N']} samples; {run_label(data)}", fontsize=11.2)
    fig.tight_layout()
