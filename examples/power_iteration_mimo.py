"""[O14] Procedure 2 on a lightly damped 2x2 system: the AVIS study's [O14] Figs. 11-13.

The H-infinity norm of a two-mass motion system (``jaxhinf.plants.two_mass``, sampled at
1 kHz, outputs in mm) is estimated from noisy experiments only, starting from white noise as in
[O14] Sec. V-C (Oomen et al., 2014):

* ``method="paper"``: [O14] Procedure 2 with estimator [O14 (22)], as published;
* ``method="lanczos"``: Krylov acceleration on the same experiments.

Every experiment of the paper run is recorded with the ask/tell driver ``jaxhinf.PowerIteration``
(same noise as the functional ``jaxhinf.power_iteration``, which is checked), so the figures show
the measured input ``u`` and the measured output ``w`` of ``Delta^T Delta`` of iterations 1, 3
and 40 ([O14] Fig. 11), their power spectral densities ([O14] Fig. 12) and the estimate per
iteration against the model-based truth ([O14] Fig. 13).

Run ``python examples/power_iteration_mimo.py [--out DIR] [--quick]``.
"""

from __future__ import annotations

import argparse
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

SHOWN = (1, 3, 40)  # iterations shown in [O14] Figs. 11 and 12 (as in the paper)


def noise_levels(sys, u0, snr):
    """Per-output noise std giving signal-to-noise power ratio ``snr`` on the white-noise input."""
    y = np.asarray(jh.simulate(sys, u0))
    return np.sqrt(np.mean(y**2, axis=-1) / snr)


def record_paper(sys, exp, u0, n_iter, key):
    """[O14] Procedure 2 through the ask/tell driver, keeping every experiment.

    The noise of every experiment is drawn exactly as ``power_iteration(exp, u0, key=key)``
    does (realization 0 uses ``fold_in(key, 0)``; iteration ``n`` draws its forward noise with
    ``fold_in(., 2n)`` and the ``p q`` transposed experiments' noise in one call with
    ``fold_in(., 2n + 1)``, on the one output each of them reads: ``Experiment.measure``), so the
    recorded estimation is the functional one.

    Returns the estimator and per iteration the input ``u`` (q, N), the forward output ``y``
    (p, N) and the measured output ``w`` (q, N) of ``Delta^T Delta`` for that input.
    """
    q, p, N = sys.n_inputs, sys.n_outputs, exp.N
    est = jh.PowerIteration(q, p, N, method="paper", n_iter=n_iter, u0=u0, dt=sys.dt)
    base = jax.random.fold_in(key, 0)
    zeros_fwd = jnp.zeros((1, q, N))
    zeros_tr = jnp.zeros((q * p, q, N))
    records = []
    for n in range(n_iter):
        # [O14] Procedure 2, step 2: forward experiment
        u = np.asarray(est.ask())
        e = np.asarray(exp(zeros_fwd, jax.random.fold_in(base, 2 * n)))[0]  # noise only
        y = np.asarray(jh.simulate(sys, u)) + e
        est.tell(y)
        # steps 3-5 of [O14] Procedure 2: p q experiments on the time-reversed output,
        # channel j on input i
        read = np.tile(np.arange(p), q)  # experiment (i, j) reads output j
        e_tr = np.asarray(exp.measure(zeros_tr, read, jax.random.fold_in(base, 2 * n + 1)))
        z = np.zeros((q, N))
        for idx in range(q * p):
            i, j = divmod(idx, p)
            v = np.asarray(est.ask())  # x_j (scaled to the input constraint) on input i
            yv = np.array(jh.simulate(sys, v))
            yv[j] += e_tr[idx]  # the read output's noise (the others are not read)
            est.tell(yv)
            # undo the scaling [O14 (23)] of this experiment: x_j = flip(y_j), v_i = mu x_j
            mu = np.linalg.norm(v[i]) / np.linalg.norm(y[j])
            z[i] += yv[j] / mu
        w = z[:, ::-1]  # w = Delta^T (Delta u + e) + noise, for the input u as applied
        records.append({"u": u, "y": y, "w": w})
        if est.done:
            break
    return est, records


def dominant_hz(x, dt):
    spec = np.sum(np.abs(np.fft.rfft(x, axis=-1)) ** 2, axis=0)
    return np.argmax(spec) / (x.shape[-1] * dt)


def model_direction(sys, freq):
    """Energy share per input channel of the top right singular vector of G at ``freq``."""
    G = np.asarray(jh.freqresp(sys, jnp.asarray([freq])))[0]
    v = np.linalg.svd(G)[2][0].conj()
    return np.abs(v) ** 2 / np.sum(np.abs(v) ** 2)


def fig11(records, dt, path):
    N = records[0]["u"].shape[-1]
    t = np.arange(N) * dt
    fig, axes = plt.subplots(len(SHOWN), 2, figsize=(11, 7.5), sharex=True, constrained_layout=True)
    for r, it in enumerate(SHOWN):
        rec = records[it - 1]
        for c, (name, sig) in enumerate((("u", rec["u"]), ("w", rec["w"]))):
            ax = axes[r, c]
            for ch in range(sig.shape[0]):
                ax.plot(t, sig[ch], lw=0.6, label=f"{name}{ch + 1}", alpha=0.85)
            ax.set_title(f"iteration {it}: {'input u' if c == 0 else 'output w = Δᵀ Δ u'}")
            ax.legend(loc="upper right", fontsize=8)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle("Fig. 11 analogue: Procedure 2, measured inputs u and outputs w (2x2 two-mass)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def psd(x, dt):
    """One-sided periodogram (units^2/Hz) per channel."""
    N = x.shape[-1]
    X = np.fft.rfft(x, axis=-1)
    P = np.abs(X) ** 2 * dt / N
    P[..., 1:-1] *= 2
    return np.fft.rfftfreq(N, dt), P


def fig12(records, dt, f_peak, path):
    fig, axes = plt.subplots(len(SHOWN), 2, figsize=(11, 7.5), sharex=True, constrained_layout=True)
    for r, it in enumerate(SHOWN):
        rec = records[it - 1]
        for c, name in enumerate(("u", "w")):
            f, P = psd(rec[name], dt)
            ax = axes[r, c]
            for ch in range(P.shape[0]):
                ax.loglog(f[1:], P[ch, 1:], lw=0.7, label=f"Ψ_{name}{ch + 1}", alpha=0.85)
            ax.axvline(f_peak, color="k", ls="--", lw=0.8, label=f"H∞ peak {f_peak:.2f} Hz")
            ax.set_title(f"iteration {it}: PSD of {'input u' if c == 0 else 'output w'}")
            ax.legend(loc="lower left", fontsize=8)
            ax.grid(alpha=0.3, which="both")
            top = P[:, 1:].max()
            ax.set_ylim(top * 1e-12, top * 10)
    for ax in axes[-1]:
        ax.set_xlabel("frequency [Hz]")
    fig.suptitle("Fig. 12 analogue: power spectral densities, the input becomes a sinusoid")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig13(histories, gamma_inf, gamma_N, N, path):
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    for name, h in histories.items():
        it = np.arange(1, len(h) + 1)
        a1.plot(it, h, "o-", ms=3, label=f"{name}")
        a2.semilogy(it, np.abs(h - gamma_N) / gamma_N, "o-", ms=3, label=name)
    a1.axhline(gamma_inf, color="k", ls="--", lw=1, label=f"‖Δ‖∞ = {gamma_inf:.4f} (SLICOT)")
    a1.axhline(gamma_N, color="r", ls=":", lw=1.2, label=f"‖Δ_N‖_i2 = {gamma_N:.4f} (N={N})")
    a1.set_xlabel("iteration n")
    a1.set_ylabel("estimate γ̂⁽ⁿ⁾")
    a1.set_title("Fig. 13 analogue: estimated norm")
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    a2.set_xlabel("iteration n")
    a2.set_ylabel("|γ̂⁽ⁿ⁾ − ‖Δ_N‖_i2| / ‖Δ_N‖_i2")
    a2.set_title("relative distance to the finite-time norm")
    a2.legend(fontsize=8)
    a2.grid(alpha=0.3, which="both")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join("examples", "output"), help="output folder")
    ap.add_argument("--quick", action="store_true", help="tiny sizes (for tests)")
    ap.add_argument("--N", type=int, default=None, help="samples per experiment (4096)")
    ap.add_argument("--n-iter", type=int, default=40, help="iterations (40, as in the paper)")
    ap.add_argument("--snr", type=float, default=100.0, help="output SNR of the white-noise input")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    N = args.N or (512 if args.quick else 4096)
    n_iter = max(args.n_iter, max(SHOWN))
    os.makedirs(args.out, exist_ok=True)
    t_start = time.perf_counter()

    sys = two_mass(1e-3)
    dt = sys.dt
    truth = jh.hinf_norm(sys)
    gamma_inf, f_peak = float(truth.gamma), float(truth.frequency_hz)
    gamma_N = jh.finite_time_norm(sys, N)
    key_u, key_e = jax.random.split(jax.random.PRNGKey(args.seed))
    u0 = jax.random.normal(key_u, (sys.n_inputs, N))  # white-noise initial input ([O14] Sec. V-C)
    std = noise_levels(sys, u0, args.snr)
    exp = jh.Experiment.from_system(sys, N, noise_std=std, key=key_e, noise_dtype=jnp.float64)
    print(f"2x2 two-mass system at 1 kHz, N = {N} ({N * dt:.3f} s), {n_iter} iterations")
    print(f"noise std per output {np.array2string(std, precision=3)} mm (SNR {args.snr:g} on u0)")

    results = {}
    for method in ("paper", "lanczos"):
        t0 = time.perf_counter()
        res = jh.power_iteration(exp, u0, n_iter=n_iter, method=method, key=key_e)
        jax.block_until_ready(res.gamma)
        results[method] = (res, time.perf_counter() - t0)

    t0 = time.perf_counter()
    est, records = record_paper(sys, exp, u0, n_iter, key_e)
    t_record = time.perf_counter() - t0
    recorded = np.asarray(est.result().history)
    functional = np.asarray(results["paper"][0].history)
    gap = float(np.max(np.abs(recorded - functional)) / gamma_N)
    # the recorded w is the product the estimator uses: [O14 (22)] from the recorded data
    g22 = [np.sqrt(np.vdot(r["u"], r["w"]) / np.vdot(r["u"], r["u"])) for r in records]
    gap22 = float(np.max(np.abs(np.array(g22) - recorded)) / gamma_N)

    fig11(records, dt, os.path.join(args.out, "fig11_signals.png"))
    fig12(records, dt, f_peak, os.path.join(args.out, "fig12_psd.png"))
    fig13(
        {m: np.asarray(r.history) for m, (r, _) in results.items()},
        gamma_inf,
        gamma_N,
        N,
        os.path.join(args.out, "fig13_estimate.png"),
    )

    d_model = model_direction(sys, float(truth.frequency))
    print()
    print(f"model-based truth ||Delta||_inf = {gamma_inf:.6f} at {f_peak:.3f} Hz (SLICOT AB13DD)")
    print(f"finite-time norm ||Delta_N||_i2 = {gamma_N:.6f} (N = {N}, ARPACK on the lifted matrix)")
    print(f"model worst-case input direction at the peak: [{d_model[0]:.3f}, {d_model[1]:.3f}]")
    print()
    cols = [
        "method",
        "gamma(1)",
        "gamma(3)",
        f"gamma({SHOWN[-1]})",
        "rel. err vs finite-time norm",
        "rel. err vs H-inf norm",
        "f_dom [Hz]",
        "f_peak [Hz]",
        "input direction",
        "experiments",
        "time [s]",
    ]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for method, (res, secs) in results.items():
        h = np.asarray(res.history)
        g = float(res.gamma)
        d = np.asarray(res.input_direction)
        print(
            f"| {method} | {h[0]:.5f} | {h[2]:.5f} | {h[SHOWN[-1] - 1]:.5f} | "
            f"{(g - gamma_N) / gamma_N:+.2e} | {(g - gamma_inf) / gamma_inf:+.2e} | "
            f"{float(res.frequency_hz):.3f} | {f_peak:.3f} | [{d[0]:.3f}, {d[1]:.3f}] | "
            f"{int(res.n_experiments)} | {secs:.2f} |"
        )
    print()
    for it in SHOWN:
        rec = records[it - 1]
        print(
            f"paper iteration {it:2d}: dominant frequency of u {dominant_hz(rec['u'], dt):7.3f} Hz, "
            f"||w|| / ||u|| = {np.linalg.norm(rec['w']) / np.linalg.norm(rec['u']):.4f}"
        )
    print(
        f"check: ask/tell recording reproduces power_iteration(method='paper'): max |diff| / "
        f"||Delta_N|| = {gap:.1e}; (22) from the recorded u, w: {gap22:.1e}"
        + ("" if max(gap, gap22) < 1e-8 else "  MISMATCH")
    )
    print(f"ask/tell recording: {t_record:.2f} s; total {time.perf_counter() - t_start:.1f} s")
    print(f"figures: {', '.join(sorted(f for f in os.listdir(args.out) if f.startswith('fig1')))}")
    # the example's claims, checked where it runs (the documentation build runs it too)
    failed = [] if max(gap, gap22) < 1e-8 else ["ask/tell recording differs"]
    for method, (res, _) in results.items():
        if not abs(float(res.gamma) - gamma_N) < 0.05 * gamma_N:
            failed.append(f"{method}: estimate not within 5 % of ||Delta_N||")
        if not abs(float(res.frequency_hz) - f_peak) < 2.0:
            failed.append(f"{method}: dominant frequency not within 2 Hz of the peak")
        if int(res.n_experiments) != n_iter * 5:
            failed.append(f"{method}: not 1 + p q = 5 experiments per iteration")
    print("checks: " + ("; ".join(failed) if failed else "all hold"))
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
