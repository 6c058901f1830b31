"""The simulation benchmark's peers (scipy.signal, python-control, numpy) and their timing."""

from __future__ import annotations

from functools import partial

import numpy as np

from ._harness import time_fn
from ._references import dlsim_reference as _dlsim
from ._references import rel_err
from ._sim_report import row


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


def time_peers(c) -> None:
    """Time every peer per experiment on ``c``'s host sub-batch, each checked against
    ``dlsim`` first: sets ``c.t_lf_exp``, ``c.t_fr_exp``, ``c.res["peers"]`` and their rows."""
    sys, u, n_check, Mp = c.sys, c.u_peer, c.n_check, c.Mp
    n_fr = c.cfg["forced_response_batch"]
    peers = {
        # name: (function of a batch, batch it is timed on, note)
        "scipy.signal.lfilter loop": (partial(lfilter_loop, c.coefs), Mp, "one call per experiment"),
        "scipy.signal.lfilter, batch axis": (partial(lfilter_axis, c.coefs), Mp, "axis=-1, one call"),
        "scipy.signal.sosfilt, batch axis": (partial(sosfilt_axis, sos_sections(sys)), Mp,
                                             "zpk2sos sections"),
        "scipy.signal.dlsim loop": (partial(_dlsim, *sys), n_fr, "state space"),
        "control.forced_response loop": (partial(forced_response_loop, sys), n_fr, ""),
    }  # fmt: skip
    t_peer, err_peer = {}, {}
    for label, (fn, Mb, _) in peers.items():
        err_peer[label] = rel_err(fn(u[:n_check]), c.ref)
        t = time_fn(fn, u[:Mb], repeats=3 if Mb > n_fr else 1, warmup=0 if Mb == n_fr else 1)
        t_peer[label] = t["median"] / Mb
        c.log(f"  {label}: {t_peer[label] * 1e3:.4f} ms/exp, err {err_peer[label]:.1e}")
    c.t_lf_exp = min(
        t_peer["scipy.signal.lfilter loop"], t_peer["scipy.signal.lfilter, batch axis"]
    )
    c.t_fr_exp = t_peer["control.forced_response loop"]
    c.res["peers"] = {
        label: {"ms_per_experiment": t_peer[label] * 1e3, "rel_err": err_peer[label], "batch": Mb}
        for label, (_, Mb, _) in peers.items()
    }
    c.res["lfilter"] = c.res["peers"]["scipy.signal.lfilter loop"]
    c.res["forced_response"] = c.res["peers"]["control.forced_response loop"]
    c.rows += [
        row(label, c.N, Mb, t_peer[label], c.t_lf_exp, c.t_fr_exp, err_peer[label], note)
        for label, (_, Mb, note) in peers.items()
    ]
