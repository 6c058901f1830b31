"""The simulation benchmark's kernel path: ``kernels.simulate`` on device arrays, the floors
(memory, arithmetic), the dense lifted product, and the exactness on resonant systems."""

from __future__ import annotations

from functools import partial
from typing import Any

import numpy as np

from ._harness import time_fn
from ._references import dlsim_reference as _dlsim
from ._references import longdouble_reference as _longdouble
from ._references import non_normal_system, rel_err, resonant_siso_system
from ._sim_peers import lfilter_coefficients, lfilter_loop, numpy_lifted_matrix
from ._sim_report import row

SEED = 20240601


def lifted_flops(M: int, N: int, n: int, p: int, q: int, L: int) -> float:
    """Flops of the lifted method's matrix products for a batch (dense GEMMs as executed):
    ``T_L`` (pL x qL), ``O_L`` (pL x n), ``R_L`` (n x qL) per block and ``A^L`` per block."""
    nb = -(-N // L)
    return float(M * nb * (2 * p * L * q * L + 2 * p * L * n + 2 * q * L * n + 2 * n * n))


def chunked(fn, u, n_chunks: int):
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


def time_floors(c) -> None:
    """Lower bounds: reading the input once and writing the output once (a fresh array, as the
    simulation's), and the lifted method's flops at the measured matmul peak."""
    from jaxhinf.kernels import default_block_length

    cfg, N, M = c.cfg, c.N, c.M
    t_mem = time_fn(lambda: np.multiply(c.u_host, 1.0), repeats=cfg["repeats"])["median"]
    t_mem *= c.n_chunks
    c.rows.append(row("floor: memory (read u, write y once)", N, M, t_mem / c.M_run, c.t_lf_exp,
                      None, None, "numpy u * 1.0 into a fresh array (p = q here)"))  # fmt: skip
    c.res["floors"] = {"memory_ms_per_experiment": t_mem / c.M_run * 1e3}
    L = default_block_length(N, c.n, c.p, c.q)
    for dtype in cfg["dtypes"]:
        if c.peak.get(dtype):
            t_ar = lifted_flops(c.M_run, N, c.n, c.p, c.q, L) / (c.peak[dtype] * 1e9) / c.M_run
            c.rows.append(row(f"floor: arithmetic ({dtype})", N, M, t_ar, c.t_lf_exp, None, None,
                              f"lifted flops (L={L}) at the matmul peak {c.peak[dtype]:.0f} "
                              "GFLOP/s"))  # fmt: skip
            c.res["floors"][f"arithmetic_ms_per_experiment/{dtype}"] = t_ar * 1e3


def _lifted_entry(c, entry: dict, t_median: float, dtype: str, note: str) -> str:
    """The lifted method's flops and share of the matmul peak, into ``entry``; the note."""
    from jaxhinf.kernels import default_block_length

    L = default_block_length(c.N, c.n, c.p, c.q)
    fl = lifted_flops(c.M_run, c.N, c.n, c.p, c.q, L)
    peak = c.peak.get(dtype)
    entry.update(block_length=L, gflop=fl / 1e9, gflops=fl / t_median / 1e9, peak_gflops=peak,
                 fraction_of_peak=fl / t_median / 1e9 / peak if peak else None)  # fmt: skip
    return (note + "; " if note else "") + (
        f"L={L}, {entry['gflops']:.1f} GFLOP/s = {100 * entry['fraction_of_peak']:.0f}% of "
        "matmul peak"
        if entry["fraction_of_peak"]
        else f"L={L}"
    )


def time_kernels(c) -> None:
    """``kernels.simulate`` per method and dtype on a batch already on the device."""
    import jax
    import jax.numpy as jnp

    cfg, n_check, q, N = c.cfg, c.n_check, c.q, c.N
    for dtype in cfg["dtypes"]:
        mats = [jnp.asarray(X, dtype) for X in c.sys]
        # The device holds one chunk (the whole batch unless BENCH_SIM_CHUNK is smaller); its
        # first experiments are the checked ones, the rest is drawn on the device.
        u = jnp.asarray(c.u_peer[:n_check], dtype)
        if c.Mc > n_check:
            extra = jax.random.normal(jax.random.key(SEED), (c.Mc - n_check, q, N), dtype)
            u = jnp.concatenate([u, extra], axis=0)
        for method in cfg["methods"]:
            if method == "dense":
                continue
            fn = partial(_sim, mats=mats, method=method)
            err = rel_err(fn(u[:n_check]), c.ref)
            t = time_fn(chunked, fn, u, c.n_chunks, repeats=cfg["repeats"], warmup=1)
            te = t["median"] / c.M_run
            note = "" if c.n_chunks == 1 else f"{c.n_chunks} chunks of {c.Mc}"
            entry = {
                "ms_per_experiment": te * 1e3,
                "ms_per_batch": t["median"] * 1e3,
                "min_ms_per_batch": t["min"] * 1e3,
                "rel_err": err,
                "dtype": dtype,
            }
            if method == "lifted":
                note = _lifted_entry(c, entry, t["median"], dtype, note)
            c.res["methods"][f"{method}/{dtype}"] = entry
            c.rows.append(row(f"kernels.simulate {method} ({dtype}), device arrays", N, c.M, te,
                              c.t_lf_exp, c.t_fr_exp, err, note))  # fmt: skip
            c.log(
                f"  {method}/{dtype}: {te * 1e3:.4f} ms/exp ({t['median'] * 1e3:.1f} ms/batch), "
                f"x{c.t_lf_exp / te:.2f} vs lfilter, err {err:.1e} {note}"
            )
        del u


def time_dense(c) -> None:
    """The dense lifted product (numpy, and jaxhinf's) at a smaller N and batch."""
    import jax.numpy as jnp

    cfg, n_check, sys = c.cfg, c.n_check, c.sys
    Nd, Md = cfg["dense_N"], cfg["dense_batch"]
    ud = c.rng.standard_normal((Md, c.q, Nd))
    refd = _dlsim(*sys, ud[:n_check])
    Tn = numpy_lifted_matrix(sys, Nd)
    uflat = ud.reshape(Md, c.q * Nd)
    yd = (uflat @ Tn.T).reshape(Md, c.p, Nd)
    t_np = time_fn(lambda: uflat @ Tn.T, repeats=cfg["repeats"])["median"] / Md
    t_lfd = time_fn(lambda: lfilter_loop(c.coefs, ud), repeats=3)["median"] / Md
    c.rows.append(row("numpy dense lifted product", Nd, Md, t_np, t_lfd, None,
                      rel_err(yd[:n_check], refd), "T (pN x qN) prebuilt"))  # fmt: skip
    c.rows.append(row("scipy.signal.lfilter loop", Nd, Md, t_lfd, t_lfd, None,
                      rel_err(lfilter_loop(c.coefs, ud[:n_check]), refd),
                      "at the dense size"))  # fmt: skip
    c.res["dense_size"] = {"N": Nd, "batch": Md, "numpy_ms_per_experiment": t_np * 1e3,
                           "lfilter_ms_per_experiment": t_lfd * 1e3}  # fmt: skip
    for dtype in cfg["dtypes"]:
        mats = [jnp.asarray(X, dtype) for X in sys]
        u = jnp.asarray(ud, dtype)
        fn = partial(_sim, mats=mats, method="dense")
        err = rel_err(fn(u[:n_check]), refd)
        t = time_fn(fn, u, repeats=cfg["repeats"])["median"] / Md
        c.res["methods"][f"dense/{dtype}"] = {"ms_per_experiment": t * 1e3, "rel_err": err,
                                              "N": Nd, "batch": Md, "dtype": dtype}  # fmt: skip
        c.rows.append(row(f"jaxhinf dense ({dtype})", Nd, Md, t, t_lfd, None, err,
                          "builds the lifted matrix"))  # fmt: skip
        c.log(f"  dense/{dtype} N={Nd}: {t * 1e3:.4f} ms/exp, err {err:.1e}")


def exactness(cfg, log) -> dict[str, Any]:
    """Lightly damped resonances and a non-normal system against a longdouble recursion."""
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
