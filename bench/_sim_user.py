"""The simulation benchmark's user path: ``jh.simulate`` on numpy batches, as users call it."""

from __future__ import annotations

import json
import os

import numpy as np

import jaxhinf as jh

from ._harness import HUGETLB_TUNABLE, hugetlb_enabled, time_fn
from ._references import rel_err
from ._sim_report import row


def hugetlb_probe(sys, u: np.ndarray, repeats: int) -> float:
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


def probe_main(path: str, repeats: int) -> None:
    """The child of :func:`hugetlb_probe`: time the case in ``path``, print JSON."""
    with np.load(path, allow_pickle=False) as f:
        S = jh.StateSpace(f["A"], f["B"], f["C"], f["D"])
        u = np.array(f["u"])
    t = time_fn(lambda: np.asarray(jh.simulate(S, u, method="lifted")), repeats=repeats)
    print(json.dumps({"seconds": t["median"], "hugetlb": hugetlb_enabled()}))


def time_user_path(c) -> None:
    """``jh.simulate`` on a numpy batch, numpy out (conversion, checks and the fresh output
    included), in this process's default environment; then on an aligned batch (used in
    place) and, once, in a child with glibc's huge pages."""
    cfg, N, M, n_check = c.cfg, c.N, c.M, c.n_check
    for dtype in cfg["dtypes"]:
        S = jh.StateSpace(*(np.asarray(X, dtype) for X in c.sys))
        u_user = np.asarray(c.u_host, dtype)
        for method in cfg["user_methods"]:

            def user(method=method, S=S, u_user=u_user):
                for _ in range(c.n_chunks):
                    y = np.asarray(jh.simulate(S, u_user, method=method))
                return y

            err = rel_err(np.asarray(jh.simulate(S, u_user[:n_check], method=method)), c.ref)
            t = time_fn(user, repeats=cfg["repeats"], warmup=1)
            te = t["median"] / c.M_run
            c.res["methods"][f"user/{method}/{dtype}"] = {
                "ms_per_experiment": te * 1e3,
                "ms_per_batch": t["median"] * 1e3,
                "rel_err": err,
            }
            c.rows.append(row(f"jh.simulate {method} ({dtype}), numpy in/out", N, M, te,
                              c.t_lf_exp, c.t_fr_exp, err, "what users call"))  # fmt: skip
            c.log(
                f"  user path {method}/{dtype}: {te * 1e3:.4f} ms/exp, x{c.t_lf_exp / te:.2f} "
                f"vs the faster lfilter, err {err:.1e}"
            )
        # The same call on a 64-byte aligned batch (jh.aligned_empty): used in place, no copy.
        u_aligned = jh.aligned_empty(u_user.shape, dtype)
        u_aligned[...] = u_user

        def user_aligned(S=S, u_aligned=u_aligned):
            for _ in range(c.n_chunks):
                y = np.asarray(jh.simulate(S, u_aligned))
            return y

        te = time_fn(user_aligned, repeats=cfg["repeats"], warmup=1)["median"] / c.M_run
        c.res["methods"][f"user/aligned/{dtype}"] = {"ms_per_experiment": te * 1e3}
        c.rows.append(row(f"jh.simulate auto ({dtype}), aligned numpy in", N, M, te, c.t_lf_exp,
                          c.t_fr_exp, None, "input from jh.aligned_empty: no copy"))  # fmt: skip
        c.log(f"  user path, aligned input, {dtype}: {te * 1e3:.4f} ms/exp, x{c.t_lf_exp / te:.2f}")
        if cfg["hugetlb_row"] and dtype == "float64" and not hugetlb_enabled():
            te = hugetlb_probe(c.sys, c.u_host, cfg["repeats"]) / c.M_run
            c.rows.append(row("jh.simulate lifted (float64), glibc hugetlb=1", N, M, te,
                              c.t_lf_exp, c.t_fr_exp, None,
                              "GLIBC_TUNABLES=glibc.malloc.hugetlb=1 (not default)"))  # fmt: skip
            c.res["methods"]["user/lifted/float64/hugetlb"] = {"ms_per_experiment": te * 1e3}
            c.log(f"  user path lifted/float64 with hugetlb: {te * 1e3:.4f} ms/exp")
