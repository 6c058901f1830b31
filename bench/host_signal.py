"""Numpy signals onto the CPU device: jaxhinf's private aligned copy against XLA's copy.

``jaxhinf/_host.py`` (``host_signal``, used by every function that takes signals) hands an
unaligned (or small) numpy signal to the device by copying it with numpy into a fresh 64-byte
aligned buffer, which XLA then uses in place; the peer is ``jax.device_put`` of the same
array, which makes XLA copy it. Both are timed with ``block_until_ready`` on the device array,
on the same unaligned float64 signal (an offset of 8 bytes into a buffer), after checking that
both give the caller's values. ``--quick``: the smaller size only.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._harness import time_fn


def _unaligned(shape, rng) -> np.ndarray:
    """A C-contiguous float64 array whose data sit 8 bytes past a 64-byte boundary."""
    n = int(np.prod(shape))
    raw = np.empty(8 * n + 128, np.uint8)
    start = (-raw.ctypes.data) % 64 + 8
    x = raw[start : start + 8 * n].view(np.float64).reshape(shape)
    x[...] = rng.standard_normal(shape)
    return x


def run(quick: bool = False) -> dict[str, Any]:
    import jax

    from jaxhinf._host import host_signal

    shapes = [(64, 1, 16384)] if quick else [(64, 1, 16384), (1000, 1, 16384)]
    rng = np.random.default_rng(0)
    rows, cases = [], []
    for shape in shapes:
        u = _unaligned(shape, rng)
        assert u.ctypes.data % 64 == 8 and u.flags.c_contiguous
        ours, aliased = host_signal(u)
        if aliased or not np.array_equal(np.asarray(ours), u):
            raise AssertionError("host_signal must copy an unaligned signal, exactly")
        if not np.array_equal(np.asarray(jax.device_put(u)), u):
            raise AssertionError("jax.device_put changed the signal")
        t_ours = time_fn(lambda u=u: host_signal(u)[0], repeats=15)
        t_xla = time_fn(lambda u=u: jax.device_put(u), repeats=15)
        mb = u.nbytes / 1e6
        ratio = t_xla["median"] / t_ours["median"]
        rows.append([f"{shape}", f"{mb:.0f}", f"{t_ours['median'] * 1e3:.1f}",
                     f"{t_xla['median'] * 1e3:.1f}", f"{ratio:.2f}x"])  # fmt: skip
        cases.append({"shape": list(shape), "MB": mb, "host_signal_s": t_ours,
                      "device_put_s": t_xla, "ratio": ratio})  # fmt: skip
        print(f"  {shape} ({mb:.0f} MB): host_signal {t_ours['median'] * 1e3:.1f} ms, "
              f"device_put {t_xla['median'] * 1e3:.1f} ms ({ratio:.2f}x)", flush=True)  # fmt: skip
    table = {
        "title": "An unaligned float64 signal onto the CPU device (medians of 15 runs)",
        "columns": ["shape", "MB", "host_signal [ms]", "jax.device_put [ms]",
                    "device_put / host_signal"],
        "rows": rows,
        "notes": [
            "host_signal copies with numpy into a fresh 64-byte aligned buffer (numpy backs a"
            " large buffer with transparent huge pages: few page faults), which XLA then uses"
            " in place; jax.device_put makes XLA copy the array. Each call is followed by"
            " block_until_ready on the device array.",
            "Why jaxhinf copies at all: an aligned array is aliased by the CPU device while a"
            " computation on it runs asynchronously, so a caller refilling it too early"
            " changes the result (tests/test_host.py shows it and that host_signal prevents it).",
        ],
    }  # fmt: skip
    return {"description": __doc__.splitlines()[0], "cases": cases, "tables": [table]}
