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

import dataclasses
import json
import os
from typing import Any

import numpy as np

from ._harness import matmul_peak_gflops
from ._references import dlsim_reference as _dlsim
from ._references import random_modal_system as _random_modal_system
from ._sim_kernel import SEED, exactness, time_dense, time_floors, time_kernels
from ._sim_peers import lfilter_coefficients, time_peers
from ._sim_report import case_table
from ._sim_user import probe_main, time_user_path


def _env_int(name: str, default: int) -> int:
    v = os.environ.get(name)
    return int(float(v)) if v else default


def _env_list(name: str, default: str) -> list[str]:
    return [s.strip() for s in os.environ.get(name, default).split(",") if s.strip()]


@dataclasses.dataclass
class Case:
    """What the sections of one case share: the system, the sizes, the host batches, the
    reference answer, the peers' times, and the rows and results they fill in."""

    sys: tuple
    cfg: dict
    peak: dict
    log: Any
    rng: np.random.Generator = dataclasses.field(
        default_factory=lambda: np.random.default_rng(SEED + 1)
    )
    rows: list = dataclasses.field(default_factory=list)
    t_lf_exp: float = 0.0
    t_fr_exp: float = 0.0

    def __post_init__(self):
        A, D = self.sys[0], self.sys[3]
        (self.p, self.q), self.n = D.shape, A.shape[0]
        self.M, self.N, chunk = self.cfg["batch"], self.cfg["N"], self.cfg["chunk"]
        self.n_check = min(3, self.M)
        self.res: dict[str, Any] = {"n": self.n, "p": self.p, "q": self.q, "batch": self.M,
                                    "N": self.N, "methods": {}}  # fmt: skip
        # peers run on the host, per experiment, on a sub-batch with the same statistics
        self.Mp = min(self.cfg["peer_batch"], self.M)
        self.u_peer = self.rng.standard_normal((max(self.Mp, self.n_check), self.q, self.N))
        self.ref = _dlsim(*self.sys, self.u_peer[: self.n_check])
        self.coefs = lfilter_coefficients(self.sys)
        # the device (and the user path) hold one chunk; the batch is run chunk after chunk
        self.Mc = min(self.M, chunk)
        self.n_chunks = -(-self.M // self.Mc)
        self.M_run = self.n_chunks * self.Mc
        extra = self.rng.standard_normal((max(0, self.Mc - self.n_check), self.q, self.N))
        self.u_host = np.concatenate([self.u_peer[: self.n_check], extra])[: self.Mc]


def _case(name, sys, cfg, peak, log) -> dict[str, Any]:
    c = Case(sys, cfg, peak, log)
    time_peers(c)
    time_user_path(c)
    time_floors(c)
    time_kernels(c)
    if "dense" in cfg["methods"]:
        time_dense(c)
    c.res["table"] = case_table(name, c)
    return c.res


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
        ex = exactness(cfg, log)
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
        probe_main(sys.argv[i + 1], int(sys.argv[i + 2]))
        sys.exit(0)
    quick = "--quick" in sys.argv
    machine = machine_info()
    result = run(quick)
    result.update(name="simulation", quick=quick, machine=machine)
    out = os.environ.get("BENCH_SIM_OUT", "bench/results/simulation_standalone.json")
    with open(out, "w") as fh:
        json.dump(result, fh, indent=2, default=float)
    print(f"wrote {out}")
