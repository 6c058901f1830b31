"""Bias and variance of the data-driven H-infinity estimates under output noise ([O14] Sec. III-C3).

Oomen et al. (2014), [O14] Sec. III-C3, state for ``y = Delta u + e`` with white ``e`` of
variance ``lambda_e``: once the input has converged to the worst-case eigenvector, estimator
[O14 (17)]/[O14 (22)] is unbiased, its variance is proportional to ``lambda_e`` and decreases
with ``N``. This study checks that on the 2x2 two-mass system (``jaxhinf.plants.two_mass``,
1 kHz) for ``method="paper"`` ([O14] Procedure 2, [O14 (22)]) and ``method="lanczos"``, with R
noise realizations per setting in ONE batched ``jaxhinf.power_iteration`` call (``u0`` of shape
(R, 2, N), one input record broadcast, noise from ``key=``):

* study A ("converged", the paper's claim): ``u0`` is the finite-time worst-case input (the Ritz
  vector of a long noise-free Lanczos run), then ``--iters-converged`` noisy iterations;
* study B ("cold start", as in [O14] Sec. V-C): ``u0`` is one white-noise record, then
  ``--iters-cold`` noisy iterations; noise-free runs from the same ``u0`` separate the bias due
  to noise from the bias of stopping before convergence.

Noise: ``e`` white, the same ``lambda_e`` on both outputs, ``SNR = mean power of Delta u_wc /
lambda_e`` for the worst-case input ``u_wc`` with ``||u||^2 = q N`` (every experiment uses that
input energy), so ``lambda_e = ||Delta_N||^2 / SNR`` does not depend on ``N``.
Truth: the noise-free finite-time norm ``||Delta_N||_i2`` of the same ``N`` (dense SVD of the
lifted matrix for ``N <= 1024``, a long noise-free Lanczos run otherwise; both are compared
where both exist) and ``hinf_norm`` (``N -> infinity``).

First-order theory for the paper estimator at convergence (both the forward experiment and the
``p q`` transposed ones add noise): ``std(gamma_hat) = sqrt(lambda_e / (2 q N))``.

Run ``python examples/noise_study.py [--out DIR] [--quick]``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import time

import matplotlib

matplotlib.use("Agg")

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxhinf as jh
from jaxhinf.plants import two_mass

METHODS = ("paper", "lanczos")
KRYLOV_DIM = 8  # lanczos keeps 3 arrays of R x KRYLOV_DIM x 2 x N doubles


def finite_time_truth(sys, N, u_white, n_ref=120):
    """``||Delta_N||_i2`` by a long noise-free Lanczos run (its Ritz vector is the worst-case
    input) and, for ``N <= 1024``, by a dense SVD of the lifted matrix (whose top right singular
    vector is then the worst-case input: no compilation, cheap for small N)."""
    q = sys.n_inputs
    dense = g_lan = resid = None
    if N <= 1024:
        _, sv, Vt = np.linalg.svd(np.asarray(jh.lifted_matrix(sys, N)))
        dense, u_wc = float(sv[0]), Vt[0].reshape(q, N)
    if N > 256:  # the Lanczos reference (and, where both exist, the cross-check)
        exp0 = jh.Experiment.from_system(sys, N)
        ref = jh.power_iteration(exp0, u_white, n_iter=n_ref, method="lanczos", krylov_dim=20)
        g_lan, resid = float(ref.gamma), float(ref.residual)
        if dense is None:
            u_wc = np.asarray(ref.u)
    return g_lan, dense, u_wc, resid


def one_setting(sys, N, snr, method, u0, n_iter, gamma_N, lam, R, key, first=False):
    """R noisy estimations in one batched call, and the noise-free one from the same u0.

    Returns one row for the final estimate and, with ``first``, one for the estimate of the
    first iteration (its input is ``u0`` itself, unperturbed by noise).
    """
    q = sys.n_inputs
    level = np.sqrt(q * N)
    kw = {"krylov_dim": KRYLOV_DIM} if method == "lanczos" else {}
    clean = jh.power_iteration(
        jh.Experiment.from_system(sys, N), u0, n_iter=n_iter, method=method, level=level, **kw
    )
    exp = jh.Experiment.from_system(sys, N, noise_std=np.sqrt(lam), key=key)
    U = jnp.broadcast_to(u0, (R, *u0.shape))
    t0 = time.perf_counter()
    res = jh.power_iteration(exp, U, n_iter=n_iter, method=method, key=key, level=level, **kw)
    history = np.asarray(res.history)
    secs = time.perf_counter() - t0
    clean_h = np.asarray(clean.history)
    picks = [(f"{method} n={n_iter}", history[:, -1], clean_h[-1])]
    if first:
        picks.insert(0, (f"{method} n=1", history[:, 0], clean_h[0]))
    rows = []
    for label, g_all, g0 in picks:
        # jaxhinf's lanczos can collapse to gamma = 0 with an all-zero input when noise makes
        # the first projected value negative (see the report); count and exclude those
        collapsed = int(np.sum(g_all == 0))
        g = g_all[g_all != 0]
        mean, std = float(g.mean()), float(g.std(ddof=1))
        rows.append(
            {
                "N": N,
                "snr": snr,
                "method": label,
                "R": R,
                "collapsed": collapsed,
                "n_iter": n_iter,
                "lambda_e": lam,
                "truth": gamma_N,
                "noise_free": float(g0),
                "mean": mean,
                "bias": mean - gamma_N,
                "rel_bias": (mean - gamma_N) / gamma_N,
                "noise_bias": mean - float(g0),
                "t_noise_bias": (mean - float(g0)) / (std / np.sqrt(g.size)),
                "std": std,
                "std_sqrtN": std * np.sqrt(N),
                "std_theory": float(np.sqrt(lam / (2 * q * N))),
                "seconds": secs,
            }
        )
    return rows


def table(rows, study):
    cols = (
        "| N | SNR | method | noise-free | mean | bias | rel. bias | noise bias | t(noise bias) "
        "| std | std x sqrt(N) | std / theory | collapsed | time [s] |"
    )
    lines = [f"**Study {study}**", "", cols, "|" + "---|" * 14]
    for r in rows:
        lines.append(
            f"| {r['N']} | {r['snr']:g} | {r['method']} | {r['noise_free']:.6f} | "
            f"{r['mean']:.6f} | {r['bias']:+.2e} | {r['rel_bias']:+.2e} | {r['noise_bias']:+.2e} | "
            f"{r['t_noise_bias']:+.1f} | {r['std']:.2e} | {r['std_sqrtN']:.3e} | "
            f"{r['std'] / r['std_theory']:.3f} | {r['collapsed']} | {r['seconds']:.1f} |"
        )
    return lines


def slope(x, y):
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def labels(rows):
    return list(dict.fromkeys(r["method"] for r in rows))


def select(rows, **kw):
    return sorted(
        (r for r in rows if all(r[k] == v for k, v in kw.items())),
        key=lambda r: (r["N"], r["snr"]),
    )


def tag(method, ok):
    """``holds``/``FAILS`` for the paper's claim, ``measured`` for rows outside its premise.

    [O14] Sec. III-C3 claims unbiasedness and a variance proportional to lambda_e once the input
    IS the worst-case eigenvector: that is ``paper n=1`` (the first estimate of study A). After
    noisy iterations the input carries the noise, so the claim says nothing about those rows;
    they are measured and printed, not judged against it.
    """
    if method == "paper n=1":
        return "holds" if ok else "FAILS"
    return "measured, outside the claim"


def claims(rows_a, Ns, snrs):
    """The three statements of [O14] Sec. III-C3, checked on study A (converged input)."""
    out = []
    for m in labels(rows_a):
        sel = [r for r in select(rows_a, method=m) if r["snr"] >= 100]
        ratio = max(abs(r["bias"]) / r["std"] for r in sel)
        worst_t = max(abs(r["t_noise_bias"]) for r in sel)
        ok = all(abs(r["bias"]) < 0.1 * r["std"] or abs(r["t_noise_bias"]) < 3 for r in sel)
        out.append(
            f"- [{tag(m, ok)}] {m}: essentially unbiased at SNR >= 100 "
            f"(|bias| < 0.1 std or not significant, |t| < 3): max |bias| / std = {ratio:.3f}, "
            f"max |t| = {worst_t:.1f}"
        )
    for m in labels(rows_a):
        slopes = []
        for N in Ns:
            sel = select(rows_a, method=m, N=N)
            if len(sel) >= 2:
                slopes.append(slope([r["lambda_e"] for r in sel], [r["std"] ** 2 for r in sel]))
        ok = bool(slopes) and all(0.85 <= x <= 1.15 for x in slopes)
        out.append(
            f"- [{tag(m, ok)}] {m}: variance proportional to lambda_e: slope of "
            f"log var vs log lambda_e per N = {', '.join(f'{x:.3f}' for x in slopes)} (1 expected)"
        )
    for m in labels(rows_a):
        slopes, mono = [], True
        for snr in snrs:
            sel = select(rows_a, method=m, snr=snr)
            if len(sel) >= 2:
                slopes.append(slope([r["N"] for r in sel], [r["std"] for r in sel]))
                mono &= all(a["std"] > b["std"] for a, b in itertools.pairwise(sel))
        if not slopes:
            out.append(f"- [n/a] {m}: decrease with N needs >= 2 values of N")
            continue
        out.append(
            f"- [{tag(m, mono)}] {m}: std decreases with N: slope of log std vs "
            f"log N per SNR = {', '.join(f'{x:.3f}' for x in slopes)} (-0.5 expected)"
        )
    return out


def plot(rows_a, rows_b, Ns, snrs, gamma_inf, path):
    fig, ax = plt.subplots(2, 2, figsize=(12.5, 9), constrained_layout=True)
    colors = dict(zip(snrs, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    styles = {}
    for m, (mk, ls) in zip(labels(rows_a), (("o", ":"), ("^", "-"), ("s", "--"))):
        styles[m] = {"marker": mk, "ls": ls}
    for m in labels(rows_a):
        for snr in snrs:
            sel = select(rows_a, method=m, snr=snr)
            N = np.array([r["N"] for r in sel])
            se = np.array([r["std"] / np.sqrt(r["R"]) / r["truth"] for r in sel])
            kw = {"color": colors[snr], **styles[m]}
            ax[0, 0].errorbar(
                N,
                [r["rel_bias"] for r in sel],
                yerr=2 * se,
                capsize=3,
                label=f"{m}, SNR {snr:g}",
                **kw,
            )
            ax[0, 1].loglog(N, [r["std"] for r in sel], label=f"{m}, SNR {snr:g}", **kw)
        for N in Ns:
            sel = select(rows_a, method=m, N=N)
            ax[1, 0].loglog(
                [r["lambda_e"] for r in sel],
                [r["std"] ** 2 for r in sel],
                label=f"{m}, N = {N}",
                **styles[m],
            )
    for snr in snrs:
        sel = select(rows_a, method=labels(rows_a)[0], snr=snr)
        ax[0, 1].loglog(
            [r["N"] for r in sel],
            [r["std_theory"] for r in sel],
            color=colors[snr],
            ls="-",
            lw=4,
            alpha=0.25,
        )
    for m, st in zip(labels(rows_b), ("-", "--")):
        sel = select(rows_b, method=m)
        N = np.array([r["N"] for r in sel])
        ax[1, 1].errorbar(
            N,
            [r["rel_bias"] for r in sel],
            yerr=[2 * r["std"] / r["truth"] for r in sel],
            marker="o",
            ls=st,
            capsize=3,
            label=f"{m}, SNR {sel[0]['snr']:g}: mean ± 2 std",
        )
        ax[1, 1].plot(
            N,
            [(r["noise_free"] - r["truth"]) / r["truth"] for r in sel],
            marker="x",
            ls=st,
            color="gray",
            label=f"{m}, noise-free",
        )
    ax[0, 0].axhline(0, color="k", lw=0.8)
    ax[0, 0].set_xscale("log")
    ax[0, 0].set_yscale("symlog", linthresh=1e-5)
    ax[0, 0].set_title("A (converged input): relative bias (± 2 SE)")
    ax[0, 1].set_title("A: std of the estimate (wide pale lines: sqrt(λe / (2qN)))")
    ax[1, 0].set_title("A: variance against the noise variance λe (slope 1 expected)")
    ax[1, 0].set_xlabel("λe")
    ax[1, 0].set_ylabel("var(γ̂)")
    ax[1, 1].axhline(0, color="k", lw=0.8)
    ax[1, 1].set_xscale("log")
    ax[1, 1].set_yscale("symlog", linthresh=1e-4)
    ax[1, 1].set_title("B (white-noise start): relative error vs ‖Δ_N‖")
    for a in (ax[0, 0], ax[0, 1], ax[1, 1]):
        a.set_xlabel("N")
    ax[0, 0].set_ylabel("(mean − ‖Δ_N‖) / ‖Δ_N‖")
    ax[0, 1].set_ylabel("std(γ̂)")
    ax[1, 1].set_ylabel("(γ̂ − ‖Δ_N‖) / ‖Δ_N‖")
    for a in ax.flat:
        a.grid(alpha=0.3, which="both")
        a.legend(fontsize=7)
    fig.suptitle(f"Noise study, 2x2 two-mass system (‖Δ‖∞ = {gamma_inf:.4f})")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join("examples", "output"), help="output folder")
    ap.add_argument("--quick", action="store_true", help="tiny sizes (for tests)")
    ap.add_argument("--R", type=int, default=None, help="noise realizations per setting (1000)")
    ap.add_argument("--iters-converged", type=int, default=5, help="iterations of study A")
    ap.add_argument("--iters-cold", type=int, default=20, help="iterations of study B")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.quick:  # three short N (the "against N" claims and panels), equal iteration counts
        Ns, snrs, snr_b, R = (128, 256, 512), (10.0, 1000.0), 100.0, args.R or 128
        iters_a = iters_b = 4
    else:
        Ns, snrs, snr_b, R = (256, 1024, 4096), (10.0, 100.0, 1000.0), 100.0, args.R or 1000
        iters_a, iters_b = args.iters_converged, args.iters_cold
    os.makedirs(args.out, exist_ok=True)
    t_start = time.perf_counter()
    sys = two_mass(1e-3)
    q = sys.n_inputs
    hinf = jh.hinf_norm(sys)
    gamma_inf = float(hinf.gamma)
    key = jax.random.PRNGKey(args.seed)
    print(
        f"noise study: 2x2 two-mass system, H-inf norm {gamma_inf:.6f} at "
        f"{float(hinf.frequency_hz):.3f} Hz; R = {R} per setting; N = {Ns}; SNR = {snrs}",
        flush=True,
    )

    truths, rows_a, rows_b, check_lines = {}, [], [], []
    for N in Ns:
        u_white = jax.random.normal(jax.random.fold_in(key, N), (q, N))
        g_lan, g_dense, u_wc, resid = finite_time_truth(sys, N, u_white)
        gamma_N = g_dense if g_dense is not None else g_lan
        truths[N] = {"lanczos": g_lan, "dense_svd": g_dense, "lanczos_residual": resid}
        line = f"- N = {N}: ||Delta_N||_i2 = {gamma_N:.12f}"
        if g_lan is not None and g_dense is not None:
            line += (
                f" (dense SVD); noise-free lanczos {g_lan:.12f} (residual {resid:.1e}), rel. "
                f"diff {abs(g_lan - g_dense) / g_dense:.1e}"
            )
        elif g_dense is not None:
            line += " (dense SVD)"
        else:
            line += f" (noise-free lanczos, residual {resid:.1e})"
        check_lines.append(line)
        for i, snr in enumerate(snrs):
            lam = gamma_inf**2 / snr
            for j, m in enumerate(METHODS):
                k = jax.random.fold_in(key, 1000 * N + 10 * i + j)
                rows_a += one_setting(
                    sys,
                    N,
                    snr,
                    m,
                    jnp.asarray(u_wc),
                    iters_a,
                    gamma_N,
                    lam,
                    R,
                    k,
                    first=m == "paper",
                )
        for j, m in enumerate(METHODS):
            k = jax.random.fold_in(key, 1000 * N + 500 + j)
            lam = gamma_inf**2 / snr_b
            rows_b += one_setting(sys, N, snr_b, m, u_white, iters_b, gamma_N, lam, R, k)
        print(f"  N = {N} done ({time.perf_counter() - t_start:.0f} s)", flush=True)

    lines = [
        "# Noise study: bias and variance of the power-iteration estimates",
        "",
        f"2x2 two-mass system (1 kHz), ||Delta||_inf = {gamma_inf:.6f} (SLICOT). R = {R} noise "
        "realizations per setting, one batched power_iteration call each (one input record "
        "broadcast). White output noise of variance lambda_e = ||Delta||_inf^2 / SNR on both "
        "outputs; every experiment has input energy q N. lanczos: krylov_dim = "
        f"{KRYLOV_DIM}. Truth = noise-free finite-time norm ||Delta_N||_i2 of the same N.",
        "",
        "bias = mean - ||Delta_N||; noise bias = mean - noise-free estimate from the same u0 and "
        "iterations; t = noise bias / (std / sqrt(R)); theory std = sqrt(lambda_e / (2 q N)) "
        "(first order, paper estimator at the eigenvector). 'paper n=1' is the estimate of the "
        "first iteration, whose input is the exact worst-case eigenvector. collapsed = "
        "realizations that ended with gamma = 0 (a jaxhinf lanczos failure when the first "
        "projected value is negative under noise); they are left out of mean and std.",
        "",
        "Truth checks:",
        *check_lines,
        "",
        *table(rows_a, f"A: converged input (worst-case eigenvector), {iters_a} noisy iterations"),
        "",
        *table(rows_b, f"B: white-noise initial input, {iters_b} noisy iterations"),
        "",
        "Claims of Sec. III-C3, checked on study A. They are about the estimate from the exact "
        "worst-case eigenvector ('paper n=1'); the iterated rows are measured beside them, "
        "since after noisy iterations the input carries the noise (its bias is bounded on the "
        "power-iteration concept page):",
        *claims(rows_a, Ns, snrs),
    ]
    text = "\n".join(lines)
    print(text)
    with open(os.path.join(args.out, "noise_study.md"), "w") as fh:
        fh.write(text + "\n")
    with open(os.path.join(args.out, "noise_study.json"), "w") as fh:
        json.dump({"truths": truths, "converged": rows_a, "cold_start": rows_b}, fh, indent=1)
    plot(rows_a, rows_b, Ns, snrs, gamma_inf, os.path.join(args.out, "noise_study.png"))
    print()
    print(
        f"total {time.perf_counter() - t_start:.1f} s; wrote noise_study.md/.json/.png to {args.out}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
