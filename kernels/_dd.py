"""Double-double matrix products for the operators that a simulation reuses many times.

The lifted recursion applies the same ``C A^t``, ``A^t B`` and ``A^L`` in every block, and the
Markov parameters of a long record are products of such powers. Rounded the ordinary way, their
errors are the same in every block and add up coherently: on a non-normal system with poles of
radius 0.999 the lifted response was 1e-8 off an 80-bit recursion while the plain state
recursion was 3e-11 off. Computed here in double-double arithmetic (a value is a pair
``(hi, lo)`` of arrays, about twice the significand) and rounded once, they are correct to
about the last bit, and the float64 products that apply them are as accurate as the recursion.

Products are exact by Ozaki's splitting (slices whose products and sums a GEMM forms without
rounding) and summed by Knuth's TwoSum; no step depends on how the compiler orders or fuses
a multiplication and an addition. The powers are scans with one product per step, so the
compiled program stays small whatever the block length.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


def two_sum(a, b):
    """``a + b = s + e`` exactly (Knuth)."""
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def _fast_two_sum(a, b):
    # |a| >= |b|: the renormalization of a double-double
    s = a + b
    return s, b - (s - a)


def dd(x):
    """A float array as a double-double ``(x, 0)``."""
    return x, jnp.zeros_like(x)


def _slices(X, axis: int, beta: int, count: int):
    """``X`` as ``count`` slices of at most ``beta`` significant bits each, aligned to the
    largest magnitude along ``axis`` (Ozaki's error-free splitting), stacked on a new leading
    axis. The remainder, below ``2^(-count beta)`` of that magnitude, is dropped."""
    out = []
    for _ in range(count):
        m = jnp.max(jnp.abs(X), axis=axis, keepdims=True, initial=0.0)
        e = jnp.ceil(jnp.log2(jnp.where(m > 0, m, 1.0)))
        sigma = jnp.exp2(e + (jnp.finfo(X.dtype).nmant + 1 - beta))
        hi = (X + sigma) - sigma
        out.append(hi)
        X = X - hi
    return out


def _sum_terms(P):
    """The double-double sum of the terms ``P[i]`` (Sum2 of Ogita, Rump and Oishi: a cascade of
    TwoSums, the errors aside). A chain of elementwise operations that XLA fuses into one pass;
    a pairwise tree with its concatenations was ten times slower."""
    s, c = P[0], jnp.zeros_like(P[0])
    for i in range(1, P.shape[0]):
        s, e = two_sum(s, P[i])
        c = c + e
    return _fast_two_sum(s, c)


class Sliced(NamedTuple):
    """An operand already split for :func:`matmul` (a loop-invariant factor is split once, not
    in every step): the slices stacked on a leading axis."""

    slices: jax.Array
    side: str  # "left": (count + 1, ..., m, k); "right": (count + 1, ..., k, n)


def _slice_params(k: int, dtype):
    bits = jnp.finfo(dtype).nmant + 1
    beta = (bits - max(1, (k - 1).bit_length()) - 1) // 2  # 2 beta + log2 k bits: exact sums
    count = -(-(bits + 17) // beta)  # the high parts' slices, to about 2^-70 of the row maximum
    return beta, count


def sliced(x, side: str) -> Sliced:
    """``x`` (a float array or a double-double) split as the ``side`` operand of :func:`matmul`."""
    x = _as_dd(x)
    axis = -1 if side == "left" else -2
    beta, count = _slice_params(x[0].shape[axis], x[0].dtype)
    return Sliced(jnp.stack(_slices(x[0], axis, beta, count) + _slices(x[1], axis, beta, 1)), side)


def matmul(x, y):
    """``x @ y`` of double-doubles ``(..., m, k)`` and ``(..., k, n)``; a float operand is
    taken exactly, a :class:`Sliced` one as split. About 70 significant bits relative to
    ``|x| |y|``.

    Ozaki's scheme: each operand is split into slices short enough that every product of two
    slices is an exact floating-point matrix product, whatever order or fused multiply-adds the
    BLAS uses; the exact products come from one batched GEMM and are summed in double-double.
    A compiler cannot break it by contracting operations, as it did an elementwise TwoProduct.
    """
    X = (x if isinstance(x, Sliced) else sliced(x, "left")).slices
    Y = (y if isinstance(y, Sliced) else sliced(y, "right")).slices
    count = X.shape[0] - 1  # the last slice is the low part's
    order = lambda i: min(i, count)  # noqa: E731 - the low part sits below the last high slice
    pairs = [
        (i, j) for i in range(count + 1) for j in range(count + 1) if order(i) + order(j) <= count
    ]
    batch = jnp.broadcast_shapes(X.shape[1:-2], Y.shape[1:-2])  # the pair axis leads

    def pick(S, index):
        S = S[jnp.asarray(index)]
        S = S.reshape(S.shape[:1] + (1,) * (len(batch) + 3 - S.ndim) + S.shape[1:])
        return jnp.broadcast_to(S, S.shape[:1] + batch + S.shape[-2:])

    X, Y = pick(X, [i for i, _ in pairs]), pick(Y, [j for _, j in pairs])
    return _sum_terms(jnp.matmul(X, Y))  # (pairs, ..., m, n): one batched GEMM


def rounded(x):
    """A double-double rounded to its float type."""
    return x[0] + x[1]


def _as_dd(x):
    return x if isinstance(x, tuple) else dd(x)


def _scan_products(step, init, length: int):
    """``[init, step(init), step(step(init)), ...]`` (``length`` terms) of double-doubles, by
    one scan: one compiled body, whatever ``length``."""

    def body(carry, _):
        return step(carry), carry

    last, stacked = jax.lax.scan(body, _as_dd(init), None, length=length)
    return stacked, last


def left_powers(C, A, L: int):
    """``[C A^0, ..., C A^{L-1}]`` in double-double, ``(L, p, n)``, and ``C A^L``."""
    A = sliced(A, "right")
    return _scan_products(lambda X: matmul(X, A), C, L)


def right_powers(A, B, L: int):
    """``[B, A B, ..., A^{L-1} B]`` in double-double, ``(L, n, q)``, and ``A^L B``;
    ``A`` a float array or a double-double."""
    A = sliced(A, "left")
    return _scan_products(lambda Y: matmul(A, Y), B, L)


def both_powers(C, A, B, L: int):
    """``C A^t``, ``A^t B`` and ``C A^t B`` for ``t < L`` in double-double, ``(L, p, n)``,
    ``(L, n, q)`` and ``(L, p, q)``, by one scan with one batched product per step: ``C A^t``
    and ``(A^t B)^T = B^T (A^T)^t`` are stacked, and ``B`` rides along as extra columns of ``A``
    (``C A^t [A | B] = [C A^{t+1} | C A^t B]``). Each term equals the separate product's bit for
    bit (the slices of a column or a row do not depend on its neighbours); one compiled product
    instead of two halves the compilation."""
    p, q, n = C.shape[-2], B.shape[-1], C.shape[-1]
    r = max(p, q)
    Bt = jnp.swapaxes(B, -1, -2)
    pad = lambda M: jnp.pad(M, [(0, 0)] * (M.ndim - 2) + [(0, r - M.shape[-2]), (0, 0)])  # noqa: E731
    batch = jnp.broadcast_shapes(C.shape[:-2], A.shape[:-2], B.shape[:-2])
    init = jnp.stack([jnp.broadcast_to(pad(M), batch + (r, n)) for M in (C, Bt)])
    At = jnp.swapaxes(A, -1, -2)
    wide = lambda M, E: jnp.concatenate(  # noqa: E731
        [jnp.broadcast_to(M, batch + (n, n)), jnp.broadcast_to(E, batch + (n, q))], axis=-1
    )
    ops = sliced(jnp.stack([wide(A, B), wide(At, jnp.zeros_like(B))]), "right")

    def body(X, _):
        P = matmul(X, ops)  # (2, ..., r, n + q)
        return tuple(v[..., :n] for v in P), (X, tuple(v[0, ..., :p, n:] for v in P))

    _, (stacked, h) = jax.lax.scan(body, _as_dd(init), None, length=L)  # (L, 2, ..., r, n)
    obs = tuple(v[:, 0, ..., :p, :] for v in stacked)
    reach = tuple(jnp.swapaxes(v[:, 1, ..., :q, :], -1, -2) for v in stacked)
    return obs, reach, h


def power(A, L: int):
    """``A^L`` in double-double, by binary powering in one loop over the bits of ``L``."""
    A = _as_dd(A)
    eye = dd(jnp.broadcast_to(jnp.eye(A[0].shape[-1], dtype=A[0].dtype), A[0].shape))
    if L == 0:
        return eye
    bits = jnp.asarray([(L >> i) & 1 for i in range(L.bit_length())], bool)

    def body(carry, bit):
        result, base = carry
        # result @ base and base @ base as one batched product: one compiled product, not two
        # (bit for bit the same: a GEMM of exact slice products does not depend on its batch)
        left = tuple(jnp.stack([r, b]) for r, b in zip(result, base, strict=True))
        product = matmul(left, tuple(jnp.stack([b, b]) for b in base))
        result = tuple(
            jnp.where(bit, new[0], old) for new, old in zip(product, result, strict=True)
        )
        return (result, tuple(v[1] for v in product)), None

    (result, _), _ = jax.lax.scan(body, (eye, A), bits)
    return result
