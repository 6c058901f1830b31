"""Numpy signals onto the device: without XLA's slow copy, and without racing the caller.

On the CPU, ``jax.device_put`` of a numpy array whose data is 64-byte aligned does not copy: the
device array *is* the caller's memory. The computation it feeds runs asynchronously, so a
caller who refills the array after the call returns (a Monte Carlo loop reusing one buffer)
changes a result that is still being computed: ``jh.simulate`` of an aligned batch followed by
``u[...] = 0`` returned partly zero outputs (``tests/test_host.py`` keeps that from coming back).

:func:`host_signal` therefore either aliases an aligned array and tells the caller to wait for
the result before returning, or makes a private aligned copy with numpy. The numpy copy is
also faster than XLA's: numpy backs large arrays with transparent huge pages, so the fresh
buffer costs few page faults (the figures: ``python -m bench host_signal``, in
``bench/RESULTS.md``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import DTypeLike

from ._errors import InputError

# XLA's CPU client uses a host buffer in place when its address is a multiple of this.
ALIGNMENT = 64

# Below this size a copy costs less than waiting for the result (no pipelining is lost).
_ALIAS_MIN_BYTES = 1 << 20


def aligned_empty(shape: int | tuple[int, ...], dtype: DTypeLike = np.float64) -> np.ndarray:
    """An uninitialised C-contiguous array whose data starts on a 64-byte boundary.

    Filling such an array and passing it to :func:`jaxhinf.simulate` (or any function that
    takes signals) hands it to the CPU device without a copy.

    Parameters
    ----------
    shape : int or tuple of int
        The array's shape.
    dtype : numpy dtype, optional
        Its element type (float64 by default).

    Returns
    -------
    buffer : numpy.ndarray
        Writeable, C-contiguous, uninitialised, of ``shape`` and ``dtype``; its data starts on
        a 64-byte boundary.

    See Also
    --------
    simulate : takes a filled buffer of inputs without a copy (1 MiB or more, on the CPU).
    toeplitz_matvec, toeplitz_rmatvec : the same for products with Markov parameters.

    Examples
    --------
    >>> from jaxhinf import aligned_empty
    >>> u = aligned_empty((4, 1, 1024))
    >>> u.shape, u.ctypes.data % 64, u.flags.c_contiguous
    ((4, 1, 1024), 0, True)
    """
    dtype = np.dtype(dtype)
    shape = (shape,) if isinstance(shape, int | np.integer) else tuple(shape)
    if not all(isinstance(s, int | np.integer) and s >= 0 for s in shape):
        raise InputError(f"shape must be non-negative integers, got {shape!r}")
    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    raw = np.empty(nbytes + ALIGNMENT, np.uint8)
    start = (-raw.ctypes.data) % ALIGNMENT
    return raw[start : start + nbytes].view(dtype).reshape(shape)


def _on_cpu() -> bool:
    return jax.default_backend() == "cpu"


def _aliasable(x: np.ndarray) -> bool:
    return (
        x.flags.c_contiguous
        and x.dtype.isnative
        and x.ctypes.data % ALIGNMENT == 0
        and x.nbytes >= _ALIAS_MIN_BYTES
    )


def host_signal(x) -> tuple[jax.Array, bool]:
    """``x`` as a device array, and whether it aliases the caller's memory.

    When the second value is True the caller must wait for every result computed from the
    array (``block_until_ready``) before returning, so that the caller may reuse its buffer.
    """
    if not (isinstance(x, np.ndarray) and x.dtype.kind in "fc"):
        return jnp.asarray(x), False
    if not _on_cpu():
        return jax.device_put(x), False  # a transfer: never aliases host memory
    if _aliasable(x):
        return jax.device_put(x), True
    private = aligned_empty(x.shape, x.dtype.newbyteorder("="))
    np.copyto(private, x)
    return jax.device_put(private), False
