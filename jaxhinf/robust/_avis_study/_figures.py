"""The figures of the AVIS study (Figs. 4/9, 10, 11, 12, 13 of Oomen et al. 2014)."""

from __future__ import annotations

import jax
import numpy as np

from ..._power._functional import power_iteration
from ..._system._freqresp import freqresp
from ._setup import CHANNELS, TEX, study_experiment


def sigma(sys, f_hz):
    """Singular values of ``sys`` at ``f_hz`` (rows: frequencies)."""
    G = np.asarray(freqresp(sys, 2 * np.pi * np.asarray(f_hz) * sys.dt))
    return np.linalg.svd(G, compute_uv=False)


def figures(r, out) -> None:
    """Figs. 4/9, 10, 11, 12 and 13 of a study ``r`` as PNG files in the directory ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for draw in (_fig04, _fig10, _fig11_12, _fig13):
        draw(plt, r, out)


def _fig04(plt, r, out):
    """Fig. 4/9: |P| of the z and phi responses, the true plant and the nominal model."""
    s = r["setup"]
    f = np.logspace(-1, np.log10(499), 1500)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, (i, name) in zip(axes, [(0, "z"), (1, "phi")], strict=True):
        for sys, label, style in ((s["P_o"], "P_o (AVIS model)", "-"), (s["P_hat"], "P^", "--")):
            G = np.asarray(freqresp(sys, 2 * np.pi * f * sys.dt))[:, i, i]
            ax.loglog(f, np.abs(G), style, label=label)
        ax.set(title=f"{name} -> {name}", xlabel="frequency [Hz]", ylabel="|P|")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig04_plant.png", dpi=120)
    plt.close(fig)


def _fig10(plt, r, out):
    """Fig. 10: sigma_max of Delta_o, the FRF grid and the local-model peak."""
    s = r["setup"]
    f = np.logspace(-1, np.log10(499), 1500)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.semilogx(f, sigma(s["delta"], f)[:, 0], "k-", label="sigma_max(Delta_o) (model)")
    f_grid = r["bins"] / (r["n_ms"] * s["P_o"].dt)
    ax.semilogx(f_grid, r["grid"], "r.", ms=3, label="FRF grid (H1, Procedure 4)")
    est = r["local"]
    ax.axhline(r["gamma"], color="k", ls=":", label=f"||Delta_o|| = {r['gamma']:.4g} (SLICOT)")
    ax.plot(est.frequency_hz, est.gamma, "gs", label=f"local models + KYP: {est.gamma:.4g}")
    ax.set(xlabel="frequency [Hz]", ylabel="sigma_max", title="Fig. 10: Delta_o")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig10_delta.png", dpi=120)
    plt.close(fig)


def _fig11_12(plt, r, out):
    """Figs. 11-12: iterates of Procedure 2 and their PSD (the same noise sequence: same
    seeds); the last one is the study's own run."""
    s = r["setup"]
    from scipy.signal import periodogram

    N, dt, seed = r["N"], s["P_o"].dt, r["options"]["seed"]
    u0 = jax.random.normal(jax.random.key(seed), (2, N))
    n_last = r["runs"]["paper"].history.shape[-1]
    iters = sorted({1, min(3, n_last), n_last})
    fig11, ax11 = plt.subplots(len(iters), 2, figsize=(12, 2.7 * len(iters)), squeeze=False,
                               sharex=True)  # fmt: skip
    fig12, ax12 = plt.subplots(len(iters), 1, figsize=(9, 2.7 * len(iters)), squeeze=False,
                               sharex=True)  # fmt: skip
    t = np.arange(N) * dt
    f_peak = float(s["truth"].frequency_hz)
    colors = ("C0", "C1")
    for row, n in enumerate(iters):
        if n == n_last:
            res = r["runs"]["paper"]
        else:
            exp = study_experiment(s, r["noise_std"], seed + 3)
            res = power_iteration(exp, u0, n_iter=n, n_outputs=2, dt=dt, throw=False)
        u, y = np.asarray(res.u), np.asarray(res.y)  # the iterate and its measured Delta_o u
        for col, (x, name, what) in enumerate(((u, "u", "input"), (y, "y", "measured output"))):
            ax = ax11[row, col]
            for i in np.argsort(-np.max(np.abs(x), axis=-1)):  # the larger channel behind
                ch = CHANNELS[i]
                ax.plot(t, x[i], lw=0.5, color=colors[i],
                        label=rf"${name}_{{\Delta,{TEX[ch]}}}$: {ch} channel")  # fmt: skip
            ax.set(
                ylabel=rf"${name}_{{\Delta}}$ [-]",
                title=f"iteration {n}: {what} "
                + (r"$u_\Delta$" if name == "u" else r"$y_\Delta = \Delta_o u_\Delta$ + noise"),
            )
        # one-sided periodogram, density scaling: [signal^2 / Hz]; its integral over
        # 0 .. fs/2 is the mean power of the record
        F, P = periodogram(u, fs=1 / dt, window="boxcar", detrend=False, scaling="density",
                           axis=-1)  # fmt: skip
        ax = ax12[row, 0]
        for i, ch in enumerate(CHANNELS):
            ax.semilogy(F[1:], P[i, 1:], lw=0.6, color=colors[i],
                        label=rf"$u_{{\Delta,{TEX[ch]}}}$: {ch} channel")  # fmt: skip
        ax.axvline(f_peak, color="k", ls=":", lw=0.8,
                   label=rf"peak of $\bar\sigma(\Delta_o)$: {f_peak:.1f} Hz (SLICOT)")  # fmt: skip
        ax.set(
            xscale="log",
            ylabel=r"PSD of $u_\Delta$ [1/Hz]",
            title=f"iteration {n}: dominant frequency {float(res.frequency_hz):.1f} Hz",
        )
    for ax in ax11[-1]:
        ax.set_xlabel("time [s]")
    ax12[-1, 0].set_xlabel("frequency [Hz]")
    # one legend per figure, above the panels (the channels are the same in every panel), in
    # channel order (z, phi)
    for fig_, axes, top in ((fig11, ax11[0], 0.93), (fig12, ax12[0], 0.92)):
        handles = {lab: h for ax in axes for h, lab in zip(*ax.get_legend_handles_labels())}
        labels = sorted(handles, key=lambda lab: (lab.startswith("peak"), lab.startswith("$y"),
                                                      "phi" in lab))  # fmt: skip
        fig_.legend([handles[lab] for lab in labels], labels, loc="upper center",
                    bbox_to_anchor=(0.5, top + 0.005), ncol=len(labels), fontsize=9,
                    frameon=False)  # fmt: skip
        fig_.tight_layout(rect=(0, 0, 1, top - 0.02))
    fig11.suptitle(r"Fig. 11: Procedure 2 through Procedure 4, input $u_\Delta$ and measured "
                   r"output $y_\Delta$ of $\Delta_o$ (normalized coordinates of (27): no unit)",
                   fontsize=10)  # fmt: skip
    fig12.suptitle(r"Fig. 12: PSD of $u_\Delta$ per channel (one-sided periodogram, density "
                   r"scaling: signal$^2$/Hz; $u_\Delta$ has no unit, so 1/Hz)", fontsize=10)  # fmt: skip
    fig11.savefig(out / "fig11_signals.png", dpi=110)
    fig12.savefig(out / "fig12_psd.png", dpi=110)
    plt.close(fig11)
    plt.close(fig12)


def _fig13(plt, r, out):
    """Fig. 13: the estimate per iteration, the finite-time norm it converges to and the
    H-infinity norm; below, the distance to the finite-time norm."""
    ftn, gamma = r["finite_time_norm"]["value"], r["gamma"]
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True,
                                  gridspec_kw={"height_ratios": (3, 2)})  # fmt: skip
    for method, style in (("paper", "o-"), ("lanczos", "s-")):
        h = np.asarray(r["runs"][method].history)
        n = np.arange(1, h.size + 1)
        ax.plot(n, h, style, ms=3, label=f"Procedure 2 ({method}): {float(h[-1]):.5g}")
        ax2.semilogy(n, np.abs(h / ftn - 1), style, ms=3, label=f"Procedure 2 ({method})")
    ax.axhline(gamma, color="k", ls=":", label=rf"$\|\Delta_o\|_\infty$ = {gamma:.5g} (SLICOT)")
    ax.axhline(ftn, color="C3", ls="--", lw=1,
               label=rf"$\|\Delta_{{o,N}}\|_{{i2}}$ = {ftn:.5g} at N = {r['N']} "
               f"({r['finite_time_norm']['below_hinf_percent']:.2g} % below)")  # fmt: skip
    ax.set(ylabel=r"estimate $\hat\gamma_2^{(n)}$ (22) [-]",
           title=r"Fig. 13: estimated norm $\hat\gamma_2^{(n)}$")  # fmt: skip
    ax.legend(loc="lower right", fontsize=8)
    ax2.axhline(1 - ftn / gamma, color="k", ls=":",
                label=r"$1 - \|\Delta_{o,N}\|_{i2} / \|\Delta_o\|_\infty$")  # fmt: skip
    ax2.set(xlabel="iteration n",
            ylabel=r"$|\hat\gamma_2^{(n)} / \|\Delta_{o,N}\|_{i2} - 1|$")  # fmt: skip
    ax2.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig13_estimate.png", dpi=120)
    plt.close(fig)
