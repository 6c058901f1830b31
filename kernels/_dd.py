"""Double-double matrix products for the operators that a simulation reuses many times.

The lifted recursion applies the same ``C A^t``, ``A^t B`` and ``A^L`` in every block, and the
Markov parameters of a long record are products of such powers. Rounded the ordinary way, their
errors are the same in every block and add up coherently: on a non-normal system with poles of
radius 0.999 the lifted response was 1e-8 off an 80-bit recursion while the plain state
recursion was 3e-11 off. Computed here in double-double arithmetic (a value is ``hi + lo``,
about twice the significand) and rounded once, they are correct to the last bit, and the
float64 products that apply them are as accurate as the recursion.

The error-free transformations are Knuth's TwoSum and Dekker's TwoProduct with Veltkamp's
split (no fused multiply-add needed). A double-double is a pair ``(hi, lo)`` of arrays.
"""

from __future__ import annotations

import jax.numpy as jnp


def _splitter(dtype) -> float:
    # 2^ceil(t/2) + 1 for a t-bit significand: float64 53 -> 2^27 + 1, float32 24 -> 2^12 + 1
    return float(2 ** ((jnp.finfo(dtype).nmant + 2) // 2) + 1)


def two_sum(a, b):
    """``a + b = s + e`` exactly (Knuth)."""
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def _fast_two_sum(a, b):
    # |a| >= |b|: the renormalization of a double-double
    s = a + b
    return s, b - (s - a)


def _split(a):
    c = _splitter(a.dtype) * a
    hi = c - (c - a)
    return hi, a - hi


def two_prod(a, b):
    """``a b = p + e`` exactly (Dekker, with Veltkamp's split)."""
    p = a * b
    ah, al = _split(a)
    bh, bl = _split(b)
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


def dd(x):
    """A float array as a double-double ``(x, 0)``."""
    return x, jnp.zeros_like(x)


def add(x, y):
    """The sum of two double-doubles."""
    s, e = two_sum(x[0], y[0])
    return _fast_two_sum(s, e + (x[1] + y[1]))


def _slices(X, axis: int, beta: int, n: int):
    """``X`` as ``n`` slices of at most ``beta`` bits each, aligned to the largest magnitude
    along ``axis`` (Ozaki's error-free splitting), and the remainder."""
    out = []
    for _ in range(n):
        m = jnp.max(jnp.abs(X), axis=axis, keepdims=True)
        e = jnp.ceil(jnp.log2(jnp.where(m > 0, m, 1.0)))
        sigma = jnp.exp2(e + (jnp.finfo(X.dtype).nmant + 1 - beta))
        hi = (X + sigma) - sigma
        out.append(hi)
        X = X - hi
    return out, X


def matmul(x, y):
    """``x @ y`` of double-doubles ``(..., m, k)`` and ``(..., k, n)`` (batch dimensions lead).

    Ozaki's scheme: both operands are split into slices short enough that every product of
    two slices is an exact floating-point matrix product (a BLAS call), and the exact partial
    products are summed in double-double. The result carries about 70 significant bits
    relative to ``|x| |y|`` whatever the cancellation.
    """
    k = x[0].shape[-1]
    if k == 0:  # an empty sum
        shape = jnp.broadcast_shapes(x[0].shape[:-1], y[0].shape[:-2] + (1,)) + y[0].shape[-1:]
        return dd(jnp.zeros(shape, jnp.result_type(x[0], y[0])))
    bits = jnp.finfo(x[0].dtype).nmant + 1
    beta = (bits - max(1, (k - 1).bit_length()) - 1) // 2  # 2 beta + log2 k bits: exact sums
    n_hi = -(-bits // beta)
    xs, _ = _slices(x[0], -1, beta, n_hi)
    ys, _ = _slices(y[0], -2, beta, n_hi)
    xs += _slices(x[1], -1, beta, 1)[0]
    ys += _slices(y[1], -2, beta, 1)[0]
    terms = sorted(
        ((i + j, a, b) for i, a in enumerate(xs) for j, b in enumerate(ys)),
        key=lambda term: -term[0],
    )  # smallest first
    acc = None
    for _, a, b in terms:
        p = jnp.matmul(a, b)
        acc = dd(p) if acc is None else add(acc, dd(p))
    return acc


def rounded(x):
    """A double-double rounded to its float type."""
    return x[0] + x[1]


def _as_dd(x):
    return x if isinstance(x, tuple) else dd(x)


def _concat(x, y):
    return tuple(jnp.concatenate([a, b], axis=0) for a, b in zip(x, y, strict=True))


def power(A, L: int):
    """``A^L`` in double-double (binary powering; ``A`` a float array or a double-double)."""
    base = _as_dd(A)
    result = None
    while True:
        if L & 1:
            result = base if result is None else matmul(result, base)
        L >>= 1
        if not L:
            return (
                result
                if result is not None
                else dd(jnp.eye(base[0].shape[-1], dtype=base[0].dtype))
            )
        base = matmul(base, base)


def left_powers(C, A, L: int):
    """``[C A^0, ..., C A^{L-1}]`` in double-double, ``(L, p, n)``.

    By doubling (``[X, X A^m]`` with ``A^m`` squared each time): ``log2 L`` batched products,
    not ``L`` sequential ones.
    """
    X = tuple(v[None] for v in _as_dd(C))
    P = _as_dd(A)
    while X[0].shape[0] < L:
        X = _concat(X, matmul(X, tuple(v[None] for v in P)))
        P = matmul(P, P)
    return tuple(v[:L] for v in X)


def right_powers(A, B, L: int):
    """``[B, A B, ..., A^{L-1} B]`` in double-double, ``(L, n, q)`` (by doubling, as
    :func:`left_powers`)."""
    Y = tuple(v[None] for v in _as_dd(B))
    P = _as_dd(A)
    while Y[0].shape[0] < L:
        Y = _concat(Y, matmul(tuple(v[None] for v in P), Y))
        P = matmul(P, P)
    return tuple(v[:L] for v in Y)
