"""The report of a Monte Carlo summary: numbers to as many digits as tell them apart, the
markdown table, strict JSON values."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping

import numpy as np


def jsonable(value):
    """Plain JSON types; NaN becomes None so that the JSON is strict and round-trips."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


def fmt(value, digits: int = 4) -> str:
    if value is None:
        return ""
    return f"{value:.{digits}g}"


def _digits(*values) -> int:
    """Significant digits (4 to 15) that tell apart every two of ``values`` that differ."""
    finite = [float(v) for v in values if v is not None and np.isfinite(v)]
    for d in range(4, 16):
        shown = [f"{v:.{d}g}" for v in finite]
        if all(
            a != b or x == y for (a, x), (b, y) in itertools.combinations(zip(shown, finite), 2)
        ):
            return d
    return 16


def fmt_ci(value, ci) -> str:
    d = _digits(value, *ci)
    return f"{fmt(value, d)} [{fmt(ci[0], d)}, {fmt(ci[1], d)}]"


def fmt_pm(value, half) -> str:
    """``value ± half`` with the value to the half-width's resolution (two digits of it)."""
    d = 4
    if value is not None and half is not None and np.isfinite(value) and half > 0 and value:
        d = int(np.clip(np.floor(np.log10(abs(value))) - np.floor(np.log10(half)) + 2, 4, 15))
    return f"{fmt(value, d)} ± {fmt(half, 2 if half and np.isfinite(half) else 4)}"


def summary_markdown(summary) -> str:
    """One table of the floating fields, then a line per integer field and per note."""
    level = f"{summary.confidence:.0%}"
    with_truth = any(f.truth is not None for f in summary.fields.values())
    head = ["field", "n", "non-finite", f"mean ± {level} CI", "std [CI]"]
    if with_truth:
        head += ["bias [CI]", "RMSE"]
    head += [f"q{q:g} [CI]" for q in summary.quantile_levels]
    lines = [
        f"Monte Carlo summary: {level} intervals (t for the mean; {summary.method} bootstrap, "
        f"{summary.n_bootstrap} resamples, otherwise)",
        "",
    ]
    if summary.fields:
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for f in summary.fields.values():
        half = (f.mean_ci[1] - f.mean_ci[0]) / 2
        row = [f"`{f.name}`", str(f.n), str(f.n_nonfinite), fmt_pm(f.mean, half)]
        row.append(fmt_ci(f.std, f.std_ci))
        if with_truth:
            has = f.truth is not None
            row += [fmt_ci(f.bias, f.bias_ci) if has else "", fmt(f.rmse)]
        row += [fmt_ci(f.quantiles[q], f.quantile_cis[q]) for q in summary.quantile_levels]
        lines.append("| " + " | ".join(row) + " |")
    if summary.counts:
        lines.append("")
    lines += [c.to_markdown() for c in summary.counts.values()]
    if summary.notes:
        lines.append("")
    lines += [f"- note: {note}" for note in summary.notes]
    return "\n".join(lines)
