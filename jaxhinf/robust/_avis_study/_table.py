"""Table I of Oomen et al. (2014): ``J(P^, C)`` and the worst case ``J_WC(P, C)`` over the
model set for the experimental controller ``C^exp`` and the syntheses ``C_NP`` and ``C_RP``.
"""

from __future__ import annotations

import time

import numpy as np

from ..._errors import stage
from .._dual_youla import random_delta
from .._four_block import criterion
from .._hinf_synthesis import hinf_synthesis
from .._mu import robust_synthesis, worst_case_performance


def worst_case(model_set, C, gamma, deltas):
    """``max_k J(P(Delta_k), C)`` over sampled Delta (inf if one destabilizes)."""
    W, V = model_set.W, model_set.V
    values = [criterion(model_set.plant(d), C, W, V).value for d in deltas]
    return float(np.max(values)), int(np.sum(~np.isfinite(values)))


def table_one(r, n_samples, log=print, rp_options=None) -> list[dict]:
    """Table I: ``J(P^, C)`` and the sampled ``J_WC(P, C)`` for C_exp, C_NP and C_RP."""
    s = r["setup"]
    ms, gamma = s["model_set"], r["gamma"]
    deltas = random_delta(gamma, 2, 2, s["P_o"].dt, n_samples, seed=1)
    rows = []
    with stage("Table I: worst case of C_exp"):
        wc = ms.worst_case(gamma, n_samples=n_samples, seed=1)
    rows.append({"controller": "C_exp", "J_nominal": wc.nominal, "J_wc_sampled": wc.sampled,
                 "J_wc_bound": wc.lft_bound, "J_true": s["J_true"], "destabilized": 0})  # fmt: skip
    controllers = {}
    t = time.perf_counter()
    with stage("Table I: C_NP by H-infinity synthesis"):
        controllers["C_NP"] = hinf_synthesis(s["P_hat"], s["W"], s["V"]).controller
    log(f"C_NP: H-infinity synthesis for P^ in {time.perf_counter() - t:.1f} s")
    t = time.perf_counter()
    rp = {"n_iter": 3, **(rp_options or {})}
    with stage("Table I: C_RP by D-K iterations"):
        controllers["C_RP"] = robust_synthesis(ms, gamma, **rp).controller
    log(f"C_RP: robust synthesis in {time.perf_counter() - t:.1f} s")
    for name, C in controllers.items():
        with stage(f"Table I: J and J_WC of {name}"):
            nominal = criterion(s["P_hat"], C, s["W"], s["V"]).value
            true = criterion(s["P_o"], C, s["W"], s["V"]).value
            sampled, unstable = worst_case(ms, C, gamma, deltas)
            # the upper side: the D-scaled skewed-mu bound on a grid (inf: not robustly stable)
            grid = rp.get("n_grid", 200)
            bound = worst_case_performance(ms, C, gamma, n_samples=1, n_grid=grid)
        rows.append({"controller": name, "J_nominal": float(nominal), "J_wc_sampled": sampled,
                     "J_wc_bound": float(bound.mu_bound), "J_true": float(true),
                     "destabilized": unstable})  # fmt: skip
    return rows
