"""Inter-grid H-infinity estimates from local rational models ([TO] Figs. 5-6, [TO] Table I).

A 2x2 lightly damped motion system (two modes, 1 kHz) is excited by an orthogonal random-phase
multisine with a coarse 3.5 Hz resolution, as in the example of Tacx & Oomen, [TO] Sec. VI, and
its outputs are measured with white noise. ``jaxhinf.lrm`` fits a local rational model at every
bin (N_W = 12, a 2x2 matrix denominator, orders 2/2/2, one period from rest so the transient
term is needed), with three Sanathanan-Koerner iterations; ``jaxhinf.local_peak`` takes the
maximum of each model over its validity range [TO (13)]. The figure shows the true largest
singular value, every local model over its validity range and the at-grid points; the table
compares the at-grid and the inter-grid estimate with the true H-infinity norm (SLICOT), and a
batched Monte Carlo over noise realizations gives the spread of the inter-grid error.

Run ``python examples/local_models.py [--quick] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import jax
import matplotlib.pyplot as plt
import numpy as np

import jaxhinf as jh

FS = 1000.0
RESOLUTION = 3.5  # Hz, as in the paper's example


def plant() -> jh.StateSpace:
    """Two weakly coupled lightly damped modes (41.3 Hz, zeta 0.03; 131 Hz, zeta 0.02), ZOH."""
    modes = [
        (2 * np.pi * 41.3, 0.03, [1.0, 0.3], [1.0, 0.4]),
        (2 * np.pi * 131.0, 0.02, [0.2, 1.0], [-0.3, 1.0]),
    ]
    A = np.zeros((4, 4))
    B = np.zeros((4, 2))
    C = np.zeros((2, 4))
    for i, (w, z, b, c) in enumerate(modes):
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [[0.0, 1.0], [-(w**2), -2 * z * w]]
        B[2 * i + 1] = np.asarray(b) * w**2
        C[:, 2 * i] = c
    return jh.c2d(jh.StateSpace(A, B, C, np.zeros((2, 2)), dt=None), 1 / FS)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer Monte Carlo runs")
    ap.add_argument("--out", default=str(Path(__file__).parent / "output"), help="output folder")
    ap.add_argument("--snr", type=float, default=100.0, help="output signal-to-noise ratio (power)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    R = 20 if args.quick else 200

    sys = plant()
    truth = jh.hinf_norm(sys)
    N = round(FS / RESOLUTION)
    bins = np.arange(1, (N - 1) // 2 + 1)
    w = 2 * np.pi * bins / N
    ms = jh.multisine(N, bins, n_inputs=2, rms=1.0, key=jax.random.key(0))
    y0 = jh.simulate(sys, ms.u)  # one period from rest: the transient is in the data
    sigma = float(np.sqrt(np.mean(np.asarray(y0) ** 2) / args.snr))
    noise = sigma * jax.random.normal(jax.random.key(1), (R, *y0.shape))
    U, Y = jh.dft(ms.u, bins), jh.dft(y0 + noise, bins)

    t0 = time.perf_counter()
    levy = jh.lrm(U, Y, 12, (2, 2, 2), frequency=w, dt=1 / FS)
    peaks_levy = jh.local_peak(levy)
    jax.block_until_ready(peaks_levy.gamma)
    elapsed = time.perf_counter() - t0
    # Sanathanan-Koerner re-weighting removes most of Levy's bias at sharp resonances
    models = jh.lrm(U, Y, 12, (2, 2, 2), frequency=w, dt=1 / FS, sk_iterations=3)
    peaks = jh.local_peak(models)

    db = lambda g: 20 * np.log10(np.asarray(g))  # noqa: E731
    g_true = db(truth.gamma)
    inter, levy_db, grid = db(peaks.gamma), db(peaks_levy.gamma), db(peaks.gamma_at_grid)
    print(f"plant: 2x2, two modes; N = {N} samples per period ({FS / N:.2f} Hz resolution), "
          f"{bins.size} bins, 2 experiments, SNR {args.snr:g}, {R} noise realizations")  # fmt: skip
    print(f"lrm + local_peak for all {R} realizations: {elapsed:.2f} s (including compilation)")
    print()
    print("| H-infinity estimate (realization 0) | [dB] | error [dB] |")
    print("|---|---|---|")
    print(f"| true (SLICOT AB13DD) | {g_true:.2f} | - |")
    print(f"| inter-grid, LRM + 3 SK iterations | {inter[0]:.2f} | {inter[0] - g_true:+.3f} |")
    print(f"| inter-grid, LRM (Levy only) | {levy_db[0]:.2f} | {levy_db[0] - g_true:+.3f} |")
    print(f"| at-grid (bins only) | {grid[0]:.2f} | {grid[0] - g_true:+.3f} |")
    print("| paper, Table I: inter-grid / at-grid error | | -0.02 / -3.89 |")
    print()
    for name, est in (("inter-grid SK", inter), ("inter-grid Levy", levy_db), ("at-grid", grid)):
        err = est - g_true
        print(f"Monte Carlo over {R} realizations, {name}: error {np.mean(err):+.3f} dB mean, "
              f"{np.std(err):.3f} dB std, max |error| {np.max(abs(err)):.3f} dB")  # fmt: skip
    f_peak = float(peaks.frequency_hz[0])
    print(f"peak frequency: local models {f_peak:.3f} Hz, SLICOT {truth.frequency_hz:.3f} Hz, "
          f"model of bin {bins[int(peaks.bin[0])] * FS / N:.2f} Hz")  # fmt: skip

    # [TO] Figures 5 and 6: the whole band, and a zoom on the peak
    m0 = jax.tree.map(
        lambda x: x[0] if getattr(x, "ndim", 0) and x.shape[:1] == (R,) else x, models
    )
    dense = np.linspace(w[0], w[-1], 20000)
    true_sv = np.asarray(jh.sigma_max(sys, dense))
    grid_w = np.asarray(m0.validity_grid(16))
    local_sv = np.asarray(jh.kernels.sigma_max(m0.evaluate(grid_w)))
    at_grid = np.asarray(jh.kernels.sigma_max(m0.frf))
    hz = FS / (2 * np.pi)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax, (lo, hi) in zip(
        axes, [(w[0], w[-1]), (truth.frequency - 4 * w[0], truth.frequency + 4 * w[0])]
    ):
        ax.plot(dense * hz, db(true_sv), "k-", lw=1, label="true $\\bar\\sigma(\\Delta)$")
        for k in range(bins.size):
            ax.plot(
                grid_w[k] * hz,
                db(local_sv[k]),
                "-",
                color="tab:blue",
                lw=1.5,
                label="local models" if k == 0 else None,
            )
        ax.plot(w * hz, db(at_grid), "o", color="tab:red", ms=4, label="at-grid estimate")
        ax.set_xlim(lo * hz, hi * hz)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("largest singular value [dB]")
        ax.grid(True, alpha=0.3)
    axes[0].set_xscale("log")
    axes[0].legend()
    axes[1].set_ylim(g_true - 12, g_true + 2)
    axes[1].set_title("zoom: local models between the bins")
    fig.tight_layout()
    fig.savefig(out / "local_models.png", dpi=120)
    print(f"wrote {out / 'local_models.png'}")


if __name__ == "__main__":
    main()
