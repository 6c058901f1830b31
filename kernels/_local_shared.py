"""The shared-regressor path of the local fit: one local variable for a run of uniform windows.

On the interior of a uniform grid every window has the same ``x``, so the regressor of
Tacx & Oomen [TO (10)–(12)] shares its structure across bins: one Householder pass per bin on the
stacked data, a written-out back substitution for small ``R11``, and the covariances.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


def powers(x: jax.Array, order: int, first: int = 0) -> jax.Array:
    """``x (..., W) -> (..., W, order + 1 - first)`` with columns ``x**first .. x**order``."""
    if order < first:
        return jnp.zeros((*x.shape, 0), x.dtype)
    # repeated products, not ``x ** arange``: an array exponent makes XLA use exp(log(.))
    cols = [jnp.ones_like(x)]
    for _ in range(order):
        cols.append(cols[-1] * x)
    return jnp.stack(cols[first:], axis=-1)


def _householder_rows(V):
    """Householder QR of the real ``(W, t)`` matrix whose columns are the rows of ``V (..., t, W)``.

    Returns the reflectors ``Vh (..., t, W)`` (unit leading entry, zeros above it), ``G = T Vh``
    with the compact-WY factor ``T`` (``Q = I - Vh^T T Vh``, so ``Q^T M = M - G^T (Vh M)``) and
    the triangular factor ``R (..., t, t)`` of ``V^T = Q[:, :t] R``. Written out in ``jnp`` (``t``
    is a polynomial order, a handful of columns) with one reduction per reflector, so it
    vectorizes over the bins.
    """
    t, W = V.shape[-2], V.shape[-1]
    row = jnp.arange(W)
    A = V  # the columns j.. still to reduce
    vs, taus, r_rows = [], [], []
    for j in range(t):
        below = jnp.where(row > j, A[..., 0, :], 0.0)  # column j under the diagonal
        S = jnp.sum(below[..., None, :] * A, axis=-1)  # below . (columns j..); [0]: its norm^2
        alpha = A[..., 0, j]
        norm = jnp.sqrt(alpha * alpha + S[..., 0])
        beta = jnp.where(alpha >= 0, -norm, norm)  # no cancellation in alpha - beta
        d = alpha - beta
        tau = -d / beta
        v = below / d[..., None] + (row == j)
        # H = I - tau v v^T on the columns j+1..: v . a = (below . a) / d + a_j
        A = A[..., 1:, :]
        vA = S[..., 1:] / d[..., None] + A[..., :, j]
        A = A - (tau[..., None] * vA)[..., None] * v[..., None, :]
        zeros = jnp.zeros((*beta.shape, j), V.dtype)
        r_rows.append(jnp.concatenate([zeros, beta[..., None], A[..., :, j]], -1))
        vs.append(v)
        taus.append(tau)
    # T = [[T_, -tau_j T_ z_j], [0, tau_j]] with z_j = Vh[:j] v_j (LAPACK's dlarft)
    T = [[None] * t for _ in range(t)]
    for j in range(t):
        T[j][j] = taus[j]
        z = [jnp.sum(vs[k] * vs[j], axis=-1) for k in range(j)]
        for i in range(j):
            T[i][j] = -taus[j] * sum(T[i][k] * z[k] for k in range(i, j))
    G = jnp.stack([sum(T[i][k][..., None] * vs[k] for k in range(i, t)) for i in range(t)], -2)
    return jnp.stack(vs, axis=-2), G, jnp.stack(r_rows, axis=-2)


_WRITTEN_OUT = 12  # largest R11 of fit_shared solved by _back_substitute (compile time ~ n^2)


def _back_substitute(R, B):
    """``R^{-1} B`` for a small upper-triangular ``R (..., n, n)``, written out row by row.

    Elementwise over the batch, so XLA vectorizes it across the bins: for the benchmark's
    ``n = 10`` that is quicker than a batched LAPACK solve (microseconds per matrix).
    """
    n = R.shape[-1]
    X = [None] * n
    for i in reversed(range(n)):
        acc = B[..., i, :]
        for j in range(i + 1, n):
            acc = acc - R[..., i, j, None] * X[j]
        X[i] = acc / R[..., i, i, None]
    return jnp.stack(X, axis=-2)


def _gram_small(X):
    """``X^H X`` of a small matrix as an elementwise product and sum (no batched dot)."""
    return jnp.sum(jnp.conj(X)[..., :, :, None] * X[..., :, None, :], axis=-3)


def _shared_columns(q, p, n_num, n_den):
    """The QR columns of ``fit_shared``: blocks ``(signals, s0, s1)`` and ``(signal, power)``.

    Power-major inside a block: numerator and denominator columns (``s >= 1``), then the ``N_0``
    columns ``U_j`` (``s = 0``) and, last, the right-hand sides ``Y_l`` (the denominator columns
    are ``+Y_l x^s`` here, their coefficients negated in ``shared_post``).
    """
    offset = {"U": 0, "Y": q}
    width = {"U": q, "Y": p}
    blocks = [("U", 1, n_num + 1), ("Y", 1, n_den + 1), ("U", 0, 1), ("Y", 0, 1)]
    blocks = [b for b in blocks if b[2] > b[1]]
    cols = [
        (offset[g] + f, s) for g, s0, s1 in blocks for s in range(s0, s1) for f in range(width[g])
    ]
    return blocks, cols


def fit_shared(U, Y, x, n_num, n_den, n_trans, run=None):
    """Levy fit with the matrix denominator: every output row shares one regressor.

    The columns are ``U_j x^s`` (numerator), ``delta_e x^s`` (transient) and ``-Y_l x^s``
    (denominator), the right-hand sides ``Y_l``. The transient columns of experiment ``e`` are
    the real polynomials ``V = [x^0 .. x^{N_M}]`` on that experiment's rows only, the same for
    every experiment, so the first ``E (N_M + 1)`` steps of the Householder QR of the whole
    problem are the reflectors of ``V`` alone (one small real QR per bin), applied to every
    other column experiment by experiment. That leaves the rows of each
    experiment orthogonal to ``V``, ``E (W - N_M - 1)`` of them, and one batched complex QR of
    those rows of ``[A_rest | Y]`` (44 x 12 instead of 50 x 18 for the 2x2 benchmark: 0.4 of the
    flops). Its ``R`` holds everything else, as in the augmented QR before: ``R11 t = R12``
    (solution), ``R22^H R22`` (residual Gram matrix) and, with the columns of ``N_0`` last, the
    trailing block of ``R11^{-1}`` (their block of ``(A^H A)^{-1}``; Frisch-Waugh: eliminating
    the transient columns leaves the other blocks of the inverse as they are). The transient
    coefficients follow from the rows in ``span(V)``: ``R_V m_e = Q_V^T (y_e - A_rest t)``.

    Column scaling: the rank test uses the diagonal of ``R`` of the column-scaled problem,
    ``|R_jj| / ||a_j||`` (Householder QR is column-scaling equivariant, so the QR runs on the
    unscaled columns; ``||a_j||^2`` is the squared column norm of ``R`` plus that of the
    ``span(V)`` rows). LAPACK does the QR and, for more than ``_WRITTEN_OUT`` unknowns, the
    triangular solve after it (never two LAPACK calls side by side: that deadlocked XLA:CPU);
    the rest is written out in ``jnp``.

    Returns ``(num, trans, den)`` in ``local_fit``'s layout, the block of ``(A^H A)^{-1}`` of the
    ``N_0`` columns ``(..., K, q, q)``, the residual covariance sum ``E^T conj(E)``
    ``(..., K, p, p)`` and the full-rank flags.
    """
    M, aux = shared_pre(U, Y, x, n_num, n_den, n_trans, run)
    # materialized once: fused into every consumer, each re-read the QR's 44-row work array
    R = jax.lax.optimization_barrier(jnp.linalg.qr(M, mode="r"))
    return shared_post(R, aux, Y.shape[-1], U.shape[-1], n_num, n_den, n_trans, *U.shape[-3:-1])


def shared_pre(U, Y, x, n_num, n_den, n_trans, run=None):
    """``fit_shared`` up to the QR: its input ``(..., K, E (W - N_M - 1), n_cols)`` and what
    ``shared_post`` needs besides ``R`` (the rows in ``span(V)``, ``R_V``, its scaled diagonal).

    ``run = (a, b)``: the bins ``a .. b-1`` share the ``x`` of bin ``a`` (``local_fit``'s
    ``shared_run``); their transient basis is factored once and their projections ``c`` are one
    product instead of one per bin.
    """
    p, q, n_exp, width = Y.shape[-1], U.shape[-1], U.shape[-3], U.shape[-2]
    s_hi = max(n_num, n_den)
    nt = n_trans + 1
    K = x.shape[0]
    # segments of bins (k0, k1) and their rows of the per-window arrays below: with a run
    # (a, b), only the bins outside it and the run's first have rows of their own
    if run is None:
        sel, segments = np.arange(K), [(0, K, slice(None))]
    else:
        a, b = run
        sel = np.r_[0 : a + 1, b:K]
        segments = [(0, a, slice(0, a)), (a, b, slice(a, a + 1)), (b, K, slice(a + 1, None))]
        segments = [seg for seg in segments if seg[1] > seg[0]]

    def per_bin(v):  # rows of sel -> one row per bin (the run repeats its row)
        if run is None:
            return v
        parts = [v[rows] if k1 - k0 == v[rows].shape[0] else jnp.broadcast_to(
            v[rows], (k1 - k0, *v.shape[1:])) for k0, k1, rows in segments]  # fmt: skip
        return jnp.concatenate(parts, axis=0) if len(parts) > 1 else parts[0]

    xp = jnp.moveaxis(powers(x[sel], max(s_hi, n_trans)), -1, -2)  # (K_sel, powers, W)
    xs, xt = xp[:, : s_hi + 1], xp[:, :nt]
    blocks, _ = _shared_columns(q, p, n_num, n_den)
    sig = {"U": U, "Y": Y}
    c = {}  # c[g][segment] = (real, imag), each (..., k1 - k0, s, f, E, t)
    aux = {}
    if nt > 0:
        Vh, G, Rv = _householder_rows(xt)  # (K_sel, nt, W), (K_sel, nt, W), (K_sel, nt, nt)
        aux["Rv"] = per_bin(Rv)
        dv = jnp.abs(jnp.diagonal(Rv, axis1=-2, axis2=-1)) / jnp.sqrt(jnp.sum(xt * xt, -1))
        aux["dv"] = per_bin(dv)
        # Q^T (X_f x^s) = X_f x^s - Vh^T T^T c = X_f x^s - sum_t c_t G_t with c = Vh (X_f x^s)
        # per experiment and G = T Vh. c is one real product per signal group (real and
        # imaginary parts side by side): a product batched over the bins is the cheapest
        # reduction XLA:CPU has for it, and over a shared run a plain product is cheaper still.
        B = xs[:, :, None, :] * Vh[:, None, :, :]  # (K_sel, s, t, W)
        for g, X in sig.items():
            nf = X.shape[-1]
            Xri = jnp.concatenate([jnp.real(X), jnp.imag(X)], -1)  # (..., K, E, W, 2f)
            c[g] = []
            for k0, k1, rows in segments:
                Bs, Xs = B[rows], Xri[..., k0:k1, :, :, :]
                if Bs.shape[0] == k1 - k0:
                    cri = jnp.einsum("...kewf,kstw->...ksfet", Xs, Bs)
                else:
                    cri = jnp.einsum("...kewf,stw->...ksfet", Xs, Bs[0])
                c[g].append((cri[..., :nf, :, :], cri[..., nf:, :, :]))
        # Materialized: fused into the QR input below they were recomputed for every element.
        xs, G, c = jax.lax.optimization_barrier((xs, G, c))

    def block(g, s0, s1, r0, r1, seg):  # rows r0..r1-1 of Q^T (X_f x^s): (..., k, s, f, E, r)
        # real arithmetic on the real and imaginary parts (x, G and c's parts are real)
        k0, k1, rows = segments[seg]
        X = jnp.moveaxis(sig[g][..., k0:k1, :, r0:r1, :], -1, -3)[..., None, :, :, :]
        xr = xs[rows][:, s0:s1, None, None, r0:r1]  # one row per bin, or one for the run
        parts = []
        for k, Xp in enumerate((jnp.real(X), jnp.imag(X))):
            out = Xp * xr
            if nt > 0:  # unrolled: a reduction here would become a batched product
                cs = c[g][seg][k][..., s0:s1, :, :, :]  # (..., k, s, f, E, t)
                Gs = G[rows]
                for i in range(nt):
                    out = out - cs[..., i, None] * Gs[:, None, None, None, i, r0:r1]
            parts.append(out)
        return jax.lax.complex(*parts)

    def assemble(r0, r1):  # (..., K, n_cols, E, r1 - r0)
        pieces = []
        for seg in range(len(segments)):
            parts = [block(*bl, r0, r1, seg) for bl in blocks]
            parts = [v.reshape(*v.shape[:-4], -1, *v.shape[-2:]) for v in parts]
            pieces.append(jnp.concatenate(parts, axis=-3) if len(parts) > 1 else parts[0])
        return jnp.concatenate(pieces, axis=-4) if len(pieces) > 1 else pieces[0]

    if nt > 0:
        aux["top"] = assemble(0, nt)  # the rows in span(V): (..., K, n_cols, E, nt)
    M = assemble(nt, width)
    return jnp.swapaxes(M.reshape(*M.shape[:-2], n_exp * (width - nt)), -1, -2), aux


def shared_post(R, aux, p, q, n_num, n_den, n_trans, n_exp, width):
    """``fit_shared`` from the ``R (..., K, n_cols, n_cols)`` of the QR on."""
    dt = R.dtype
    eps = jnp.finfo(jnp.real(R).dtype).eps
    nt = n_trans + 1
    _, cols = _shared_columns(q, p, n_num, n_den)
    nr = len(cols) - p
    R11, R12, R22 = R[..., :nr, :nr], R[..., :nr, nr:], R[..., nr:, nr:]
    # squared column norms of the unscaled columns, unrolled (small reductions become batched
    # products in XLA:CPU): the rows of R, plus the rows in span(V)
    norm2 = sum(jnp.real(R11[..., i, :]) ** 2 + jnp.imag(R11[..., i, :]) ** 2 for i in range(nr))
    if nt > 0:
        top = aux["top"]
        top_r = top[..., :nr, :, :].reshape(*top.shape[:-3], nr, n_exp * nt)
        norm2 = norm2 + sum(
            jnp.real(top_r[..., i]) ** 2 + jnp.imag(top_r[..., i]) ** 2 for i in range(n_exp * nt)
        )
    scale = jnp.sqrt(norm2)
    diag = jnp.abs(jnp.diagonal(R11, axis1=-2, axis2=-1)) / jnp.where(scale > 0, scale, 1.0)
    lo, hi = jnp.min(diag, axis=-1), jnp.max(diag, axis=-1)
    if nt > 0:
        dv = aux["dv"]
        lo, hi = jnp.minimum(lo, jnp.min(dv, axis=-1)), jnp.maximum(hi, jnp.max(dv, axis=-1))
    n_row = nr + n_exp * nt
    full_rank = lo > 1e3 * eps * max(n_exp * width, n_row) * hi
    # R11 t = R12, written out for a few unknowns (quicker than a batched LAPACK solve), else
    # one LAPACK call, after the QR. Rb^{-1}: the trailing q x q block of R11^{-1}.
    if nr <= _WRITTEN_OUT:
        t = _back_substitute(R11, R12)  # (..., K, nr, p)
    else:
        t = jax.scipy.linalg.solve_triangular(R11, R12)
    Rb = R11[..., nr - q :, nr - q :]
    Rb_inv = _back_substitute(Rb, jnp.broadcast_to(jnp.eye(q, dtype=dt), Rb.shape))
    g0 = _gram_small(jnp.conj(jnp.swapaxes(Rb_inv, -1, -2)))  # Rb^-1 Rb^-H
    gram_resid = jnp.swapaxes(_gram_small(R22), -1, -2)  # (E^H E)^T = E^T conj(E)
    if nt > 0:
        # R_V m_e = Q_V^T (y_e - A_rest,e t), one (..., K, E, p) slice per power
        Rv = aux["Rv"].astype(dt)
        rhs = [
            jnp.swapaxes(top[..., nr:, :, i], -1, -2)
            - jnp.sum(top[..., :nr, :, i, None] * t[..., :, None, :], axis=-3)
            for i in range(nt)
        ]
        m = [None] * nt
        for i in reversed(range(nt)):
            acc = rhs[i]
            for j in range(i + 1, nt):
                acc = acc - Rv[:, i, j, None, None] * m[j]
            m[i] = acc / Rv[:, i, i, None, None]
        trans = jnp.stack(m, axis=-3)  # (..., K, n_trans + 1, E, p)
    else:
        trans = jnp.zeros((*t.shape[:-2], 0, n_exp, p), dt)
    # the coefficients in local_fit's layout, straight from the rows of t
    pos = {col: i for i, col in enumerate(cols)}
    num = jnp.stack(
        [jnp.stack([t[..., pos[(j, s)], :] for j in range(q)], -1) for s in range(n_num + 1)], -3
    )  # (..., K, n_num + 1, p, q)
    eye = jnp.broadcast_to(jnp.eye(p, dtype=dt), (*t.shape[:-2], 1, p, p))
    den = [
        -jnp.stack([t[..., pos[(q + i, s)], :] for i in range(p)], -1) for s in range(1, n_den + 1)
    ]
    den = jnp.concatenate([eye, jnp.stack(den, -3)], -3) if n_den else eye
    return (num, trans, den), g0, gram_resid, full_rank


def promote(U, Y, x):
    U = U.astype(jnp.result_type(U.dtype, Y.dtype, jnp.complex64))
    return U, Y.astype(U.dtype), x.astype(jnp.real(U).dtype)


class LocalFit(NamedTuple):
    """What :func:`local_fit` returns (arrays only: a pytree through ``jit`` and ``vmap``).

    The coefficients of the local models [TO (8)–(12)] at every bin and their covariances:
    ``num (..., K, n_num+1, p, q)`` (``N_s``), ``den (..., K, n_den+1, p, p)`` (``D_s``,
    ``D_0 = I``), ``trans (..., K, n_trans+1, E, p)`` (``M_s`` per experiment), ``noise_cov
    (..., K, p, p)``, ``frf_cov (..., K, p q, p q)`` (row-major ``vec`` of ``N_0``) and
    ``full_rank (..., K)``.

    See Also
    --------
    local_fit : the fit that returns it.
    local_frf : evaluates ``num`` and ``den`` in the window.
    jaxhinf.LocalModels : the user-facing models built from it by :func:`jaxhinf.lrm`.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> from jaxhinf.kernels import LocalFit, local_fit
    >>> x = jnp.tile(jnp.linspace(-1.0, 1.0, 7), (5, 1))
    >>> U = jax.random.normal(jax.random.key(0), (5, 1, 7, 1)) + 0j
    >>> fit = local_fit(U, 3 * U, x, n_num=1, n_den=0, n_trans=0)
    >>> isinstance(fit, LocalFit), fit.num.shape, fit.noise_cov.shape
    (True, (5, 2, 1, 1), (5, 1, 1))
    """

    num: jax.Array  # (..., K, n_num+1, p, q)
    den: jax.Array  # (..., K, n_den+1, p, p)
    trans: jax.Array  # (..., K, n_trans+1, E, p)
    noise_cov: jax.Array  # (..., K, p, p)
    frf_cov: jax.Array  # (..., K, p q, p q), row-major vec
    full_rank: jax.Array  # (..., K)


def shared_result(coeffs, g0, gram_resid, full_rank, q, n_num, n_den, n_trans, n_exp, width):
    """``local_fit``'s result from ``fit_shared``'s pieces."""
    num, trans, den = coeffs
    p = den.shape[-1]
    n_row = q * (n_num + 1) + n_exp * (n_trans + 1) + p * n_den
    noise_cov = gram_resid / (n_exp * width - n_row)
    return LocalFit(num, den, trans, noise_cov, kron_last(noise_cov, g0), full_rank)


def kron_last(a, b):
    """Batched Kronecker product over the last two axes."""
    out = a[..., :, None, :, None] * b[..., None, :, None, :]
    return out.reshape(*out.shape[:-4], a.shape[-2] * b.shape[-2], a.shape[-1] * b.shape[-1])
