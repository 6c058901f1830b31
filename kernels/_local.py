"""Local polynomial / rational frequency-response models, fitted at every bin at once.

Tacx & Oomen, Sec. IV, (7)-(12): around bin ``k`` the data of the window ``r = -N_W..N_W`` obey

    D_k(x) Y(k+r) = N_k(x) U(k+r) + M_k(x) + D_k(x) V(k+r),     D_k(0) = I,

in a local frequency variable ``x`` (zero at bin ``k``, scaled to ``|x| <= 1`` over the window).
Every bin is one small complex least-squares problem; here all of them are one batched QR
(or SVD), never a Python loop over bins and never the normal equations.

Layout of the per-window data: ``U (..., K, E, W, q)`` and ``Y (..., K, E, W, p)`` for ``K``
bins, ``E`` experiments and ``W = 2 N_W + 1`` window points; ``x (K, W)`` real.
"""

from __future__ import annotations

from functools import lru_cache, partial

import jax
import jax.numpy as jnp
import numpy as np

try:  # for the QR as an executable of its own (_fit_split); without them: one executable
    from jax._src.lax.linalg import geqrf as _geqrf
    from jax.experimental.layout import Format as _Format
    from jax.experimental.layout import Layout as _Layout
except ImportError:  # pragma: no cover
    _geqrf = None


def window_starts(n_lines: int, n_window: int, at: np.ndarray) -> np.ndarray:
    """First line of the window of every bin in ``at``, shifted inwards at the band edges."""
    width = 2 * n_window + 1
    return np.clip(np.asarray(at) - n_window, 0, n_lines - width)


def shared_window_run(
    frequency: np.ndarray, index: np.ndarray, at: np.ndarray, tol: float, min_length: int = 64
) -> tuple | None:
    """The longest run of consecutive windows that share one local variable, or ``None``.

    ``index (K, W)``: the lines of the window of each bin ``at (K,)`` on the grid ``frequency``.
    A window shares the middle window's variable when its line gaps all equal the middle
    window's first gap to ``tol`` and its bin sits at the same place in it: the interior of a
    uniform stretch of the grid (a multisine's DFT lines). Given as ``local_fit``'s
    ``shared_run``, the run is fitted with one variable. O(K) on the host: the gaps are
    compared through a running count, not window by window. Returns ``(start, stop)`` when
    the run has at least ``min_length`` windows.
    """
    w, index, at = np.asarray(frequency, float), np.asarray(index), np.asarray(at)
    K, width = index.shape
    if K < min_length or width < 2:
        return None
    gaps = np.diff(w)
    mid = K // 2
    ok = np.abs(gaps - gaps[index[mid, 0]]) <= tol
    n_bad = np.concatenate([[0], np.cumsum(~ok)])  # gaps not like the reference, up to a line
    first = index[:, 0]
    same = (n_bad[first + width - 1] == n_bad[first]) & (at - first == at[mid] - first[mid])
    # run boundaries: +1 where a run of `same` starts, -1 after it ends
    edges = np.flatnonzero(np.diff(np.concatenate([[0], same.astype(np.int8), [0]])))
    if edges.size == 0:
        return None
    starts, stops = edges[::2], edges[1::2]
    longest = int(np.argmax(stops - starts))
    if stops[longest] - starts[longest] < min_length:
        return None
    return int(starts[longest]), int(stops[longest])


def gather_windows(X: jax.Array, index: np.ndarray) -> jax.Array:
    """``X (..., E, c, L)`` -> ``(..., K, E, W, c)`` with ``index (K, W)`` lines per window."""
    return _gather_windows(jnp.asarray(X), jnp.asarray(index))


@jax.jit
def _gather_windows(X, index):
    # one jitted gather of whole lines (E x c values each), not of single values
    Xw = jnp.take(jnp.moveaxis(X, -1, -3), index, axis=-3)  # (..., K, W, E, c)
    return jnp.swapaxes(Xw, -3, -2)


@jax.jit
def window_excitation(Uw: jax.Array) -> jax.Array:
    """How well each window excites the inputs, relative to the best-excited window.

    ``Uw (..., K, E, W, q)`` (from :func:`gather_windows`) -> ``(..., K)``: the smallest
    singular value of the window's ``(E W, q)`` input matrix over the largest singular value of
    any window's. A window with input at rounding level only (an unexcited band) gives about
    1e-16 even where the column-scaled regression has full rank (scaling blows its columns up).
    """
    M = Uw.reshape(*Uw.shape[:-3], -1, Uw.shape[-1])
    if M.shape[-1] == 1:
        s = jnp.sqrt(jnp.sum(jnp.abs(M[..., 0]) ** 2, axis=-1))[..., None]
    else:
        s = jnp.linalg.svd(M, compute_uv=False)
    top = jnp.max(s[..., 0], axis=-1, keepdims=True)
    return s[..., -1] / jnp.where(top > 0, top, 1.0)


def _powers(x: jax.Array, order: int, first: int = 0) -> jax.Array:
    """``x (..., W) -> (..., W, order + 1 - first)`` with columns ``x**first .. x**order``."""
    if order < first:
        return jnp.zeros((*x.shape, 0), x.dtype)
    # repeated products, not ``x ** arange``: an array exponent makes XLA use exp(log(.))
    cols = [jnp.ones_like(x)]
    for _ in range(order):
        cols.append(cols[-1] * x)
    return jnp.stack(cols[first:], axis=-1)


def _regressor(U, Y, x, n_num, n_den, n_trans, matrix_den):
    """Rows ``(E, W)`` of the linearized (Levy) equation shared by every output row.

    Columns: numerator ``U_j x^s`` (j major), transient ``delta_e x^s`` (e major) and, for the
    matrix denominator, ``-Y_l x^s`` for ``s >= 1`` (l major).
    """
    n_exp = U.shape[-3]
    xe = jnp.broadcast_to(x[:, None, :], (*x.shape[:1], n_exp, x.shape[-1]))  # (K, E, W)
    xe = jnp.broadcast_to(xe, (*U.shape[:-1],))  # (..., K, E, W)
    pn = _powers(xe, n_num).astype(U.dtype)  # (..., K, E, W, n_num + 1)
    num = (U[..., :, None] * pn[..., None, :]).reshape(*U.shape[:-1], -1)
    pt = _powers(xe, n_trans).astype(U.dtype)
    eye = jnp.eye(n_exp, dtype=U.dtype)[:, None, :, None]  # (E, 1, E, 1)
    trans = (eye * pt[..., None, :]).reshape(*U.shape[:-1], -1)
    cols = [num, trans]
    if matrix_den and n_den > 0:
        pd = _powers(xe, n_den, first=1).astype(Y.dtype)
        cols.append(-(Y[..., :, None] * pd[..., None, :]).reshape(*Y.shape[:-1], -1))
    A = jnp.concatenate(cols, axis=-1)
    return A.reshape(*A.shape[:-3], -1, A.shape[-1])  # rows (E, W) flattened


def lstsq(A, b, solver="qr"):
    """Column-scaled least squares ``min ||A t - b||`` per batch, with ``(A^H A)^{-1}``.

    ``A (..., m, n)``, ``b (..., m, k)``; ``solver`` is ``"qr"`` (Householder QR of the
    column-scaled ``A``) or ``"svd"`` (minimum-norm). Returns the solution ``(..., n, k)``, the
    inverse Gram matrix ``(A^H A)^{-1}`` (for covariances) and whether the scaled problem had
    full column rank.
    """
    scale = jnp.sqrt(jnp.sum(jnp.abs(A) ** 2, axis=-2))
    scale = jnp.where(scale > 0, scale, 1.0)
    As = A / scale[..., None, :]
    n = A.shape[-1]
    eps = jnp.finfo(jnp.real(A).dtype).eps
    if solver == "qr":
        Q, R = jnp.linalg.qr(As, mode="reduced")
        diag = jnp.abs(jnp.diagonal(R, axis1=-2, axis2=-1))
        full_rank = jnp.min(diag, axis=-1) > 1e3 * eps * max(A.shape[-2], n) * jnp.max(
            diag, axis=-1
        )
        # One triangular solve for the solution and R^{-1} together. (Two independent solves
        # next to a matrix product deadlocked XLA:CPU's concurrent scheduler on 2 cores.)
        rhs = jnp.concatenate(
            [
                jnp.conj(jnp.swapaxes(Q, -1, -2)) @ b,
                jnp.broadcast_to(jnp.eye(n, dtype=A.dtype), R.shape),
            ],
            axis=-1,
        )
        X = jax.scipy.linalg.solve_triangular(R, rhs)
        t, Rinv = X[..., : b.shape[-1]], X[..., b.shape[-1] :]
        gram_inv = Rinv @ jnp.conj(jnp.swapaxes(Rinv, -1, -2))
    else:  # "svd": minimum-norm solution, robust when a window does not excite every column
        W, s, Vh = jnp.linalg.svd(As, full_matrices=False)
        cutoff = 1e3 * eps * max(A.shape[-2], n) * s[..., :1]
        keep = s > cutoff
        full_rank = jnp.all(keep, axis=-1)
        s_inv = jnp.where(keep, 1.0 / jnp.where(keep, s, 1.0), 0.0)
        V = jnp.conj(jnp.swapaxes(Vh, -1, -2))
        t = V @ (s_inv[..., :, None] * (jnp.conj(jnp.swapaxes(W, -1, -2)) @ b))
        gram_inv = (V * s_inv[..., None, :] ** 2) @ Vh
    t = t / scale[..., :, None]
    gram_inv = gram_inv / (scale[..., :, None] * scale[..., None, :])
    return t, gram_inv, full_rank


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


_WRITTEN_OUT = 12  # largest R11 of _fit_shared solved by _back_substitute (compile time ~ n^2)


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
    """The QR columns of ``_fit_shared``: blocks ``(signals, s0, s1)`` and ``(signal, power)``.

    Power-major inside a block: numerator and denominator columns (``s >= 1``), then the ``N_0``
    columns ``U_j`` (``s = 0``) and, last, the right-hand sides ``Y_l`` (the denominator columns
    are ``+Y_l x^s`` here, their coefficients negated in ``_shared_post``).
    """
    offset = {"U": 0, "Y": q}
    width = {"U": q, "Y": p}
    blocks = [("U", 1, n_num + 1), ("Y", 1, n_den + 1), ("U", 0, 1), ("Y", 0, 1)]
    blocks = [b for b in blocks if b[2] > b[1]]
    cols = [
        (offset[g] + f, s) for g, s0, s1 in blocks for s in range(s0, s1) for f in range(width[g])
    ]
    return blocks, cols


def _fit_shared(U, Y, x, n_num, n_den, n_trans, run=None):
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
    M, aux = _shared_pre(U, Y, x, n_num, n_den, n_trans, run)
    # materialized once: fused into every consumer, each re-read the QR's 44-row work array
    R = jax.lax.optimization_barrier(jnp.linalg.qr(M, mode="r"))
    return _shared_post(R, aux, Y.shape[-1], U.shape[-1], n_num, n_den, n_trans, *U.shape[-3:-1])


def _shared_pre(U, Y, x, n_num, n_den, n_trans, run=None):
    """``_fit_shared`` up to the QR: its input ``(..., K, E (W - N_M - 1), n_cols)`` and what
    ``_shared_post`` needs besides ``R`` (the rows in ``span(V)``, ``R_V``, its scaled diagonal).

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

    xp = jnp.moveaxis(_powers(x[sel], max(s_hi, n_trans)), -1, -2)  # (K_sel, powers, W)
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


def _shared_post(R, aux, p, q, n_num, n_den, n_trans, n_exp, width):
    """``_fit_shared`` from the ``R (..., K, n_cols, n_cols)`` of the QR on."""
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


def _den_matrix(den, x):
    """``D(x) = sum_s D_s x^s`` with ``den (..., K, n_den + 1, p, p)`` and ``x (K, W)``."""
    px = _powers(x, den.shape[-3] - 1).astype(den.dtype)  # (..., K, W, n_den + 1)
    return jnp.einsum("...kws,...ksil->...kwil", px, den)


def _big_system(U, Y, x, weight, n_num, n_den, n_trans, matrix_den):
    """The weighted equation ``W(x) (D(x) Y - N(x) U - M(x))`` with every output row coupled.

    ``weight (..., K, W, p, p)``; rows are ``(E, W, i)``, columns ``(l, c)`` for the per-row
    parameters ``c`` of output ``l`` then, for the scalar denominator, its ``n_den`` coefficients.
    """
    p = Y.shape[-1]
    base = _regressor(U, Y, x, n_num, n_den, n_trans, matrix_den)  # (..., K, E*W, n_row)
    n_exp, width = U.shape[-3], U.shape[-2]
    base = base.reshape(*base.shape[:-2], n_exp, width, base.shape[-1])
    # A[(e,w,i), (l,c)] = W_il(w) base_c(e,w); b[(e,w,i)] = sum_l W_il(w) Y_l(e,w)
    A = jnp.einsum("...kwil,...kewc->...kewilc", weight, base)
    A = A.reshape(*A.shape[:-5], n_exp * width * p, p * base.shape[-1])
    b = jnp.einsum("...kwil,...kewl->...kewi", weight, Y)
    b = b.reshape(*b.shape[:-3], n_exp * width * p, 1)
    if not matrix_den and n_den > 0:
        pd = _powers(x, n_den, first=1).astype(Y.dtype)  # (K, W, n_den)
        z = -Y[..., None] * pd[:, None, :, None, :]  # (..., K, E, W, p, n_den)
        z = jnp.einsum("...kwil,...kewls->...kewis", weight, z)
        A = jnp.concatenate([A, z.reshape(*z.shape[:-4], n_exp * width * p, n_den)], axis=-1)
    return A, b


def _unpack_row_params(theta, p, q, n_exp, n_num, n_den, n_trans, matrix_den):
    """Per-row parameters ``theta (..., K, n_row, p)`` -> numerator, transient, denominator."""
    nn, nt = q * (n_num + 1), n_exp * (n_trans + 1)
    num = theta[..., :nn, :].reshape(*theta.shape[:-2], q, n_num + 1, p)
    num = jnp.moveaxis(num, (-3, -2, -1), (-1, -3, -2))  # (..., K, n_num+1, p, q)
    trans = theta[..., nn : nn + nt, :].reshape(*theta.shape[:-2], n_exp, n_trans + 1, p)
    trans = jnp.swapaxes(trans, -3, -2)  # (..., K, n_trans+1, E, p)
    eye = jnp.eye(p, dtype=theta.dtype)
    if matrix_den and n_den > 0:
        d = theta[..., nn + nt :, :].reshape(*theta.shape[:-2], p, n_den, p)  # (l, s, i)
        d = jnp.moveaxis(d, (-3, -2, -1), (-1, -3, -2))  # (..., K, n_den, i, l)
        den = jnp.concatenate([jnp.broadcast_to(eye, (*d.shape[:-3], 1, p, p)), d], axis=-3)
    else:
        den = jnp.broadcast_to(eye, (*theta.shape[:-2], 1, p, p))
    return num, trans, den


def local_fit(
    U: jax.Array,
    Y: jax.Array,
    x: jax.Array,
    *,
    n_num: int,
    n_den: int,
    n_trans: int,
    denominator: str = "matrix",
    sk_iterations: int = 0,
    solver: str = "qr",
    shared_run: tuple | None = None,
) -> dict:
    """Fit a local model at every bin (Tacx & Oomen (8)-(12); polynomial when ``n_den = 0``).

    Parameters
    ----------
    U, Y : complex arrays ``(..., K, E, W, q)`` and ``(..., K, E, W, p)``, windowed DFT data.
    x : real ``(K, W)``, the scaled local frequency variable of each window (0 at the bin).
    n_num, n_den, n_trans : orders of ``N``, ``D`` and ``M`` in (10)-(12).
    denominator : ``"matrix"`` (``D`` is ``p x p``, as in (10)) or ``"scalar"`` (common ``d I``).
    sk_iterations : Sanathanan-Koerner re-weightings after the linearized (Levy) solution.
    solver : ``"qr"`` or ``"svd"``.
    shared_run : ``(a, b)`` or ``None``: the bins ``a .. b-1`` have the same ``x`` (to rounding,
        see ``shared_window_run``) and are fitted with the ``x`` of bin ``a``, which makes the
        shared-regressor QR fit quicker. Ignored by the other fits.

    Returns
    -------
    dict with ``num (..., K, n_num+1, p, q)``, ``den (..., K, n_den+1, p, p)``, ``trans
    (..., K, n_trans+1, E, p)``, ``noise_cov (..., K, p, p)``, ``frf_cov (..., K, p q, p q)``
    (row-major ``vec``), ``full_rank (..., K)``.

    Traced (under ``jit`` or ``vmap``) it is one jitted function. Called with arrays on the
    CPU, the shared-regressor QR fit (matrix denominator, no Sanathanan-Koerner step, ``"qr"``)
    runs as three jitted stages instead, the batched QR as the first operation of its own
    (``_fit_split``); the results are the same.
    """
    opts = dict(n_num=n_num, n_den=n_den, n_trans=n_trans)
    opts.update(denominator=denominator, sk_iterations=sk_iterations, solver=solver)
    shared = (denominator == "matrix" or n_den == 0) and sk_iterations == 0 and solver == "qr"
    run = None
    if shared and shared_run is not None:
        a, b = (int(v) for v in shared_run)
        if not 0 <= a < b <= x.shape[0]:
            raise ValueError(
                f"shared_run must be (a, b) with 0 <= a < b <= {x.shape[0]}, got {shared_run!r}"
            )
        run = (a, b) if b - a > 1 else None
    if shared and _geqrf is not None:
        arrays = [a for a in (U, Y, x) if isinstance(a, jax.Array)]
        if (
            len(arrays) == 3
            and not any(isinstance(a, jax.core.Tracer) for a in arrays)
            and all(len(a.devices()) == 1 and a.devices() == U.devices() for a in arrays)
            and next(iter(U.devices())).platform == "cpu"
        ):
            return _fit_split(U, Y, x, n_num, n_den, n_trans, run)
    return _local_fit(U, Y, x, **opts, run=run)


def _promote(U, Y, x):
    U = U.astype(jnp.result_type(U.dtype, Y.dtype, jnp.complex64))
    return U, Y.astype(U.dtype), x.astype(jnp.real(U).dtype)


def _fit_split(U, Y, x, n_num, n_den, n_trans, run=None):
    """``_fit_shared`` as three executables: before the QR, the QR alone, after it.

    Inside one executable the batched LAPACK QR runs on an XLA:CPU intra-op thread (after the
    fusions before it), and its batch goes through serially; as the first operation of an
    executable it runs on the client thread and the batch is split over the intra-op threads
    (10 000 44 x 12 QRs on 2 cores: 100-110 ms inside the whole fit, 55 ms alone). Being first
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
        return _shared_pre(*_promote(U, Y, x), n_num, n_den, n_trans, run)

    def qr(M):
        # the work array only: R is its upper triangle, read by post (a copy of R here would
        # be one more output buffer of the QR to allocate and fill)
        return _geqrf(M)[0]

    def post(a, aux):
        R = jnp.triu(a[..., : min(a.shape[-2:]), :])  # below the diagonal: the reflectors
        return _shared_result(
            *_shared_post(R, aux, p, q, n_num, n_den, n_trans, n_exp, width),
            q, n_num, n_den, n_trans, n_exp, width,
        )  # fmt: skip

    return (
        jax.jit(pre, out_shardings=(fmt, None)),
        jax.jit(qr, in_shardings=(fmt,), out_shardings=fmt, donate_argnums=0),
        jax.jit(post, in_shardings=(fmt, None)),
    )


def _shared_result(coeffs, g0, gram_resid, full_rank, q, n_num, n_den, n_trans, n_exp, width):
    """``local_fit``'s dict from ``_fit_shared``'s pieces."""
    num, trans, den = coeffs
    p = den.shape[-1]
    n_row = q * (n_num + 1) + n_exp * (n_trans + 1) + p * n_den
    noise_cov = gram_resid / (n_exp * width - n_row)
    return dict(
        num=num, den=den, trans=trans, noise_cov=noise_cov, frf_cov=_kron_last(noise_cov, g0),
        full_rank=full_rank,
    )  # fmt: skip


@partial(
    jax.jit,
    static_argnames=("n_num", "n_den", "n_trans", "denominator", "sk_iterations", "solver", "run"),
)
def _local_fit(
    U: jax.Array,
    Y: jax.Array,
    x: jax.Array,
    *,
    n_num: int,
    n_den: int,
    n_trans: int,
    denominator: str = "matrix",
    sk_iterations: int = 0,
    solver: str = "qr",
    run: tuple | None = None,
) -> dict:
    """``local_fit`` as one jitted function."""
    p, q, n_exp, width = Y.shape[-1], U.shape[-1], U.shape[-3], U.shape[-2]
    U, Y, x = _promote(U, Y, x)
    matrix_den = denominator == "matrix" or n_den == 0
    n_row = q * (n_num + 1) + n_exp * (n_trans + 1) + (p * n_den if matrix_den else 0)
    m = n_exp * width

    if matrix_den and sk_iterations == 0:
        # Every output row shares one regressor: one QR with p right-hand sides.
        if solver == "qr":
            shared = _fit_shared(U, Y, x, n_num, n_den, n_trans, run)
            return _shared_result(*shared, q, n_num, n_den, n_trans, n_exp, width)
        A = _regressor(U, Y, x, n_num, n_den, n_trans, True)
        b = Y.reshape(*Y.shape[:-3], m, p)
        theta, gram_inv, full_rank = lstsq(A, b, solver)
        resid = b - A @ theta
        noise_cov = jnp.swapaxes(resid, -1, -2) @ jnp.conj(resid) / (m - n_row)
        idx = np.arange(q) * (n_num + 1)  # the columns of N_0
        g0 = gram_inv[..., idx[:, None], idx[None, :]]
        num, trans, den = _unpack_row_params(theta, p, q, n_exp, n_num, n_den, n_trans, True)
        return dict(
            num=num,
            den=den,
            trans=trans,
            noise_cov=noise_cov,
            frf_cov=_kron_last(noise_cov, g0),
            full_rank=full_rank,
        )

    eye = jnp.eye(p, dtype=U.dtype)

    def solve(den):
        # Sanathanan-Koerner: weight the equation error by D_prev(x)^{-1} (D = I: Levy)
        Dx = _den_matrix(den, x)  # (..., K, W, p, p)
        if matrix_den:
            weight = jnp.linalg.inv(Dx)
        else:
            weight = eye / jnp.abs(Dx[..., :1, :1])
        A, b = _big_system(U, Y, x, weight, n_num, n_den, n_trans, matrix_den)
        theta, gram_inv, full_rank = lstsq(A, b, solver)
        if matrix_den:
            rows = theta[..., 0].reshape(*theta.shape[:-2], p, n_row)
            num, trans, den = _unpack_row_params(
                jnp.swapaxes(rows, -1, -2), p, q, n_exp, n_num, n_den, n_trans, True
            )
        else:
            n_base = q * (n_num + 1) + n_exp * (n_trans + 1)
            rows = theta[..., : p * n_base, 0].reshape(*theta.shape[:-2], p, n_base)
            num, trans, _ = _unpack_row_params(
                jnp.swapaxes(rows, -1, -2), p, q, n_exp, n_num, 0, n_trans, True
            )
            d = theta[..., p * n_base :, 0]  # (..., K, n_den)
            dfull = jnp.concatenate([jnp.ones((*d.shape[:-1], 1), d.dtype), d], axis=-1)
            den = dfull[..., :, None, None] * eye
        return A, b, theta, gram_inv, full_rank, num, trans, den

    # A loop, not unrolled iterations: the body compiles once whatever sk_iterations is.
    den0 = jnp.zeros((*U.shape[:-3], n_den + 1, p, p), U.dtype).at[..., 0, :, :].set(eye)
    den = jax.lax.fori_loop(0, sk_iterations, lambda i, d: solve(d)[-1], den0)
    A, b, theta, gram_inv, full_rank, num, trans, den = solve(den)
    n_tot = A.shape[-1]
    resid = (b - A @ theta)[..., 0].reshape(*b.shape[:-2], m, p)
    dof = m * p - n_tot
    noise_cov = jnp.swapaxes(resid, -1, -2) @ jnp.conj(resid) * (p / dof)  # E[v v^H]
    # Cov(theta) = G^-1 A^H (I (x) C) A G^-1: the rows (e, w, i) carry noise of covariance C.
    A3 = A.reshape(*A.shape[:-2], m, p, n_tot)
    CA = jnp.einsum("...il,...mln->...min", noise_cov, A3)
    middle = jnp.einsum("...mia,...min->...an", jnp.conj(A3), CA)
    cov = gram_inv @ middle @ gram_inv
    per_row = n_row if matrix_den else q * (n_num + 1) + n_exp * (n_trans + 1)
    idx = (np.arange(p)[:, None] * per_row + np.arange(q)[None, :] * (n_num + 1)).ravel()
    frf_cov = cov[..., idx[:, None], idx[None, :]]
    return dict(
        num=num, den=den, trans=trans, noise_cov=noise_cov, frf_cov=frf_cov, full_rank=full_rank
    )


def _kron_last(a, b):
    """Batched Kronecker product over the last two axes."""
    out = a[..., :, None, :, None] * b[..., None, :, None, :]
    return out.reshape(*out.shape[:-4], a.shape[-2] * b.shape[-2], a.shape[-1] * b.shape[-1])


@jax.jit
def local_frf(num: jax.Array, den: jax.Array, x: jax.Array) -> jax.Array:
    """Evaluate ``D(x)^{-1} N(x)`` (8): ``num (..., K, a, p, q)``, ``den (..., K, b, p, p)``,
    ``x (..., K, M)`` -> ``(..., K, M, p, q)`` (batch dimensions broadcast)."""
    pn = _powers(x, num.shape[-3] - 1).astype(num.dtype)
    N = jnp.einsum("...kms,...ksij->...kmij", pn, num)
    if den.shape[-3] == 1:  # D = I
        return N
    return jnp.linalg.solve(_den_matrix(den, x), N)


def local_descriptor(num: jax.Array, den: jax.Array) -> tuple:
    """Descriptor realization ``C (x E - A)^{-1} B + 0`` of ``D(x)^{-1} N(x)`` (Theorem 1's (20)).

    With ``c_s = D_s y - N_s u`` the model says ``sum_s x^s c_s = 0``. Horner's scheme
    ``h_d = c_d``, ``h_s = c_s + x h_{s+1}``, ``0 = c_0 + x h_1`` is a first-order (in ``x``)
    system in ``z = [h_1 .. h_d, y]`` of size ``p (d + 1)``, ``d = max(orders)``; its last block
    row is algebraic, so ``E`` is singular and improper (polynomial) models are covered too.
    """
    num = jnp.asarray(num)
    den = jnp.asarray(den)
    p, q = num.shape[-2], num.shape[-1]
    d = max(num.shape[-3], den.shape[-3]) - 1
    dt = jnp.result_type(num.dtype, den.dtype)
    batch = jnp.broadcast_shapes(num.shape[:-3], den.shape[:-3])
    Ns = jnp.zeros((*batch, d + 1, p, q), dt).at[..., : num.shape[-3], :, :].set(num)
    Ds = jnp.zeros((*batch, d + 1, p, p), dt).at[..., : den.shape[-3], :, :].set(den)
    if d == 0:  # static: y = D_0^{-1} N_0 u
        n = p
        E = jnp.zeros((*batch, n, n), dt)
        A = jnp.broadcast_to(-jnp.eye(n, dtype=dt), (*batch, n, n))
        B = jnp.linalg.solve(Ds[..., 0, :, :], Ns[..., 0, :, :])
        C = jnp.broadcast_to(jnp.eye(n, dtype=dt), (*batch, n, n))
        return E, A, B, C, jnp.zeros((*batch, p, q), dt)
    n = p * (d + 1)
    E = jnp.zeros((*batch, n, n), dt)
    A = jnp.zeros((*batch, n, n), dt)
    B = jnp.zeros((*batch, n, q), dt)
    I = jnp.eye(p, dtype=dt)
    y = slice(d * p, (d + 1) * p)
    # block row 0: x h_1 = -D_0 y + N_0 u
    E = E.at[..., 0:p, 0:p].set(I)
    A = A.at[..., 0:p, y].set(-Ds[..., 0, :, :])
    B = B.at[..., 0:p, :].set(Ns[..., 0, :, :])
    for s in range(1, d):  # block row s: x h_{s+1} = h_s - D_s y + N_s u
        r = slice(s * p, (s + 1) * p)
        E = E.at[..., r, r].set(I)
        A = A.at[..., r, (s - 1) * p : s * p].set(I)
        A = A.at[..., r, y].set(-Ds[..., s, :, :])
        B = B.at[..., r, :].set(Ns[..., s, :, :])
    # last block row (algebraic): 0 = h_d - D_d y + N_d u
    A = A.at[..., y, (d - 1) * p : d * p].set(I)
    A = A.at[..., y, y].set(-Ds[..., d, :, :])
    B = B.at[..., y, :].set(Ns[..., d, :, :])
    C = jnp.zeros((p, n), dt).at[:, y].set(I)
    return E, A, B, jnp.broadcast_to(C, (*batch, p, n)), jnp.zeros((*batch, p, q), dt)
