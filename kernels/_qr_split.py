"""The shared-regressor fit as three executables, with the QR alone in the middle one (CPU).

The only module that uses a private JAX name (``jax._src.lax.linalg.geqrf``); without it (or on
another JAX) the fit runs as one executable, with the same result.
"""

from __future__ import annotations

from functools import lru_cache

import jax
import jax.numpy as jnp

from ._local_shared import promote, shared_post, shared_pre, shared_result

try:  # for the QR as an executable of its own (fit_split); without them: one executable
    from jax._src.lax.linalg import geqrf as _geqrf
    from jax.experimental.layout import Format as _Format
    from jax.experimental.layout import Layout as _Layout
except ImportError:  # pragma: no cover
    _geqrf = None

SPLIT_AVAILABLE = _geqrf is not None  # else local_fit runs the shared fit as one executable


def fit_split(U, Y, x, n_num, n_den, n_trans, run=None):
    """``fit_shared`` as three executables: before the QR, the QR alone, after it.

    Inside one executable the batched LAPACK QR runs on an XLA:CPU intra-op thread (after the
    fusions before it), and its batch goes through serially; as the first operation of an
    executable it runs on the client thread and the batch is split over the intra-op threads
    (about twice as fast on 2 cores; ``bench/local_models.py`` times the fit). Being first
    needs an input buffer it may overwrite (donated) in the layout LAPACK wants (column-major
    matrices): otherwise XLA copies it first, and that copy hands the QR to an intra-op thread.
    This leans on how XLA:CPU places the call, not on an API; elsewhere it is merely as fast
    as the one executable. The geqrf primitive (private, as ``jnp.linalg.qr`` has no mode that
    returns its work array) keeps the donated buffer aliased; its work array is the QR's only
    output, and ``post`` reads ``R`` from its upper triangle.
    """
    p, q, n_exp, width = Y.shape[-1], U.shape[-1], U.shape[-3], U.shape[-2]
    device = next(iter(U.devices()))
    stages = _split_stages(p, q, n_num, n_den, n_trans, n_exp, width, U.ndim, device, run)
    pre, qr, post = stages
    M, aux = pre(U, Y, x)
    a = qr(M)  # M is donated: the QR works in its buffer
    return post(a, aux)


@lru_cache(maxsize=64)
def _split_stages(p, q, n_num, n_den, n_trans, n_exp, width, ndim, device, run):
    nd = ndim - 1  # M (..., K, rows, n_cols)
    fmt = _Format(
        _Layout(major_to_minor=(*range(nd - 2), nd - 1, nd - 2)),
        jax.sharding.SingleDeviceSharding(device),
    )

    def pre(U, Y, x):
        return shared_pre(*promote(U, Y, x), n_num, n_den, n_trans, run)

    def qr(M):
        # the work array only: R is its upper triangle, read by post (a copy of R here would
        # be one more output buffer of the QR to allocate and fill)
        return _geqrf(M)[0]

    def post(a, aux):
        R = jnp.triu(a[..., : min(a.shape[-2:]), :])  # below the diagonal: the reflectors
        return shared_result(
            *shared_post(R, aux, p, q, n_num, n_den, n_trans, n_exp, width),
            q, n_num, n_den, n_trans, n_exp, width,
        )  # fmt: skip

    return (
        jax.jit(pre, out_shardings=(fmt, None)),
        jax.jit(qr, in_shardings=(fmt,), out_shardings=fmt, donate_argnums=0),
        jax.jit(post, in_shardings=(fmt, None)),
    )
