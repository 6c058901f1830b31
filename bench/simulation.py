"""Batched exact simulation: ``jaxhinf.kernels.simulate`` against scipy and python-control.

Sizes (full run): batches of 1000 experiments of N = 16384 samples, (a) SISO of order 8 and
(b) 2x2 of order 16, random stable systems from a fixed seed. Peers measured in the same run:
a Python loop of ``scipy.signal.lfilter`` per experiment (MIMO: one per input-output pair,
summed, coefficients from ``scipy.signal.ss2tf`` per input), ``control.forced_response`` (a
few experiments, per-experiment time) and the dense lifted-matrix product in numpy (smaller N).
Every answer is checked against ``scipy.signal.dlsim`` before it is timed. An exactness case
runs lightly damped resonances (zeta = 1e-3) against a numpy ``longdouble`` state recursion.

Where the time goes, and what is reachable on a 2-core CPU (SISO, order n = 8, L = 32)
-------------------------------------------------------------------------------------
The lifted method does, per sample, ``2 L`` flops for the Toeplitz block ``T_L`` (a dense
``L x L`` GEMM: the zero upper triangle is cheaper to multiply than to skip), ``2 n`` for the
free response ``O_L x_b`` and ``2 n`` for the block input map ``R_L u_b``, plus ``2 n^2 / L``
for the block-state recursion: about 96 flops per sample at L = 32, i.e. 1.6 GFLOP for a
1000 x 16384 batch. At the measured float64 matmul peak of this machine (about 35-42 GFLOP/s,
2 Zen cores) that alone is 37-45 ms; shorter blocks cut the flops (L = 16: 64 flops/sample,
25-30 ms at peak) but make the GEMMs too narrow to run near peak and double the sequential
state recursion. The memory floor is reading the 131 MB input once and writing the 131 MB
output once: a 131 MB elementwise op (one read, one write) takes about 23 ms here even with
huge pages, and the lifted method needs at least two passes over ``u`` (the block states must
be known before the outputs of a block can be formed) plus the output write. The lfilter loop
costs about 0.18 ms per experiment (180 ms per batch), so 5x would need 36 ms per batch: below
the flop floor at L = 32 and about at the sum of the flop floor at L = 16 and the bandwidth
floor, with no room for the sequential part. It is not reachable in float64 on this machine;
the table reports what is reached, and the lifted method's achieved GFLOP/s against the
measured matmul peak. On a GPU (``bench/gpu.sh``) the same kernels are bandwidth-bound instead.

Environment overrides (used by ``bench/gpu.sh``; defaults are the sizes above):
``BENCH_SIM_BATCH``, ``BENCH_SIM_N``, ``BENCH_SIM_DTYPES`` (comma list, e.g.
``float32,float64``), ``BENCH_SIM_CHUNK`` (experiments per ``simulate`` call: a memory guard;
the batch is run as consecutive chunks and the time is the total), ``BENCH_SIM_METHODS``,
``BENCH_SIM_PEER_BATCH`` (experiments in the lfilter loop; its time is per experiment),
``BENCH_SIM_CASES`` (``siso,mimo``), ``BENCH_SIM_EXACT`` (0 skips the exactness case).
"""

from __future__ import annotations

import math
import os
import time
from functools import partial
from typing import Any

import numpy as np

from ._harness import matmul_peak_gflops, rel_err, time_fn

SEED = 20240601


# ----------------------------------------------------------------------------- systems


def random_stable_system(n: int, p: int, q: int, rng: np.random.Generator, rmax: float = 0.97):
    """Random stable discrete-time (A, B, C, D): real modal blocks with poles in
    ``0.3 <= |z| <= rmax``, mixed by a well-conditioned random similarity (cond <= 4)."""
    A = np.zeros((n, n))
    k = 0
    while k < n:
        if n - k >= 2 and rng.random() < 0.75:
            r, th = rng.uniform(0.3, rmax), rng.uniform(0.02, np.pi - 0.02)
            A[k : k + 2, k : k + 2] = r * np.array(
                [[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]
            )
            k += 2
        else:
            A[k, k] = rng.uniform(-rmax, rmax)
            k += 1
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    S = Q * rng.uniform(0.5, 2.0, n)
    A = S @ A @ np.linalg.inv(S)
    B = rng.standard_normal((n, q))
    C = rng.standard_normal((p, n)) / math.sqrt(n)
    D = rng.standard_normal((p, q))
    return A, B, C, D


def lightly_damped_system(omegas, zeta: float, rng: np.random.Generator):
    """SISO system with resonances at ``omegas`` (rad/sample), damping ``zeta``, zero D;
    poles at ``exp(-zeta w) e^{+-j w sqrt(1 - zeta^2)}``, mixed by a random orthogonal matrix."""
    n = 2 * len(omegas)
    A = np.zeros((n, n))
    for i, w in enumerate(omegas):
        r, th = math.exp(-zeta * w), w * math.sqrt(1 - zeta**2)
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = r * np.array(
            [[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]
        )
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (
        Q @ A @ Q.T,
        Q @ rng.standard_normal((n, 1)),
        rng.standard_normal((1, n)) @ Q.T,
        np.zeros((1, 1)),
    )


# ----------------------------------------------------------------------------- peers


def dlsim_reference(sys, u: np.ndarray) -> np.ndarray:
    """float64 reference by ``scipy.signal.dlsim``: ``u (k, q, N) -> (k, p, N)``."""
    import scipy.signal as ss

    A, B, C, D = sys
    return np.stack([ss.dlsim((A, B, C, D, 1), ui.T)[1].T for ui in u])


def longdouble_reference(sys, u: np.ndarray) -> np.ndarray:
    """State recursion in numpy ``longdouble`` (80-bit on x86), ``(k, q, N) -> (k, p, N)``."""
    A, B, C, D = (np.asarray(X, np.longdouble) for X in sys)
    ul = np.asarray(u, np.longdouble)
    k, _, N = u.shape
    x = np.zeros((k, A.shape[0]), np.longdouble)
    y = np.empty((k, C.shape[0], N), np.longdouble)
    for t in range(N):
        y[:, :, t] = x @ C.T + ul[:, :, t] @ D.T
        x = x @ A.T + ul[:, :, t] @ B.T
    return y


def lfilter_coefficients(sys):
    """``b[j] (p, n+1)`` and ``a`` per input ``j`` from ``scipy.signal.ss2tf``."""
    import scipy.signal as ss

    A, B, C, D = sys
    coefs = [ss.ss2tf(A, B, C, D, input=j) for j in range(B.shape[1])]
    return [np.atleast_2d(b) for b, _ in coefs], coefs[0][1]


def lfilter_loop(coefs, u: np.ndarray) -> np.ndarray:
    """One ``scipy.signal.lfilter`` per experiment and input-output pair, summed over inputs."""
    import scipy.signal as ss

    bs, a = coefs
    M, q, N = u.shape
    p = bs[0].shape[0]
    y = np.zeros((M, p, N))
    for i in range(M):
        for j in range(q):
            for k in range(p):
                y[i, k] += ss.lfilter(bs[j][k], a, u[i, j])
    return y


def forced_response_loop(sys, u: np.ndarray) -> np.ndarray:
    import control

    A, B, C, D = sys
    csys = control.ss(A, B, C, D, 1)
    T = np.arange(u.shape[-1], dtype=float)
    out = []
    for ui in u:
        r = control.forced_response(csys, T=T, U=ui)
        out.append(np.asarray(r.outputs).reshape(C.shape[0], -1))
    return np.stack(out)


def numpy_lifted_matrix(sys, N: int) -> np.ndarray:
    """Dense lifted matrix (p*N, q*N) in the channel-major layout, built in numpy."""
    A, B, C, D = sys
    p, q = D.shape
    h = np.empty((N, p, q))
    h[0] = D
    G = B.copy()
    for k in range(1, N):
        h[k] = C @ G
        G = A @ G
    lag = np.arange(N)[:, None] - np.arange(N)[None, :]
    blocks = np.where((lag >= 0)[..., None, None], h[np.clip(lag, 0, None)], 0.0)
    return blocks.transpose(2, 0, 3, 1).reshape(p * N, q * N)


# ----------------------------------------------------------------------------- helpers


def _env_int(name: str, default: int) -> int:
    v = os.environ.get(name)
    return int(float(v)) if v else default


def _env_list(name: str, default: str) -> list[str]:
    return [s.strip() for s in os.environ.get(name, default).split(",") if s.strip()]


def lifted_flops(M: int, N: int, n: int, p: int, q: int, L: int) -> float:
    """Flops of the lifted method's matrix products for a batch (dense GEMMs as executed):
    ``T_L`` (pL x qL), ``O_L`` (pL x n), ``R_L`` (n x qL) per block and ``A^L`` per block."""
    nb = -(-N // L)
    return float(M * nb * (2 * p * L * q * L + 2 * p * L * n + 2 * q * L * n + 2 * n * n))


def _chunked(fn, u, n_chunks: int):
    """``fn(u)`` run ``n_chunks`` times back to back: a batch larger than the device memory is
    processed as consecutive chunks of ``u.shape[0]`` experiments (a memory guard)."""
    import jax

    out = None
    for _ in range(n_chunks):
        out = jax.block_until_ready(fn(u))
    return out


def _sim(u, mats, method):
    from jaxhinf.kernels import simulate

    return simulate(*mats, u, method=method)


def _row(method, N, M, t, t_lf, t_fr, err, note=""):
    return [
        method,
        N,
        M,
        t * 1e3,
        (t_lf / t) if t_lf else None,
        (t_fr / t) if t_fr else None,
        err,
        note,
    ]


COLUMNS = [
    "method",
    "N",
    "batch",
    "ms / experiment",
    "speed-up vs lfilter loop",
    "speed-up vs forced_response",
    "rel. error vs dlsim",
    "note",
]


# ----------------------------------------------------------------------------- cases


def _case(name, sys, cfg, peak, log) -> dict[str, Any]:
    import jax
    import jax.numpy as jnp
    from jaxhinf.kernels import default_block_length

    A, D = sys[0], sys[3]
    p, q = D.shape
    n = A.shape[0]
    M, N, chunk = cfg["batch"], cfg["N"], cfg["chunk"]
    rng = np.random.default_rng(SEED + 1)
    n_check = min(3, M)
    res: dict[str, Any] = {"n": n, "p": p, "q": q, "batch": M, "N": N, "methods": {}}

    # Peers on the host, per experiment, on a sub-batch with the same statistics.
    Mp = min(cfg["peer_batch"], M)
    u_peer = rng.standard_normal((max(Mp, n_check), q, N))
    ref = dlsim_reference(sys, u_peer[:n_check])
    coefs = lfilter_coefficients(sys)
    y_lf = lfilter_loop(coefs, u_peer[:n_check])
    t_lf = time_fn(lambda: lfilter_loop(coefs, u_peer[:Mp]), repeats=3, warmup=1)
    t_lf_exp = t_lf["median"] / Mp
    res["lfilter"] = {
        "ms_per_experiment": t_lf_exp * 1e3,
        "rel_err": rel_err(y_lf, ref),
        "batch": Mp,
    }
    log(f"  lfilter loop: {t_lf_exp * 1e3:.4f} ms/exp, err {res['lfilter']['rel_err']:.1e}")
    n_fr = cfg["forced_response_batch"]
    y_fr = forced_response_loop(sys, u_peer[:n_check])
    t0 = time.perf_counter()
    forced_response_loop(sys, u_peer[:n_fr])
    t_fr_exp = (time.perf_counter() - t0) / n_fr
    # forced_response has no compile step to warm up; its first call above was the check.
    res["forced_response"] = {
        "ms_per_experiment": t_fr_exp * 1e3,
        "rel_err": rel_err(y_fr, ref),
        "batch": n_fr,
    }
    log(
        f"  forced_response: {t_fr_exp * 1e3:.3f} ms/exp, err {res['forced_response']['rel_err']:.1e}"
    )
    rows = [
        _row(
            "scipy.signal.lfilter loop",
            N,
            Mp,
            t_lf_exp,
            t_lf_exp,
            t_fr_exp,
            res["lfilter"]["rel_err"],
        ),
        _row(
            "control.forced_response",
            N,
            n_fr,
            t_fr_exp,
            t_lf_exp,
            t_fr_exp,
            res["forced_response"]["rel_err"],
        ),
    ]

    for dtype in cfg["dtypes"]:
        mats = [jnp.asarray(X, dtype) for X in sys]
        # The device holds one chunk (the whole batch unless BENCH_SIM_CHUNK is smaller); its
        # first experiments are the checked ones, the rest is drawn on the device.
        Mc = min(M, chunk)
        u = jnp.asarray(u_peer[:n_check], dtype)
        if Mc > n_check:
            extra = jax.random.normal(jax.random.key(SEED), (Mc - n_check, q, N), dtype)
            u = jnp.concatenate([u, extra], axis=0)
        n_chunks = -(-M // Mc)
        M_run = n_chunks * Mc  # experiments actually simulated per timed run
        for method in cfg["methods"]:
            if method == "dense":
                continue
            fn = partial(_sim, mats=mats, method=method)
            y = fn(u[:n_check])
            err = rel_err(y, ref)
            t = time_fn(_chunked, fn, u, n_chunks, repeats=cfg["repeats"], warmup=1)
            te = t["median"] / M_run
            note = "" if n_chunks == 1 else f"{n_chunks} chunks of {Mc}"
            entry = {
                "ms_per_experiment": te * 1e3,
                "ms_per_batch": t["median"] * 1e3,
                "min_ms_per_batch": t["min"] * 1e3,
                "rel_err": err,
                "dtype": dtype,
            }
            if method == "lifted":
                L = default_block_length(N, n)
                fl = lifted_flops(M_run, N, n, p, q, L)
                entry.update(
                    block_length=L,
                    gflop=fl / 1e9,
                    gflops=fl / t["median"] / 1e9,
                    peak_gflops=peak.get(dtype),
                    fraction_of_peak=fl / t["median"] / 1e9 / peak[dtype]
                    if peak.get(dtype)
                    else None,
                )
                note = (note + "; " if note else "") + (
                    f"L={L}, {entry['gflops']:.1f} GFLOP/s = "
                    f"{100 * entry['fraction_of_peak']:.0f}% of matmul peak"
                    if entry["fraction_of_peak"]
                    else f"L={L}"
                )
            res["methods"][f"{method}/{dtype}"] = entry
            rows.append(
                _row(f"jaxhinf {method} ({dtype})", N, M, te, t_lf_exp, t_fr_exp, err, note)
            )
            log(
                f"  {method}/{dtype}: {te * 1e3:.4f} ms/exp ({t['median'] * 1e3:.1f} ms/batch), "
                f"x{t_lf_exp / te:.2f} vs lfilter, err {err:.1e} {note}"
            )
            del y
        del u

    # Dense lifted product: smaller N and batch, per experiment.
    if "dense" in cfg["methods"]:
        Nd, Md = cfg["dense_N"], cfg["dense_batch"]
        ud = rng.standard_normal((Md, q, Nd))
        refd = dlsim_reference(sys, ud[:n_check])
        Tn = numpy_lifted_matrix(sys, Nd)
        uflat = ud.reshape(Md, q * Nd)
        yd = (uflat @ Tn.T).reshape(Md, p, Nd)
        t_np = time_fn(lambda: uflat @ Tn.T, repeats=cfg["repeats"])["median"] / Md
        t_lfd = time_fn(lambda: lfilter_loop(coefs, ud), repeats=3)["median"] / Md
        rows.append(
            _row(
                "numpy dense lifted product",
                Nd,
                Md,
                t_np,
                t_lfd,
                None,
                rel_err(yd[:n_check], refd),
                "T (pN x qN) prebuilt",
            )
        )
        rows.append(
            _row(
                "scipy.signal.lfilter loop",
                Nd,
                Md,
                t_lfd,
                t_lfd,
                None,
                rel_err(lfilter_loop(coefs, ud[:n_check]), refd),
                "at the dense size",
            )
        )
        res["dense_size"] = {
            "N": Nd,
            "batch": Md,
            "numpy_ms_per_experiment": t_np * 1e3,
            "lfilter_ms_per_experiment": t_lfd * 1e3,
        }
        for dtype in cfg["dtypes"]:
            mats = [jnp.asarray(X, dtype) for X in sys]
            u = jnp.asarray(ud, dtype)
            fn = partial(_sim, mats=mats, method="dense")
            err = rel_err(fn(u[:n_check]), refd)
            t = time_fn(fn, u, repeats=cfg["repeats"])["median"] / Md
            res["methods"][f"dense/{dtype}"] = {
                "ms_per_experiment": t * 1e3,
                "rel_err": err,
                "N": Nd,
                "batch": Md,
                "dtype": dtype,
            }
            rows.append(
                _row(
                    f"jaxhinf dense ({dtype})",
                    Nd,
                    Md,
                    t,
                    t_lfd,
                    None,
                    err,
                    "builds the lifted matrix",
                )
            )
            log(f"  dense/{dtype} N={Nd}: {t * 1e3:.4f} ms/exp, err {err:.1e}")
    res["table"] = {
        "title": f"{name}: order {n}, {p}x{q}, batch {M}, N = {N}",
        "columns": COLUMNS,
        "rows": rows,
        "notes": [
            "speed-up = peer time per experiment / this row's time per experiment; the "
            "dense-size rows compare with the lfilter loop at the dense size.",
            "rel. error = max |y - y_ref| / max |y_ref| on the first experiments, y_ref from "
            "scipy.signal.dlsim in float64 (float32 rows: expect ~1e-6).",
        ],
    }
    return res


def _exactness(cfg, log) -> dict[str, Any]:
    import jax.numpy as jnp
    from jaxhinf.kernels import simulate

    rng = np.random.default_rng(SEED + 2)
    N, k = cfg["exact_N"], cfg["exact_batch"]
    cases = {
        "|z|~0.999 (w = 0.9..1.05 rad/sample)": [0.9, 0.95, 1.0, 1.05],
        "|z|~0.9999 (w = 0.10..0.16 rad/sample)": [0.10, 0.12, 0.14, 0.16],
    }
    rows, out = [], {}
    for label, om in cases.items():
        sys = lightly_damped_system(om, 1e-3, rng)
        u = rng.standard_normal((k, 1, N))
        ref = longdouble_reference(sys, u)
        errs = {
            "lfilter (ss2tf)": rel_err(lfilter_loop(lfilter_coefficients(sys), u), ref),
            "dlsim": rel_err(dlsim_reference(sys, u), ref),
        }
        mats = [jnp.asarray(X, jnp.float64) for X in sys]
        for m in ("scan", "lifted", "fft"):
            errs[f"jaxhinf {m}"] = rel_err(simulate(*mats, jnp.asarray(u), method=m), ref)
        if N <= 4096:
            errs["jaxhinf dense"] = rel_err(simulate(*mats, jnp.asarray(u), method="dense"), ref)
        out[label] = errs
        for m, e in errs.items():
            rows.append([label, m, N, e])
        log(f"  exactness {label}: " + ", ".join(f"{m} {e:.1e}" for m, e in errs.items()))
    return {
        "errors": out,
        "table": {
            "title": "Exactness: order-8 SISO, four resonances with zeta = 1e-3",
            "columns": ["poles", "method", "N", "rel. error vs longdouble recursion"],
            "rows": rows,
            "notes": [
                "Reference: the state recursion of the same float64 realization in numpy "
                "longdouble (80-bit). lfilter runs the transfer function from ss2tf, whose "
                "polynomial coefficients lose digits for clustered poles near |z| = 1.",
            ],
        },
    }


def config(quick: bool) -> dict[str, Any]:
    batch = _env_int("BENCH_SIM_BATCH", 8 if quick else 1000)
    return {
        "batch": batch,
        "N": _env_int("BENCH_SIM_N", 1024 if quick else 16384),
        "chunk": _env_int("BENCH_SIM_CHUNK", batch),
        "dtypes": _env_list("BENCH_SIM_DTYPES", "float64"),
        "methods": _env_list("BENCH_SIM_METHODS", "scan,lifted,fft,dense"),
        "cases": _env_list("BENCH_SIM_CASES", "siso,mimo"),
        "peer_batch": _env_int("BENCH_SIM_PEER_BATCH", min(batch, 1000)),
        "forced_response_batch": 1 if quick else 3,
        "dense_N": 256 if quick else 1024,
        "dense_batch": 8 if quick else 100,
        "exact": os.environ.get("BENCH_SIM_EXACT", "1") != "0",
        "exact_N": 1024 if quick else 16384,
        "exact_batch": 2,
        "repeats": _env_int("BENCH_SIM_REPEATS", 3 if quick else 5),
    }


def run(quick: bool = False) -> dict[str, Any]:
    import jax

    import jaxhinf  # noqa: F401  (enables float64)

    cfg = config(quick)

    def log(msg: str) -> None:
        print(msg, flush=True)

    peak = {dt: matmul_peak_gflops(500 if quick else 2000, dt) for dt in cfg["dtypes"]}
    log(f"  matmul peak: {peak} GFLOP/s; config {cfg}")
    result: dict[str, Any] = {
        "description": "Batched simulation of random stable systems from rest: "
        "jaxhinf.kernels.simulate vs a scipy.signal.lfilter loop, control.forced_response "
        "and a numpy dense lifted product, all measured in this run (median of "
        f"{cfg['repeats']} runs after a warm-up).",
        "config": cfg,
        "matmul_peak_gflops": peak,
        "jax_backend": jax.default_backend(),
        "cases": {},
        "tables": [],
    }
    rng = np.random.default_rng(SEED)
    specs = {"siso": ("SISO", 8, 1, 1), "mimo": ("2x2 MIMO", 16, 2, 2)}
    for key in cfg["cases"]:
        label, n, p, q = specs[key]
        sys = random_stable_system(n, p, q, rng)
        log(f" case {label}")
        res = _case(label, sys, cfg, peak, log)
        result["tables"].append(res.pop("table"))
        result["cases"][key] = res
    if cfg["exact"]:
        ex = _exactness(cfg, log)
        result["tables"].append(ex.pop("table"))
        result["exactness"] = ex
    return result


if __name__ == "__main__":
    # Stand-alone run (used by bench/gpu.sh): sizes from the BENCH_SIM_* variables, JSON to
    # BENCH_SIM_OUT; `python -m bench simulation` is the normal entry point.
    import json
    import sys

    from ._harness import machine_info

    quick = "--quick" in sys.argv
    machine = machine_info()
    result = run(quick)
    result.update(name="simulation", quick=quick, machine=machine)
    out = os.environ.get("BENCH_SIM_OUT", "bench/results/simulation_standalone.json")
    with open(out, "w") as fh:
        json.dump(result, fh, indent=2, default=float)
    print(f"wrote {out}")
