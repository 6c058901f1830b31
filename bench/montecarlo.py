"""Monte Carlo harness: realizations per second against a Python loop over the same study.

The study is one noisy power-iteration estimate (``jaxhinf.montecarlo.power_iteration_study``:
``jaxhinf.power_iteration`` on ``Experiment.from_system`` with the realization's noise key),
at four sizes: a lightly damped SISO resonance (``N = 128``, Lanczos), and the 2x2 two-mass
system of ``jaxhinf.plants.two_mass`` (Procedure 2, estimator (22)) at ``N = 128, 256, 1024``; 10
iterations each. jaxhinf: ``jaxhinf.montecarlo.run(study, 1000, key=...)`` (vmapped blocks
sharded over the local devices; the compiled step is cached, so the timed runs do not
compile). Peers, measured in the same process on the same keys: a plain Python loop
``[study(k) for k in keys]`` (each call runs jaxhinf's own jitted iteration), and the same loop
over ``jax.jit(study)``. Both loops are timed on a subset of the keys (their time per
realization is constant) and checked to give the harness's values to 1e-12 first.
``--quick``: the first two studies, 200 realizations, loops over 8.
"""

from __future__ import annotations

import time
from typing import Any

from ._harness import time_fn


def _configs():
    import jaxhinf as jh
    from jaxhinf.plants import two_mass

    siso = jh.StateSpace([[1.6, -0.8], [1.0, 0.0]], [[1.0], [0.0]], [[0.1, 0.05]], [[0.0]], dt=1)
    two = two_mass()
    return [
        ("SISO resonance, N = 128, lanczos", siso, 128, "lanczos", 0.01),
        ("2x2 two-mass, N = 128, paper", two, 128, "paper", 0.05),
        ("2x2 two-mass, N = 256, paper", two, 256, "paper", 0.05),
        ("2x2 two-mass, N = 1024, paper", two, 1024, "paper", 0.05),
    ]


def _loop_rate(fn, keys) -> float:
    import jax

    jax.block_until_ready(fn(keys[0]))  # compile / warm up outside the timing
    t0 = time.perf_counter()
    for k in keys[1:]:
        jax.block_until_ready(fn(k))
    return (len(keys) - 1) / (time.perf_counter() - t0)


def run(quick: bool = False) -> dict[str, Any]:
    import jax

    import jaxhinf as jh

    n = 200 if quick else 1000
    n_loop = 8 if quick else 40
    key = jax.random.key(2026)
    rows, configs = [], []
    for label, sys, N, method, noise in _configs()[: 2 if quick else None]:
        study = jh.montecarlo.power_iteration_study(
            sys, N, n_iter=10, method=method, noise_std=noise
        )
        t0 = time.perf_counter()
        first = jh.montecarlo.run(study, n, key=key, progress=False)
        first_s = time.perf_counter() - t0
        b = first.batch_size
        t = time_fn(lambda s=study, b=b: jh.montecarlo.run(s, n, key=key, batch_size=b,
                                                            progress=False), repeats=3, warmup=0)  # fmt: skip
        keys = [jax.random.fold_in(key, i) for i in range(n_loop)]
        jitted = jax.jit(study)
        for i in (0, n_loop - 1):  # same answers as the harness, before timing
            for fn in (study, jitted):
                g = float(fn(keys[i])["gamma"])
                if abs(g - first.results["gamma"][i]) > 1e-12 * abs(g):
                    raise AssertionError(
                        f"{label}: loop {g} != harness {first.results['gamma'][i]}"
                    )
        loop = _loop_rate(study, keys)
        loop_jit = _loop_rate(jitted, keys)
        rate = n / t["median"]
        rows.append([label, f"{rate:.0f}", f"{loop:.1f}", f"{loop_jit:.1f}", f"{rate / loop:.1f}x",
                     f"{rate / loop_jit:.1f}x", b, f"{first_s:.1f}"])  # fmt: skip
        configs.append({"label": label, "N": N, "method": method, "noise_std": noise,
                        "harness_per_s": rate, "harness_s": t, "loop_per_s": loop,
                        "jit_loop_per_s": loop_jit, "ratio_loop": rate / loop,
                        "ratio_jit_loop": rate / loop_jit, "batch_size": b,
                        "first_call_s": first_s, "n_devices": first.n_devices})  # fmt: skip
        print(f"  {label}: harness {rate:.0f}/s, loop {loop:.1f}/s ({rate / loop:.1f}x), "
              f"jit loop {loop_jit:.1f}/s ({rate / loop_jit:.1f}x)", flush=True)  # fmt: skip
    table = {
        "title": f"Noisy power-iteration study, {n} realizations x 10 iterations",
        "columns": ["study", "harness [real/s]", "Python loop [real/s]", "jit loop [real/s]",
                    "vs loop", "vs jit loop", "batch", "first call [s]"],
        "rows": rows,
        "notes": [
            "harness: jaxhinf.montecarlo.run, median of 3 runs after the first (which compiles;"
            " its wall time is the last column). Loops: the same study function per key, timed"
            f" over {n_loop - 1} keys after a warm-up call. Target (issue 7): >= 20x vs the"
            " Python loop at 1000 realizations.",
            "Where the loop's time goes: Python dispatch of jaxhinf.power_iteration per call"
            " (argument checks, tracing-cache lookups) dominates small studies; the batched"
            " harness pays only arithmetic, so the ratio falls as N grows and the arithmetic"
            " (simulation and noise generation) takes over.",
        ],
    }  # fmt: skip
    return {
        "description": __doc__.splitlines()[0],
        "config": {"realizations": n, "loop_realizations": n_loop, "iterations": 10},
        "studies": configs,
        "tables": [table],
    }
