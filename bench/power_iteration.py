"""Time-reversal power iterations: experiments to converge, and a batched noisy Monte Carlo.

Oomen et al. (2014), Sec. III: Procedure 1 (SISO, estimator (17)) and Procedure 2 (MIMO,
estimator (22)) estimate ``||Delta||_i2 = sigma_max(Delta)`` of the finite-time lifted
operator (13)/(18) from experiments alone. ``jaxhinf.power_iteration`` runs them
(``method="paper"``) and a Krylov acceleration on the same experiments (``"lanczos"``).

1. Convergence (noise-free): experiments spent until the estimate is within 1e-3 and 1e-6 of
   ``sigma_max`` of the dense lifted matrix (numpy SVD of ``jaxhinf.lifted_matrix``), over
   random stable systems of order 10 (2x2 MIMO, and SISO), ``N = 1024``. The count is read
   from ``res.history``: the first iteration within the tolerance, times the experiments per
   iteration (1 for SISO, ``1 + p q`` for MIMO, both methods). Runs that do not reach the
   tolerance within the iteration cap are counted at the cap (this favours the capped method).
2. Monte Carlo (noisy): 1000 realizations x 40 iterations of Procedure 2 on a 2x2 system of
   order 10 at ``N = 4096`` in one batched ``power_iteration`` call, against a straightforward
   numpy/scipy implementation of Procedure 2 written here (``scipy.signal.lfilter`` per
   input-output pair, numpy Gaussian noise, ``p q`` transposed experiments on time-reversed
   records (19)-(21), estimator (22), input scaling (23)), timed per realization on a few
   realizations. Both are checked against each other noise-free first. The noise generation
   alone (``jax.random.normal`` of the same total size, same key schedule) and the noise-free
   batched run are timed too, to show where the time goes.

Environment overrides: ``BENCH_PI_SYSTEMS`` (systems per convergence set),
``BENCH_PI_MC`` (Monte Carlo realizations), ``BENCH_PI_KRYLOV`` (``krylov_dim`` of the noisy
lanczos run), ``BENCH_PI_LANCZOS_MC`` (realizations of the noisy lanczos run; 0 skips it).
"""

from __future__ import annotations

import os
import statistics
import time
import warnings
from typing import Any

import numpy as np

from ._harness import HUGETLB_TUNABLE, hugetlb_enabled, time_fn
from ._references import random_modal_system

SEED = 20240602
TOLERANCES = (1e-3, 1e-6)


def _env_int(name: str, default: int) -> int:
    v = os.environ.get(name)
    return int(float(v)) if v else default


def config(quick: bool) -> dict[str, Any]:
    if quick:
        return {
            "order": 6,
            "n_systems": _env_int("BENCH_PI_SYSTEMS", 2),
            "N_conv": 128,
            "cap_paper": 400,
            "cap_lanczos": 200,
            "mc_order": 6,
            "mc_N": 256,
            "mc_batch": _env_int("BENCH_PI_MC", 8),
            "mc_iter": 10,
            "noise_std": 0.1,
            "peer_realizations": 2,
            "lanczos_batch": _env_int("BENCH_PI_LANCZOS_MC", 0),
            "krylov_dim": _env_int("BENCH_PI_KRYLOV", 8),
            "repeats": 2,
            "repeats_other": 1,
            "measure_compile": False,
        }
    return {
        "order": 10,
        "n_systems": _env_int("BENCH_PI_SYSTEMS", 20),
        "N_conv": 1024,
        "cap_paper": 3000,
        "cap_lanczos": 1000,
        "mc_order": 10,
        "mc_N": 4096,
        "mc_batch": _env_int("BENCH_PI_MC", 1000),
        "mc_iter": 40,
        "noise_std": 0.1,
        "peer_realizations": 10,
        "lanczos_batch": _env_int("BENCH_PI_LANCZOS_MC", 200),
        "krylov_dim": _env_int("BENCH_PI_KRYLOV", 8),
        "repeats": 2,
        "repeats_other": 1,
        "measure_compile": True,
    }


# ----------------------------------------------------------------------------- convergence


def _first_within(history: np.ndarray, truth: float, tol: float) -> int | None:
    """0-based index of the first iteration whose estimate is within ``tol`` of ``truth``."""
    err = np.abs(np.abs(history) - truth) / truth
    hit = np.nonzero(err <= tol)[0]
    return int(hit[0]) if hit.size else None


def _quantiles(x: list[float]) -> tuple[float, float, float]:
    q25, q50, q75 = np.percentile(np.asarray(x, float), [25, 50, 75])
    return float(q50), float(q25), float(q75)


def _convergence_set(label: str, p: int, q: int, cfg, rng, log) -> dict[str, Any]:
    import jax
    import jax.numpy as jnp

    import jaxhinf as jh

    N, n = cfg["N_conv"], cfg["order"]
    caps = {"paper": cfg["cap_paper"], "lanczos": cfg["cap_lanczos"]}
    per_iter = 1 if p == q == 1 else 1 + p * q
    systems, t_truth, t_est = [], 0.0, {"paper": 0.0, "lanczos": 0.0}
    for s in range(cfg["n_systems"]):
        A, B, C, D = random_modal_system(rng, n, p, q)
        sys = jh.StateSpace(A, B, C, D, 1.0)
        t0 = time.perf_counter()
        sv = np.linalg.svd(np.asarray(jh.lifted_matrix(sys, N)), compute_uv=False)
        t_truth += time.perf_counter() - t0
        truth = float(sv[0])
        exp = jh.Experiment.from_system(sys, N)
        u0 = jnp.asarray(rng.standard_normal((q, N)))
        entry: dict[str, Any] = {
            "sigma_max": truth,
            "rel_gap_sigma1_sigma2": float((sv[0] - sv[1]) / sv[0]),
        }
        for method, cap in caps.items():
            t0 = time.perf_counter()
            res = jh.power_iteration(exp, u0, n_iter=cap, method=method)
            hist = np.asarray(jax.block_until_ready(res.history))
            t_est[method] += time.perf_counter() - t0
            e = {"final_rel_err": float(abs(abs(hist[-1]) - truth) / truth)}
            for tol in TOLERANCES:
                k = _first_within(hist, truth, tol)
                e[f"experiments_{tol:g}"] = (k + 1) * per_iter if k is not None else None
            e["oscillating"] = bool(res.oscillating)
            entry[method] = e
        systems.append(entry)
        log(
            f"  {label} system {s}: sigma {truth:.6g}, gap {entry['rel_gap_sigma1_sigma2']:.1e}; "
            + "; ".join(
                f"{m} "
                + ", ".join(str(entry[m][f"experiments_{t:g}"]) for t in TOLERANCES)
                + (" (osc.)" if entry[m]["oscillating"] else "")
                for m in caps
            )
        )

    rows, summary = [], {}
    for tol in TOLERANCES:
        med = {}
        for method, cap in caps.items():
            raw = [e[method][f"experiments_{tol:g}"] for e in systems]
            missed = sum(r is None for r in raw)
            counts = [r if r is not None else cap * per_iter for r in raw]
            m50, m25, m75 = _quantiles(counts)
            med[method] = m50
            summary[f"{method}/{tol:g}"] = {
                "median": m50,
                "q25": m25,
                "q75": m75,
                "not_reached": missed,
                "cap_experiments": cap * per_iter,
            }
        for method, cap in caps.items():
            s = summary[f"{method}/{tol:g}"]
            rows.append(
                [
                    f"{tol:g}",
                    method,
                    s["median"],
                    s["q25"],
                    s["q75"],
                    f"{s['not_reached']} / {len(systems)} (cap {cap} it.)",
                    med["paper"] / med["lanczos"] if method == "paper" else None,
                ]
            )
    n_osc = sum(e["paper"]["oscillating"] for e in systems)
    gaps = [e["rel_gap_sigma1_sigma2"] for e in systems]
    notes = [
        f"{len(systems)} random stable {p}x{q} systems of order {n}, N = {N}, noise-free, "
        f"random Gaussian u0; {per_iter} experiment(s) per iteration for both methods. "
        "Truth: numpy SVD of the dense lifted matrix jaxhinf.lifted_matrix(sys, N).",
        "Experiments = (first iteration whose estimate is within the tolerance) x experiments "
        "per iteration. Runs that never reach it within the cap are counted at the cap, which "
        "favours the capped method (its median and quantiles are then lower bounds).",
        f"Median relative gap (sigma_1 - sigma_2) / sigma_1 of the lifted matrices: "
        f"{statistics.median(gaps):.1e} (the finite-time singular values cluster near the "
        "H-infinity peak, which is what makes the plain power iteration slow).",
    ]
    if p == q == 1:
        notes.append(
            f"SISO paper = Procedure 1's experiments on T_N Delta, reporting the norm ratio "
            f"||Delta u|| / ||u|| (res.history); the published Rayleigh quotient (17) "
            f"(res.paper_history) fell below it in {n_osc} / {len(systems)} systems "
            "(res.oscillating: the iterate mixes the eigenvalues +sigma and -sigma of T_N Delta "
            "and (17) need not converge to the norm)."
        )
    return {
        "systems": systems,
        "summary": summary,
        "paper_oscillating": n_osc,
        "truth_svd_s": t_truth,
        "estimation_s": t_est,
        "table": {
            "title": f"Experiments to converge: {label}, order {n}, N = {N} "
            f"({len(systems)} systems, noise-free)",
            "columns": [
                "rel. tolerance",
                "method",
                "median experiments",
                "25 %",
                "75 %",
                "not reached",
                "paper / lanczos (medians)",
            ],
            "rows": rows,
            "notes": notes,
        },
    }


# ----------------------------------------------------------------------------- numpy peer


def lfilter_coefficients(A, B, C, D):
    """Transfer-function coefficients per input (``scipy.signal.ss2tf``): ``b[j]`` (p, n+1), ``a``."""
    import scipy.signal as ss

    bs, a = [], None
    for j in range(B.shape[1]):
        b, a = ss.ss2tf(A, B, C, D, input=j)
        bs.append(np.atleast_2d(b))
    return bs, a


def numpy_experiment(coefs, u: np.ndarray, noise_std: float, rng) -> np.ndarray:
    """One experiment ``y = Delta u + e`` on a (q, N) record: ``lfilter`` per input-output pair,
    the system at rest, white Gaussian noise of standard deviation ``noise_std`` per output."""
    import scipy.signal as ss

    bs, a = coefs
    q, N = u.shape
    p = bs[0].shape[0]
    y = np.zeros((p, N))
    for j in range(q):
        for k in range(p):
            y[k] += ss.lfilter(bs[j][k], a, u[j])
    if noise_std:
        y += noise_std * rng.standard_normal((p, N))
    return y


def numpy_procedure2(coefs, u0: np.ndarray, n_iter: int, noise_std: float, rng) -> np.ndarray:
    """Procedure 2 with estimator (22) and energy scaling (23), one realization, in numpy.

    Every experiment's input is scaled to the energy of ``u0`` and its output divided by the
    same factor (23); the iterate is normalized between iterations (power method; it leaves
    (22) unchanged). Returns the estimate after every iteration.
    """
    q, N = u0.shape
    p = coefs[0][0].shape[0]
    level = np.linalg.norm(u0)
    u = u0 / level
    history = np.empty(n_iter)
    for n in range(n_iter):
        mu = level / np.linalg.norm(u)
        y = numpy_experiment(coefs, mu * u, noise_std, rng) / mu  # step 2
        x = y[:, ::-1]  # step 3: x = T_pN y
        z = np.zeros((q, N))
        for i in range(q):  # step 4: z += I_ij Delta I_ij x, one experiment per (i, j)
            for j in range(p):
                nj = np.linalg.norm(x[j])
                mu_j = level / nj if nj > 0 else 0.0
                e = np.zeros((q, N))
                e[i] = mu_j * x[j]
                if mu_j > 0:
                    z[i] += numpy_experiment(coefs, e, noise_std, rng)[j] / mu_j
        w = z[:, ::-1]  # step 5: w = T_qN z
        history[n] = np.sqrt(max(np.vdot(u, w) / np.vdot(u, u), 0.0))  # (22)
        u = w / np.linalg.norm(w)  # step 6 (normalized)
    return history


# ----------------------------------------------------------------------------- Monte Carlo


def _noise_draws(M: int, n_iter: int, q: int, p: int, N: int, dtype: str):
    """A jitted function drawing the same Gaussian samples as the noisy batched study: per
    realization ``b`` and iteration ``n`` one (1, p, N) and one (q p, p, N) record from
    ``fold_in(fold_in(key, b), 2n)`` / ``2n + 1``, cast to float64 and reduced (so nothing
    large is kept)."""
    import jax
    import jax.numpy as jnp

    def one(key):
        def body(n, acc):
            e0 = jax.random.normal(jax.random.fold_in(key, 2 * n), (1, p, N), dtype)
            e1 = jax.random.normal(jax.random.fold_in(key, 2 * n + 1), (q * p, p, N), dtype)
            return acc + jnp.sum(e0.astype(jnp.float64)) + jnp.sum(e1.astype(jnp.float64))

        return jax.lax.fori_loop(0, n_iter, body, jnp.zeros((), jnp.float64))

    @jax.jit
    def draw(key):
        keys = jax.vmap(lambda b: jax.random.fold_in(key, b))(jnp.arange(M))
        return jax.vmap(one)(keys)

    return draw


def _monte_carlo(cfg, rng, log) -> dict[str, Any]:
    import jax
    import jax.numpy as jnp

    import jaxhinf as jh

    p = q = 2
    n, N, M, n_iter = cfg["mc_order"], cfg["mc_N"], cfg["mc_batch"], cfg["mc_iter"]
    sigma_e = cfg["noise_std"]
    A, B, C, D = random_modal_system(rng, n, p, q)
    sys = jh.StateSpace(A, B, C, D, 1.0)
    coefs = lfilter_coefficients(A, B, C, D)
    exp_clean = jh.Experiment.from_system(sys, N)
    exp_noisy = jh.Experiment.from_system(sys, N, noise_std=sigma_e, key=jax.random.PRNGKey(1))
    key = jax.random.PRNGKey(SEED)
    u0 = jax.random.normal(jax.random.PRNGKey(SEED + 1), (M, q, N), jnp.float64)
    out: dict[str, Any] = {"order": n, "N": N, "batch": M, "n_iter": n_iter, "noise_std": sigma_e}
    n_exp = M * n_iter * (1 + p * q)

    noise_dtype = str(getattr(exp_noisy, "noise_dtype", "float64"))

    def batched(exp, method, batch, **kw):
        def f():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                return jh.power_iteration(
                    exp, u0[:batch], n_iter=n_iter, method=method, key=key, **kw
                )

        t0 = time.perf_counter()
        res = jax.block_until_ready(f())
        first = time.perf_counter() - t0
        return (lambda: f().gamma), res, first

    # --- noise-free batched run; its first call also gives the check against numpy
    f0, res0, first0 = batched(exp_clean, "paper", M)
    n_chk = min(2, M)
    h_jax = np.asarray(res0.history[:n_chk])
    h_np = np.stack([numpy_procedure2(coefs, np.asarray(u), n_iter, 0.0, None) for u in u0[:n_chk]])
    check = float(np.max(np.abs(h_np - h_jax) / np.abs(h_jax)))
    out["check_noise_free_max_rel_diff"] = check
    log(f"  check numpy Procedure 2 vs jaxhinf (noise-free): max rel diff {check:.1e}")
    if not check <= 1e-10:
        raise AssertionError(f"numpy Procedure 2 and jaxhinf differ by {check:.1e} (> 1e-10)")
    sv = (
        np.linalg.svd(np.asarray(jh.lifted_matrix(sys, N)), compute_uv=False)[0]
        if N <= 1024
        else None
    )
    out["gamma_noise_free"] = float(h_jax[0, -1])
    rows = []

    # --- jaxhinf paper, noisy, one batched call (first call compiles)
    f, g, first = batched(exp_noisy, "paper", M)
    g = np.asarray(g.gamma)
    # compile time, measured directly: the same call jitted as a whole, lowered and compiled
    t_compile = t_lower = None
    if cfg["measure_compile"]:
        jf = jax.jit(
            lambda u, k: (
                jh.power_iteration(
                    exp_noisy, u, n_iter=n_iter, method="paper", key=k, throw=False
                ).gamma
            )
        )
        t0 = time.perf_counter()
        lowered = jf.lower(u0, key)
        t_lower = time.perf_counter() - t0
        t0 = time.perf_counter()
        lowered.compile()
        t_compile = time.perf_counter() - t0
        log(f"  jit(...).lower: {t_lower:.2f} s, .compile(): {t_compile:.2f} s")
    # --- noise generation alone (compiled ahead of time)
    draw = _noise_draws(M, n_iter, q, p, N, noise_dtype)
    t0 = time.perf_counter()
    draw = draw.lower(key).compile()
    t_noise_compile = time.perf_counter() - t0

    # --- timed runs, interleaved (noisy, noise-free, noise only, noisy, ...) so that the rows
    # compared in "where the time goes" see the same load from other processes
    runs: dict[str, list[float]] = {"noisy": [], "noise_free": [], "noise": [], "load": []}
    for r in range(cfg["repeats"]):
        runs["load"].append(os.getloadavg()[0])
        runs["noisy"].append(time_fn(f, repeats=1, warmup=0)["median"])
        if r < cfg["repeats_other"]:
            runs["noise_free"].append(time_fn(f0, repeats=1, warmup=0)["median"])
            runs["noise"].append(time_fn(draw, key, repeats=1, warmup=0)["median"])
        log(
            f"  timed round {r} (load {runs['load'][-1]:.2f}): "
            + ", ".join(f"{k} {v[r]:.2f} s" for k, v in runs.items() if k != "load" and len(v) > r)
        )
    t = {"median": statistics.median(runs["noisy"]), "min": min(runs["noisy"])}
    t0_ = {"median": statistics.median(runs["noise_free"])}
    t_noise = {"median": statistics.median(runs["noise"])}
    compile_s = first - t["median"]
    out["timed_runs_s"] = runs
    out["paper_noise_free"] = {"median_s": t0_["median"], "first_call_s": first0}
    out["paper"] = {
        "first_call_s": first,
        "median_s": t["median"],
        "min_s": t["min"],
        "compile_s_first_minus_median": compile_s,
        "per_realization_ms": t["median"] / M * 1e3,
        "gamma_mean": float(g.mean()),
        "gamma_std": float(g.std()),
        "trace_lower_s": t_lower,
        "compile_s": t_compile,
    }
    log(
        f"  jaxhinf paper noisy: {t['median']:.2f} s for {M} x {n_iter} it. "
        f"(first call {first:.2f} s); noise-free {t0_['median']:.2f} s; "
        f"gamma {g.mean():.5g} +- {g.std():.2g}"
    )
    n_samples = M * n_iter * (1 + p * q) * p * N
    out["noise_generation"] = {
        "median_s": t_noise["median"],
        "samples": n_samples,
        "dtype": noise_dtype,
        "ns_per_sample": t_noise["median"] / n_samples * 1e9,
        "compile_s": t_noise_compile,
    }
    log(f"  noise generation ({n_samples:.3g} {noise_dtype}): {t_noise['median']:.2f} s")

    # --- numpy / scipy peer, per realization
    R = cfg["peer_realizations"]
    u_np = np.asarray(u0[:R])
    prng = np.random.default_rng(SEED + 3)
    numpy_procedure2(coefs, u_np[0], n_iter, sigma_e, prng)  # warm-up
    tp = time_fn(
        lambda: [numpy_procedure2(coefs, u, n_iter, sigma_e, prng) for u in u_np],
        repeats=3,
        warmup=0,
    )
    peer_per = tp["median"] / R
    g_np = np.array([numpy_procedure2(coefs, u, n_iter, sigma_e, prng)[-1] for u in u_np])
    out["numpy"] = {
        "realizations": R,
        "per_realization_ms": peer_per * 1e3,
        "extrapolated_batch_s": peer_per * M,
        "gamma_mean": float(g_np.mean()),
    }
    log(f"  numpy Procedure 2: {peer_per * 1e3:.1f} ms / realization ({R} realizations)")
    jax_per = t["median"] / M
    rows.append(
        [
            "numpy/scipy Procedure 2 (lfilter)",
            R,
            peer_per * 1e3,
            peer_per * M,
            1.0,
            None,
            f"{n_exp // M} experiments / realization",
        ]
    )
    rows.append(
        [
            "jaxhinf paper (Procedure 2), noisy",
            M,
            jax_per * 1e3,
            t["median"],
            peer_per / jax_per,
            t_compile if t_compile is not None else compile_s,
            f"first call {first:.1f} s; target < 60 s: {'met' if t['median'] < 60 else 'NOT met'}",
        ]
    )
    rows.append(
        [
            "jaxhinf paper, noise-free (same sizes)",
            M,
            t0_["median"] / M * 1e3,
            t0_["median"],
            peer_per / (t0_["median"] / M),
            None,
            "simulation + iteration only",
        ]
    )
    rows.append(
        [
            f"jax.random.normal alone ({noise_dtype})",
            M,
            t_noise["median"] / M * 1e3,
            t_noise["median"],
            None,
            None,
            f"{n_samples:.3g} samples, {t_noise['median'] / n_samples * 1e9:.2f} ns each",
        ]
    )

    # --- lanczos, noisy, same study (basis memory permitting)
    Ml, kd = cfg["lanczos_batch"], cfg["krylov_dim"]
    if Ml:
        gb = Ml * kd * max(p, q) * N * 8 / 1e9
        fl, gl, firstl = batched(exp_noisy, "lanczos", Ml, krylov_dim=kd)
        tl = time_fn(fl, repeats=cfg["repeats_other"], warmup=0)
        gl = np.asarray(gl.gamma)
        out["lanczos"] = {
            "batch": Ml,
            "krylov_dim": kd,
            "basis_gb_per_array": gb,
            "median_s": tl["median"],
            "first_call_s": firstl,
            "per_realization_ms": tl["median"] / Ml * 1e3,
            "gamma_mean": float(gl.mean()),
            "gamma_std": float(gl.std()),
        }
        log(
            f"  jaxhinf lanczos noisy (krylov_dim {kd}, {Ml}): {tl['median']:.2f} s "
            f"(first {firstl:.2f} s); gamma {gl.mean():.5g} +- {gl.std():.2g}"
        )
        rows.append(
            [
                f"jaxhinf lanczos (krylov_dim={kd}), noisy",
                Ml,
                tl["median"] / Ml * 1e3,
                tl["median"],
                peer_per / (tl["median"] / Ml),
                None,
                f"first call {firstl:.1f} s; {Ml} realizations (time budget); basis arrays "
                f"Q, W, Y: {gb:.2f} GB each (1000 x krylov_dim 20 would be "
                f"{1000 * 20 * max(p, q) * N * 8 / 1e9:.2f} GB each)",
            ]
        )
    gamma_row = (
        f"Estimates after {n_iter} iterations: noise-free {out['gamma_noise_free']:.6g}; "
        f"noisy paper mean {out['paper']['gamma_mean']:.6g} (std {out['paper']['gamma_std']:.2g})"
        + (
            f", lanczos mean {out['lanczos']['gamma_mean']:.6g} (std {out['lanczos']['gamma_std']:.2g})"
            if Ml
            else ""
        )
        + f", numpy mean {out['numpy']['gamma_mean']:.6g} over {R}."
    )
    if sv is not None:
        gamma_row += f" sigma_max(Delta_N) = {sv:.6g}."
    out["table"] = {
        "title": f"Batched noisy Monte Carlo: {M} realizations x {n_iter} iterations, 2x2 order "
        f"{n}, N = {N}, noise_std = {sigma_e}",
        "columns": [
            "implementation",
            "realizations timed",
            "ms / realization",
            f"s for {M} realizations",
            "speed-up vs numpy (per realization)",
            "compile s",
            "note",
        ],
        "rows": rows,
        "notes": [
            f"Each realization: {n_iter} iterations of Procedure 2, {1 + p * q} experiments of "
            f"{N} samples each (one forward, {p * q} transposed on time-reversed records), "
            f"white Gaussian output noise of std {sigma_e} (u0 standard normal, inputs scaled "
            "to its energy (23)).",
            "jaxhinf: one call power_iteration(Experiment.from_system(sys, N, noise_std, key), "
            f"u0 of shape ({M}, {q}, {N}), key=...), median of {cfg['repeats']} runs after the "
            "first (compiling) call; 'compile s' is jax.jit(...).lower(...).compile() of the same "
            "call (quick mode: first call - median; both are in the JSON). Timed runs are "
            f"interleaved: {cfg['repeats']} rounds of (noisy{', noise-free, noise only' if cfg['repeats_other'] else ''}), "
            f"the noise-free and noise-only rows in the first {cfg['repeats_other']} round(s) only "
            "(time budget); every run and the 1-min load before each round are in the JSON "
            "(timed_runs_s).",
            f"Where the time goes: noisy - noise-free = "
            f"{out['paper']['median_s'] - out['paper_noise_free']['median_s']:.3g} s, "
            f"noise generation alone {t_noise['median']:.3g} s.",
            f"numpy/scipy: the Procedure 2 loop in this file, scipy.signal.lfilter per "
            f"input-output pair (ss2tf coefficients) and numpy.random noise, {R} realizations "
            f"timed, reported per realization (s for {M} = extrapolated). Checked noise-free "
            f"against jaxhinf on the same u0: max rel. difference of the estimates {check:.1e}.",
            "The noise row draws the same Gaussian samples as the noisy runs (same key "
            "schedule and dtype) and reduces them, so 'noisy - noise-free' and this row show "
            "what the noise costs.",
            gamma_row,
        ]
        + (
            [
                f"The first (compiling) call took {first:.3g} s, less than the later runs "
                f"({', '.join(f'{x:.3g}' for x in runs['noisy'])} s); the cause is not "
                "established (other processes share the machine; allocator state is another "
                "candidate), so these times carry that much uncertainty."
            ]
            if compile_s < 0
            else []
        ),
    }
    return out


# ----------------------------------------------------------------------------- entry point


def run(quick: bool = False) -> dict[str, Any]:
    import jaxhinf  # noqa: F401  (enables float64)

    load_start = os.getloadavg()
    cfg = config(quick)
    t_start = time.perf_counter()

    def log(msg: str) -> None:
        print(msg, flush=True)

    log(f"  config {cfg}; load average {load_start}")
    rng = np.random.default_rng(SEED)
    result: dict[str, Any] = {
        "description": "Time-reversal power iterations (Oomen et al. 2014, Procedures 1 and 2): "
        "experiments needed by method='paper' and method='lanczos' to reach a given accuracy of "
        "the finite-time norm, and a batched noisy Monte Carlo of Procedure 2 against a "
        "numpy/scipy implementation measured in the same run.",
        "config": cfg,
        "tables": [],
    }
    mimo = _convergence_set("2x2 MIMO", 2, 2, cfg, rng, log)
    siso = _convergence_set("SISO", 1, 1, cfg, rng, log)
    mc = _monte_carlo(cfg, rng, log)
    for key, part in (("mimo", mimo), ("siso", siso), ("monte_carlo", mc)):
        result["tables"].append(part.pop("table"))
        result[key] = part
    load_end = os.getloadavg()
    result["environment"] = {
        "loadavg_start": list(load_start),
        "loadavg_end": list(load_end),
        "GLIBC_TUNABLES": os.environ.get("GLIBC_TUNABLES"),
        "hugetlb": hugetlb_enabled(),
        "wall_s": time.perf_counter() - t_start,
    }
    result["notes"] = [
        f"Load average (1, 5, 15 min) at start {tuple(round(x, 2) for x in load_start)}, at end "
        f"{tuple(round(x, 2) for x in load_end)}; GLIBC_TUNABLES {HUGETLB_TUNABLE} "
        f"{'set' if hugetlb_enabled() else 'not set'}. Other processes share this 2-core "
        "machine, so absolute times vary between runs; the ratios are from the same run.",
    ]
    return result
