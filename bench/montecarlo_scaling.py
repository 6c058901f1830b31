"""One Monte Carlo study run by 1, 2 and 4 processes of one device each (``jax.distributed``).

Every job is ``jaxhinf montecarlo CONFIG --coordinator 127.0.0.1:PORT --num-processes K
--process-id I`` started K times on this machine (K = 1: no job options), each process with one
CPU device, as the hosts of a cluster would run it. The study: Procedure 2 (estimator (22)) on
the 2x2 two-mass plant, ``N = 1024``, 10 iterations, SNR 100, 512 realizations, blocks of 16 per
device. Reported per K: the job's wall time (interpreter start, joining the job, the truth,
compilation loaded from a warm persistent cache, the run, the summary) and the throughput that
process 0 prints (realizations per second of the run, compilation excluded), medians over the
rounds, and both relative to one process in the same run.

On a machine with fewer cores than processes the cores bound the work, so the figures show what
the distribution costs (the coordination service, the gathers after every step, K interpreters),
not a speed-up; on K hosts the same commands split the realizations K ways. Every job's results
are checked bitwise against the single process's before anything is reported.

``--quick``: K = 1 and 2, 64 realizations at ``N = 256``, one round.
Stand-alone (``python -m bench.montecarlo_scaling``, used by ``bench/gpu.sh``): one process on
every local device of the default platform, at ``BENCH_MCS_N`` realizations (default 4096),
JSON to ``BENCH_MCS_OUT``.
"""

from __future__ import annotations

import json
import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

DONE = re.compile(r"(\d+) realizations \((\d+) from the checkpoint\) on (\d+) device\(s\)"
                  r"(?: of (\d+) processes)?, (\d+) realizations/s, ([\d.]+) s")  # fmt: skip


def _study(quick: bool, n: int | None = None) -> dict[str, Any]:
    return {"study": "power_iteration", "system": "two_mass", "n": n or (64 if quick else 512),
            "N": 256 if quick else 1024, "n_iter": 10, "snr": 100, "batch_size": 16,
            "truth": "none"}  # fmt: skip


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(cache: Path, one_device: bool = True) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("JAXHINF_", "JAX_COMPILATION_CACHE", "JAX_PERSISTENT_CACHE",
                                "SLURM_", "OMPI_", "PMI_", "PMIX_"))}  # fmt: skip
    env.update(JAXHINF_CACHE_DIR=str(cache), PYTHONWARNINGS="ignore")
    if one_device:
        env.update(JAX_PLATFORMS="cpu", XLA_FLAGS="--xla_force_host_platform_device_count=1")
    return env


def _job(k: int, config: Path, out: Path, env: dict[str, str]) -> tuple[float, re.Match]:
    """Wall time of a K-process job and process 0's result line; checks every status."""
    port = _free_port()
    procs = []
    t0 = time.perf_counter()
    for i in range(k):
        job = [] if k == 1 else ["--coordinator", f"127.0.0.1:{port}", "--num-processes",
                                 str(k), "--process-id", str(i), "--timeout", "60"]  # fmt: skip
        argv = [sys.executable, "-m", "jaxhinf", "montecarlo", str(config), "--no-progress",
                "--bootstrap", "100", "--out", str(out), *job]  # fmt: skip
        procs.append(subprocess.Popen(argv, env=env, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True))  # fmt: skip
    outs = [p.communicate(timeout=900) for p in procs]
    elapsed = time.perf_counter() - t0
    for i, (p, (_, err)) in enumerate(zip(procs, outs)):
        if p.returncode != 0:
            raise RuntimeError(f"process {i} of {k} failed ({p.returncode}): {err[-600:]}")
    m = DONE.search(outs[0][0])
    if m is None:
        raise RuntimeError(f"no result line from process 0: {outs[0][0][-600:]}")
    return elapsed, m


def _results(out: Path) -> dict[str, Any]:
    import numpy as np

    with np.load(out / "results.npz") as z:
        return {k: z[k] for k in z.files}


def run(quick: bool = False) -> dict[str, Any]:
    import numpy as np

    counts = (1, 2) if quick else (1, 2, 4)
    rounds = 1 if quick else 2
    study = _study(quick)
    load_start = os.getloadavg()
    times: dict[int, list[float]] = {k: [] for k in counts}
    rates: dict[int, list[float]] = {k: [] for k in counts}
    with tempfile.TemporaryDirectory(prefix="jaxhinf-bench-mcs-") as tmp:
        work = Path(tmp)
        config = work / "study.json"
        config.write_text(json.dumps(study))
        env = _env(work / "cache")
        reference = None
        for k in counts:  # warm the compilation cache and check the bits once per K
            _job(k, config, work / f"out-{k}", env)
            res = _results(work / f"out-{k}")
            if reference is None:
                reference = res
            for name, v in reference.items():
                if not np.array_equal(v, res[name]):
                    raise AssertionError(f"{k} processes: {name} differs from one process")
        for r in range(rounds):
            for k in counts:
                elapsed, m = _job(k, config, work / f"out-{k}", env)
                if int(m[1]) != study["n"] or int(m[3]) != k:
                    raise AssertionError(f"unexpected result line {m[0]!r}")
                times[k].append(elapsed)
                rates[k].append(float(m[5]))
                print(f"  round {r + 1}, {k} process(es): {elapsed:.1f} s, {m[5]} /s", flush=True)
    med_t = {k: statistics.median(v) for k, v in times.items()}
    med_r = {k: statistics.median(v) for k, v in rates.items()}
    rows = [[k, rounds, med_t[k], med_t[k] / med_t[1], med_r[k], med_r[k] / med_r[1]]
            for k in counts]  # fmt: skip
    load_end = os.getloadavg()
    return {
        "description": "A Procedure 2 Monte Carlo study as a jax.distributed job of K local "
        "processes with one CPU device each, through the jaxhinf montecarlo command line.",
        "config": study,
        "raw": {"wall_s": times, "realizations_per_s": rates},
        "tables": [
            {
                "title": f"One study over K processes (two-mass, N = {study['N']}, "
                f"n = {study['n']}, blocks of {study['batch_size']} per device; medians)",
                "columns": [
                    "processes",
                    "rounds",
                    "job wall s",
                    "wall / 1 process",
                    "realizations/s (run)",
                    "rate / 1 process",
                ],
                "rows": rows,
                "notes": [
                    f"{os.cpu_count()} cores: with more processes than cores the cores bound "
                    "the work, so the rows show the distribution's overhead, not a speed-up.",
                    "Every job's results were checked bitwise equal to one process's.",
                    "Wall time: start to the last process's exit, compilation loaded from a "
                    "warm persistent cache; realizations/s: process 0's figure for the run "
                    "(compilation excluded).",
                    f"Load average (1, 5, 15 min) at start {tuple(round(x, 2) for x in load_start)}"
                    f", at end {tuple(round(x, 2) for x in load_end)}.",
                ],
            }
        ],
    }


def _devices_main() -> None:
    """One process on every local device of the default platform (a GPU machine's cards)."""
    import jax

    from ._harness import machine_info

    n = int(os.environ.get("BENCH_MCS_N", "4096"))
    study = _study(False, n)
    with tempfile.TemporaryDirectory(prefix="jaxhinf-bench-mcs-") as tmp:
        work = Path(tmp)
        config = work / "study.json"
        config.write_text(json.dumps(study))
        env = _env(work / "cache", one_device=False)
        _job(1, config, work / "out", env)  # fills the compilation cache
        elapsed, m = _job(1, config, work / "out", env)
    data = {
        "machine": machine_info(),
        "config": study,
        "tables": [{
            "title": f"One study on every device of {jax.devices()[0].platform} "
            f"({len(jax.devices())} devices)",
            "columns": ["devices", "job wall s", "realizations/s (run)"],
            "rows": [[int(m[3]), elapsed, float(m[5])]],
            "notes": ["Second run: compilation loaded from the persistent cache."],
        }],
    }  # fmt: skip
    out = Path(os.environ.get("BENCH_MCS_OUT", "bench/results/montecarlo_scaling_gpu.json"))
    out.write_text(json.dumps(data, indent=1, default=float))
    print(json.dumps(data["tables"][0], indent=1, default=float))


if __name__ == "__main__":
    _devices_main()
