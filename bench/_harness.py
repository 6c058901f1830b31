"""Shared timing helpers and machine description for the benchmarks.

Rules (the design page, docs/design.rst): compile and warm up outside the timing, ``block_until_ready`` every
result, check the answer before timing, report the median of several runs, and compare with the
peer measured in the same process.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

HUGETLB_TUNABLE = "glibc.malloc.hugetlb=1"


def hugetlb_enabled() -> bool:
    """Whether this process was started with transparent huge pages for malloc."""
    return HUGETLB_TUNABLE in os.environ.get("GLIBC_TUNABLES", "")


def _block(out: Any) -> Any:
    import jax

    return jax.block_until_ready(out)


def time_fn(
    fn: Callable[..., Any],
    *args: Any,
    repeats: int = 5,
    warmup: int = 1,
    min_time: float = 0.0,
) -> dict[str, float]:
    """Wall time of ``fn(*args)`` in seconds: median, min and max of ``repeats`` runs.

    ``warmup`` calls run first (they compile jitted functions and fault in buffers); every call
    is followed by ``jax.block_until_ready`` so asynchronous dispatch is not mistaken for
    speed. With ``min_time > 0`` more runs are made until their total passes ``min_time``.
    """
    for _ in range(warmup):
        _block(fn(*args))
    times = []
    while len(times) < repeats or sum(times) < min_time:
        t0 = time.perf_counter()
        _block(fn(*args))
        times.append(time.perf_counter() - t0)
        if len(times) >= 1000:
            break
    return {
        "median": statistics.median(times),
        "min": min(times),
        "max": max(times),
        "runs": len(times),
    }


def matmul_peak_gflops(n: int = 2000, dtype: str = "float64", repeats: int = 5) -> float:
    """Measured GFLOP/s of one jitted ``n x n`` matrix product (``2 n^3`` flops), best run."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    a = jnp.asarray(np.random.default_rng(0).standard_normal((n, n)), dtype=dtype)
    f = jax.jit(lambda x: x @ x)
    t = time_fn(f, a, repeats=repeats)
    return 2.0 * n**3 / t["min"] / 1e9


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict[str, Any]:
    """CPU, cores, jax version and device, library versions, load, date."""
    import jax
    import numpy as np
    import scipy

    import jaxhinf  # noqa: F401  (its import decides float64)

    dev = jax.devices()[0]
    info: dict[str, Any] = {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "platform": jax.default_backend(),
        "device": getattr(dev, "device_kind", str(dev)),
        "n_devices": jax.device_count(),
        "jax": jax.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "python": platform.python_version(),
        "x64": bool(jax.config.read("jax_enable_x64")),
        "glibc_hugetlb": hugetlb_enabled(),
        "date": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }
    try:
        import control

        info["control"] = control.__version__
    except ImportError:
        pass
    try:
        info["loadavg_1min_before"] = os.getloadavg()[0]
    except OSError:
        pass
    return info
