"""Certified inter-grid H-infinity estimate of a robust-control-relevant uncertainty (Tacx & Oomen,
[TO] Sec. VI: [TO] Table I, [TO] Figs. 3, 5 and 6).

What is reproduced. A 12th-order 2x2 mass-spring-damper motion system ``P_o`` (two weakly coupled
chains of three masses, collocated force inputs and position outputs, sampled at 1 kHz) is
stabilized by a diagonal PD controller ``C_exp``; an 8th-order nominal model ``P_hat`` is made
by balanced truncation. The uncertainty of the dual-Youla (robust-control-relevant) structure
[TO (24)], ``Delta_o``, is excited directly, as in the paper: an orthogonal random-phase multisine
with a linear 3.5 Hz grid (``N = 286`` samples, 3.4965 Hz, all 142 lines, 2 experiments), one
period from rest (so a transient is present), white output noise with a signal-to-noise ratio
of 11 (rms of the noise-free output over rms of the noise, per output). Local rational models
(``N_W = 12``, validity ``[-1, 1]`` lines, a full 2x2 matrix denominator) are fitted at every
line; the inter-grid estimate [TO (5)] is the maximum of their finite-frequency peaks [TO (4)],
certified by the generalized-KYP LMI of [TO] Theorem 1 for the models near the maximum
(``hinf_from_local_models(method="lmi")``: level-set fast path for all models, LMIs only where
the maximum can be); the at-grid estimate is the maximum over the lines only. [TO] Table I is
printed beside the paper's values, with a Monte Carlo over noise realizations.

The system (all parameters are module constants):

* chain 1: masses 2.0, 0.5, 0.3 kg; springs ground-m1 2e4, m1-m2 5e5, m2-m3 1.0007e6 N/m;
* chain 2: masses 1.8, 0.45, 0.25 kg; springs 2.5e4, 6e5, 1.3e6 N/m;
* a weak spring of 5e3 N/m couples the last masses of the chains;
* modal damping (assigned to the undamped modes, ``C_d = M Phi diag(2 zeta w) Phi^T M``):
  2 % for the two suspension modes (14.2, 18.1 Hz), 1 % for 143.8 and 168.8 Hz, 0.5 % for
  382.9 and 468.2 Hz;
* forces on masses 1 and 4, their positions measured in nanometres (so that ``Delta_o`` is of
  order 10-30 in numbers, 28.3 dB);
* zero-order hold at 1 kHz (``jh.c2d``).

``C_exp`` is ``k_i (1 + s / w_z) / (1 + s / w_p)`` per channel (PD with a first-order low-pass
on the derivative: proper and stable), ``w_z = 2 pi 25/3``, ``w_p = 2 pi 75`` rad/s, with
``k_i`` such that ``|P_o,ii C_ii| = 1`` at 25 Hz (crossover above the suspension modes),
ZOH-discretized. Closed-loop stability with ``P_o`` and with ``P_hat`` is checked from the
closed-loop poles, and the peak sensitivity is printed (1.86, at 146 Hz).

``P_hat``: square-root balanced truncation to order 8 of the discrete-time ``P_o`` (SLICOT
AB09AD with ``DICO='D'``; python-control 0.10's ``balred`` always uses ``DICO='C'``, i.e.
treats a discrete-time system as continuous, so it is not used). It keeps the four lowest
modes; the 382.9 and 468.2 Hz modes are the unmodelled dynamics. The truncation error is
checked against the bound ``2 sum`` of the truncated Hankel singular values.

The uncertainty. ``C_exp`` is stable, so ``N_C = C``, ``D_C = I`` is a right coprime
factorization of it, and ``N_hat = P_hat (I + C P_hat)^{-1}``, ``D_hat = (I + C P_hat)^{-1}``
of ``P_hat`` (they satisfy the Bezout identity with the controller's factors). With negative
feedback the model set is ``P = (N_hat + D_C Delta) (D_hat - N_C Delta)^{-1}``, and the true
plant is in it with ``Delta_o = (I + P_o C)^{-1} (P_o - P_hat) (I + C P_hat)^{-1}``, which is
stable. The paper's [TO (24)] has ``+ N_C Delta`` because of its sign convention: with the
controller's minus sign inside ``C`` (positive feedback, ``C' = -C``), ``D_hat - N_C Delta =
D_hat + N_C' Delta``. The robust-control-relevant normalization of [TO] ref. [22] (weighting
filters around ``Delta``) is not applied here, so the numbers are in nm/N and not comparable
in level with the paper's 82.5 dB. ``Delta_o`` is built with
``jh.feedback``/``jh.series``/``jh.parallel`` and checked on a frequency grid against the
formula and against ``P_o = (N_hat + Delta_o) (D_hat - C Delta_o)^{-1}``. Its true norm is
SLICOT's (AB13DD).

What differs from the paper.

* The system is ours (the paper's is not given): the numbers differ, not the effect. The
  dominant mode of ``Delta_o`` (382.9 Hz) was placed between lines 109 and 110 (at line
  109.50) by tuning the m2-m3 spring of chain 1 (1.0e6 -> 1.0007e6 N/m), so that the grid
  misses the peak; with noise-free data the at-grid value is 2.63 dB low (the paper: 3.89 dB).
* Orders. The paper's ``(N_N, N_D, N_M) = (8, 8, 4)`` with a matrix denominator needs 44
  parameters per output equation from 2 x 25 = 50 lines: 6 degrees of freedom. With SNR 11
  such models are poorly determined: realization 0 is 0.40 dB high, and over 100
  realizations (``--compare-runs 100``) the error has mean +0.24 dB, std 2.4 dB and, once, a
  spurious local peak 24 dB above the truth. Lower orders with Levy's linearization are
  biased low (errors in variables: -0.7 dB for (2, 2, 2), -0.1 dB for (4, 4, 2)). The table
  uses ``(2, 2, 2)`` (34 degrees of freedom; one resonance per window is all the data
  support) with ``SK_ITERATIONS = 2`` Sanathanan-Koerner re-weightings, which remove that
  bias: mean -0.02 dB, std 0.08 dB over 100 realizations, about the noise floor of the peak
  lines at SNR 11. The orders comparison (paper's orders included) is printed.
* The local variable is jaxhinf's default for sampled data, ``xi = tan((w - w_k) / 2) /
  tan(delta / 2)`` (exact for rational functions of ``z``), not the paper's linear ``r``; the
  validity range is the same ``[-1, 1]`` lines. With 3.5 Hz lines both give the same numbers
  to 0.01 dB here.
* The paper solves an LMI bisection for every line; here the level-set path bounds every model
  and only the models within 1 % of the maximum get an LMI (all others are proven lower).
* The at-grid estimate is ``max_k sigma_max`` of the local models' FRF at the lines (the
  smoothed FRF), for the same noisy data.

Run ``python examples/lrm_kyp_msd.py [--quick] [--runs N] [--compare-runs N] [--out DIR]
[--no-plot]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import jax
import matplotlib.pyplot as plt
import numpy as np
import scipy.linalg as sla

import jaxhinf as jh

FS = 1000.0  # Hz
DT = 1 / FS
N = 286  # samples per period: 1000 / 286 = 3.4965 Hz lines
BINS = np.arange(1, (N - 1) // 2 + 1)  # all 142 lines below Nyquist
N_W = 12  # local window half-width (the paper's)
VALIDITY = (-1.0, 1.0)  # validity range [TO (13)] in lines (the paper's)
SNR = 11.0  # rms(noise-free output) / rms(noise), per output
ORDERS = (2, 2, 2)  # (N_N, N_D, N_M) of the table
SK_ITERATIONS = 2  # Sanathanan-Koerner re-weightings of the table's models
PAPER_ORDERS = (8, 8, 4)
# (orders, SK iterations) of the orders comparison; the table's own are reused, not refitted
VARIANTS = [(PAPER_ORDERS, 0), ((4, 4, 2), 0), ((2, 2, 2), 0), (ORDERS, SK_ITERATIONS)]
PAPER = {"true": 82.50, "inter": 82.48, "grid": 78.61}  # [TO] Table I [dB]

MASSES = ((2.0, 0.5, 0.3), (1.8, 0.45, 0.25))  # kg, chain 1 and chain 2
SPRINGS = ((2e4, 5e5, 1.0007e6), (2.5e4, 6e5, 1.3e6))  # N/m: ground-m1, m1-m2, m2-m3
COUPLING = 5e3  # N/m, between the last masses of the chains
ZETA = (0.02, 0.02, 0.01, 0.01, 0.005, 0.005)  # relative damping of the modes, low to high
POSITION_UNIT = 1e9  # outputs in nm
F_CROSS = 25.0  # Hz, controller crossover
LEAD = 3.0  # PD zero at F_CROSS / LEAD, low-pass pole at F_CROSS * LEAD
ORDER_HAT = 8  # nominal model order


def plant() -> tuple[jh.StateSpace, np.ndarray]:
    """The 12th-order 2x2 mass-spring-damper system, ZOH at 1 kHz, and its modal frequencies."""
    M = np.diag(np.concatenate(MASSES))
    K = np.zeros((6, 6))

    def spring(i, j, k):
        K[i, i] += k
        if j is not None:
            K[j, j] += k
            K[i, j] -= k
            K[j, i] -= k

    for c, (k0, k1, k2) in enumerate(SPRINGS):
        o = 3 * c
        spring(o, None, k0)
        spring(o, o + 1, k1)
        spring(o + 1, o + 2, k2)
    spring(2, 5, COUPLING)
    w2, Phi = sla.eigh(K, M)  # mass-normalized undamped modes, ascending
    w = np.sqrt(w2)
    Cd = M @ Phi @ np.diag(2 * np.asarray(ZETA) * w) @ Phi.T @ M
    Mi = np.linalg.inv(M)
    Bf = np.zeros((6, 2))
    Bf[0, 0] = Bf[3, 1] = 1.0  # forces on masses 1 and 4, positions of the same masses
    A = np.block([[np.zeros((6, 6)), np.eye(6)], [-Mi @ K, -Mi @ Cd]])
    B = np.vstack([np.zeros((6, 2)), Mi @ Bf])
    C = np.hstack([POSITION_UNIT * Bf.T, np.zeros((2, 6))])
    return jh.c2d(jh.StateSpace(A, B, C, np.zeros((2, 2)), dt=None), DT), w / (2 * np.pi)


def controller(P: jh.StateSpace) -> jh.StateSpace:
    """Diagonal PD with a first-order low-pass, crossover ``F_CROSS`` on each diagonal entry."""
    wc = 2 * np.pi * F_CROSS
    wz, wp = wc / LEAD, wc * LEAD
    lead = abs((1 + 1j * wc / wz) / (1 + 1j * wc / wp))
    Pc = np.asarray(jh.freqresp(P, [wc * DT]))[0]
    k = 1 / (np.abs(np.diag(Pc)) * lead)
    # k (1 + s/wz) / (1 + s/wp) = k wp/wz + k wp/wz (wz - wp) / (s + wp)
    g = k * wp / wz
    Cc = jh.StateSpace(-wp * np.eye(2), np.eye(2), np.diag(g * (wz - wp)), np.diag(g), dt=None)
    return jh.c2d(Cc, DT)


def balanced_truncation(P: jh.StateSpace, order: int) -> tuple[jh.StateSpace, np.ndarray]:
    """Discrete-time balanced truncation (SLICOT AB09AD, DICO='D') and the Hankel singular
    values."""
    import slycot

    A, B, C, D = (np.array(X, float) for X in (P.A, P.B, P.C, P.D))
    n, q, p = A.shape[0], B.shape[1], C.shape[0]
    nr, Ar, Br, Cr, hsv = slycot.ab09ad("D", "B", "N", n, q, p, A, B, C, nr=order, tol=0.0)
    assert nr == order, nr
    return jh.StateSpace(Ar, Br, Cr, D, dt=P.dt), np.asarray(hsv)


def modes(G: jh.StateSpace) -> np.ndarray:
    """Frequencies (Hz) of the complex pole pairs of a discrete-time system, ascending."""
    z = np.linalg.eigvals(np.asarray(G.A))
    return np.sort(np.angle(z[z.imag > 0])) / (2 * np.pi * G.dt)


def _identity(p: int) -> jh.StateSpace:
    return jh.StateSpace(np.zeros((0, 0)), np.zeros((0, p)), np.zeros((p, 0)), np.eye(p), dt=DT)


def _neg(G: jh.StateSpace) -> jh.StateSpace:
    return jh.StateSpace(G.A, G.B, -G.C, -G.D, dt=G.dt)


def uncertainty(P, P_hat, C) -> dict:
    """``Delta_o = (I + P C)^{-1} (P - P_hat) (I + C P_hat)^{-1}`` and the loops it is made of."""
    S_o = jh.feedback(_identity(2), jh.series(C, P))  # (I + P C)^{-1}
    D_hat = jh.feedback(_identity(2), jh.series(P_hat, C))  # (I + C P_hat)^{-1}
    N_hat = jh.series(D_hat, P_hat)  # P_hat (I + C P_hat)^{-1}
    Delta = jh.series(jh.series(D_hat, jh.parallel(P, _neg(P_hat))), S_o)
    return dict(Delta=Delta, S_o=S_o, D_hat=D_hat, N_hat=N_hat)


def _frd(G: jh.StateSpace, w) -> np.ndarray:
    """``G(e^{i w})`` in numpy (the check does not reuse jaxhinf's kernels)."""
    A, B, C, D = (np.asarray(X) for X in (G.A, G.B, G.C, G.D))
    z = np.exp(1j * np.asarray(w))[:, None, None]
    return (
        C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, np.broadcast_to(B, (z.size, *B.shape))) + D
    )


def check_uncertainty(P, P_hat, C, parts, w) -> tuple[float, float]:
    """Relative errors of the realization of ``Delta_o`` and of the model-set reconstruction of
    ``P_o`` on the grid ``w``."""
    Po, Ph, Cw = _frd(P, w), _frd(P_hat, w), _frd(C, w)
    eye = np.eye(2)
    formula = np.linalg.solve(eye + Po @ Cw, Po - Ph) @ np.linalg.inv(eye + Cw @ Ph)
    Dw = _frd(parts["Delta"], w)
    err_delta = np.max(np.abs(Dw - formula)) / np.max(np.abs(formula))
    Nh, Dh = _frd(parts["N_hat"], w), _frd(parts["D_hat"], w)
    back = (Nh + Dw) @ np.linalg.inv(Dh - Cw @ Dw)  # (N_hat + D_C Delta)(D_hat - N_C Delta)^-1
    err_set = np.max(np.abs(back - Po)) / np.max(np.abs(Po))
    return float(err_delta), float(err_set)


def experiment(Delta, runs: int):
    """Orthogonal multisine, one period from rest, ``runs`` white-noise realizations (stacked)."""
    ms = jh.multisine(N, BINS, n_inputs=2, rms=1.0, key=jax.random.key(0))
    y0 = jh.simulate(Delta, ms.u)  # (2 experiments, 2 outputs, N), transient included
    rms = np.sqrt(np.mean(np.asarray(y0) ** 2, axis=(0, 2), keepdims=True))  # per output
    noise = (rms / SNR) * jax.random.normal(jax.random.key(1), (runs, *y0.shape))
    return jh.dft(ms.u, BINS), jh.dft(y0 + noise, BINS)


def fit(U, Y, orders, sk):
    return jh.lrm(U, Y, N_W, orders, frequency=2 * np.pi * BINS / N, dt=DT, validity=VALIDITY,
                  sk_iterations=sk)  # fmt: skip


_BATCHED = ("frf", "num", "den", "trans", "noise_cov", "frf_cov", "full_rank")


def take(models: jh.LocalModels, r: int) -> jh.LocalModels:
    """Realization ``r`` of models fitted to stacked noise realizations."""
    return dataclasses.replace(models, **{f: getattr(models, f)[r] for f in _BATCHED})


def fast_estimates(models: jh.LocalModels) -> tuple[np.ndarray, np.ndarray]:
    """Inter-grid (fast level-set path) and at-grid estimates of every realization at once."""
    est = jh.hinf_from_local_models(models, method="fast")  # batched over the realizations
    return np.asarray(est.gamma), np.asarray(est.gamma_at_grid)


def db(x):
    return 20 * np.log10(np.asarray(x, float))


def stats_row(name, err):
    q05, q50, q95 = np.quantile(err, [0.05, 0.5, 0.95])
    return (f"| {name} | {np.mean(err):+.3f} | {np.std(err):.3f} | {q05:+.3f} | {q50:+.3f} | "
            f"{q95:+.3f} | {np.max(np.abs(err)):.3f} |")  # fmt: skip


def compare_orders(U, Y, models, inter, est, g_true, n_cmp):
    """The paper's orders and simpler ones on the first ``n_cmp`` noise realizations."""
    print()
    print(f"Orders ({n_cmp} realizations, realization 0 as in Table I; inter-grid error, dB):")
    print()
    print("| orders (N_N, N_D, N_M) | SK | dof | realization 0 | mean | std | max abs | "
          "realization 0, certified [dB] | seconds |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for orders, sk in VARIANTS:
        t0 = time.perf_counter()
        if (orders, sk) == (ORDERS, SK_ITERATIONS):
            mv, g, ev = models, inter[:n_cmp], est
        else:
            mv = fit(U, Y[:n_cmp], orders, sk)
            g, _ = fast_estimates(mv)
            ev = jh.hinf_from_local_models(take(mv, 0), method="lmi", executor="serial")
        err = db(g) - g_true
        print(f"| {orders} | {sk} | {mv.dof} | {err[0]:+.3f} | {np.mean(err):+.3f} | "
              f"{np.std(err):.3f} | {np.max(np.abs(err)):.3f} | {db(ev.gamma):.3f} "
              f"({ev.n_certified} LMIs) | {time.perf_counter() - t0:.1f} |")  # fmt: skip


def figure(P, P_hat, Delta, models, est, truth, out: Path):
    """[TO] Fig. 3 (plant and model), [TO] Fig. 5 (whole band) and [TO] Fig. 6 (zoom on the
    peak)."""
    hz = FS / (2 * np.pi)
    w = 2 * np.pi * BINS / N
    dense = np.linspace(1e-3, np.pi, 20000)
    fig, axes = plt.subplots(1, 3, figsize=(17, 4.8))
    ax = axes[0]
    Po, Ph = np.asarray(jh.freqresp(P, dense)), np.asarray(jh.freqresp(P_hat, dense))
    for (i, j), color in zip([(0, 0), (1, 1), (0, 1)], ["tab:blue", "tab:orange", "tab:green"]):
        ax.plot(dense * hz, db(abs(Po[:, i, j])), "-", color=color, lw=1,
                label=f"$P_{{o,{i + 1}{j + 1}}}$")  # fmt: skip
        ax.plot(dense * hz, db(abs(Ph[:, i, j])), "--", color=color, lw=1,
                label=f"$\\hat P_{{{i + 1}{j + 1}}}$")  # fmt: skip
    ax.set_title("Fig. 3: true system and 8th-order model")
    ax.set_ylabel("magnitude [dB nm/N]")
    true_sv = db(jh.sigma_max(Delta, dense))
    grid_w = np.asarray(models.validity_grid(16))
    local_sv = db(jh.kernels.sigma_max(models.evaluate(grid_w)))
    g_true = db(truth.gamma)
    lo, hi = np.asarray(models.lower), np.asarray(models.upper)
    zoom = (truth.frequency - 5 * w[0], truth.frequency + 5 * w[0])
    for ax, (a, b) in zip(axes[1:], [(w[0], np.pi), zoom]):
        ax.plot(dense * hz, true_sv, "k-", lw=1, label="true $\\bar\\sigma(\\Delta_o)$")
        for k in range(BINS.size):
            ax.plot(grid_w[k] * hz, local_sv[k], ":", color="tab:blue", lw=1.5,
                    label="local models" if k == 0 else None)  # fmt: skip
            ax.plot([lo[k] * hz, hi[k] * hz], [db(est.gamma_k[k])] * 2, "-", color="tab:red",
                    lw=1, label="$\\gamma_k$" if k == 0 else None)  # fmt: skip
        ax.plot(w * hz, db(jh.kernels.sigma_max(models.frf)), "o", color="tab:green", ms=3,
                label="at-grid")  # fmt: skip
        ax.axhline(g_true, color="k", ls="--", lw=1, label="true $\\|\\Delta_o\\|_\\infty$")
        ax.set_xlim(a * hz, b * hz)
        ax.set_ylabel("largest singular value [dB]")
    axes[1].set_title("Fig. 5: uncertainty and local models")
    axes[2].set_title("Fig. 6: zoom on the peak")
    axes[2].set_ylim(g_true - 15, g_true + 3)
    for ax in axes:
        ax.set_xlabel("frequency [Hz]")
        ax.grid(True, alpha=0.3)
    axes[0].set_xscale("log")
    axes[1].set_xscale("log")
    axes[0].legend(fontsize=7, ncol=2)
    axes[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "lrm_kyp_msd.png", dpi=120)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 runs, no orders comparison")
    ap.add_argument("--runs", type=int, default=None, help="noise realizations (default 100)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "output"), help="output folder")
    ap.add_argument("--compare-runs", type=int, default=20,
                    help="realizations in the orders comparison (default 20)")  # fmt: skip
    ap.add_argument("--no-plot", action="store_true", help="skip the figure")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = args.runs or (20 if args.quick else 100)
    t_start = time.perf_counter()

    # the system, the controller, the model and the uncertainty
    P, f_modes = plant()
    C = controller(P)
    P_hat, hsv = balanced_truncation(P, ORDER_HAT)
    parts = jax.jit(uncertainty)(P, P_hat, C)  # one compilation instead of many small ones
    Delta = parts["Delta"]
    stable = {name: jh.is_stable(G) for name, G in
              [("C_exp", C), ("loop with P_o", parts["S_o"]), ("loop with P_hat", parts["D_hat"]),
               ("Delta_o", Delta)]}  # fmt: skip
    if not all(stable.values()):
        raise RuntimeError(f"not stable: {stable}")
    w_check = np.linspace(1e-3, np.pi - 1e-3, 4001)
    err_delta, err_set = check_uncertainty(P, P_hat, C, parts, w_check)
    bt_err = jh.hinf_norm(jh.parallel(P, _neg(P_hat))).gamma
    s_peak = jh.hinf_norm(parts["S_o"])
    truth = jh.hinf_norm(Delta)
    g_true = db(truth.gamma)
    line = truth.frequency_hz / (FS / N)
    grid_true = db(np.max(jh.sigma_max(Delta, 2 * np.pi * BINS / N)))
    print(f"P_o: 2x2, 12 states, modes {', '.join(f'{f:.1f}' for f in f_modes)} Hz, "
          f"damping {', '.join(f'{100 * z:g}' for z in ZETA)} %, ZOH at {FS:g} Hz")  # fmt: skip
    print(f"C_exp: diagonal PD, crossover {F_CROSS:g} Hz, DC gains "
          f"{', '.join(f'{g:.4g}' for g in np.diag(np.asarray(jh.freqresp(C, [0.0]))[0]).real)} "
          f"N/nm; peak sensitivity {s_peak.gamma:.2f} at {s_peak.frequency_hz:.1f} Hz")  # fmt: skip
    print(f"stable: {', '.join(f'{k} {v}' for k, v in stable.items())}")
    print(f"P_hat: balanced truncation to {ORDER_HAT} states (AB09AD, discrete); Hankel SVs "
          f"kept down to {hsv[ORDER_HAT - 1]:.3g}, dropped {hsv[ORDER_HAT]:.3g} ..; "
          f"||P_o - P_hat||_inf = {bt_err:.3g} <= bound {2 * hsv[ORDER_HAT:].sum():.3g}: "
          f"{bt_err <= 2 * hsv[ORDER_HAT:].sum() * (1 + 1e-6)}; its modes "
          f"{', '.join(f'{f:.1f}' for f in modes(P_hat))} Hz")  # fmt: skip
    print(f"Delta_o: {Delta.n_states} states; realization vs formula: max rel. error "
          f"{err_delta:.1e}; P_o from the model set with Delta_o: {err_set:.1e} "
          f"({w_check.size} frequencies)")  # fmt: skip
    print(f"||Delta_o||_inf = {truth.gamma:.4f} ({g_true:.2f} dB) at {truth.frequency_hz:.3f} "
          f"Hz = line {line:.2f} (lines {FS / N:.4f} Hz apart); noise-free at-grid "
          f"{grid_true:.2f} dB ({grid_true - g_true:+.2f} dB)")  # fmt: skip

    # data: stacked noise realizations, one input design
    U, Y = experiment(Delta, runs)
    print(f"data: multisine N = {N}, lines 1..{BINS[-1]}, 2 inputs x 2 orthogonal experiments, "
          f"one period from rest, SNR {SNR:g}, {runs} noise realizations")  # fmt: skip

    t0 = time.perf_counter()
    models = fit(U, Y, ORDERS, SK_ITERATIONS)
    jax.block_until_ready(models.frf)
    t_fit = time.perf_counter() - t0
    t0 = time.perf_counter()
    inter, at_grid = fast_estimates(models)
    t_fast = time.perf_counter() - t0
    m0 = take(models, 0)
    est_fast = jh.hinf_from_local_models(m0, method="fast")
    est = jh.hinf_from_local_models(m0, method="lmi", executor="serial")
    cert = est.certified
    gap = est.gamma_k[cert] / est_fast.gamma_k[cert] - 1
    e_inter, e_grid = db(est.gamma) - g_true, db(est.gamma_at_grid) - g_true

    print()
    print(f"Table I (realization 0; orders {ORDERS}, {SK_ITERATIONS} SK iterations, "
          f"N_W = {N_W}, validity {VALIDITY}):")  # fmt: skip
    print()
    print("| H-infinity estimate | paper [dB] | paper error [dB] | here [dB] | here error [dB] |")
    print("|---|---|---|---|---|")
    print(f"| true (SLICOT) | {PAPER['true']:.2f} | - | {g_true:.2f} | - |")
    print(f"| inter-grid (local models, LMI-certified) | {PAPER['inter']:.2f} | "
          f"{PAPER['true'] - PAPER['inter']:.2f} | {db(est.gamma):.2f} | {e_inter:+.3f} |")  # fmt: skip
    print(f"| at-grid (lines only) | {PAPER['grid']:.2f} | {PAPER['true'] - PAPER['grid']:.2f} "
          f"| {db(est.gamma_at_grid):.2f} | {e_grid:+.3f} |")  # fmt: skip
    print()
    print(f"certified LMIs: {est.n_certified} of {est.stats['n_lmi']} (models within 1 % of the "
          f"maximum; {BINS.size - est.stats['n_lmi']} pruned by the level-set bound), solver "
          f"{est.stats['solve_time']:.2f} s, hinf_from_local_models(lmi) {est.time:.2f} s")  # fmt: skip
    print(f"certified bound / fast lower bound - 1: min {np.min(gap):.2e}, max {np.max(gap):.2e}; "
          f"peak at {est.frequency_hz:.3f} Hz (true {truth.frequency_hz:.3f} Hz)")  # fmt: skip
    print()
    print(f"Monte Carlo, {runs} noise realizations, orders {ORDERS}, {SK_ITERATIONS} SK "
          f"iterations (error = estimate - true, dB):")  # fmt: skip
    print()
    print("| estimate | mean | std | 5 % | median | 95 % | max abs |")
    print("|---|---|---|---|---|---|---|")
    print(stats_row("inter-grid (fast)", db(inter) - g_true))
    print(stats_row("at-grid", db(at_grid) - g_true))
    print(f"lrm for {runs} realizations {t_fit:.1f} s, fast estimates {t_fast:.1f} s "
          f"(including compilation)")  # fmt: skip

    if args.quick:
        print("(orders comparison: full run only)")
    else:
        compare_orders(U, Y, models, inter, est, g_true, min(runs, args.compare_runs))

    if not args.no_plot:
        figure(P, P_hat, Delta, m0, est, truth, out)
        print(f"wrote {out / 'lrm_kyp_msd.png'}")
    print(f"runtime: {time.perf_counter() - t_start:.1f} s")


if __name__ == "__main__":
    main()
