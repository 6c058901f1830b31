"""Finite-frequency norms of local models: level sets and the KYP LMI against the paper's bisection.

Tacx & Oomen, Sec. V: per-model time of Theorem 1 as the paper's Algorithm 1 (one feasibility
SDP per bisection step, CVXPY + Clarabel) and as one direct SDP (minimize gamma^2), both
verified, and of the batched level-set path (``jaxhinf.finite_frequency_linf(method="fast")``),
for state dimensions 4, 8 and 16 (random lightly damped complex 2x2 models); the accuracy study
of issue 5 on 52 such models (n = 2-16) against a refined 1e5-point grid; and the global
estimate (5) for 1000 local models of a 2x2 system (fast path; certified path = fast path plus
LMIs for the models within 1 % of the maximum). The peer for the global estimate is the
paper's route, a bisection per bin: its time is the measured per-bin bisection time times the
number of bins (extrapolated, said so in the table). ``--quick``: n = 4 only, 100 bins.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ._references import random_descriptor_model


def reference_peak(modal, n=100_000):
    """1e5-point grid of the modal form refined by a bounded scalar minimizer."""
    import scipy.optimize

    lam, b, c, D = modal

    def s(x):
        x = np.atleast_1d(x)
        G = np.einsum("pi,ki,iq->kpq", c, 1 / (x[:, None] - lam[None, :]), b) + D
        return np.linalg.svd(G, compute_uv=False)[:, 0]

    x = np.linspace(-1, 1, n)
    f = np.concatenate([s(chunk) for chunk in np.array_split(x, 20)])
    i = int(np.argmax(f))
    r = scipy.optimize.minimize_scalar(
        lambda t: -s(t)[0], bounds=(x[max(i - 1, 0)], x[min(i + 1, n - 1)]), method="bounded",
        options=dict(xatol=1e-15),
    )  # fmt: skip
    return max(f[i], -r.fun)


def global_estimate_plant(rng, K, n_modes=5):
    """2x2, ``n_modes`` resonances (real 2x2 blocks, pole radius 0.99-0.997) at random
    frequencies between bins of a ``K``-bin grid: the setting of the paper's example."""
    import scipy.linalg

    import jaxhinf as jh

    N = 2 * K + 2
    blocks = []
    for _ in range(n_modes):
        theta = 2 * np.pi * (rng.integers(2, K - 2) + rng.uniform(0.2, 0.8)) / N
        r = rng.uniform(0.99, 0.997)
        blocks.append(
            r * np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
        )
    A = scipy.linalg.block_diag(*blocks)
    B = rng.normal(size=(2 * n_modes, 2))
    C = rng.normal(size=(2, 2 * n_modes)) * 0.05
    return jh.StateSpace(A, B, C, np.zeros((2, 2)))


def _per_model(dims, n_direct, bisection_dims):
    import jaxhinf as jh

    rows, raw = [], {}
    rng = np.random.default_rng(11)
    for n in dims:
        models = [random_descriptor_model(rng, n)[0] for _ in range(n_direct)]
        # build the CVXPY problems of this shape once (cached per process), outside the timing
        jh.finite_frequency_linf(*models[0], -1.0, 1.0, method="lmi", executor="serial")
        direct = []
        for m in models:
            t0 = time.perf_counter()
            r = jh.finite_frequency_linf(*m, -1.0, 1.0, method="lmi", executor="serial")
            direct.append(time.perf_counter() - t0)
            assert bool(r.certified), r.status_name
        bis = []
        if n in bisection_dims:
            jh.finite_frequency_linf(*models[-1], -0.1, 0.1, method="bisection", rtol=1e-2,
                                     executor="serial")  # fmt: skip
            t0 = time.perf_counter()
            rb = jh.finite_frequency_linf(*models[0], -1.0, 1.0, method="bisection",
                                          executor="serial")  # fmt: skip
            bis.append(time.perf_counter() - t0)
            assert bool(rb.certified), rb.status_name
            n_bis = int(rb.n_solves)
        stacked = [np.stack([m[i] for m in models] * (1000 // n_direct)) for i in range(5)]
        jh.finite_frequency_linf(*stacked, -1.0, 1.0)  # compile
        t0 = time.perf_counter()
        jh.finite_frequency_linf(*stacked, -1.0, 1.0)
        fast_batch = (time.perf_counter() - t0) / stacked[0].shape[0]
        jh.finite_frequency_linf(*models[0], -1.0, 1.0)
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            jh.finite_frequency_linf(*models[0], -1.0, 1.0)
            ts.append(time.perf_counter() - t0)
        d_med, b_med = float(np.median(direct)), float(np.median(bis)) if bis else float("nan")
        raw[n] = dict(direct_s=direct, bisection_s=bis, fast_batched_s=fast_batch,
                      fast_single_s=float(np.median(ts)))  # fmt: skip
        rows.append([
            str(n), f"{d_med * 1e3:.0f}",
            f"{b_med * 1e3:.0f} ({n_bis} solves)" if bis else "not run",
            f"{b_med / d_med:.0f}x" if bis else "",
            f"{np.median(ts) * 1e3:.1f}", f"{fast_batch * 1e3:.2f}",
        ])  # fmt: skip
        print(f"  n={n}: direct {d_med:.3f} s, bisection {b_med:.3f} s, fast "
              f"{np.median(ts) * 1e3:.1f} ms single / {fast_batch * 1e3:.2f} ms batched",
              flush=True)  # fmt: skip
    table = {
        "title": "Per model: LMI (direct SDP, Algorithm 1 bisection) and the level-set fast path",
        "columns": ["n", "direct SDP [ms]", "bisection [ms]", "bisection / direct",
                    "fast, one model [ms]", "fast, per model in a batch of 1000 [ms]"],
        "rows": rows,
        "notes": [
            "Random lightly damped complex 2x2 models on [-1, 1], every LMI answer verified "
            "(Q > 0, F < 0 in numpy). Direct: median over the models; bisection: one model, "
            "bracket [lower, 2 lower], stopped at 1e-7 relative width.",
        ],
    }  # fmt: skip
    return table, raw


def _accuracy(dims, per_dim):
    import jaxhinf as jh

    rng = np.random.default_rng(5)
    err_fast, err_lmi, certified, total = [], [], 0, 0
    for n in dims:
        for j in range(per_dim):
            m, modal = random_descriptor_model(
                rng, n, *rng.integers(1, 3, 2), ("inside", "end", "left")[j % 3]
            )
            ref = reference_peak(modal)
            f = jh.finite_frequency_linf(*m, -1.0, 1.0)
            lm = jh.finite_frequency_linf(*m, -1.0, 1.0, method="lmi", executor="serial")
            err_fast.append(abs(float(f.gamma) - ref) / ref)
            err_lmi.append(abs(float(lm.gamma) - ref) / ref if lm.certified else np.inf)
            certified += int(bool(lm.certified))
            total += 1
    table = {
        "title": f"Accuracy on {total} random local models (n = {min(dims)}-{max(dims)})",
        "columns": ["path", "max relative error vs refined 1e5-point grid", "certified"],
        "rows": [
            ["fast (level sets)", f"{max(err_fast):.1e}", "n/a"],
            ["LMI (direct SDP)", f"{max(err_lmi):.1e}", f"{certified} / {total}"],
        ],
        "notes": ["Targets (issue 5): LMI within 1e-6, 100 % certified, fast within 1e-9."],
    }
    return table, dict(max_err_fast=max(err_fast), max_err_lmi=max(err_lmi),
                       certified=certified, total=total)  # fmt: skip


def _global(K, orders):
    import jax

    import jaxhinf as jh

    rng = np.random.default_rng(3)
    sys = global_estimate_plant(rng, K)
    N = 2 * K + 2
    ms = jh.multisine(N, np.arange(1, K + 1), n_inputs=2, key=jax.random.key(0))
    y = jh.simulate(sys, ms.u)
    y = y + 1e-4 * jax.random.normal(jax.random.key(1), y.shape)
    w = 2 * np.pi * ms.bins / N
    models = jh.lrm(jh.dft(ms.u, ms.bins), jh.dft(y, ms.bins), 12, orders, frequency=w)
    true = float(jh.hinf_norm(sys).gamma)
    jh.hinf_from_local_models(models)  # compile
    t0 = time.perf_counter()
    fast = jh.hinf_from_local_models(models)
    t_fast = time.perf_counter() - t0
    t0 = time.perf_counter()
    cert = jh.hinf_from_local_models(models, method="lmi")
    t_cert = time.perf_counter() - t0
    # the paper's route: a bisection per bin; timed on the peak bin, times K
    d = models.descriptor()
    k = int(cert.bin)
    jh.finite_frequency_linf(d.E[k], d.A[k], d.B[k], d.C[k], d.D[k], d.lower[k], d.upper[k],
                             method="bisection", rtol=1e-2, executor="serial")  # fmt: skip
    t0 = time.perf_counter()
    rb = jh.finite_frequency_linf(d.E[k], d.A[k], d.B[k], d.C[k], d.D[k], d.lower[k], d.upper[k],
                                  method="bisection", executor="serial")  # fmt: skip
    t_bis = time.perf_counter() - t0
    n = int(d.A.shape[-1])
    print(f"  global K={K} orders {orders} (descriptor n={n}): fast {t_fast:.2f} s, certified "
          f"{t_cert:.2f} s ({cert.stats['n_lmi']} LMIs), bisection per bin {t_bis:.2f} s; "
          f"gamma {fast.gamma:.6g} / {cert.gamma:.6g}, true {true:.6g}", flush=True)  # fmt: skip
    rows = [
        ["fast (level sets, all bins)", f"{t_fast:.2f}", f"{fast.gamma:.6g}", "-", ""],
        ["certified (fast + pruned LMIs)", f"{t_cert:.2f}", f"{cert.gamma:.6g}",
         f"{cert.n_certified} / {cert.stats['n_lmi']}", ""],
        ["paper: bisection at every bin", f"{t_bis * K:.0f} (extrapolated)",
         f"{rb.gamma:.6g} (peak bin)", "", f"{t_bis * K / t_cert:.0f}x slower than certified"],
    ]  # fmt: skip
    table = {
        "title": f"Global estimate (5), {K} local models, 2x2 LRM orders {orders}, "
        f"descriptor size {n}",
        "columns": ["path", "time [s]", "gamma", "certified / LMIs", "ratio"],
        "rows": rows,
        "notes": [
            f"System: 2x2 with 5 lightly damped resonances between bins (order 10), true "
            f"H-infinity norm (SLICOT) {true:.6g}; "
            f"at-grid estimate {float(fast.gamma_at_grid):.6g}. Targets (issue 5): fast < 5 s, "
            "certified < 60 s for 1000 bins. The bisection row is the measured bisection time "
            f"of the peak bin ({t_bis:.2f} s, {int(rb.n_solves)} SDPs) times {K}.",
        ],
    }
    return table, dict(K=K, orders=list(orders), n=n, fast_s=t_fast, certified_s=t_cert,
                       bisection_per_bin_s=t_bis, gamma_fast=float(fast.gamma),
                       gamma_certified=float(cert.gamma), true=true,
                       n_lmi=cert.stats["n_lmi"], n_certified=cert.n_certified)  # fmt: skip


def run(quick: bool = False) -> dict[str, Any]:
    if quick:
        t1, raw1 = _per_model([4], 2, [4])
        t2, raw2 = _accuracy([2, 4], 1)
        t3, raw3 = _global(60, (2, 2, 2))
        tables, glob = [t1, t2, t3], [raw3]
    else:
        t1, raw1 = _per_model([4, 8, 16], 4, [4, 8, 16])
        t2, raw2 = _accuracy([2, 5, 9, 16], 13)
        t3, raw3 = _global(1000, (2, 2, 2))
        t4, raw4 = _global(1000, (8, 8, 4))
        tables, glob = [t1, t2, t3, t4], [raw3, raw4]
    return {
        "description": __doc__.splitlines()[0],
        "per_model": {str(k): v for k, v in raw1.items()},
        "accuracy": raw2,
        "global": glob,
        "tables": tables,
    }
