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
for the block-state recursion: about 100 flops per sample at L = 32, 1.6 GFLOP for a
1000 x 16384 batch. A direct-form recursion (lfilter) needs ``2 (2 n + 1) = 34``, run one
sample after the other at about 2.6 GFLOP/s on one core (latency-bound, 13 ns per sample). The
lifted method buys its parallelism with three times the arithmetic, so on 2 cores it ties with
lfilter at about 20 % of the measured matmul peak and is 2x faster only at about 45 %. XLA's
tall, narrow GEMM (K = 32) and its output pass reach about 20 % here, page faults included;
on more cores and on a GPU the same kernel pulls ahead.

A profile of the kernel on that batch (``jax.profiler``, float64, 2-core EPYC, 4 KiB pages),
in ms: the GEMM ``u_b [T_L^T | R_L]`` 87-91, the output pass ``y_b = (T_L u_b) + O_L x_b``
72-75, the block-state scan 19-24, layout copies around the scan (XLA's choice) about 30;
about 240 in all. With ``GLIBC_TUNABLES=glibc.malloc.hugetlb=1`` the same profile reads 57, 59,
17 and 19 (172 in all): a third of the time is page faults and TLB misses on XLA's fresh
buffers, which a library cannot avoid from inside XLA. float32 halves the GEMM (45) but not the
output pass (59), which XLA's loop emitter does not vectorize well. Structural variants measured
and dropped (no gain beyond noise): a two-pass form with ``T_L`` and ``O_L`` in one GEMM over
``[u_b | x_b]``, an elementwise block-state recursion, chunking the batch over experiments or
over time to keep XLA's temporaries small, and a per-sample recursion vectorized across
experiments (0.76-3.2 s: XLA's per-step loop overhead).

Why the page faults stay: ``strace`` shows two fresh ``mmap`` per call, the 131 MB output and a
229 MB temporary arena (88,019 minor faults, 140-190 ms of system time over both threads). XLA
allocates them on its worker threads, whose glibc arenas map blocks above 64 MB directly:
``mallopt(M_MMAP_MAX, 0)`` with an unlimited ``M_TRIM_THRESHOLD`` left the count at 88,019.
Chunking only the output pass inside the jitted function (a ``fori_loop`` over 20-125
experiments writing into the result) cut the faults to 48,006 and the system time to 85 ms, but
the wall time rose from 205 to 223-239 ms. Outside XLA the picture is the same: the three
products by numpy/OpenBLAS, ``R_L u_b`` 22.5 ms, ``T_L u_b`` by ``dgemm`` into the output 65 ms
and ``O_L x_b`` accumulated into it by ``dgemm`` 19 ms, plus a Python loop for the block states
(53 ms), took 213 ms against 198 ms for the lfilter loop in the same run; the 107 ms of GEMMs
alone would be 1.85x lfilter. Twice lfilter in float64 on 2 cores takes one fused pass (read
``u`` once, write ``y`` once) in compiled code, which this pure-Python package does not ship.

MIMO is different: the Toeplitz block costs ``2 p q L`` flops per time step and the GEMM is
compute-bound (2x2, order 16, L = 64: 368 ms at 26 GFLOP/s, 78 % of the matmul peak), so the
block length shrinks with ``sqrt(p q)`` (``kernels.default_block_length``; 3x3 order 24:
``jh.simulate`` 2.00x -> 3.08x lfilter).

The memory floor is reading the 131 MB input once and writing the 131 MB output once: about
35-47 ms for a fresh numpy array here.

Environment overrides (used by ``bench/gpu.sh``; defaults are the sizes above):
``BENCH_SIM_BATCH``, ``BENCH_SIM_N``, ``BENCH_SIM_DTYPES`` (comma list, e.g.
``float32,float64``), ``BENCH_SIM_CHUNK`` (experiments per ``simulate`` call: a memory guard;
the batch is run as consecutive chunks and the time is the total), ``BENCH_SIM_METHODS``,
``BENCH_SIM_PEER_BATCH`` (experiments in the lfilter loop; its time is per experiment),
``BENCH_SIM_CASES`` (``siso,mimo``), ``BENCH_SIM_EXACT`` (0 skips the exactness case).
"""

from __future__ import annotations

import json
import os
from functools import partial
from typing import Any

import numpy as np

import jaxhinf as jh

from ._harness import HUGETLB_TUNABLE, hugetlb_enabled, matmul_peak_gflops, time_fn
from ._references import dlsim_reference as _dlsim
from ._references import longdouble_reference as _longdouble
from ._references import non_normal_system, rel_err, resonant_siso_system
from ._references import random_modal_system as _random_modal_system

SEED = 20240601


# ----------------------------------------------------------------------------- peers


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


def lfilter_axis(coefs, u: np.ndarray) -> np.ndarray:
    """``scipy.signal.lfilter`` along the time axis of the whole batch, once per input-output
    pair (the vectorized use of scipy)."""
    import scipy.signal as ss

    bs, a = coefs
    p = bs[0].shape[0]
    y = np.zeros((u.shape[0], p, u.shape[-1]))
    for j in range(u.shape[1]):
        for k in range(p):
            y[:, k] += ss.lfilter(bs[j][k], a, u[:, j], axis=-1)
    return y


def sos_sections(sys):
    """Second-order sections per input-output pair (``ss2zpk`` then ``zpk2sos``): the accurate
    way to run a transfer function in scipy."""
    import scipy.signal as ss

    A, B, C, D = sys
    p, q = D.shape
    sos = {}
    for j in range(q):
        for k in range(p):
            z, pole, g = ss.ss2zpk(A, B[:, j : j + 1], C[k : k + 1], D[k : k + 1, j : j + 1])
            sos[k, j] = ss.zpk2sos(z, pole, g)
    return sos


def sosfilt_axis(sos, u: np.ndarray) -> np.ndarray:
    """``scipy.signal.sosfilt`` along the time axis of the whole batch, per input-output pair."""
    import scipy.signal as ss

    p = 1 + max(k for k, _ in sos)
    y = np.zeros((u.shape[0], p, u.shape[-1]))
    for (k, j), sec in sos.items():
        y[:, k] += ss.sosfilt(sec, u[:, j], axis=-1)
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
    "speed-up vs the faster lfilter",
    "speed-up vs forced_response",
    "rel. error vs dlsim",
    "note",
]


# ----------------------------------------------------------------------------- cases


def _hugetlb_probe(sys, u: np.ndarray, repeats: int) -> float:
    """Seconds per batch of the lifted user path in a child process started with glibc's
    huge pages for malloc (the tunable is read at start-up only): an extra row, not the default,
    since a user's process does not have it."""
    import subprocess
    import sys as _sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "case.npz")
        np.savez(path, A=sys[0], B=sys[1], C=sys[2], D=sys[3], u=u)
        env = dict(os.environ)
        old = env.get("GLIBC_TUNABLES")
        env["GLIBC_TUNABLES"] = f"{old}:{HUGETLB_TUNABLE}" if old else HUGETLB_TUNABLE
        out = subprocess.run(
            [_sys.executable, "-m", "bench.simulation", "--probe", path, str(repeats)],
            env=env, capture_output=True, text=True, check=True, timeout=1800,
        )  # fmt: skip
    return float(json.loads(out.stdout.strip().splitlines()[-1])["seconds"])


def _probe_main(path: str, repeats: int) -> None:
    with np.load(path, allow_pickle=False) as f:
        S = jh.StateSpace(f["A"], f["B"], f["C"], f["D"])
        u = np.array(f["u"])
    t = time_fn(lambda: np.asarray(jh.simulate(S, u, method="lifted")), repeats=repeats)
    print(json.dumps({"seconds": t["median"], "hugetlb": hugetlb_enabled()}))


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
    ref = _dlsim(*sys, u_peer[:n_check])
    coefs = lfilter_coefficients(sys)
    sos = sos_sections(sys)
    n_fr = cfg["forced_response_batch"]
    peers = {
        # name: (function of a batch, batch it is timed on, note)
        "scipy.signal.lfilter loop": (partial(lfilter_loop, coefs), Mp, "one call per experiment"),
        "scipy.signal.lfilter, batch axis": (partial(lfilter_axis, coefs), Mp, "axis=-1, one call"),
        "scipy.signal.sosfilt, batch axis": (partial(sosfilt_axis, sos), Mp, "zpk2sos sections"),
        "scipy.signal.dlsim loop": (partial(_dlsim, *sys), n_fr, "state space"),
        "control.forced_response loop": (partial(forced_response_loop, sys), n_fr, ""),
    }
    t_peer, err_peer = {}, {}
    for label, (fn, Mb, _) in peers.items():
        err_peer[label] = rel_err(fn(u_peer[:n_check]), ref)
        t = time_fn(fn, u_peer[:Mb], repeats=3 if Mb > n_fr else 1, warmup=0 if Mb == n_fr else 1)
        t_peer[label] = t["median"] / Mb
        log(f"  {label}: {t_peer[label] * 1e3:.4f} ms/exp, err {err_peer[label]:.1e}")
    t_lf_exp = min(t_peer["scipy.signal.lfilter loop"], t_peer["scipy.signal.lfilter, batch axis"])
    t_fr_exp = t_peer["control.forced_response loop"]
    res["peers"] = {
        label: {"ms_per_experiment": t_peer[label] * 1e3, "rel_err": err_peer[label], "batch": Mb}
        for label, (_, Mb, _) in peers.items()
    }
    res["lfilter"] = res["peers"]["scipy.signal.lfilter loop"]
    res["forced_response"] = res["peers"]["control.forced_response loop"]
    rows = [
        _row(label, N, Mb, t_peer[label], t_lf_exp, t_fr_exp, err_peer[label], note)
        for label, (_, Mb, note) in peers.items()
    ]

    # What users call: jh.simulate on a numpy batch, numpy out (conversion, checks and the
    # fresh output included), in this process's default environment.
    Mc = min(M, chunk)
    n_chunks = -(-M // Mc)
    M_run = n_chunks * Mc
    u_host = np.concatenate([u_peer[:n_check], rng.standard_normal((max(0, Mc - n_check), q, N))])
    u_host = u_host[:Mc]
    for dtype in cfg["dtypes"]:
        S = jh.StateSpace(*(np.asarray(X, dtype) for X in sys))
        u_user = np.asarray(u_host, dtype)
        for method in cfg["user_methods"]:

            def user(method=method, S=S, u_user=u_user):
                for _ in range(n_chunks):
                    y = np.asarray(jh.simulate(S, u_user, method=method))
                return y

            err = rel_err(np.asarray(jh.simulate(S, u_user[:n_check], method=method)), ref)
            t = time_fn(user, repeats=cfg["repeats"], warmup=1)
            te = t["median"] / M_run
            res["methods"][f"user/{method}/{dtype}"] = {
                "ms_per_experiment": te * 1e3,
                "ms_per_batch": t["median"] * 1e3,
                "rel_err": err,
            }
            rows.append(
                _row(
                    f"jh.simulate {method} ({dtype}), numpy in/out",
                    N,
                    M,
                    te,
                    t_lf_exp,
                    t_fr_exp,
                    err,
                    "what users call",
                )
            )
            log(
                f"  user path {method}/{dtype}: {te * 1e3:.4f} ms/exp, x{t_lf_exp / te:.2f} "
                f"vs the faster lfilter, err {err:.1e}"
            )
        # The same call on a 64-byte aligned batch (jh.aligned_empty): used in place, no copy.
        u_aligned = jh.aligned_empty(u_user.shape, dtype)
        u_aligned[...] = u_user

        def user_aligned(S=S, u_aligned=u_aligned):
            for _ in range(n_chunks):
                y = np.asarray(jh.simulate(S, u_aligned))
            return y

        te = time_fn(user_aligned, repeats=cfg["repeats"], warmup=1)["median"] / M_run
        res["methods"][f"user/aligned/{dtype}"] = {"ms_per_experiment": te * 1e3}
        rows.append(
            _row(
                f"jh.simulate auto ({dtype}), aligned numpy in",
                N,
                M,
                te,
                t_lf_exp,
                t_fr_exp,
                None,
                "input from jh.aligned_empty: no copy",
            )
        )
        log(f"  user path, aligned input, {dtype}: {te * 1e3:.4f} ms/exp, x{t_lf_exp / te:.2f}")
        if cfg["hugetlb_row"] and dtype == "float64" and not hugetlb_enabled():
            te = _hugetlb_probe(sys, u_host, cfg["repeats"]) / M_run
            rows.append(
                _row(
                    "jh.simulate lifted (float64), glibc hugetlb=1",
                    N,
                    M,
                    te,
                    t_lf_exp,
                    t_fr_exp,
                    None,
                    "GLIBC_TUNABLES=glibc.malloc.hugetlb=1 (not default)",
                )
            )
            res["methods"]["user/lifted/float64/hugetlb"] = {"ms_per_experiment": te * 1e3}
            log(f"  user path lifted/float64 with hugetlb: {te * 1e3:.4f} ms/exp")

    # Floors: reading the input once and writing the output once (a fresh array, as the
    # simulation's), and the lifted method's flops at the measured matmul peak.
    t_mem = time_fn(lambda: np.multiply(u_host, 1.0), repeats=cfg["repeats"])["median"] * n_chunks
    rows.append(
        _row(
            "floor: memory (read u, write y once)",
            N,
            M,
            t_mem / M_run,
            t_lf_exp,
            None,
            None,
            "numpy u * 1.0 into a fresh array (p = q here)",
        )
    )
    res["floors"] = {"memory_ms_per_experiment": t_mem / M_run * 1e3}
    L = default_block_length(N, n, p, q)
    for dtype in cfg["dtypes"]:
        if peak.get(dtype):
            t_ar = lifted_flops(M_run, N, n, p, q, L) / (peak[dtype] * 1e9) / M_run
            rows.append(
                _row(
                    f"floor: arithmetic ({dtype})",
                    N,
                    M,
                    t_ar,
                    t_lf_exp,
                    None,
                    None,
                    f"lifted flops (L={L}) at the matmul peak {peak[dtype]:.0f} GFLOP/s",
                )
            )
            res["floors"][f"arithmetic_ms_per_experiment/{dtype}"] = t_ar * 1e3

    for dtype in cfg["dtypes"]:
        mats = [jnp.asarray(X, dtype) for X in sys]
        # The device holds one chunk (the whole batch unless BENCH_SIM_CHUNK is smaller); its
        # first experiments are the checked ones, the rest is drawn on the device.
        u = jnp.asarray(u_peer[:n_check], dtype)
        if Mc > n_check:
            extra = jax.random.normal(jax.random.key(SEED), (Mc - n_check, q, N), dtype)
            u = jnp.concatenate([u, extra], axis=0)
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
                L = default_block_length(N, n, p, q)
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
                _row(
                    f"kernels.simulate {method} ({dtype}), device arrays",
                    N,
                    M,
                    te,
                    t_lf_exp,
                    t_fr_exp,
                    err,
                    note,
                )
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
        refd = _dlsim(*sys, ud[:n_check])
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
            "speed-up = time per experiment of the faster of the lfilter loop and lfilter "
            "along the batch axis / this row's time per experiment; the dense-size rows compare "
            "with the lfilter loop at the dense size.",
            "jh.simulate rows time what users call (numpy in, numpy out, in the process's "
            "default environment); kernels.simulate rows time the kernel on arrays already on "
            "the device; floor rows are lower bounds, not methods.",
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
    if cfg["exact_quick"]:
        cases = {}
    cases["non-normal 2x2, 13 states, |z| <= 0.999, eigenvector cond. 4e3"] = None
    rows, out = [], {}
    for label, om in cases.items():
        sys = resonant_siso_system(om, 1e-3, rng) if om else non_normal_system(rng)
        u = rng.standard_normal((k, sys[1].shape[1], N))
        ref = _longdouble(*sys, u)
        errs = {
            "lfilter (ss2tf)": rel_err(lfilter_loop(lfilter_coefficients(sys), u), ref),
            "dlsim": rel_err(_dlsim(*sys, u), ref),
        }
        mats = [jnp.asarray(X, jnp.float64) for X in sys]
        for m in ("lifted", "fft") if cfg["exact_quick"] else ("scan", "lifted", "fft"):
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
            "title": "Exactness: order-8 SISO, four resonances with zeta = 1e-3; a non-normal 2x2",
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
        "dtypes": _env_list("BENCH_SIM_DTYPES", "float64" if quick else "float64,float32"),
        # quick (CI's smoke run): the harness's every path, the fewest compilations
        "methods": _env_list(
            "BENCH_SIM_METHODS", "lifted,dense" if quick else "scan,lifted,fft,dense"
        ),
        "cases": _env_list("BENCH_SIM_CASES", "siso,mimo"),
        "peer_batch": _env_int("BENCH_SIM_PEER_BATCH", min(batch, 1000)),
        "user_methods": _env_list("BENCH_SIM_USER_METHODS", "lifted"),
        "hugetlb_row": not quick and os.environ.get("BENCH_SIM_HUGETLB", "1") != "0",
        "forced_response_batch": 1 if quick else 3,
        "dense_N": 256 if quick else 1024,
        "dense_batch": 8 if quick else 100,
        "exact": os.environ.get("BENCH_SIM_EXACT", "1") != "0",
        "exact_N": 256 if quick else 16384,
        "exact_quick": quick,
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
    log(
        f"  matmul peak {', '.join(f'{k} {v:.1f}' for k, v in peak.items())} GFLOP/s; batch "
        f"{cfg['batch']}, N {cfg['N']}, methods {','.join(cfg['methods'])}"
        + ("  (quick sizes: timings measure overheads, not representative)" if quick else "")
    )
    result: dict[str, Any] = {
        "description": "Batched simulation of random stable systems from rest: jh.simulate "
        "(numpy in and out, what users call) and kernels.simulate (device arrays) against "
        "scipy.signal.lfilter (a loop and along the batch axis), sosfilt, dlsim, "
        "control.forced_response and a numpy dense lifted product, with the memory and "
        "arithmetic floors, all measured in this run (median of "
        f"{cfg['repeats']} runs after a warm-up)."
        + (
            " QUICK SIZES: these timings measure overheads, not throughput; they are not "
            "representative."
            if quick
            else ""
        ),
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
        sys = _random_modal_system(rng, n, p, q)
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
    import sys

    from ._harness import machine_info

    if "--probe" in sys.argv:
        i = sys.argv.index("--probe")
        _probe_main(sys.argv[i + 1], int(sys.argv[i + 2]))
        sys.exit(0)
    quick = "--quick" in sys.argv
    machine = machine_info()
    result = run(quick)
    result.update(name="simulation", quick=quick, machine=machine)
    out = os.environ.get("BENCH_SIM_OUT", "bench/results/simulation_standalone.json")
    with open(out, "w") as fh:
        json.dump(result, fh, indent=2, default=float)
    print(f"wrote {out}")
