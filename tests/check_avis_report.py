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
#: ||Delta_o,N||_i2 at the full (4096) and the quick (1024) N for the same Delta_o: the largest
#: singular value of the lifted matrix, by a dense numpy SVD (N = 1024: 2.18179481483457) and by
#: scipy svds on numpy FFT convolutions with numpy Markov parameters (N = 4096: 2.24041564798726)
FINITE_TIME_NORM = {4096: 2.240416, 1024: 2.181795}


def check(out) -> str:
    """Assert the report in ``out``; returns a one-line summary."""
    out = Path(out)
    for png in FIGURES:  # each figure exists and is a PNG with content
        assert (out / png).stat().st_size > 10_000, png
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    text = (out / "avis.md").read_text()
    assert "## Table I" in text and "| C_RP |" in text
    # the figure list says what Figs. 11-13 show: the channels, the PSD's unit, the finite-time norm
    figs = text.split("## Figures", 1)[1]
    assert "per channel (z, phi)" in figs and "in signal^2/Hz (here 1/Hz)" in figs, figs
    assert "the finite-time norm ||Delta_o,N||_i2 they converge to" in figs, figs
    doc = json.loads((out / "avis.json").read_text())
    gamma, n_iter = doc["gamma"], doc["options"]["n_iter"]
    rows = {r["method"].split(" ")[0]: r for r in doc["rows"]}
    assert abs(gamma - GAMMA) < 1e-4 * GAMMA, gamma
    # a quick run says so, at the top of avis.md and in avis.json; a full one does not
    assert doc["quick"] is doc["options"]["quick"] and isinstance(doc["quick"], bool), doc["quick"]
    head = "\n".join(text.splitlines()[:4])
    assert ("Quick run (--quick)" in head) is doc["quick"], (doc["quick"], head)
    # the finite-time norm at the experiments' N: below the H-infinity norm, what the power
    # iterations converge to (about 0.2 % below for N = 4096, 2.8 % for the quick N = 1024)
    ftn = doc["finite_time_norm"]
    assert ftn["N"] == doc["options"]["N"], ftn
    assert 0.9 * gamma < ftn["value"] < gamma, ftn
    assert abs(ftn["below_hinf_percent"] - 100 * (1 - ftn["value"] / gamma)) < 1e-9, ftn
    assert f"{ftn['value']:.6g} at N = {ftn['N']}" in text
    if ftn["N"] in FINITE_TIME_NORM:  # the default sizes: the independently computed value
        assert abs(ftn["value"] / FINITE_TIME_NORM[ftn["N"]] - 1) < 1e-4, ftn
    # every estimate says whether its estimator converged, by a status name, never a code
    for r in doc["rows"]:
        assert isinstance(r["status"], str) and not r["status"].lstrip("-").isdigit(), r
        assert r["converged"] in (True, False, None) and r["convergence"] in text, r
    assert doc["J_true"] <= doc["bound_28"]  # (28) for Delta_o itself
    assert abs(rows["LRM"]["error"]) < 0.01, rows["LRM"]  # local models + certified KYP peak
    assert -0.05 < rows["FRF"]["error"] < 0.001, rows["FRF"]  # the grid misses the peak
    for r in doc["rows"]:
        if r["method"].startswith("Procedure 2"):
            assert -0.05 < r["error"] < 0.01 and r["experiments"] == n_iter * 5, r
            # at most a little above the finite-time norm (noise), well within 2 % below it
            assert -0.02 < r["error_finite_time"] < 0.002, r
            assert abs(r["estimate"] / ftn["value"] - 1 - r["error_finite_time"]) < 1e-9, r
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
    return (f"{out}: {'quick run; ' if doc['quick'] else ''}||Delta_o|| = {gamma:.6g}, "
            f"||Delta_o,N||_i2 = {ftn['value']:.6g} at N = {ftn['N']} "
            f"({ftn['below_hinf_percent']:.3g} % below); Table I J_WC bound C_exp "
            f"{exp['J_wc_bound']:.4g}, C_NP {np_['J_wc_bound']:.4g}, C_RP {rp['J_wc_bound']:.4g}: "
            "as expected")  # fmt: skip


if __name__ == "__main__":
    try:
        print(check(sys.argv[1] if len(sys.argv) > 1 else "avis-report"))
    except (AssertionError, OSError, KeyError) as err:
        print(f"check_avis_report: FAILED {type(err).__name__}: {err}", file=sys.stderr)
        sys.exit(1)
