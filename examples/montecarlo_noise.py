"""Reference Monte Carlo study: bias and variance of the data-driven H-infinity estimates.

Two estimators of the H-infinity norm of the 2x2 two-mass system (``jaxhinf.plants.two_mass``,
1 kHz) are run over many output-noise realizations with the Monte Carlo harness
(``jaxhinf.montecarlo.run``: vmapped blocks, checkpointed chunks, bootstrap summaries):

1. **Power iterations** (Oomen et al. 2014, [O14] Procedure 2, estimator [O14 (22)], and
   jaxhinf's Lanczos variant on the same experiments), ``y = Delta u + e`` with white ``e`` of
   variance ``lambda_e`` on both outputs. [O14] Sec. III-C3 states that once the input has
   converged to the worst-case singular vector the estimate is unbiased and its variance is
   proportional to ``lambda_e`` and decreases with ``N``; to first order ``std(gamma_hat) =
   sqrt(lambda_e / (2 q N))`` (the forward experiment and the ``p q`` transposed ones both add
   noise). Every realization starts from the converged input (the top right singular vector of
   the lifted matrix) and runs 10 noisy iterations; every experiment has input energy
   ``||u||^2 = q N`` (``level = sqrt(q N)``), ``SNR = ||Delta_N||^2 / lambda_e``. Truth: the
   finite-time norm ``||Delta_N||_i2`` (dense SVD of ``jh.lifted_matrix``), next to
   ``jh.hinf_norm``.

   Second order, the noise of iteration ``k`` also tilts the next input away from the singular
   vector, and a Rayleigh quotient at a tilted vector is low. Per iteration the tilt along right
   singular vector ``i`` has variance ``(1 + s_i^2) / (q N SNR)`` (``s_i = sigma_i / sigma_1``:
   transposed-experiment noise, white, plus the forward noise mapped by ``T^T``) and decays by
   ``s_i^4`` per iteration, which gives after ``n`` iterations the relative bias of [O14 (22)]

       bias_n / ||Delta_N|| = -1 / (2 SNR) * (1 / (q N)) * sum_{i >= 2} (1 - s_i^(4 (n - 1))),

   zero for ``n = 1`` (the estimate at the singular vector itself, the paper's claim) and close
   to ``-1 / (2 SNR)`` after a few iterations. The tables give this "bias theory" next to the
   measured bias; the Lanczos estimate (a top Ritz value of a noisy projection) is biased up.
   jaxhinf's Lanczos can collapse to ``gamma = 0`` under heavy noise (see examples/noise_study.py);
   such realizations are counted in "collapsed" and left out of every statistic.

2. **Local rational models** (Tacx & Oomen, [TO (8)-(13)]): one period of an orthogonal
   random-phase multisine (all lines ``1 .. N/2 - 1``) from rest on both inputs, white output
   noise with ``SNR = mean(y_clean^2) / noise variance`` (mean over both outputs and
   experiments), an LRM with ``N_W = 8`` and orders (2, 2, 2) at every line, and
   ``jh.local_peak``: the inter-grid estimate [TO (5)] (maximum of every local model over its
   validity range) against the at-grid one (the largest ``sigma_max`` at the lines). Truth:
   ``jh.hinf_norm`` (SLICOT). The H-infinity peak of this system is at 8.006 Hz, 0.19 Hz above a
   line for any power-of-two ``N``, with a half-power bandwidth of about 2 Hz: ``N = 1024``
   (0.98 Hz lines) resolves it.

For every setting the script reports the number of realizations, mean, bias and standard
deviation with 95 % intervals (t for the mean, percentile bootstrap for the std), the ratio to
the theory and the harness throughput. Power-iteration and LRM runs are checkpointed under
``OUT/ckpt/``: a rerun with the same settings resumes instead of recomputing.

Run ``python examples/montecarlo_noise.py [--quick] [--out DIR]``; ``--quick`` (for the tests)
uses N = 256 only, 200 realizations per power-iteration setting and 50 LRM fits at N = 512.

References: [O14] T. Oomen, R. van der Maas, C. R. Rojas, H. Hjalmarsson, "Iterative
data-driven H-infinity norm estimation of multivariable systems with application to robust
active vibration isolation", IEEE TCST 2014, [O14] Sec. III-C3; [TO] P. Tacx, T. Oomen,
"Accurate H-infinity-norm estimation via finite-frequency norms of local parametric models",
[TO (5)], [TO (8)-(13)].
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxhinf as jh
from jaxhinf.plants import two_mass

FS = 1000.0  # Hz
SNRS = (10.0, 100.0, 1000.0)
METHODS = ("paper", "lanczos")
KRYLOV_DIM = 8  # small, as in noise_study.py: lanczos keeps 3 bases of KRYLOV_DIM x q x N
N_ITER = 10  # noisy iterations from the converged start
LRM_WINDOW, LRM_ORDERS = 8, (2, 2, 2)
CONFIDENCE = 0.95


def tag(snr: float) -> str:
    return f"snr{snr:g}"


# ---------------------------------------------------------------------------------------------
# truths and theory


def finite_time_truth(sys, N):
    """All singular values of the lifted matrix (the largest is ``||Delta_N||_i2``; the rest
    feed the bias theory) and the worst-case input, its top right singular vector, as (q, N)."""
    _, sv, vt = np.linalg.svd(np.asarray(jh.lifted_matrix(sys, N)))
    return sv, vt[0].reshape(sys.n_inputs, N)


def relative_bias_theory(sv, snr: float, n: int) -> float:
    """Second-order relative bias of [O14 (22)] after ``n`` noisy iterations (module docstring)."""
    s2 = (sv[1:] / sv[0]) ** 2
    return float(-np.sum(1.0 - s2 ** (2 * (n - 1))) / (2.0 * snr * sv.size))


# ---------------------------------------------------------------------------------------------
# studies: pure functions key -> dict of arrays, one compile per (N, method)


def power_study(sys, N, method, u_wc, gamma_N):
    """One realization = one noisy estimation at every SNR level (independent noise per level
    by ``fold_in``), so the three levels share one compiled program instead of three."""
    q = sys.n_inputs
    # the noise level is a leaf of the Experiment pytree, so one Experiment per level is built
    # here, outside the study, and closed over as constants
    experiments = [
        jh.Experiment.from_system(sys, N, noise_std=gamma_N / math.sqrt(s), key=jax.random.key(0))
        for s in SNRS
    ]
    u0 = jnp.asarray(u_wc)
    kw = {"krylov_dim": KRYLOV_DIM} if method == "lanczos" else {}

    def study(key):
        out = {}
        for i, (snr, exp) in enumerate(zip(SNRS, experiments)):
            r = jh.power_iteration(exp, u0, n_iter=N_ITER, method=method,
                                   key=jax.random.fold_in(key, i), level=math.sqrt(q * N),
                                   throw=False, **kw)  # fmt: skip
            out[f"gamma_{tag(snr)}"] = r.gamma
            if method == "paper":  # the estimate at the exact singular vector (iteration 1)
                out[f"first_{tag(snr)}"] = r.history[0]
            out[f"status_{tag(snr)}"] = r.status
        return out

    jax.eval_shape(study, jax.random.key(0))  # a tracing error surfaces here, not in the run
    return study


def lrm_design(sys, N, seed=0):
    """The multisine, its noise-free response and DFT lines (shared by all realizations)."""
    ms = jh.multisine(N, np.arange(1, N // 2), n_inputs=sys.n_inputs, key=jax.random.key(seed))
    y0 = jh.simulate(sys, ms.u)  # (experiments, p, N), from rest: a transient in every period
    U = jh.dft(ms.u, ms.bins)
    w = 2 * np.pi * np.asarray(ms.bins) / N
    return ms, y0, U, w


def fit_lrm(ms, U, w, y):
    return jh.lrm(U, jh.dft(y, ms.bins), LRM_WINDOW, LRM_ORDERS, frequency=w)


def lrm_study(ms, y0, U, w, noise_stds):
    """``lrm_peak_study`` adapted to evaluate every noise level per key (one compile)."""

    def study(key):
        out = {}
        for i, (snr, sd) in enumerate(zip(SNRS, noise_stds)):
            y = y0 + sd * jax.random.normal(jax.random.fold_in(key, i), y0.shape, y0.dtype)
            peak = jh.local_peak(fit_lrm(ms, U, w, y))
            out[f"inter_{tag(snr)}"] = peak.gamma
            out[f"grid_{tag(snr)}"] = peak.gamma_at_grid
            out[f"freq_{tag(snr)}"] = peak.frequency
        return out

    jax.eval_shape(study, jax.random.key(0))
    return study


def run_study(study, n, key, batch, ckpt, label):
    """``jh.montecarlo.run`` with a checkpoint; returns the result and realizations/s.

    The rate of the run that computed the realizations is kept next to the checkpoint, so a
    rerun that resumes everything still reports it (the harness measures only what it
    computes)."""
    res = jh.montecarlo.run(study, n, key=key, batch_size=batch, chunk_size=batch,
                            checkpoint=ckpt, progress=False, description=label)  # fmt: skip
    rate_file = Path(f"{ckpt}.rate.json")
    if res.n_computed:
        rate, note = res.throughput, f"{res.throughput:.1f} realizations/s"
        rate_file.write_text(json.dumps({"realizations_per_s": rate, "n": res.n_computed}))
    elif rate_file.exists():
        rate = json.loads(rate_file.read_text())["realizations_per_s"]
        note = f"all resumed ({rate:.1f} realizations/s when computed)"
    else:
        rate, note = float("nan"), "all resumed"
    print(f"  {label}: {n} realizations ({res.n_resumed} resumed) in {res.elapsed:.1f} s, "
          f"compile {res.compile_time:.1f} s, {note}", flush=True)  # fmt: skip
    return res, rate


def config_hash(*parts) -> str:
    """Part of a checkpoint's name: a changed setting gets a fresh directory, never a mix."""
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:8]


# ---------------------------------------------------------------------------------------------
# statistics -> rows


def field_row(s, n_total):
    half = (s.mean_ci[1] - s.mean_ci[0]) / 2
    return {
        "n": s.n,
        "n_total": n_total,
        "truth": s.truth,
        "mean": s.mean,
        "mean_ci": list(s.mean_ci),
        "mean_half_ci": half,
        "bias": s.bias,
        "bias_ci": list(s.bias_ci),
        "rel_bias": s.relative_bias,
        "sem": s.sem,
        "std": s.std,
        "std_ci": list(s.std_ci),
        "rmse": s.rmse,
    }


def power_rows(results, N, q, method, sv, throughput):
    """Rows of one (N, method) run: per SNR the final estimate (and, for paper, iteration 1)."""
    gamma_N = float(sv[0])
    data, collapsed, nonfinite, status = {}, {}, {}, {}
    picks = [("gamma", f"{method} n={N_ITER}", N_ITER)]
    if method == "paper":
        picks.insert(0, ("first", "paper n=1", 1))
    for snr in SNRS:
        for prefix, _, _ in picks:
            name = f"{prefix}_{tag(snr)}"
            g = np.asarray(results[name], np.float64)
            # a collapsed lanczos run reports exactly 0: keep it out of the statistics (NaN is
            # excluded by summarize) and count it instead
            collapsed[name] = int(np.sum(g == 0))
            nonfinite[name] = int(np.sum(~np.isfinite(g)))
            data[name] = np.where(g == 0, np.nan, g)
        codes, counts = np.unique(results[f"status_{tag(snr)}"], return_counts=True)
        status[tag(snr)] = {str(jh.Status.from_code(c)): int(k) for c, k in zip(codes, counts)}
    summary = jh.montecarlo.summarize(data, truth=dict.fromkeys(data, gamma_N),
                                      confidence=CONFIDENCE, quantiles=(0.5,))  # fmt: skip
    rows = []
    for snr in SNRS:
        lam = gamma_N**2 / snr
        std_theory = math.sqrt(lam / (2 * q * N))
        for prefix, label, n_it in picks:
            name = f"{prefix}_{tag(snr)}"
            s = summary.fields[name]
            row = {"N": N, "snr": snr, "method": label, "n_iter": n_it, "lambda_e": lam}
            row.update(field_row(s, len(data[name])))
            theory = relative_bias_theory(sv, snr, n_it) if method == "paper" else None
            row.update(
                rel_bias_theory=theory,
                std_theory=std_theory,
                std_ratio=s.std / std_theory,
                std_ratio_ci=[c / std_theory for c in s.std_ci],
                collapsed=collapsed[name],
                nonfinite=nonfinite[name],
                status=status[tag(snr)],
                realizations_per_s=throughput,
            )
            rows.append(row)
    return rows, summary


def lrm_rows(results, N, truth, noise_free, throughput):
    data = {}
    for snr in SNRS:
        for est in ("inter", "grid"):
            g = np.asarray(results[f"{est}_{tag(snr)}"], np.float64)
            data[f"{est}_{tag(snr)}"] = g
            data[f"{est}_db_{tag(snr)}"] = 20 * np.log10(g / truth)
    truths = {k: (0.0 if "_db_" in k else truth) for k in data}
    summary = jh.montecarlo.summarize(data, truth=truths, confidence=CONFIDENCE,
                                      quantiles=(0.5,))  # fmt: skip
    rows = []
    for snr in SNRS:
        freq = np.asarray(results[f"freq_{tag(snr)}"]) * FS / (2 * np.pi)
        err = {e: np.abs(data[f"{e}_db_{tag(snr)}"]) for e in ("inter", "grid")}
        for est, label in (("inter", "inter-grid"), ("grid", "at-grid")):
            s = summary.fields[f"{est}_{tag(snr)}"]
            d = summary.fields[f"{est}_db_{tag(snr)}"]
            row = {"N": N, "snr": snr, "estimator": label}
            row.update(field_row(s, len(data[f"{est}_{tag(snr)}"])))
            row.update(
                noise_free=noise_free[est],
                bias_db=d.mean,
                bias_db_ci=list(d.mean_ci),
                std_db=d.std,
                std_db_ci=list(d.std_ci),
                rmse_db=d.rmse,
                # share of realizations in which this estimator is the closer one (in dB)
                closer_share=float(np.mean(err[est] < err["grid" if est == "inter" else "inter"])),
                frequency_hz_median=float(np.median(freq)) if est == "inter" else None,
                realizations_per_s=throughput,
            )
            rows.append(row)
    return rows, summary


# ---------------------------------------------------------------------------------------------
# tables


def _e(x, digits=2):
    return "—" if x is None or not np.isfinite(x) else f"{x:+.{digits}e}"


def _rate(x):
    return "resumed" if x is None or not np.isfinite(x) else f"{x:.3g}"


def power_table(rows):
    head = ("| N | SNR | method | n | truth ‖Δ_N‖ | mean ± 95% CI | bias ± 95% CI | rel. bias | "
            "rel. bias theory | std [95% CI] | std / theory | collapsed | real./s |")  # fmt: skip
    lines = [head, "|" + "---|" * 13]
    for r in rows:
        half_b = (r["bias_ci"][1] - r["bias_ci"][0]) / 2
        theory = r["rel_bias_theory"]
        lines.append(
            f"| {r['N']} | {r['snr']:g} | {r['method']} | {r['n']} | {r['truth']:.6f} | "
            f"{r['mean']:.6f} ± {r['mean_half_ci']:.1e} | {r['bias']:+.2e} ± {half_b:.1e} | "
            f"{_e(r['rel_bias'])} | {_e(theory) if theory != 0 else '0'} | "
            f"{r['std']:.3e} [{r['std_ci'][0]:.3e}, {r['std_ci'][1]:.3e}] | "
            f"{r['std_ratio']:.3f} | {r['collapsed']} | {_rate(r['realizations_per_s'])} |"
        )
    return lines


def lrm_table(rows):
    head = ("| N | SNR | estimator | n | truth ‖Δ‖∞ | noise-free | mean ± 95% CI | bias ± 95% CI | "
            "rel. bias | bias [dB] ± 95% CI | std [dB] [95% CI] | RMSE [dB] | closer | "
            "real./s |")  # fmt: skip
    lines = [head, "|" + "---|" * 14]
    for r in rows:
        half_b = (r["bias_ci"][1] - r["bias_ci"][0]) / 2
        half_db = (r["bias_db_ci"][1] - r["bias_db_ci"][0]) / 2
        lines.append(
            f"| {r['N']} | {r['snr']:g} | {r['estimator']} | {r['n']} | {r['truth']:.6f} | "
            f"{r['noise_free']:.6f} | {r['mean']:.6f} ± {r['mean_half_ci']:.1e} | "
            f"{r['bias']:+.2e} ± {half_b:.1e} | {_e(r['rel_bias'])} | "
            f"{r['bias_db']:+.4f} ± {half_db:.4f} | "
            f"{r['std_db']:.4f} [{r['std_db_ci'][0]:.4f}, {r['std_db_ci'][1]:.4f}] | "
            f"{r['rmse_db']:.4f} | {r['closer_share']:.0%} | {_rate(r['realizations_per_s'])} |"
        )
    return lines


def checks(pi_rows, l_rows):
    """The statements the study is about, each with the numbers behind it."""
    hi = [r for r in pi_rows if r["snr"] >= 100]
    first = [r for r in pi_rows if r["method"] == "paper n=1"]
    t_first = max(abs(r["bias"]) / r["sem"] for r in first)
    last = [r for r in hi if r["method"] == f"paper n={N_ITER}"]
    ratio = [r["rel_bias"] / r["rel_bias_theory"] for r in last]
    lines = [
        f"- paper n=1 (at the singular vector): unbiased, max |bias| / SE = {t_first:.2f} over "
        f"{len(first)} settings (Sec. III-C3)",
        f"- paper n={N_ITER}: measured / theory bias = {min(ratio):.3f} .. {max(ratio):.3f} at "
        "SNR >= 100 (second-order law, about -1/(2 SNR) relative)",
    ]
    for m in list(dict.fromkeys(r["method"] for r in pi_rows)):
        v = [r["std_ratio"] for r in hi if r["method"] == m]
        low = ", ".join(
            f"{r['std_ratio']:.3f}" for r in pi_rows if r["method"] == m and r["snr"] < 100
        )
        lines.append(
            f"- {m}: std / theory = {min(v):.3f} .. {max(v):.3f} at SNR >= 100, {low} at SNR 10"
        )
    lan = [r for r in pi_rows if r["method"].startswith("lanczos")]
    lines.append(
        "- lanczos: relative bias x SNR = "
        + ", ".join(f"{r['rel_bias'] * r['snr']:+.3f}" for r in lan)
        + f"; collapsed: {sum(r['collapsed'] for r in lan)} of {sum(r['n_total'] for r in lan)}"
    )
    for snr in SNRS:
        i, g = (next(r for r in l_rows if r["snr"] == snr and r["estimator"] == e)
                for e in ("inter-grid", "at-grid"))  # fmt: skip
        ok = abs(i["bias_db"]) < abs(g["bias_db"]) and i["rmse_db"] < g["rmse_db"]
        lines.append(
            f"- LRM SNR {snr:g}: inter-grid {'closer' if ok else 'NOT closer'} than at-grid: "
            f"bias {i['bias_db']:+.3f} vs {g['bias_db']:+.3f} dB, RMSE {i['rmse_db']:.3f} vs "
            f"{g['rmse_db']:.3f} dB"
        )
    return lines


# ---------------------------------------------------------------------------------------------
# figures


def plot_histograms(pi_results, pi_rows, Ns, path):
    labels = list(dict.fromkeys(r["method"] for r in pi_rows))
    panels = [(N, lab) for N in Ns for lab in labels]
    fig, axes = plt.subplots(len(panels), len(SNRS), figsize=(4.2 * len(SNRS), 2.9 * len(panels)),
                             constrained_layout=True, squeeze=False)  # fmt: skip
    for i, (N, lab) in enumerate(panels):
        method = lab.split()[0]
        prefix = "first" if lab.endswith("n=1") else "gamma"
        for j, snr in enumerate(SNRS):
            g = np.asarray(pi_results[N, method][f"{prefix}_{tag(snr)}"], np.float64)
            row = next(r for r in pi_rows if r["N"] == N and r["method"] == lab and r["snr"] == snr)
            ax = axes[i, j]
            jh.montecarlo.plot_histogram(np.where(g == 0, np.nan, g), truth=row["truth"], ax=ax,
                                         bins=40, label="γ̂")  # fmt: skip
            ax.legend(fontsize=6)
            ax.set_title(f"N = {N}, SNR {snr:g}, {lab}", fontsize=9)
    fig.suptitle("Power-iteration estimates over noise realizations (black: ‖Δ_N‖_i2)")
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_bias_std(pi_rows, Ns, path):
    fig, (ax_b, ax_s) = plt.subplots(1, 2, figsize=(12, 4.8), constrained_layout=True)
    labels = list(dict.fromkeys(r["method"] for r in pi_rows))
    markers = dict(zip(labels, ("s", "o", "^")))
    styles = dict(zip(labels, ("-.", ":", "-")))
    snr = np.array(SNRS)
    for ci, N in enumerate(Ns):
        color = f"C{ci}"
        for lab in labels:
            sel = [r for r in pi_rows if r["N"] == N and r["method"] == lab]
            b = np.abs([r["bias"] for r in sel])
            se = np.array([r["sem"] for r in sel])
            sig = b > 1.96 * se  # hollow markers: the bias is not significant at 95 %
            for mask, face in ((sig, color), (~sig, "none")):
                ax_b.loglog(snr[mask], b[mask], markers[lab], mfc=face, color=color, ls="none")
            ax_b.loglog(snr, b, color=color, alpha=0.5, ls=styles[lab],
                        label=f"N = {N}, {lab}")  # fmt: skip
            ax_s.loglog(snr, [r["std"] for r in sel], markers[lab], color=color, ls="none",
                        mfc="none" if lab.startswith("lan") else color,
                        label=f"N = {N}, {lab}")  # fmt: skip
        sel = [r for r in pi_rows if r["N"] == N and r["method"] == f"paper n={N_ITER}"]
        ax_b.loglog(snr, [-r["rel_bias_theory"] * r["truth"] for r in sel], color=color, lw=5,
                    alpha=0.2, label=f"N = {N}: theory, paper n={N_ITER}")  # fmt: skip
        ax_b.loglog(snr, [1.96 * r["sem"] for r in sel], color=color, ls="--", lw=0.8,
                    label=f"N = {N}: 1.96 SE (resolution)")  # fmt: skip
        ax_s.loglog(snr, [r["std_theory"] for r in sel], color=color, lw=5, alpha=0.2,
                    label=f"N = {N}: sqrt(λe / (2qN))")  # fmt: skip
    ax_b.set_title("|bias| vs SNR (hollow: not significant at 95 %)")
    ax_b.set_ylabel("|mean − ‖Δ_N‖|")
    ax_s.set_title("std vs SNR; wide pale lines: first-order theory")
    ax_s.set_ylabel("std(γ̂)")
    for ax in (ax_b, ax_s):
        ax.set_xlabel("SNR = ‖Δ_N‖² / λe")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_convergence(pi_results, pi_rows, N, snr, path):
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    for ax, prefix, lab in zip(axes, ("first", "gamma"), ("paper n=1", f"paper n={N_ITER}")):
        row = next(r for r in pi_rows if r["N"] == N and r["method"] == lab and r["snr"] == snr)
        g = np.asarray(pi_results[N, "paper"][f"{prefix}_{tag(snr)}"], np.float64)
        jh.montecarlo.plot_convergence(g, truth=row["truth"], ax=ax)
        if row["rel_bias_theory"]:
            ax.axhline(row["truth"] * (1 + row["rel_bias_theory"]), color="C3", ls="--",
                       label="truth × (1 + bias theory)")  # fmt: skip
            ax.legend()
        ax.set_title(f"running mean, N = {N}, SNR {snr:g}, {lab}")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_lrm(sys, lrm_res, rows, ms, y0, U, w, noise_stds, truth, N, path):
    fig, axes = plt.subplots(2, 3, figsize=(14, 8), constrained_layout=True)
    for ax, snr in zip(axes[0], SNRS):
        for est, lab in (("inter", "inter-grid"), ("grid", "at-grid")):
            g = np.asarray(lrm_res[f"{est}_{tag(snr)}"], np.float64)
            jh.montecarlo.plot_histogram(20 * np.log10(g / truth), ax=ax, bins=40, label=lab,
                                         truth=0.0 if est == "grid" else None)  # fmt: skip
        ax.set_xlabel("error [dB] vs ‖Δ‖∞")
        ax.legend(fontsize=7)
        ax.set_title(f"N = {N}, SNR {snr:g}")
    # one noisy realization at the middle SNR: sigma_max of the local models near the peak
    ax = axes[1, 0]
    f = np.linspace(0.5, 20, 800)
    ax.plot(f, np.asarray(jh.sigma_max(sys, 2 * np.pi * f / FS)), "k", label="true σ_max")
    mid = len(SNRS) // 2
    key = jax.random.key(12345)
    y = y0 + noise_stds[mid] * jax.random.normal(key, y0.shape, y0.dtype)
    models = fit_lrm(ms, U, w, y)
    grid = models.validity_grid(16)
    sv = np.linalg.svd(np.asarray(models.evaluate(grid)), compute_uv=False)[..., 0]
    at = np.linalg.svd(np.asarray(models.frf), compute_uv=False)[..., 0]
    fb = w * FS / (2 * np.pi)
    near = np.flatnonzero(fb < 20)
    for k in near:
        ax.plot(np.asarray(grid[k]) * FS / (2 * np.pi), sv[k], "C0", lw=1,
                label="local models" if k == near[0] else None)  # fmt: skip
    ax.plot(fb[near], at[near], "C1o", ms=4, label="at-grid σ_max(frf_k)")
    ax.axhline(truth, color="gray", lw=0.6)
    ax.set_xlabel("frequency [Hz]")
    ax.set_title(f"one realization, SNR {SNRS[mid]:g}: lines {FS / N:.3g} Hz apart")
    ax.legend(fontsize=7)
    # bias and std in dB against the SNR
    for est, color in (("inter-grid", "C0"), ("at-grid", "C1")):
        sel = [r for r in rows if r["estimator"] == est]
        yerr = [(r["bias_db_ci"][1] - r["bias_db_ci"][0]) / 2 for r in sel]
        axes[1, 1].errorbar(SNRS, [r["bias_db"] for r in sel], yerr=yerr, color=color,
                            marker="o", capsize=3, label=est)  # fmt: skip
        axes[1, 2].loglog(SNRS, [r["std_db"] for r in sel], color=color, marker="o", label=est)
    axes[1, 1].axhline(0, color="k", lw=0.8)
    axes[1, 1].set_xscale("log")
    axes[1, 1].set_title("bias [dB] (± 95 % CI)")
    axes[1, 2].set_title("std [dB]")
    for ax in axes[1, 1:]:
        ax.set_xlabel("SNR")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle(f"LRM (N_W = {LRM_WINDOW}, orders {LRM_ORDERS}) peak estimates, ‖Δ‖∞ = "
                 f"{truth:.6f}")  # fmt: skip
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------


def _clean(x):
    """JSON-safe: numpy scalars to Python, NaN/Inf to None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    return x


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path("examples") / "output" / "montecarlo_noise"),
                    help="output folder")  # fmt: skip
    ap.add_argument("--quick", action="store_true", help="small sizes (for the tests)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.quick:
        Ns, n_pi, lrm_N, n_lrm, batch_pi, batch_lrm = (256,), 200, 512, 50, 100, 50
    else:
        Ns, n_pi, lrm_N, n_lrm, batch_pi, batch_lrm = (256, 1024), 1000, 1024, 1000, 250, 50
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    sys = two_mass(1 / FS)
    q = sys.n_inputs
    hinf = jh.hinf_norm(sys)
    gamma_inf, f_peak = float(hinf.gamma), float(hinf.frequency_hz)
    key = jax.random.key(args.seed)
    print(f"2x2 two-mass system at {FS:g} Hz: ||Delta||_inf = {gamma_inf:.6f} at "
          f"{f_peak:.3f} Hz (SLICOT)", flush=True)  # fmt: skip

    # ---- power iterations
    pi_rows, pi_results, summaries, truths, timing = [], {}, {}, {}, {}
    for N in Ns:
        sv, u_wc = finite_time_truth(sys, N)
        gamma_N = float(sv[0])
        truths[N] = gamma_N
        print(f"N = {N}: ||Delta_N||_i2 = {gamma_N:.12f} (dense SVD), sigma_2 / sigma_1 = "
              f"{sv[1] / sv[0]:.4f}", flush=True)  # fmt: skip
        for j, method in enumerate(METHODS):
            study = power_study(sys, N, method, u_wc, gamma_N)
            name = f"pi_N{N}_{method}"
            h = config_hash(SNRS, N_ITER, KRYLOV_DIM, args.seed, batch_pi)
            ckpt = out / "ckpt" / f"{name}_n{n_pi}_{h}"
            k = jax.random.fold_in(jax.random.fold_in(key, N), j)
            res, rate = run_study(study, n_pi, k, batch_pi, ckpt, f"power iteration N={N} {method}")
            pi_results[N, method] = res.results
            rows, summary = power_rows(res.results, N, q, method, sv, rate)
            pi_rows += rows
            summaries[name] = summary.to_dict()
            timing[name] = {"elapsed_s": res.elapsed, "compile_s": res.compile_time,
                            "realizations_per_s": rate, "resumed": res.n_resumed,
                            "batch_size": res.batch_size}  # fmt: skip

    # ---- local rational models
    ms, y0, U, w = lrm_design(sys, lrm_N, seed=args.seed)
    y_rms = float(np.sqrt(np.mean(np.asarray(y0) ** 2)))
    noise_stds = [y_rms / math.sqrt(s) for s in SNRS]
    line = f_peak / (FS / lrm_N)
    poles = np.log(np.linalg.eigvals(np.asarray(sys.A)).astype(complex)) * FS  # rad/s
    dom = poles[np.argmin(np.abs(np.abs(poles) / (2 * np.pi) - f_peak))]
    zeta = -dom.real / abs(dom)
    bw = 2 * zeta * abs(dom) / (2 * np.pi)
    print(f"LRM: N = {lrm_N}, lines {FS / lrm_N:.4g} Hz apart; the peak {f_peak:.3f} Hz is at "
          f"line {line:.2f}; resonance zeta = {zeta:.3f}, half-power bandwidth {bw:.2f} Hz = "
          f"{bw / (FS / lrm_N):.1f} lines; output rms {y_rms:.4f}", flush=True)  # fmt: skip
    clean = jh.local_peak(fit_lrm(ms, U, w, y0))
    noise_free = {"inter": float(clean.gamma), "grid": float(clean.gamma_at_grid)}
    study = lrm_study(ms, y0, U, w, noise_stds)
    h = config_hash(SNRS, LRM_WINDOW, LRM_ORDERS, args.seed, batch_lrm)
    ckpt = out / "ckpt" / f"lrm_N{lrm_N}_n{n_lrm}_{h}"
    k = jax.random.fold_in(key, 10**6 + lrm_N)
    res, rate = run_study(study, n_lrm, k, batch_lrm, ckpt, f"LRM peak N={lrm_N}")
    lrm_res = res.results
    l_rows, summary = lrm_rows(lrm_res, lrm_N, gamma_inf, noise_free, rate)
    summaries[f"lrm_N{lrm_N}"] = summary.to_dict()
    timing[f"lrm_N{lrm_N}"] = {"elapsed_s": res.elapsed, "compile_s": res.compile_time,
                               "realizations_per_s": rate, "resumed": res.n_resumed,
                               "batch_size": res.batch_size}  # fmt: skip

    # ---- report
    n_total = n_pi * len(Ns) * len(METHODS) * len(SNRS)
    text = [
        "# Monte Carlo reference study: bias and variance of the H-infinity estimates",
        "",
        f"2x2 two-mass system at {FS:g} Hz, ||Delta||_inf = {gamma_inf:.6f} at {f_peak:.3f} Hz "
        f"(SLICOT). Run by `jaxhinf.montecarlo.run` on {jax.devices()[0].platform}; "
        f"{CONFIDENCE:.0%} intervals: t for mean and bias, percentile bootstrap for the std.",
        "",
        f"## Power iterations ({n_total} estimations: {n_pi} realizations per setting)",
        "",
        f"Start: the worst-case input (top right singular vector of the lifted matrix), then "
        f"{N_ITER} noisy iterations; input energy q N in every experiment; SNR = "
        f"||Delta_N||^2 / lambda_e. Truth = ||Delta_N||_i2 (dense SVD): "
        + ", ".join(f"N = {N}: {g:.9f}" for N, g in truths.items())
        + f". lanczos: krylov_dim = {KRYLOV_DIM}. 'paper n=1' is the estimate of the first "
        "iteration, at the singular vector itself. rel. bias theory: the second-order law "
        "-(1/(2 SNR)) (1/(qN)) sum_i>=2 (1 - s_i^(4(n-1))) (docstring). std theory = "
        "sqrt(lambda_e / (2 q N)). collapsed: realizations with gamma = 0, left out. real./s: "
        "realizations per second of the (N, method) run (compilation excluded); one "
        f"realization is one estimation at each of the {len(SNRS)} SNR levels.",
        "",
        *power_table(pi_rows),
        "",
        f"## LRM inter-grid vs at-grid peak ({n_lrm * len(SNRS)} fits: {n_lrm} realizations "
        "per SNR)",
        "",
        f"One period of an orthogonal random-phase multisine (lines 1 .. {lrm_N // 2 - 1}) "
        f"from rest, N = {lrm_N} (lines {FS / lrm_N:.4g} Hz apart; the peak is at line "
        f"{line:.2f}, half-power bandwidth {bw / (FS / lrm_N):.1f} lines), LRM N_W = "
        f"{LRM_WINDOW}, orders {LRM_ORDERS}, `jh.local_peak`. SNR = mean(y_clean^2) / noise "
        f"variance, both outputs. Truth = ||Delta||_inf (SLICOT). noise-free: the same fit "
        "without noise. closer: share of realizations in which this estimator has the smaller "
        "|error| in dB (each model's range contains its line, so the inter-grid value is "
        "practically never below the at-grid one: 'closer' is 100 % when both are low). "
        + ", ".join(
            f"SNR {r['snr']:g}: inter-grid peak at {r['frequency_hz_median']:.3f} Hz (median)"
            for r in l_rows
            if r["estimator"] == "inter-grid"
        )
        + ".",
        "",
        *lrm_table(l_rows),
        "",
        "## Checks",
        "",
        *checks(pi_rows, l_rows),
    ]
    report = "\n".join(text)
    print()
    print(report, flush=True)
    (out / "montecarlo_noise.md").write_text(report + "\n")

    plot_histograms(pi_results, pi_rows, Ns, out / "montecarlo_histograms.png")
    plot_bias_std(pi_rows, Ns, out / "montecarlo_bias_std.png")
    plot_convergence(pi_results, pi_rows, Ns[-1], 100.0, out / "montecarlo_convergence.png")
    plot_lrm(sys, lrm_res, l_rows, ms, y0, U, w, noise_stds, gamma_inf, lrm_N,
             out / "montecarlo_lrm.png")  # fmt: skip

    total = time.perf_counter() - t_start
    doc = {
        "config": {"quick": args.quick, "seed": args.seed, "fs": FS, "snrs": SNRS,
                   "Ns": Ns, "n_realizations": n_pi, "n_iter": N_ITER, "krylov_dim": KRYLOV_DIM,
                   "lrm": {"N": lrm_N, "n_realizations": n_lrm, "n_window": LRM_WINDOW,
                           "orders": LRM_ORDERS, "noise_std": noise_stds, "y_rms": y_rms}},
        "truth": {"hinf": gamma_inf, "frequency_hz": f_peak,
                  "finite_time": {str(N): g for N, g in truths.items()}},
        "power_iteration": pi_rows,
        "lrm": l_rows,
        "summaries": summaries,
        "timing": timing,
        "total_s": total,
    }  # fmt: skip
    (out / "montecarlo_noise.json").write_text(json.dumps(_clean(doc), indent=1) + "\n")
    print(f"\ntotal {total:.1f} s; wrote montecarlo_noise.md/.json and 4 figures to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
