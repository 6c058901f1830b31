"""What a Monte Carlo run returns, and the summary of it."""

from __future__ import annotations

import functools
from dataclasses import field
from typing import Any

import jax
import numpy as np

from .._result import describe, result
from . import _summary
from ._summaries import Summary

_NAMES = 8  # fields of the results named in the repr


@result(static=("n", "batch_size", "chunk_size", "n_devices", "n_processes", "n_computed",
                "n_resumed", "n_evaluated", "elapsed", "compile_time", "throughput",
                "checkpoint", "info", "labels"))  # fmt: skip
class MonteCarloResult:
    """What :func:`run` returns.

    The realizations in ``results`` and how they were computed (devices, blocks, checkpoint,
    timing); ``summary(truth=...)`` gives their statistics.

    Attributes
    ----------
    results : pytree of numpy.ndarray
        The study's pytree with a leading axis of ``n`` realizations (numpy arrays),
        realization ``i`` in row ``i``.
    n : int
        Number of realizations.
    batch_size : int
        Realizations per device per step (the compiled block).
    chunk_size : int
        Realizations per checkpointed chunk (a whole number of steps).
    n_devices, n_processes : int
        Devices and processes the run was sharded over.
    n_computed, n_resumed : int
        Realizations computed by this call; ``n_resumed`` came from the checkpoint.
    n_evaluated : int
        Realizations the compiled steps evaluated in this call, the padding of short last
        blocks included (``n_computed`` rounded up to whole steps per computed range).
    elapsed, compile_time : float
        Wall time of the call in seconds; ``compile_time`` of it went to compilation (with
        several processes also the first gather of results: compiling it and waiting for the
        slowest process to finish compiling).
    throughput : float
        Computed realizations per second, compilation excluded.
    checkpoint : str or None
        The checkpoint directory, or ``None``.
    info : dict
        The run's ``platform`` (of its devices) and ``keys`` (a fingerprint of its keys).
    labels : dict
        Names of the study's integer codes (its ``labels`` attribute), for the summary.

    See Also
    --------
    run : the function that returns it.
    summarize : the statistics of its ``results`` (also ``summary``).
    Summary : what ``summary`` returns.
    plot_histogram, plot_convergence : figures of one of its fields.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> from jaxhinf import montecarlo
    >>> def study(key):  # the sample mean of 10 standard normals
    ...     return {"mean": jnp.mean(jax.random.normal(key, (10,)))}
    >>> res = montecarlo.run(study, 64, key=jax.random.key(0), progress=False)
    >>> res.n, res.results["mean"].shape, res.n_computed, res.n_resumed, res.checkpoint
    (64, (64,), 64, 0, None)
    >>> res.batch_size * res.n_devices <= res.chunk_size, res.n_evaluated
    (True, 64)
    """

    results: Any
    n: int
    batch_size: int
    chunk_size: int
    n_devices: int
    n_processes: int
    n_computed: int
    n_resumed: int
    n_evaluated: int
    elapsed: float
    compile_time: float
    throughput: float
    checkpoint: str | None = None
    info: dict = field(default_factory=dict)
    labels: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        """One line: the fields of the results (not their values), status counts, the timing."""
        leaves = jax.tree_util.tree_flatten_with_path(self.results)[0]
        names = [jax.tree_util.keystr(path, simple=True, separator=".") for path, _ in leaves]
        shown = names[:_NAMES] + ([f"+{len(names) - _NAMES} more"] if len(names) > _NAMES else [])
        parts = [f"n={self.n}", f"fields=[{', '.join(shown)}]"]
        by_name = dict(zip(names, (leaf for _, leaf in leaves)))
        if by_name.get("status") is not None:
            parts.append(f"status={describe(by_name['status'], status=True)}")
        converged = by_name.get("converged")
        if converged is not None and np.asarray(converged).dtype.kind == "b":
            parts.append(f"converged={int(np.sum(converged))} of {np.size(converged)}")
        parts += [f"n_devices={self.n_devices}", f"throughput={self.throughput:.3g}/s",
                  f"elapsed={self.elapsed:.3g} s"]  # fmt: skip
        return f"MonteCarloResult({', '.join(parts)})"

    def summary(self, truth: float | dict | None = None, **kwargs: Any) -> Summary:
        """:func:`jaxhinf.montecarlo.summarize` of the results (keyword arguments pass on; the
        study's ``labels`` name its status codes)."""
        kwargs.setdefault("labels", self.labels)
        return _summary.summarize(self.results, truth=truth, **kwargs)


@functools.wraps(_summary.summarize)
def summarize(results: Any, *args: Any, **kwargs: Any) -> Summary:
    if isinstance(results, MonteCarloResult):
        kwargs.setdefault("labels", results.labels)
        results = results.results
    return _summary.summarize(results, *args, **kwargs)
