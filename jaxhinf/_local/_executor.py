"""Where the KYP LMIs of many local models run: in this process or in a pool of processes."""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import sys

from .._errors import InputTypeError
from . import _kyp

AUTO_POOL_MIN_JOBS = 8  # executor="auto" uses a process pool above this many LMIs


def default_executor(n_jobs: int):
    """A spawn-context process pool (JAX is multithreaded: never fork it) or ``None``.

    The workers are started at once with the ``__main__`` module's file hidden: they only need
    ``jaxhinf._local._kyp``, and so a script without an ``if __name__ == "__main__"`` guard is not
    re-run by every worker (what spawn would otherwise do).
    """
    workers = min(os.cpu_count() or 1, n_jobs)
    if workers <= 1:
        return None
    ctx = multiprocessing.get_context("spawn")
    pool = concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
    main = sys.modules.get("__main__")
    hidden = {k: getattr(main, k) for k in ("__file__", "__spec__") if hasattr(main, k)}
    try:
        if "__file__" in hidden:
            del main.__file__
        if "__spec__" in hidden:
            main.__spec__ = None
        for f in [pool.submit(os.getpid) for _ in range(workers)]:
            f.result()
    finally:
        for k, v in hidden.items():
            setattr(main, k, v)
    return pool


def run_lmis(jobs, mode, rtol, executor="auto"):
    """:func:`jaxhinf._local._kyp.lmi_peak` for every job, serially or through an executor."""
    if not jobs:
        return []
    own = None
    if executor == "auto":
        # starting spawned workers (each imports JAX) costs seconds: worth it for many LMIs
        executor = own = default_executor(len(jobs)) if len(jobs) > AUTO_POOL_MIN_JOBS else None
    elif executor == "serial":
        executor = None
    elif executor is not None and not hasattr(executor, "map"):
        raise InputTypeError(
            "executor must be 'auto', 'serial', None or a concurrent.futures.Executor, "
            f"got {executor!r}"
        )
    try:
        if executor is None:
            return _kyp.lmi_peak_batch(jobs, mode, rtol)
        n_chunks = min(len(jobs), 4 * (os.cpu_count() or 1))
        chunks = [jobs[i::n_chunks] for i in range(n_chunks)]
        results = list(executor.map(_kyp.lmi_peak_batch, chunks, [mode] * n_chunks,
                                    [rtol] * n_chunks))  # fmt: skip
        out = [None] * len(jobs)
        for i, res in enumerate(results):
            for j, r in enumerate(res):
                out[i + j * n_chunks] = r
        return out
    finally:
        if own is not None:
            own.shutdown()
