"""
[O14] Procedure 1 on a resonant plant: the Rayleigh quotient [O14 (17)] and the reported estimate
=================================================================================================

[O14] Procedure 1 iterates on :math:`\\mathcal{T}_N \\underline\\Delta`, which
is symmetric with eigenvalues :math:`\\pm\\sigma_k`. A lightly damped mode gives a pair of
nearly equal magnitude; the iterate keeps a share of both eigenvectors, and the Rayleigh
quotient [O14 (17)] cancels them: it oscillates and stays far below the norm. The norm
ratio :math:`\\|\\underline\\Delta u\\| / \\|u\\|` of the same experiments, which jaxhinf reports as
``gamma`` (keeping (17) in ``paper_history``), rises monotonically to the finite-time norm.

The plant: one mode at 50 Hz with damping 0.02, sampled at 1 kHz, N = 2048 samples per
experiment, 40 experiments from white noise. The dashed lines are the finite-time norm at N
(the largest singular value of the lifted matrix, from the model) and the H-infinity norm.
"""

import control
import jax
import matplotlib.pyplot as plt
import numpy as np

import jaxhinf as jh

wn, zeta, dt, N = 2 * np.pi * 50.0, 0.02, 1e-3, 2048
G = control.c2d(control.ss(control.tf([wn**2], [1, 2 * zeta * wn, wn**2])), dt, "zoh")
plant = jh.StateSpace(*(np.asarray(M, float) for M in (G.A, G.B, G.C, G.D)), dt=dt)

exp = jh.Experiment.from_system(plant, N)
res = jh.power_iteration(exp, jax.random.normal(jax.random.key(1), (1, N)), n_iter=40)
finite = float(jh.finite_time_norm(plant, N))
hinf = float(jh.hinf_norm(plant).gamma)
print(repr(res))
print("warnings:", res.warnings or "none")
print(f"finite-time norm {finite:.4f}, H-infinity norm {hinf:.4f}")
print(f"reported {float(res.gamma):.4f} ({float(res.gamma) / finite - 1:+.2%} of the "
      f"finite-time norm); (17) at the last iteration {float(res.paper_history[-1]):.4f}")

it = np.arange(1, 41)
fig, ax = plt.subplots(figsize=(7, 3.8))
ax.plot(it, res.history, "o-", ms=3, label=r"reported: $\|\Delta u\| / \|u\|$")
ax.plot(it, res.paper_history, "x--", ms=4, lw=0.8, color="C3",
        label="Rayleigh quotient (17), as published")
ax.axhline(finite, ls="--", color="k", lw=0.8, label=f"finite-time norm at N = {N}")
ax.axhline(hinf, ls=":", color="0.4", lw=0.8, label="H-infinity norm")
ax.axhline(0.0, color="0.8", lw=0.5)
ax.set_xlabel("iteration (one experiment each)")
ax.set_ylabel("estimate")
ax.set_title("Procedure 1, 50 Hz mode, damping 0.02", fontsize=10)
ax.legend(fontsize=8, loc="center right")
ax.grid(True, alpha=0.3)
fig.tight_layout()
plt.show()
