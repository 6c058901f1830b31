"""``jaxhinf.montecarlo.run``: a study over many keys, vmapped, sharded, checkpointed.

How the work is cut, and why the results do not depend on it:

* realization ``i`` always gets the key ``fold_in(key, i)`` (or ``keys[i]``);
* every device evaluates ``vmap(study)`` over a block of exactly ``batch_size`` keys, the same
  compiled computation whatever the number of devices, hosts or the chunk size (a short last
  block is padded with copies of its last key and the copies are dropped);
* a chunk is a whole number of steps (the chunk size is rounded up to one): only the last
  block of a run (or of a range left by a resumed checkpoint) is padded, so a run does the
  same arithmetic for any chunk size (``MonteCarloResult.n_evaluated`` counts the
  realizations evaluated, padding included); the block size does not depend on the chunk
  size, so neither do the bits;
* a *step* hands one block to each device of a 1-d mesh over ``jax.devices()`` (``shard_map``);
  with several processes (``jax.distributed.initialize`` called first) the mesh spans all hosts,
  every process runs the same steps and the results are gathered with
  ``multihost_utils.process_allgather``;
* a *chunk* (``chunk_size`` realizations, several steps) is the unit of checkpointing.

So for the same keys and ``batch_size`` the results are bitwise the same for any chunk size,
device count, host count and after any number of kill-and-resume cycles.
"""

from __future__ import annotations

import hashlib
import math
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from .._checks import check_positive_int
from .._errors import InputError, InputTypeError
from ._checkpoint import Checkpoint
from ._keys import fold_in_keys, keys_fingerprint, realization_keys
from ._result import MonteCarloResult
from ._step import choose_batch, compiled_step, result_shapes, study_fingerprint


def _missing(n: int, done: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """``[0, n)`` without the ``done`` ranges, as sorted ranges."""
    have = np.zeros(n, bool)
    for a, b in done:
        have[a:b] = True
    edges = np.flatnonzero(np.diff(np.concatenate([[1], have.astype(np.int8), [1]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def run(
    study: Callable[[jax.Array], Any],
    n_or_keys: int | jax.Array,
    *,
    key: jax.Array | None = None,
    batch_size: int | None = None,
    chunk_size: int | None = None,
    checkpoint: str | os.PathLike | None = None,
    resume: bool = True,
    progress: bool = True,
    memory_limit: int | None = None,
    devices: Sequence[jax.Device] | None = None,
    description: str | None = None,
    compilation_cache: bool = True,
) -> MonteCarloResult:
    """Evaluate ``study(key)`` for ``n`` keys, in batches, over all devices and hosts.

    Parameters
    ----------
    study : callable
        Pure function ``key -> pytree of arrays`` (any jaxhinf computation that traces: a noisy
        power iteration, an LRM fit and its peak, ...). It is vmapped and jitted.
    n_or_keys : int or jax.Array
        The number of realizations ``n`` (then ``key=`` is required and realization ``i``
        uses ``jax.random.fold_in(key, i)``), or the keys themselves (typed keys of shape
        ``(n,)`` or raw uint32 key data ``(n, k)``).
    key : jax.Array or None, optional
        Base key for ``n``; typed (``jax.random.key``) or raw (``PRNGKey``): the study gets
        keys of the same kind.
    batch_size : int or None, optional
        Realizations per device per step. Default: the largest power of two that is at most
        1024 and at most ``n`` whose compiled step needs at most ``memory_limit`` bytes per
        device. Results are bitwise reproducible for a fixed ``batch_size``; the default does
        not depend on the number of devices, hosts or the chunk size. Across block sizes
        results agree to rounding (XLA may vectorize a reduction differently).
    chunk_size : int or None, optional
        Realizations per checkpoint, rounded up to a whole number of steps (a step is
        ``batch_size`` realizations on each device): a chunk smaller than a step would pad
        every chunk to a full step. The result's ``chunk_size`` is the value used; to
        checkpoint more often than a default step allows, give a smaller ``batch_size``.
        Default: 8 steps, at least 1/64 of ``n``.
    checkpoint : str or os.PathLike or None, optional
        Directory for checkpoints; a run with the same keys, ``n`` and batch size resumes from
        it (``resume=True``) and computes only the realizations not yet on disk. Default
        ``None``: no checkpoint.
    resume : bool, optional
        Continue a run found in ``checkpoint`` (``False``: refuse a non-empty directory).
        Default True.
    progress : bool, optional
        Show a tqdm progress bar (realizations, realizations/s) on process 0. Default True.
    memory_limit : int or None, optional
        Bytes one device may use for a block (default: half of an accelerator's memory, 1 GiB
        on the CPU).
    devices : sequence of jax.Device, optional
        The devices to shard over (default ``jax.devices()``, all hosts).
    description : str or None, optional
        Label of the progress bar.
    compilation_cache : bool, optional
        Keep the compiled study in JAX's persistent compilation cache (the default, True), so
        that the next run of the same study in a new process (a rerun, a resume, the other
        hosts of a job sharing the directory) loads it instead of compiling; in the user's
        cache directory (``~/.cache/jaxhinf/jax``, ``$JAXHINF_CACHE_DIR``; off with
        ``JAXHINF_NO_COMPILATION_CACHE=1``; see :doc:`/concepts/compilation_cache`). A
        ``jax_compilation_cache_dir`` of the user's own is left as it is.

    Returns
    -------
    result : MonteCarloResult
        ``results`` (numpy pytree with leading axis ``n``), timing and layout information, and
        ``summary(truth=...)`` for the statistics.

    See Also
    --------
    MonteCarloResult : the result's fields.
    summarize : the statistics of the results.
    power_iteration_study, lrm_peak_study : ready-made studies to run.
    run_config : a study described by a JSON or TOML file.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> import jaxhinf as jh
    >>> def study(key):  # the sample mean of 100 standard normals
    ...     return {"mean": jnp.mean(jax.random.normal(key, (100,)))}
    >>> res = jh.montecarlo.run(study, 1000, key=jax.random.key(0), progress=False)
    >>> res.results["mean"].shape
    (1000,)
    >>> print(f"{res.results['mean'].std():.4f}")  # the standard error 1 / sqrt(100)
    0.0997
    """
    if not callable(study):
        raise InputTypeError(f"study must be a callable key -> pytree, got {study!r}")
    if compilation_cache:
        from .._compile_cache import enable_compilation_cache

        enable_compilation_cache()
    n, base, data, typed = realization_keys(n_or_keys, key)
    t_start = time.perf_counter()
    devices = list(jax.devices() if devices is None else devices)
    if not devices:
        raise InputError("devices is empty")
    impl = jax.random.key_impl(base) if typed else None
    base_data = None
    if data is None:
        base_data = jax.random.key_data(base) if typed else jnp.asarray(base)
    key_dim = data.shape[1:] if data is not None else tuple(np.shape(base_data))

    # the result structure, from one abstract evaluation
    try:
        shapes = result_shapes(study, impl, key_dim)
    except Exception as err:
        err.add_note("(raised by study(key) while jaxhinf.montecarlo.run traced it)")
        raise
    leaves_spec, treedef = jax.tree_util.tree_flatten(shapes)
    if not leaves_spec:
        raise InputError("study(key) returned no arrays")
    names = [f"leaf{i}" for i in range(len(leaves_spec))]  # the arrays' names in a chunk file
    if chunk_size is not None:
        chunk_size = check_positive_int("chunk_size", chunk_size)

    from tqdm.auto import tqdm

    label = description or "monte carlo"
    bar = tqdm(total=n, unit="real", unit_scale=True, desc=f"{label} (compiling)",
               disable=not progress or jax.process_index() != 0, dynamic_ncols=True)  # fmt: skip
    try:
        blocks = _Blocks(study, devices, impl, key_dim, data, base_data, bar, label)
        t0 = time.perf_counter()
        # with a known batch size, compiled on first use (not at all on a full resume)
        b, compiled = choose_batch(n, batch_size, checkpoint, resume, memory_limit, devices,
                                   blocks.compile_for)  # fmt: skip
        blocks.use(b, compiled, time.perf_counter() - t0 if compiled is not None else 0.0)
        bar.set_description(label)
        step = blocks.step
        if chunk_size is None:
            chunk_size = max(8 * step, math.ceil(n / 64))
        chunk_size = -(-chunk_size // step) * step  # whole steps: no padding in every chunk

        fingerprint = keys_fingerprint(base, data, typed)
        header = {
            "n": n,
            "keys": fingerprint,
            "batch_size": b,
            "structure": str(treedef),
            "leaves": [[list(s.shape), str(s.dtype)] for s in leaves_spec],
            "study": None if checkpoint is None else study_fingerprint(study, impl, key_dim),
        }
        writer = jax.process_index() == 0
        store = None if checkpoint is None else Checkpoint(checkpoint, header, resume, lock=writer)
        try:
            out = [np.empty((n, *s.shape), s.dtype) for s in leaves_spec]
            n_resumed = 0
            if store is not None:
                for a, bb, leaves in store.load(names):
                    for o, v in zip(out, leaves, strict=True):
                        o[a:bb] = v
                    n_resumed += bb - a
            todo = _missing(n, store.done() if store is not None else [])
            if jax.process_count() > 1 and store is not None:
                _check_same_work(todo, checkpoint)
            bar.update(n_resumed)
            n_computed = 0
            t_work, compile_before = time.perf_counter(), blocks.compile_time
            for a0, b0 in todo:
                for a in range(a0, b0, chunk_size):
                    bb = min(a + chunk_size, b0)
                    leaves = blocks.compute(a, bb)
                    for o, v in zip(out, leaves, strict=True):
                        o[a:bb] = v
                    if store is not None and writer:
                        store.save(a, bb, names, leaves)
                    n_computed += bb - a
            # compilation excluded
            work = time.perf_counter() - t_work - (blocks.compile_time - compile_before)
            return MonteCarloResult(
                results=jax.tree_util.tree_unflatten(treedef, out),
                n=n,
                batch_size=b,
                chunk_size=chunk_size,
                n_devices=len(devices),
                n_processes=jax.process_count(),
                n_computed=n_computed,
                n_resumed=n_resumed,
                n_evaluated=blocks.n_evaluated,
                elapsed=time.perf_counter() - t_start,
                compile_time=blocks.compile_time,
                throughput=n_computed / work if work > 0 and n_computed else float("nan"),
                checkpoint=None if checkpoint is None else str(checkpoint),
                info={"platform": devices[0].platform, "keys": fingerprint},
                labels=dict(getattr(study, "labels", None) or {}),
            )
        finally:
            if store is not None:
                store.close()  # the directory's lock
    finally:
        bar.close()


class _Blocks:
    """The realizations ``[a, b)`` computed block by block: one block of ``batch`` keys per
    device and step, the last block padded with copies of its last key (dropped), the
    results gathered from every process; counts the realizations evaluated and the time
    spent compiling."""

    def __init__(self, study, devices, impl, key_dim, data, base_data, bar, label):
        self._study, self._devices, self._impl, self._key_dim = study, devices, impl, key_dim
        self._data, self._base_data, self._bar, self._label = data, base_data, bar, label
        self._sharding = NamedSharding(Mesh(np.array(devices), ("mc",)), P("mc"))
        self.n_evaluated = 0  # padding included
        self.compile_time = 0.0
        self._gathered = False

    def compile_for(self, batch: int):
        return compiled_step(self._study, tuple(self._devices), self._impl, self._key_dim, batch)

    def use(self, batch: int, compiled, compile_time: float) -> None:
        self.step = len(self._devices) * batch
        self._batch, self._compiled, self.compile_time = batch, compiled, compile_time

    def _program(self):
        if self._compiled is None:
            t = time.perf_counter()
            self._bar.set_description(f"{self._label} (compiling)")
            self._compiled = self.compile_for(self._batch)
            self._bar.set_description(self._label)
            self.compile_time += time.perf_counter() - t
        return self._compiled

    def _raw_keys(self, a: int, b: int) -> np.ndarray:
        if self._data is not None:
            return self._data[a:b]
        idx = jnp.arange(a, b, dtype=jnp.uint32)
        return np.asarray(fold_in_keys(self._impl, self._base_data, idx))

    def compute(self, a: int, b: int) -> list[np.ndarray]:
        """Realizations ``[a, b)`` as a list of leaves."""
        step, parts = self.step, []
        for s in range(a, b, step):
            e = min(s + step, b)
            raw = self._raw_keys(s, e)
            if e - s < step:  # pad with the last key; the copies are dropped below
                raw = np.concatenate([raw, np.repeat(raw[-1:], step - (e - s), axis=0)])
            arr = jax.make_array_from_callback(raw.shape, self._sharding, lambda i, r=raw: r[i])
            res = self._program()(arr)
            self.n_evaluated += step
            if jax.process_count() > 1:
                from jax.experimental import multihost_utils

                t = time.perf_counter()
                res = multihost_utils.process_allgather(res, tiled=True)
                if not self._gathered:
                    # the first gather compiles the gather and waits for the slowest
                    # process's compilation: counted as compilation, not as work
                    self._gathered = True
                    self.compile_time += time.perf_counter() - t
            parts.append([np.asarray(leaf)[: e - s] for leaf in jax.tree_util.tree_leaves(res)])
            self._bar.update(e - s)  # per compiled block, not per checkpointed chunk
        return [np.concatenate(p, axis=0) for p in zip(*parts, strict=True)]


def _check_same_work(todo: list[tuple[int, int]], checkpoint) -> None:
    """Refuse a job whose processes would compute different ranges.

    Every process reads the checkpoint itself; one that sees another manifest (a directory
    that is not shared, or not the same path) would run other steps than its peers, and the
    gathered blocks would silently mix realizations. One small collective compares them.
    """
    from jax.experimental import multihost_utils

    mine = np.frombuffer(hashlib.sha256(repr(todo).encode()).digest()[:8], np.uint32)
    every = np.asarray(multihost_utils.process_allgather(mine))
    if not (every == mine).all():
        raise InputError(
            f"the processes of this job see different checkpoints in {str(checkpoint)!r}: "
            "every process must be given the same directory, on a file system they all share"
        )
