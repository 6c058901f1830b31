"""Checks of a ``jaxhinf avis`` report directory: what the paper's study must show.

Used by the slow test of ``jaxhinf avis --quick`` and by CI on the report of the README's first
command (``python tests/check_avis_report.py avis-report``). Exit status 1 with the failed check.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

FIGURES = ("fig04_plant.png", "fig10_delta.png", "fig11_signals.png", "fig12_psd.png",
           "fig13_estimate.png")  # fmt: skip
GAMMA = 2.24502  # SLICOT's ||Delta_o||_inf for the default model and nominal fit


def check(out) -> str:
    """Assert the report in ``out``; returns a one-line summary."""
    out = Path(out)
    for png in FIGURES:
        assert (out / png).stat().st_size > 10_000, png
    text = (out / "avis.md").read_text()
    assert "## Table I" in text and "| C_RP |" in text
    doc = json.loads((out / "avis.json").read_text())
    gamma, n_iter = doc["gamma"], doc["options"]["n_iter"]
    rows = {r["method"].split(" ")[0]: r for r in doc["rows"]}
    assert abs(gamma - GAMMA) < 1e-4 * GAMMA, gamma
    assert doc["J_true"] <= doc["bound_28"]  # (28) for Delta_o itself
    assert abs(rows["LRM"]["error"]) < 0.01, rows["LRM"]  # local models + certified KYP peak
    assert -0.05 < rows["FRF"]["error"] < 0.001, rows["FRF"]  # the grid misses the peak
    for r in doc["rows"]:
        if r["method"].startswith("Procedure 2"):
            assert -0.05 < r["error"] < 0.01 and r["experiments"] == n_iter * 5, r
    t1 = {r["controller"]: r for r in doc["table_I"]}
    exp, np_, rp = t1["C_exp"], t1["C_NP"], t1["C_RP"]
    assert exp["J_wc_sampled"] <= exp["J_wc_bound"] * (1 + 1e-9)
    assert abs(exp["J_wc_bound"] - (exp["J_nominal"] + gamma)) < 1e-6 * exp["J_wc_bound"]
    # Table I's pattern: C_NP is best for the model but fragile, C_RP robust
    assert np_["J_nominal"] < rp["J_nominal"] < exp["J_nominal"], t1
    assert rp["J_wc_sampled"] < exp["J_wc_sampled"] and rp["destabilized"] == 0, t1
    assert np_["J_wc_sampled"] > rp["J_wc_sampled"] and np_["destabilized"] > 0, t1
    # the mu upper bound (a grid value, 1 % slack) sits above the sampled lower bound; C_NP's
    # set is not robustly stable, so its bound is infinite
    assert rp["J_wc_sampled"] <= 1.01 * rp["J_wc_bound"] < 1.2 * rp["J_wc_sampled"], rp
    assert np_["J_wc_bound"] == float("inf"), np_
    return (f"{out}: ||Delta_o|| = {gamma:.6g}; Table I J_WC bound C_exp {exp['J_wc_bound']:.4g}, "
            f"C_NP {np_['J_wc_bound']:.4g}, C_RP {rp['J_wc_bound']:.4g}: as expected")  # fmt: skip


if __name__ == "__main__":
    try:
        print(check(sys.argv[1] if len(sys.argv) > 1 else "avis-report"))
    except (AssertionError, OSError, KeyError) as err:
        print(f"check_avis_report: FAILED {type(err).__name__}: {err}", file=sys.stderr)
        sys.exit(1)
