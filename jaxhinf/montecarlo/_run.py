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

import functools
import hashlib
import math
import re
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from .._checks import check_positive_int
from .._errors import InputError, InputTypeError
from ._checkpoint import Checkpoint
from ._result import MonteCarloResult

DEFAULT_MEMORY_LIMIT = 1 << 30  # bytes per device and block on the CPU
MAX_BATCH = 1024


def _keys(n_or_keys, key):
    """``(n, base key or None, key data (n, ...) or None, typed?)``."""
    if isinstance(n_or_keys, (int, np.integer)) and not isinstance(n_or_keys, bool):
        n = check_positive_int("n", int(n_or_keys))
        if key is None:
            raise InputError("run(study, n) needs key= (a jax.random key); or pass the keys")
        typed = jax.dtypes.issubdtype(jnp.asarray(key).dtype, jax.dtypes.prng_key)
        if not typed and (jnp.asarray(key).dtype != jnp.uint32 or jnp.ndim(key) != 1):
            raise InputTypeError(
                f"key must be a jax.random key (jax.random.key or PRNGKey), got {key!r}"
            )
        if typed and jnp.ndim(key) != 0:
            raise InputError(f"key must be a single key, got shape {jnp.shape(key)}")
        return n, key, None, typed
    if key is not None:
        raise InputError("give either n and key= or an array of keys, not both")
    keys = n_or_keys
    try:
        dtype = jnp.asarray(keys).dtype
    except TypeError as err:
        raise InputTypeError(
            f"the second argument must be n (int) or an array of keys, got {keys!r}"
        ) from err
    typed = jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key)
    if typed:
        if jnp.ndim(keys) != 1:
            raise InputError(f"keys must be a 1-d array of keys, got shape {jnp.shape(keys)}")
        data = np.asarray(jax.random.key_data(keys))
    else:
        data = np.asarray(keys)
        if data.dtype != np.uint32 or data.ndim != 2:
            raise InputTypeError(
                "keys must be typed keys of shape (n,) (jax.random.split(key, n)) or raw "
                f"uint32 key data of shape (n, k), got dtype {data.dtype} and shape {data.shape}"
            )
    if data.shape[0] == 0:
        raise InputError("keys is empty: nothing to run")
    return data.shape[0], (keys[0] if typed else None), data, typed


def _fingerprint(base, data, typed) -> str:
    h = hashlib.sha256()
    if data is not None:
        h.update(b"keys")
        h.update(np.ascontiguousarray(data).tobytes())
    else:
        h.update(b"fold_in")
        h.update(np.asarray(jax.random.key_data(base) if typed else base).tobytes())
    if typed:
        h.update(str(jax.random.key_impl(base)).encode())
    return h.hexdigest()[:32]


def _prev_pow2(n: int) -> int:
    """The largest power of two ``<= n`` (``n >= 1``)."""
    return 1 << (n.bit_length() - 1)


def _missing(n: int, done: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """``[0, n)`` without the ``done`` ranges, as sorted ranges."""
    have = np.zeros(n, bool)
    for a, b in done:
        have[a:b] = True
    edges = np.flatnonzero(np.diff(np.concatenate([[1], have.astype(np.int8), [1]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def run(
    study: Callable[[jax.Array], Any],
    n_or_keys,
    *,
    key: jax.Array | None = None,
    batch_size: int | None = None,
    chunk_size: int | None = None,
    checkpoint=None,
    resume: bool = True,
    progress: bool = True,
    memory_limit: int | None = None,
    devices=None,
    description: str | None = None,
    compilation_cache: bool = True,
) -> MonteCarloResult:
    """Evaluate ``study(key)`` for ``n`` keys, in batches, over all devices and hosts.

    Parameters
    ----------
    study : pure function ``key -> pytree of arrays`` (any jaxhinf computation that traces:
        a noisy power iteration, an LRM fit and its peak, ...). It is vmapped and jitted.
    n_or_keys : the number of realizations ``n`` (then ``key=`` is required and realization
        ``i`` uses ``jax.random.fold_in(key, i)``), or the keys themselves (typed keys of
        shape ``(n,)`` or raw uint32 key data ``(n, k)``).
    key : base key for ``n``; typed (``jax.random.key``) or raw (``PRNGKey``): the study gets
        keys of the same kind.
    batch_size : realizations per device per step. Default: the largest power of two that is
        at most 1024 and at most ``n`` whose compiled step needs at most ``memory_limit``
        bytes per device. Results are bitwise reproducible for a fixed ``batch_size``; the
        default does not depend on the number of devices, hosts or the chunk size. Across
        block sizes results agree to rounding (XLA may vectorize a reduction differently).
    chunk_size : realizations per checkpoint, rounded up to a whole number of steps (a step
        is ``batch_size`` realizations on each device): a chunk smaller than a step would pad
        every chunk to a full step. The result's ``chunk_size`` is the value used; to
        checkpoint more often than a default step allows, give a smaller ``batch_size``.
        Default: 8 steps, at least 1/64 of ``n``.
    checkpoint : directory for checkpoints; a run with the same keys, ``n`` and batch size
        resumes from it (``resume=True``) and computes only the realizations not yet on disk.
    resume : continue a run found in ``checkpoint`` (``False``: refuse a non-empty directory).
    progress : show a tqdm progress bar (realizations, realizations/s) on process 0.
    memory_limit : bytes one device may use for a block (default: half of an accelerator's
        memory, 1 GiB on the CPU).
    devices : the devices to shard over (default ``jax.devices()``, all hosts).
    description : label of the progress bar.
    compilation_cache : keep the compiled study in JAX's persistent compilation cache, so that
        the next run of the same study in a new process (a rerun, a resume, the other hosts of
        a job sharing the directory) loads it instead of compiling; in the user's cache
        directory (``~/.cache/jaxhinf/jax``, ``$JAXHINF_CACHE_DIR``; off with
        ``JAXHINF_NO_COMPILATION_CACHE=1``; see :doc:`/concepts/compilation_cache`). A
        ``jax_compilation_cache_dir`` of the user's own is left as it is.

    Returns
    -------
    MonteCarloResult
        ``results`` (numpy pytree with leading axis ``n``), timing and layout information, and
        ``summary(truth=...)`` for the statistics.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> import jaxhinf as jh
    >>> def study(key):  # the sample mean of 100 standard normals
    ...     return {"mean": jnp.mean(jax.random.normal(key, (100,)))}
    >>> res = jh.montecarlo.run(study, 1000, key=jax.random.key(0), progress=False)
    >>> res.results["mean"].shape
    (1000,)
    >>> bool(abs(res.results["mean"].std() - 0.1) < 0.01)
    True
    """
    if not callable(study):
        raise InputTypeError(f"study must be a callable key -> pytree, got {study!r}")
    if compilation_cache:
        from .._compile_cache import enable_compilation_cache

        enable_compilation_cache()
    n, base, data, typed = _keys(n_or_keys, key)
    t_start = time.perf_counter()
    devices = list(jax.devices() if devices is None else devices)
    if not devices:
        raise InputError("devices is empty")
    n_dev = len(devices)
    impl = jax.random.key_impl(base) if typed else None

    if data is None:
        base_data = jax.random.key_data(base) if typed else jnp.asarray(base)
    key_dim = data.shape[1:] if data is not None else tuple(np.shape(base_data))

    # the result structure, from one abstract evaluation
    try:
        shapes = _result_shapes(study, impl, key_dim)
    except Exception as err:
        err.add_note("(raised by study(key) while jaxhinf.montecarlo.run traced it)")
        raise
    leaves_spec, treedef = jax.tree_util.tree_flatten(shapes)
    if not leaves_spec:
        raise InputError("study(key) returned no arrays")
    names = [f"leaf{i}" for i in range(len(leaves_spec))]  # the arrays' names in a chunk file

    in_sharding = NamedSharding(Mesh(np.array(devices), ("mc",)), P("mc"))

    def compile_step(b):
        return _compiled_step(study, tuple(devices), impl, key_dim, b)

    from tqdm.auto import tqdm

    label = description or "monte carlo"
    bar = tqdm(total=n, unit="real", unit_scale=True, desc=f"{label} (compiling)",
               disable=not progress or jax.process_index() != 0, dynamic_ncols=True)  # fmt: skip
    try:
        t0 = time.perf_counter()
        ckpt_batch = None
        if checkpoint is not None:
            import json
            from pathlib import Path

            man = Path(checkpoint) / "manifest.json"
            if resume and man.exists() and batch_size is None:
                try:
                    ckpt_batch = int(json.loads(man.read_text())["batch_size"])
                except (ValueError, KeyError, TypeError, OSError):
                    ckpt_batch = None
        compiled = (
            None  # with a known batch size, compiled on first use (not at all on a full resume)
        )
        if chunk_size is not None:
            chunk_size = check_positive_int("chunk_size", chunk_size)
        if batch_size is not None:
            b = check_positive_int("batch_size", batch_size)
        elif ckpt_batch is not None:
            b = ckpt_batch
        else:
            limit = memory_limit if memory_limit is not None else _default_memory_limit(devices[0])
            b = min(MAX_BATCH, _prev_pow2(n))
            while True:
                compiled = compile_step(b)
                if b == 1 or _step_bytes(compiled, n_dev) <= limit:
                    break
                b //= 2
        compile_time = time.perf_counter() - t0 if compiled is not None else 0.0
        bar.set_description(label)
        step = n_dev * b
        if chunk_size is None:
            chunk_size = max(8 * step, math.ceil(n / 64))
        chunk_size = -(-chunk_size // step) * step  # whole steps: no padding in every chunk

        fingerprint = _fingerprint(base, data, typed)
        header = {
            "n": n,
            "keys": fingerprint,
            "batch_size": b,
            "structure": str(treedef),
            "leaves": [[list(s.shape), str(s.dtype)] for s in leaves_spec],
            "study": None if checkpoint is None else _study_fingerprint(study, impl, key_dim),
        }
        multi = jax.process_count() > 1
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
            if multi and store is not None:
                _check_same_work(todo, checkpoint)

            def raw_keys(a, bb):
                if data is not None:
                    return data[a:bb]
                return np.asarray(
                    _fold_in_keys(impl, base_data, jnp.arange(a, bb, dtype=jnp.uint32))
                )

            def step_program():
                nonlocal compiled, compile_time
                if compiled is None:
                    t = time.perf_counter()
                    bar.set_description(f"{label} (compiling)")
                    compiled = compile_step(b)
                    bar.set_description(label)
                    compile_time += time.perf_counter() - t
                return compiled

            n_evaluated = 0  # padding included

            gathered = []

            def compute(a, bb):  # realizations [a, bb) -> list of leaves
                nonlocal n_evaluated, compile_time
                parts = []
                for s in range(a, bb, step):
                    e = min(s + step, bb)
                    raw = raw_keys(s, e)
                    if e - s < step:  # pad with the last key; the copies are dropped below
                        raw = np.concatenate([raw, np.repeat(raw[-1:], step - (e - s), axis=0)])
                    arr = jax.make_array_from_callback(
                        raw.shape, in_sharding, lambda idx, r=raw: r[idx]
                    )
                    res = step_program()(arr)
                    n_evaluated += step
                    if multi:
                        from jax.experimental import multihost_utils

                        t = time.perf_counter()
                        res = multihost_utils.process_allgather(res, tiled=True)
                        if not gathered:
                            # the first gather compiles the gather and waits for the slowest
                            # process's compilation: counted as compilation, not as work
                            gathered.append(True)
                            compile_time += time.perf_counter() - t
                    parts.append(
                        [np.asarray(leaf)[: e - s] for leaf in jax.tree_util.tree_leaves(res)]
                    )
                    bar.update(e - s)  # per compiled block, not per checkpointed chunk
                return [np.concatenate(p, axis=0) for p in zip(*parts, strict=True)]

            bar.update(n_resumed)
            n_computed = 0
            t_work, compile_before = time.perf_counter(), compile_time
            for a0, b0 in todo:
                for a in range(a0, b0, chunk_size):
                    bb = min(a + chunk_size, b0)
                    leaves = compute(a, bb)
                    for o, v in zip(out, leaves, strict=True):
                        o[a:bb] = v
                    if store is not None and writer:
                        store.save(a, bb, names, leaves)
                    n_computed += bb - a
            work = (
                time.perf_counter() - t_work - (compile_time - compile_before)
            )  # compilation excluded
            results = jax.tree_util.tree_unflatten(treedef, out)
            return MonteCarloResult(
                results=results,
                n=n,
                batch_size=b,
                chunk_size=chunk_size,
                n_devices=n_dev,
                n_processes=jax.process_count(),
                n_computed=n_computed,
                n_resumed=n_resumed,
                n_evaluated=n_evaluated,
                elapsed=time.perf_counter() - t_start,
                compile_time=compile_time,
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


@functools.partial(jax.jit, static_argnums=0)
def _fold_in_keys(impl, base_data, idx):
    """Raw data of the keys ``fold_in(base, i)`` for the indices ``idx``."""
    base = jax.random.wrap_key_data(base_data, impl=impl) if impl is not None else base_data
    keys = jax.vmap(lambda i: jax.random.fold_in(base, i))(idx)
    return jax.random.key_data(keys) if impl is not None else keys


@functools.lru_cache(maxsize=32)
def _study_fingerprint(study, impl, key_dim) -> str:
    """A hash of what ``study`` computes: its traced program and its closed-over constants.

    A checkpoint of another study (another system, noise level, record length or iteration
    count: another program or other constants) is then refused instead of resumed. Function
    addresses that a program's text may print (``<function f at 0x...>``) are left out: they
    differ between processes running the same program.
    """

    def one(raw):
        return study(jax.random.wrap_key_data(raw, impl=impl) if impl is not None else raw)

    closed = jax.make_jaxpr(one)(jax.ShapeDtypeStruct(key_dim, np.uint32))
    h = hashlib.sha256(re.sub(r" at 0x[0-9a-fA-F]+", "", str(closed.jaxpr)).encode())
    for c in closed.consts:
        try:
            if jax.dtypes.issubdtype(jnp.result_type(c), jax.dtypes.prng_key):
                c = jax.random.key_data(c)
            a = np.asarray(c)
            h.update(f"{a.dtype}{a.shape}".encode() + np.ascontiguousarray(a).tobytes())
        except TypeError:  # not an array: its text
            h.update(re.sub(r" at 0x[0-9a-fA-F]+", "", repr(c)).encode())
    return h.hexdigest()[:32]


def _result_shapes(study, impl, key_dim):
    """``study``'s output structure, from one abstract evaluation (cached: tracing a jaxhinf
    estimator takes a good fraction of a second)."""

    def one(raw):
        return study(jax.random.wrap_key_data(raw, impl=impl) if impl is not None else raw)

    return jax.eval_shape(one, jax.ShapeDtypeStruct(key_dim, np.uint32))


@functools.lru_cache(maxsize=32)
def _compiled_step(study, devices, impl, key_dim, batch):
    """The compiled step of ``study``: ``vmap`` over ``batch`` keys on each device (cached, so
    a second run of the same study does not compile again)."""
    mesh = Mesh(np.array(devices), ("mc",))

    def block(raw):  # (batch, k) on one device -> pytree with leading batch
        return jax.vmap(study)(
            jax.random.wrap_key_data(raw, impl=impl) if impl is not None else raw
        )

    step = jax.jit(jax.shard_map(block, mesh=mesh, in_specs=P("mc"), out_specs=P("mc"),
                                 check_vma=False))  # fmt: skip
    sharding = NamedSharding(mesh, P("mc"))
    arg = jax.ShapeDtypeStruct((len(devices) * batch, *key_dim), np.uint32, sharding=sharding)
    return step.lower(arg).compile()


def _default_memory_limit(device) -> int:
    stats = None
    try:
        stats = device.memory_stats()
    except Exception:  # backends without memory statistics (the CPU)
        stats = None
    if stats and stats.get("bytes_limit"):
        return int(stats["bytes_limit"]) // 2
    return DEFAULT_MEMORY_LIMIT


def _step_bytes(compiled, n_dev: int) -> int:
    """Bytes one device needs for a step: arguments, outputs and temporaries of its program."""
    m = compiled.memory_analysis()
    if m is None:
        return 0
    # on a multi-device CPU client the analysis may cover one device's program or all of them
    return int(m.temp_size_in_bytes + m.argument_size_in_bytes + m.output_size_in_bytes)
