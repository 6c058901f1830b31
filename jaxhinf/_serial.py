"""One lock for the XLA:CPU computations that must not run side by side in Python threads.

With jax 0.10.2 on the CPU, two Python threads executing jaxhinf's compiled programs at once
(the level sets of the finite-frequency norms, the Lanczos power iterations, the grid H-infinity
norm) deadlocked: every thread waiting in ``PjRtCpuLoadedExecutable::Execute`` on a semaphore,
two inside jaxlib's batched LAPACK kernels (``EigenvalueDecompositionSymmetricKernel``) that
share XLA's thread pool, no CPU used (seen with gdb). The entry points that run such programs
hold :data:`SERIAL` until their results are on the host, so threads (notebooks, servers,
``dask``'s in-process workers) take turns instead.
"""

from __future__ import annotations

import functools
import threading

import jax

#: Reentrant: a locked entry point may call another.
SERIAL = threading.RLock()


def _ready(out):
    """Wait for every concrete JAX array in ``out`` (tracers under a user's ``jit`` pass)."""
    for leaf in jax.tree_util.tree_leaves(out):
        if isinstance(leaf, jax.Array) and not isinstance(leaf, jax.core.Tracer):
            leaf.block_until_ready()
    return out


def serialized(fn):
    """Run ``fn`` under :data:`SERIAL` and wait for its results before releasing it."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with SERIAL:
            return _ready(fn(*args, **kwargs))

    return wrapper
