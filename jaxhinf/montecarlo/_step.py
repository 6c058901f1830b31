"""The compiled step of a Monte Carlo study: ``vmap(study)`` over a block of keys per device,
sharded over a 1-d mesh, and the block size that fits a device's memory."""

from __future__ import annotations

import functools
import hashlib
import json
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from .._checks import check_positive_int

DEFAULT_MEMORY_LIMIT = 1 << 30  # bytes per device and block on the CPU
MAX_BATCH = 1024


def prev_pow2(n: int) -> int:
    """The largest power of two ``<= n`` (``n >= 1``)."""
    return 1 << (n.bit_length() - 1)


def choose_batch(n, batch_size, checkpoint, resume, memory_limit, devices, compile_step):
    """``(batch, compiled step or None)``: the block size, with its step if compiling it
    was how the size was chosen.

    A given ``batch_size`` wins; else a checkpoint's (a resume must do the same arithmetic);
    else the largest power of two ``<= min(MAX_BATCH, n)`` whose step needs at most
    ``memory_limit`` bytes per device (compiled to measure it).
    """
    if batch_size is not None:
        return check_positive_int("batch_size", batch_size), None
    if checkpoint is not None and resume:
        man = Path(checkpoint) / "manifest.json"
        if man.exists():
            try:
                return int(json.loads(man.read_text())["batch_size"]), None
            except (ValueError, KeyError, TypeError, OSError):
                pass  # the checkpoint's own check refuses it with a clear message
    limit = memory_limit if memory_limit is not None else default_memory_limit(devices[0])
    b = min(MAX_BATCH, prev_pow2(n))
    while True:
        compiled = compile_step(b)
        if b == 1 or step_bytes(compiled, len(devices)) <= limit:
            return b, compiled
        b //= 2


@functools.lru_cache(maxsize=32)
def study_fingerprint(study, impl, key_dim) -> str:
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


def result_shapes(study, impl, key_dim):
    """``study``'s output structure, from one abstract evaluation (cached: tracing a jaxhinf
    estimator takes a good fraction of a second)."""

    def one(raw):
        return study(jax.random.wrap_key_data(raw, impl=impl) if impl is not None else raw)

    return jax.eval_shape(one, jax.ShapeDtypeStruct(key_dim, np.uint32))


@functools.lru_cache(maxsize=32)
def compiled_step(study, devices, impl, key_dim, batch):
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


def default_memory_limit(device) -> int:
    stats = None
    try:
        stats = device.memory_stats()
    except Exception:  # backends without memory statistics (the CPU)
        stats = None
    if stats and stats.get("bytes_limit"):
        return int(stats["bytes_limit"]) // 2
    return DEFAULT_MEMORY_LIMIT


def step_bytes(compiled, n_dev: int) -> int:
    """Bytes one device needs for a step: arguments, outputs and temporaries of its program."""
    m = compiled.memory_analysis()
    if m is None:
        return 0
    # on a multi-device CPU client the analysis may cover one device's program or all of them
    return int(m.temp_size_in_bytes + m.argument_size_in_bytes + m.output_size_in_bytes)
