"""IDDA on the twin-rotor plant: [R] Table 1, [R] Fig. 2–5, repeatability, NN-gradient error.

Radac, Precup, Petriu, Preitl, *Iterative data-driven controller tuning with actuator
constraints and reduced sensitivity*, [R] Sec. V, reproduced on the twin-rotor vertical plant
:func:`jaxhinf.plants.trms_vertical`.
Every IDDA run is repeated with the exact gradient (``jax.grad`` of the same simulated
experiment) in place of the NN estimate, to separate the algorithm from its gradient estimator.

Choices of ours, where the paper leaves room (see the printed notes):

* J2 [R (37)]: ``d y / d rho1`` is read as the output change for a 1 % change of ``rho1``
  (``sensitivity_step=0.01``, the perturbation of criterion [R (38)]); the term is then
  ``alpha/2`` times [R (38)] and the paper's ``alpha = 1e4`` is a weight of the size of J1. With
  the raw derivative (``sensitivity_step=None``) the term is ~1e8 times larger and the first step
  destabilizes the loop (also printed).
* Constrained case: the paper's ``gamma_j``, ``p_j = 15 j^0.5`` unchanged; the BFGS matrix is
  reset when one of the four constraints of [R (29)] switches on/off (not when the set of
  violating samples changes, which it does at every noisy experiment); BFGS secant pairs use
  one penalty parameter. ``d u / d rho`` from ``M_ru`` (the paper's [R (8)]) and from the known
  PI law with ``M_ry`` (``u_sensitivity="controller"``) are both shown.

[R] Fig. 2 is not reproduced: the least-squares start of the NN is already close to the best that
the paper's regressors reach on this plant (the noise floor with 1 mrad of noise; about 6e-4 rad
noise-free), so the ILC has no x1000 to gain; the full run prints the evidence.

Beyond the paper, every case is also run with linear ARX closed-loop models fitted to
prefiltered data (``model="arx"``) and with the measured-cost safeguard
(``safeguard="cost"``). Near the J1 optimum the NN gradient points backwards (about 170 deg
from the exact one on this plant): the paper's regressors are of lower order than the loop and
the series-parallel fit is biased by the output noise. The ARX models of the loop's order on
low-passed data keep it within a few degrees, and IDDA then ends where the exact gradient does.

    python examples/idda_trms.py [--quick] [--out DIR]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import jaxhinf  # noqa: F401  (float64)
from jaxhinf import plants, tuning

RHO0 = np.array([0.012, 0.001])


class LinearPlant(NamedTuple):
    """Second-order discrete LTI plant of the closed-loop protocol (the gradient check)."""

    A: tuple = ((1.6, -0.68), (1.0, 0.0))
    B: tuple = (1.0, 0.0)
    C: tuple = (0.05, 0.04)
    Ts: float = 0.1

    @property
    def x0(self):
        return jnp.zeros(2)

    @property
    def u0(self):
        return 0.0

    def step(self, x, u):
        return jnp.asarray(self.A) @ x + jnp.asarray(self.B) * u

    def output(self, x):
        return jnp.asarray(self.C) @ x


PAPER = {
    "J1": {"rho": [0.0254, 0.0147], "iters": 19, "crit": 5.88e-8, "gamma": "0.9/(j+1)^0.6"},
    "J2": {"rho": [0.0184, 0.0076], "iters": 9, "crit": 3.5e-8, "gamma": "0.6/(j+1)^0.6"},
    "SD": {"rho": [0.0189, 0.0011], "iters": 15},
    "BFGS": {"rho": [0.0187, 0.0017], "iters": 7},
}


def j1_clean(plant, rho, r):
    """J1 [R (36)] of the noise-free loop: the fair yardstick of every final controller."""
    d = tuning.run_closed_loop(plant, rho, r)
    return float(0.5 * jnp.mean(d.e**2))


def criterion_38(plant, rho, r):
    """Sensitivity criterion [R (38)]: mean squared change of y when rho1 grows by 1 % (no
    noise)."""
    y0 = tuning.run_closed_loop(plant, rho, r).y
    y1 = tuning.run_closed_loop(plant, np.asarray(rho) * [1.01, 1.0], r).y
    return float(jnp.mean((y1 - y0) ** 2))


def j2_landscape(plant, r):
    """Noise-free J1 and J2 = J1 + alpha/2 (1 % output change) on a grid: the exact trade-off."""
    a, b = np.meshgrid(np.linspace(0.010, 0.032, 23), np.linspace(-0.002, 0.02, 23), indexing="ij")
    P = jnp.asarray(np.stack([a.ravel(), b.ravel()], 1))
    j1 = np.asarray(jax.vmap(lambda p: tuning.exact_cost(plant, p, r))(P))
    s = np.asarray(jax.vmap(lambda p: tuning.exact_cost(plant, p, r, gamma_y=(2.0, 0.0),
                                                        relative_step=0.01))(P)) - j1  # fmt: skip
    y = jax.vmap(lambda p: tuning.run_closed_loop(plant, p, r).y)
    c38 = np.asarray(jnp.mean((y(P * jnp.array([1.01, 1.0])) - y(P)) ** 2, axis=1))
    P = np.asarray(P)
    ok = np.isfinite(j1) & (np.abs(P[:, 1]) < P[:, 0]) & (j1 < 1e-3)
    print(
        "\n## Exact landscape on a 23 x 23 grid (noise-free; J2 term = alpha/2 mean(1 % change)^2)"
    )
    print("| alpha | argmin J2 | J1 there | J1 rise vs grid min | (38) there |")
    print("|---|---|---|---|---|")
    for alpha in (0.0, 1e3, 1e4, 1e5):
        i = int(np.argmin(np.where(ok, j1 + alpha / 2 * s, np.inf)))
        print(f"| {alpha:g} | {np.round(P[i], 4)} | {j1[i]:.4e} | "
              f"{100 * (j1[i] / j1[ok].min() - 1):.1f} % | {c38[i]:.3e} |")  # fmt: skip


def met_at(res, bound):
    """First iterate from which every later iterate keeps max|Delta u| within the bound."""
    ok = res.history.max_du <= bound * (1 + 1e-9)
    for j in range(len(ok)):
        if ok[j:].all():
            return j
    return None


def fig(path, draw):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = plt.figure(figsize=(10, 6))
    draw(f)
    f.tight_layout()
    f.savefig(path, dpi=90)
    plt.close(f)


def plot_run(path, title, runs, plant, r):
    def draw(f):
        axes = f.subplots(2, 2)
        for label, res in runs:
            axes[0, 0].plot(res.history.rho[:, 0], res.history.rho[:, 1], "o-", label=label)
            axes[0, 1].semilogy(res.history.J_tilde, "o-", label=label)
            d = tuning.run_closed_loop(plant, res.rho, r)
            t = np.arange(len(r)) * plant.Ts
            axes[1, 0].plot(t, d.y, label=label)
            axes[1, 1].plot(t, d.du, label=label)
        axes[1, 0].plot(t, r, "k--", lw=0.8, label="r")
        for a, (xl, yl) in zip(
            axes.ravel(),
            [
                ("rho1", "rho2"),
                ("iteration", "J~"),
                ("t (s)", "y (rad)"),
                ("t (s)", "Delta u (1/s)"),
            ],
        ):
            a.set_xlabel(xl), a.set_ylabel(yl), a.legend(fontsize=7)  # fmt: skip
        f.suptitle(title)

    fig(path, draw)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs (CI)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "output")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    plant = plants.trms_vertical()
    r = tuning.paper_reference(plant.Ts)
    key, nn_key = jax.random.PRNGKey(0), jax.random.PRNGKey(1)
    q = args.quick
    it = {"J1": 4 if q else 19, "J2": 3 if q else 9, "con": 5 if q else 15}
    n_rep = 2 if q else 20
    rep_iter = 3 if q else 8
    print(f"# IDDA on the twin-rotor vertical plant ({'quick' if q else 'full'} run)")
    print(f"plant: {plant.params}")

    # ---- [R] Fig. 2: ILC training of M_ry on the initial experiment ----------------------
    d0 = tuning.run_closed_loop(plant, RHO0, r, key, 1e-3)
    d_clean = tuning.run_closed_loop(plant, RHO0, r)
    print("\n## NN training error ||E_j|| (rad) per ILC iteration (Fig. 2; entry 0 after LS init)")
    hist = {}
    cases = (("1 mrad noise", d0),) if q else (("1 mrad noise", d0), ("noise-free", d_clean))
    for name, d in cases:
        for scaling, mode in (("none", "series"),) if q else (
            ("none", "series"), ("standard", "series"), ("none", "parallel")):  # fmt: skip
            m = tuning.identify_closed_loop(d, nn_key, n_iter=8, scaling=scaling, mode=mode)
            h = np.asarray(m.error_y) * (1.0 if scaling == "none" else float(jnp.std(d.y)))
            hist[f"{name}, {scaling}, {mode}"] = h
            print(f"{name:12s} {scaling:8s} {mode:8s}: " + " ".join(f"{v:.3g}" for v in h)
                  + f"  (fall after 4: x{h[0] / h[4]:.3g}; paper: ~x1000)")  # fmt: skip
    print(f"noise floor of one-step prediction sigma sqrt(N) = {1e-3 * np.sqrt(len(r)):.3g} rad")
    if not q:
        # Why not x1000: the least-squares start is already near what the network can reach.
        # Noise-free, 300 ILC iterations from the plain LS start (Q -> 0) or the Q-regularized
        # one end at about the same level, the floor of 2nd-order regressors on this loop.
        for Q in (1e-9, 0.0005):
            h = np.asarray(tuning.identify_closed_loop(d_clean, nn_key, n_iter=300, Q=Q).error_y)
            print(f"noise-free, Q = {Q:g}: start {h[0]:.3g}, after 4 {h[4]:.3g}, after 300 "
                  f"{h[-1]:.3g} rad (x{h[0] / h[-1]:.3g})")  # fmt: skip
        # in degrees the N(0, 1) neurons start saturated: a poor start, and still no x1000
        deg = 180 / np.pi
        for name, d in cases:
            dd = d._replace(y=d.y * deg, r=d.r * deg, e=d.e * deg)
            h = np.asarray(tuning.identify_closed_loop(dd, nn_key, n_iter=40).error_y)
            print(f"{name:12s} in degrees: start {h[0]:.3g}, after 4 {h[4]:.3g} (x{h[0] / h[4]:.3g})"
                  f", after 40 {h[-1]:.3g} (x{h[0] / h[-1]:.3g}) deg")  # fmt: skip
    fig(args.out / "fig2_nn_training.png", lambda f: (
        [f.gca().semilogy(h, "o-", label=k) for k, h in hist.items()],
        f.gca().set_xlabel("ILC iteration"), f.gca().set_ylabel("||E_j|| (rad)"),
        f.gca().legend()))  # fmt: skip

    # ---- NN gradient error at rho0: linear loop and twin rotor ---------------------------
    print("\n## NN gradient of J1 vs exact (jax.grad, same noise): angle (deg) / relative error")
    lin = LinearPlant()
    r_lin = jnp.asarray(
        np.concatenate([np.full(150, 0.1), np.linspace(0.1, 0, 100), np.zeros(150)])
    )
    n_seed = 1 if q else 8
    print("| plant | NN scaling | noise | exact gradient | per seed: angle / rel. error |")
    print("|---|---|---|---|---|")
    for pname, pl, rho, rr in (("linear", lin, np.array([0.2, -0.1]), r_lin),
                               ("TRMS", plant, RHO0, r)):  # fmt: skip
        for scaling in ("none",) if q else ("none", "standard"):
            for noise in (1e-3,) if q else (0.0, 1e-3):
                dd = tuning.run_closed_loop(pl, rho, rr, key, noise)
                gx = np.asarray(jax.grad(lambda p, pl=pl, rr=rr, noise=noise: tuning.exact_cost(
                    pl, p, rr, key, noise))(jnp.asarray(rho)))  # fmt: skip
                cells = []
                for seed in range(n_seed):
                    m = tuning.identify_closed_loop(dd, jax.random.PRNGKey(seed), scaling=scaling)
                    s = tuning.estimate_sensitivities(rho, dd, m.model_y, m.model_u,
                                                      second_order="none")  # fmt: skip
                    g = np.asarray(tuning.cost_and_gradient(dd, s).grad)
                    c = np.clip(g @ gx / np.linalg.norm(g) / np.linalg.norm(gx), -1, 1)
                    rel = np.linalg.norm(g - gx) / np.linalg.norm(gx)
                    cells.append(f"{np.degrees(np.arccos(c)):.1f}/{rel:.2f}")
                print(f"| {pname} | {scaling} | {noise:g} | {np.array2string(gx, precision=3)} | "
                      + " ".join(cells) + " |")  # fmt: skip

    # ---- [R] Table 1: J1 and J2 ------------------------------------------------------------
    # J2 [R (37)]: the sensitivity term weights the output change for a 1 % change of rho1
    # (sensitivity_step=0.01, the perturbation of criterion [R (38)]), so alpha/2 [R (38)] is set
    # against J1 and the paper's alpha = 1e4 is a weight of the same size as J1 (~1e-4).
    runs = {}
    common = dict(key=key, nn_key=nn_key)
    # gradient sources: the paper's NN models, the exact jax.grad, and (beyond the paper) ARX
    # models on prefiltered data; "+sg" adds the measured-cost safeguard (halve a step whose
    # measured cost rose), without which the paper's J2 step sizes overshoot with an accurate
    # gradient
    sources = {"nn": ({}, "none"), "exact": ({"gradient": "exact"}, "none"),
               "arx": ({"model": "arx"}, "none"), "exact+sg": ({"gradient": "exact"}, "cost"),
               "arx+sg": ({"model": "arx"}, "cost")}  # fmt: skip

    def source(grad, **models):  # the option groups of a gradient source
        m, safeguard = sources[grad]
        return {"models": tuning.ModelOptions(**m, **models), "safeguard": safeguard}

    j1_steps = tuning.StepOptions(step_size=0.9, max_iter=it["J1"])
    j2_steps = tuning.StepOptions(step_size=0.6, max_iter=it["J2"])
    for grad in ("nn", "exact", "arx"):
        runs["J1", grad] = tuning.idda(plant, RHO0, r, cost="J1", steps=j1_steps,
                                       **source(grad), **common)  # fmt: skip
    for grad in ("nn", "exact", "exact+sg", "arx", "arx+sg"):
        runs["J2", grad] = tuning.idda(plant, RHO0, r, cost=tuning.CostOptions("J2", alpha=1e4),
                                       steps=j2_steps, **source(grad), **common)  # fmt: skip
    if not q:  # [R (37)] literally (raw d y / d rho1): unstable at the first step
        raw = tuning.CostOptions("J2", alpha=1e4, sensitivity_step=None)
        runs["J2raw", "nn"] = tuning.idda(plant, RHO0, r, cost=raw, steps=j2_steps, **common)
    print("\n## Table 1 analogue (criterion (38) noise-free; J1 noise-free at the final rho)")
    print(
        "| case | gradient | final rho | iterations | status | J1(final) | crit. (38) | paper rho | paper iters | paper (38) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    names = {"J1": "J1", "J2": "J2 alpha=1e4 (1% step)", "J2raw": "J2 alpha=1e4 (raw dy/drho1)"}
    for (case, grad), res in runs.items():
        pap = PAPER["J1" if case == "J1" else "J2"]
        print(f"| {names[case]} | {grad} | [{res.rho[0]:.4f} {res.rho[1]:.4f}] | {res.n_iterations} | "
              f"{res.status_name} | {j1_clean(plant, res.rho, r):.4e} | "
              f"{criterion_38(plant, res.rho, r):.3e} | {pap['rho']} | {pap['iters']} | "
              f"{pap['crit']:.3g} |")  # fmt: skip
    for g1, g2 in (("nn", "nn"), ("exact", "exact"), ("exact", "exact+sg"), ("arx", "arx+sg")):
        c1 = criterion_38(plant, runs["J1", g1].rho, r)
        c2 = criterion_38(plant, runs["J2", g2].rho, r)
        verdict = "holds" if c2 < c1 else "does NOT hold"
        print(f"[{verdict}] {g2} gradient: (38) for J2 ({c2:.3e}) < for J1 {g1} ({c1:.3e})")
    if not q:
        j2_landscape(plant, r)
    per_iter = [("NN models (the paper's)", runs["J1", "nn"]),
                ("ARX models, prefiltered (beyond the paper)", runs["J1", "arx"])]  # fmt: skip
    for label, res in per_iter:
        print(f"\n## Gradient error per iteration (J1 run, {label})")
        print("| j | rho | grad estimate | grad exact | angle (deg) | rel. error |")
        print("|---|---|---|---|---|---|")
        for j in range(len(res.history.rho)):
            print(f"| {j} | {np.round(res.history.rho[j], 5)} | {np.array2string(res.history.grad[j], precision=3)} | "
                  f"{np.array2string(res.history.grad_exact[j], precision=3)} | "
                  f"{res.history.grad_angle_deg[j]:.1f} | {res.history.grad_rel_error[j]:.2f} |")  # fmt: skip
        print(f"final J1 {j1_clean(plant, res.rho, r):.4e}")
    plot_run(args.out / "fig3_J1.png", "IDDA on J1 (36)",
             [(f"J1 {g}", runs["J1", g]) for g in ("nn", "exact", "arx")], plant, r)  # fmt: skip
    plot_run(args.out / "fig4_J2.png", "IDDA on J2 (37)",
             [(f"J2 {g}", runs["J2", g]) for g in ("nn", "exact+sg", "arx+sg")], plant, r)  # fmt: skip

    # ---- [R] Fig. 5: constrained tuning, SD vs BFGS --------------------------------------
    print("\n## Constrained J1, -0.02 <= Delta u <= 0.02, gamma_j = 0.3/(j+1)^0.6, p_j = 15 j^0.5")
    print(
        "(d u / d rho from M_ru (the paper's (8)) or from the known PI law and M_ry; BFGS "
        "reset when one of the four constraints of (29) switches on/off)"
    )
    print(
        "| method | gradient | d u / d rho | final rho | iterations | experiments | status | "
        "first violation | met from | final max|du| | noise-free max|du| | J1(final) | "
        "paper rho | paper iters |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    con = {}
    con_cases = [("nn", "model"), ("nn", "controller"), ("arx", "model"), ("arx+sg", "model")]
    con_cases += [] if q else [("exact", "model"), ("exact+sg", "model")]
    for grad, usens in con_cases:
        for method in ("sd", "bfgs"):
            res = tuning.idda(plant, RHO0, r, cost=tuning.CostOptions(du_bounds=(-0.02, 0.02)),
                              steps=tuning.StepOptions(method, 0.3, max_iter=it["con"]),
                              **source(grad, u_sensitivity=usens),
                              exact=grad.startswith("exact"), **common)  # fmt: skip
            con[method, grad, usens] = res
            viol = np.flatnonzero(res.history.max_du > 0.02)
            first = int(viol[0]) if viol.size else None
            clean = float(jnp.max(jnp.abs(tuning.run_closed_loop(plant, res.rho, r).du)))
            pap = PAPER[method.upper()]
            usens_txt = "-" if grad.startswith("exact") else usens
            print(f"| {method} | {grad} | {usens_txt} | [{res.rho[0]:.4f} {res.rho[1]:.4f}] | "
                  f"{res.n_iterations} | {res.n_experiments} | {res.status_name} | {first} | "
                  f"{met_at(res, 0.02)} | "
                  f"{res.history.max_du[-1]:.4f} | {clean:.4f} | "
                  f"{j1_clean(plant, res.rho, r):.4e} | {pap['rho']} | {pap['iters']} |")  # fmt: skip
    plot_run(args.out / "fig5_constrained.png", "Constrained J1 (39)",
             [(f"{m} {g} {u}", con[m, g, u]) for m in ("sd", "bfgs")
              for g, u in (("nn", "controller"), ("arx", "model"))], plant, r)  # fmt: skip

    # ---- [R] Sec. V-B repeatability -----------------------------------------------------------
    print(f"\n## Repeatability of J1 tuning ({n_rep} + {n_rep} runs, {rep_iter} iterations each)")
    rng = np.random.default_rng(3)
    pert = [RHO0 * (1 + np.clip(rng.normal(0, 0.01, 2), -0.03, 0.03)) for _ in range(n_rep)]
    # the paper's two scenarios with NN gradients, then the NN runs with the cost safeguard,
    # and the +-3 % scenario with ARX models (no random initialization to vary)
    scenarios = {
        "NN init": lambda i: (RHO0, jax.random.PRNGKey(100 + i), {}),
        "rho0 +-3%": lambda i: (pert[i], nn_key, {}),
        "NN init, safeguard": lambda i: (RHO0, jax.random.PRNGKey(100 + i),
                                         {"safeguard": "cost"}),
        "rho0 +-3%, ARX": lambda i: (pert[i], nn_key, {"models": tuning.ModelOptions("arx")}),
    }  # fmt: skip
    finals = {name: [] for name in scenarios}
    for name, make in scenarios.items():
        for i in range(n_rep):
            rho0, nk, kw = make(i)
            res = tuning.idda(plant, rho0, r, steps=tuning.StepOptions(max_iter=rep_iter),
                              key=key, nn_key=nk, exact=False, **kw)  # fmt: skip
            finals[name].append((res.rho, j1_clean(plant, res.rho, r)))
    print("| scenario | mean J1 | std J1 | std/mean | mean rho | std rho | paper std J1 |")
    print("|---|---|---|---|---|---|---|")
    for name, rows in finals.items():
        rh = np.array([a for a, _ in rows])
        J = np.array([b for _, b in rows])
        pap = {"NN init": "6.5e-9 (0.0014 %)", "rho0 +-3%": "25.27e-9 (0.0056 %)"}.get(name, "-")
        print(f"| {name} | {J.mean():.4e} | {J.std():.3e} | {100 * J.std() / J.mean():.3f} % | "
              f"{np.round(rh.mean(0), 5)} | {np.round(rh.std(0), 5)} | {pap} |")  # fmt: skip

    # ---- baselines -----------------------------------------------------------------------------
    print("\n## Baselines on J1: experiments used and final cost (J1 noise-free at the final rho)")
    print("| method | experiments | final rho | J1(final) |")
    print("|---|---|---|---|")
    n_b = 4 if q else 10
    b_ift = tuning.ift(plant, RHO0, r, n_iter=n_b, key=key)
    b_spsa = tuning.spsa(plant, RHO0, r, n_iter=2 * n_b, key=key, a=0.002, c=5e-4)
    print(f"| initial | 0 | {RHO0} | {j1_clean(plant, RHO0, r):.4e} |")
    for name, res in (("IDDA (NN)", runs["J1", "nn"]), ("IDDA (ARX)", runs["J1", "arx"]),
                      ("SD exact grad", runs["J1", "exact"])):  # fmt: skip
        print(f"| {name} | {res.n_experiments} | {np.round(res.rho, 5)} | "
              f"{j1_clean(plant, res.rho, r):.4e} |")  # fmt: skip
    for res in (b_ift, b_spsa):
        print(f"| {res.method} | {res.n_experiments} | {np.round(res.rho, 5)} | "
              f"{j1_clean(plant, res.rho, r):.4e} |")  # fmt: skip
    print(f"\nruntime: {time.perf_counter() - t_start:.1f} s; figures in {args.out}")


if __name__ == "__main__":
    main()
