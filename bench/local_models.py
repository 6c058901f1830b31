"""Local rational models at every bin: one batched QR against a per-bin numpy loop.

Tacx & Oomen, Sec. IV, (8)-(12): a 2x2 local rational model with a 2x2 matrix denominator
(``N_W = 12``, orders ``N_N = N_D = N_M = 2``) from 2 experiments (an orthogonal multisine,
one period from rest with noise) at ``K = 10 000`` bins. jaxhinf: ``jaxhinf.lrm`` end to end
(argument checks, windowing, the batched column-scaled QR of ``kernels.local_fit``, noise and
FRF covariances; the DFT grid is uniform, so the interior windows share one local variable). Peer: the straightforward numpy implementation: a Python loop over bins that
builds each bin's 50 x 16 complex regressor with vectorized numpy and calls
``numpy.linalg.lstsq`` (2 right-hand sides). Both give the same FRF (checked to 1e-10 before
timing). ``--quick`` uses 1000 bins.
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from ._harness import time_fn

N_WINDOW, ORDERS, N_EXP = 12, (2, 2, 2), 2


def _data(K: int):
    import jax

    import jaxhinf as jh

    from ._references import random_modal_system

    rng = np.random.default_rng(7)
    sys = jh.StateSpace(*random_modal_system(rng, 8, 2, 2))
    N = 2 * K + 2
    ms = jh.multisine(N, np.arange(1, K + 1), n_inputs=2, key=jax.random.key(0))
    y = jh.simulate(sys, ms.u)
    y = y + 1e-3 * jax.random.normal(jax.random.key(1), y.shape)
    w = 2 * np.pi * ms.bins / N
    return jh.dft(ms.u, ms.bins), jh.dft(y, ms.bins), w


def numpy_lrm(U: np.ndarray, Y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The peer: a per-bin loop around ``numpy.linalg.lstsq`` (same model, same variable)."""
    E, q, K = U.shape
    p = Y.shape[1]
    nn, nd, nt = ORDERS
    W = 2 * N_WINDOW + 1
    gaps = np.diff(w)
    left = np.concatenate([gaps[:1], gaps])
    right = np.concatenate([gaps, gaps[-1:]])
    frf = np.empty((K, p, q), complex)
    eye = np.eye(E)
    for k in range(K):
        s = min(max(k - N_WINDOW, 0), K - W)
        idx = np.arange(s, s + W)
        delta = 0.5 * (left[k] + right[k])
        xi = np.tan((w[idx] - w[k]) / 2) / np.tan(delta / 2)
        x = xi / np.max(np.abs(xi))
        Xn = x[:, None] ** np.arange(nn + 1)  # (W, nn + 1)
        Uw = U[:, :, idx].transpose(0, 2, 1)  # (E, W, q)
        Yw = Y[:, :, idx].transpose(0, 2, 1)
        num = (Uw[..., None] * Xn[None, :, None, :]).reshape(E * W, q * (nn + 1))
        trans = np.kron(eye, x[:, None] ** np.arange(nt + 1))
        den = -(Yw[..., None] * Xn[None, :, None, 1 : nd + 1]).reshape(E * W, p * nd)
        A = np.hstack([num, trans, den])
        theta = np.linalg.lstsq(A, Yw.reshape(E * W, p), rcond=None)[0]
        frf[k] = theta[0 : q * (nn + 1) : nn + 1].T  # N_0: the bin's FRF
    return frf


def run(quick: bool = False) -> dict[str, Any]:
    import jax

    import jaxhinf as jh

    K = 1000 if quick else int(os.environ.get("BENCH_LM_BINS", 10_000))
    U, Y, w = _data(K)
    Un, Yn = np.asarray(U), np.asarray(Y)

    def ours():
        return jh.lrm(U, Y, N_WINDOW, ORDERS, frequency=w).frf

    t0 = time.perf_counter()
    first = jax.block_until_ready(ours())
    compile_s = time.perf_counter() - t0
    peer_frf = numpy_lrm(Un, Yn, w)
    err = float(np.max(abs(np.asarray(first) - peer_frf)) / np.max(abs(peer_frf)))
    if err > 1e-10:
        raise AssertionError(
            f"jaxhinf and the numpy peer disagree: max relative difference {err:.2e}"
        )
    t_ours = time_fn(ours, repeats=5)
    t_peer = time_fn(lambda: numpy_lrm(Un, Yn, w), repeats=3 if not quick else 5, warmup=0)
    ratio = t_peer["median"] / t_ours["median"]
    print(
        f"  K={K}: jaxhinf {t_ours['median'] * 1e3:.1f} ms, numpy loop {t_peer['median'] * 1e3:.0f} ms, "
        f"ratio {ratio:.1f}x, max rel diff {err:.1e}",
        flush=True,
    )
    table = {
        "title": f"2x2 LRM, N_W = {N_WINDOW}, orders {ORDERS}, {N_EXP} experiments, {K} bins",
        "columns": ["implementation", "median time [ms]", "min [ms]", "speed-up vs numpy loop"],
        "rows": [
            ["jaxhinf.lrm (batched QR)", f"{t_ours['median'] * 1e3:.1f}", f"{t_ours['min'] * 1e3:.1f}", f"{ratio:.1f}x"],
            ["numpy.linalg.lstsq per bin", f"{t_peer['median'] * 1e3:.0f}", f"{t_peer['min'] * 1e3:.0f}", "1.0x"],
        ],
        "notes": [
            f"Same FRF to {err:.1e} (max relative difference). First jaxhinf call including "
            f"compilation: {compile_s:.2f} s. Targets (issue 4): >= 20x and < 1 s at 10 000 bins.",
        ],
    }  # fmt: skip
    return {
        "description": __doc__.splitlines()[0],
        "config": {"bins": K, "n_window": N_WINDOW, "orders": ORDERS, "experiments": N_EXP},
        "jaxhinf_s": t_ours,
        "numpy_s": t_peer,
        "ratio": ratio,
        "max_rel_diff": err,
        "compile_s": compile_s,
        "tables": [table],
    }
