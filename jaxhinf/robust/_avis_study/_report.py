"""The AVIS study's report: Table I, the figures, ``avis.md`` and ``avis.json``."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..._checks import check_positive_int
from ..._errors import stage
from ..._hinf import METHOD_WORDS
from ._figures import figures
from ._setup import PAPER_TABLE_I, QUICK_LINE, WEIGHTED
from ._table import table_one


def _table(rows, columns, fmt):
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(fmt(r)) + " |" for r in rows]
    return lines


def report_markdown(r, t1, n_samples) -> str:
    """The markdown report: the estimate table, the bound (28) and Table I beside the paper's."""
    s = r["setup"]
    ftn = r["finite_time_norm"]

    def est(row):
        f = row.get("frequency_hz")
        e = row.get("error_finite_time")
        return [row["method"], f"{row['estimate']:.6g}", f"{row['error']:+.2%}",
                "" if e is None else f"{e:+.3%}", "" if f is None else f"{f:.2f}",
                str(row["experiments"]), str(row["samples"]), f"{row['seconds']:.1f}",
                row["convergence"]]  # fmt: skip

    def tab(row):
        pj, pw = PAPER_TABLE_I[row["controller"]]
        return [row["controller"], f"{row['J_nominal']:.4g}", f"{row['J_wc_sampled']:.4g}",
                f"{row['J_wc_bound']:.4g}", f"{row['J_true']:.4g}",
                f"{row['destabilized']} / {n_samples}", str(pj), str(pw)]  # fmt: skip

    o = r["options"]
    sizes = (f"N = {o['N']}, {o['n_iter']} iterations, multisine period {o['n_ms']} x "
             f"{o['periods']}")  # fmt: skip
    head = ([f"**{QUICK_LINE}** ({sizes}; the paper: N = 4096, 40 iterations).", ""]
            if r.get("quick") else [f"Full run ({sizes}).", ""])  # fmt: skip
    lines = [
        "# AVIS uncertainty modelling (Oomen et al. 2014) on the jaxhinf AVIS model", "",
        *head,
        f"- true plant: `jaxhinf.plants.avis(output='zphi')`, {s['P_o'].n_states} states; "
        f"nominal model: {s['fit']} (status: {s['fit_status']}); Delta_o: "
        f"{s['delta'].n_states} states, {WEIGHTED} (a campaign's Procedure 4 estimates the "
        "unweighted one, W = V = I)",
        f"- ||Delta_o||_inf = {r['gamma']:.6g} at {float(s['truth'].frequency_hz):.2f} Hz "
        f"({METHOD_WORDS[s['truth'].method]}); the paper's set-up: FRF peak 1.95 at 296 Hz, "
        "power iterations 1.997",
        f"- finite-time norm ||Delta_o,N||_i2 = {ftn['value']:.6g} at N = {ftn['N']} (the "
        f"experiment's record length): {ftn['below_hinf_percent']:.3g} % below the H-infinity "
        f"norm. This is the value the power iterations converge to ({ftn['method']}, "
        f"{ftn['seconds']:.1f} s).",
        f"- J(P_o, C_exp) = {s['J_true']:.4g} <= J(P^, C_exp) + gamma = "
        f"{s['J_nominal'] + r['gamma']:.4g} (bound (28))",
        f"- closed-loop sensor noise: std {np.array2string(np.asarray(r['noise_std']), precision=3)}"
        f" per output (SNR {r['snr']:g} on the closed-loop output)", "",
        "## Estimates of ||Delta_o||_inf from closed-loop experiments (Procedure 4)", "",
        "error: against ||Delta_o||_inf; vs ||Delta_o,N||: against the finite-time norm at the "
        "power iterations' N; converged: the estimator's own verdict (power iterations: the "
        "status name; a run of a fixed number of iterations stops with max_iter, which is no "
        "convergence test; the last change is the relative change of the estimate in the last "
        "iteration).", "",
        *_table(r["rows"], ["method", "estimate", "error", "vs ||Delta_o,N||", "frequency [Hz]",
                            "experiments", "samples", "time [s]", "converged"], est),
        "", f"## Table I (J_WC sampled on {n_samples} Delta on ||Delta|| = gamma, a lower bound;"
        " the bound column: (28)/LFT for C_exp, the grid skewed-mu bound for C_NP and C_RP, inf when the set is not robustly stable)",
        "",
        *_table(t1, ["controller", "J(P^, C)", "J_WC sampled", "J_WC bound", "J(P_o, C)",
                     "destabilized", "paper J(P^, C)", "paper J_WC"], tab),
        "", "## Figures", "",
        "- fig04_plant.png: |P| of the z and phi responses, P_o and P^;",
        "- fig10_delta.png: sigma_max(Delta_o), the FRF grid and the local-model peak;",
        "- fig11_signals.png (Fig. 11): u_Delta and the measured y_Delta of Procedure 2 at "
        "iterations 1, 3 and the last, per channel (z, phi), named in the legend above the "
        "panels; time in s; the signals are those of Delta_o (29), in the normalized "
        "coordinates of the dual-Youla set (27): they have no physical unit ([-]); u_Delta has "
        "the energy of the white initial input (23);",
        "- fig12_psd.png (Fig. 12): the PSD of u_Delta per channel (z, phi, named in the "
        "legend): the one-sided periodogram (`scipy.signal.periodogram`, boxcar window, no "
        "detrending, scaling='density'), |U(f)|^2 dt / N doubled for 0 < f < fs/2, in "
        f"signal^2/Hz (here 1/Hz); it integrates over 0 .. {0.5 / s['P_o'].dt:g} Hz to the mean "
        "power of the record; frequency in Hz (the DC bin left out on the log axis), the dotted "
        "line at the SLICOT peak frequency;",
        "- fig13_estimate.png (Fig. 13): the estimate (22) per iteration (paper and Lanczos) "
        "with ||Delta_o||_inf and the finite-time norm ||Delta_o,N||_i2 they converge to; "
        "below, the relative distance to the finite-time norm.",
    ]  # fmt: skip
    return "\n".join(lines) + "\n"


def write_avis_report(
    r: dict,
    out: str | os.PathLike,
    *,
    n_samples: int = 100,
    log: Callable[[str], Any] | None = print,
    rp_options: dict | None = None,
) -> dict:
    """[O14] Table I, the figures, ``avis.md`` and ``avis.json`` in ``out``; returns the JSON dict.

    [O14] Table I for the study's set: ``J(P^, C)`` and the worst case ``J_WC`` over the
    dual-Youla set (sampled, and bounded by [O14 (28)] or the skewed-mu bound) of ``C_exp``,
    ``C_NP`` (:func:`hinf_synthesis`) and ``C_RP`` (:func:`robust_synthesis`), beside
    :data:`PAPER_TABLE_I`; the figures after [O14] Figs. 4/9 and 10-13 [1]_.

    Parameters
    ----------
    r : dict
        A study (:func:`avis_study`).
    out : str or Path
        The directory (created when missing).
    n_samples : int, optional
        Boundary ``Delta`` that estimate each sampled ``J_WC`` of the report's Table I.
        Default 100.
    log : callable or None, optional
        Receives one line per step (``None``: silent). Default ``print``.
    rp_options : dict or None, optional
        Keywords of :func:`robust_synthesis` for ``C_RP`` (default 3 D-K iterations).

    Returns
    -------
    report : dict
        What ``avis.json`` holds (the estimates, the table, the bound [O14 (28)], the options)
        and the ``markdown`` of ``avis.md``.

    See Also
    --------
    avis_study : the study this reports.
    avis_setup : the set-up whose truth the report compares with.
    PAPER_TABLE_I : [O14] Table I as published, printed beside the study's.
    robust_synthesis : how ``C_RP`` is computed.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (28), Figs. 4, 9-13, Table I.

    Examples
    --------
    >>> from jaxhinf import robust
    >>> r = robust.avis_study(quick=True, log=None)  # doctest: +SKIP
    >>> doc = robust.write_avis_report(r, "avis-report", n_samples=20)  # doctest: +SKIP
    >>> sorted(doc)[:4]  # doctest: +SKIP
    ['J_nominal', 'J_true', 'bound_28', 'delta']

    The checks of a written report (``tests/check_avis_report.py`` runs them in CI):

    >>> robust.PAPER_TABLE_I["C_exp"]  # the paper's J(P^, C) and J_WC for C_exp
    (14.3, 16.3)
    """
    n_samples = check_positive_int("n_samples", n_samples)
    log = log or (lambda message: None)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t1 = table_one(r, n_samples, log=log, rp_options=rp_options)
    with stage("figures"):
        figures(r, out)
    text = report_markdown(r, t1, n_samples)
    (out / "avis.md").write_text(text)
    s = r["setup"]
    doc = {"quick": bool(r.get("quick", False)), "gamma": r["gamma"],
           "finite_time_norm": r["finite_time_norm"],
           "J_true": s["J_true"], "J_nominal": s["J_nominal"],
           "bound_28": s["J_nominal"] + r["gamma"], "nominal_model": s["fit"],
           "options": r["options"], "rows": r["rows"], "table_I": t1,
           "delta": WEIGHTED}  # fmt: skip
    (out / "avis.json").write_text(json.dumps(doc, indent=1, default=float))
    return {"markdown": text, **doc}
