"""Local polynomial / rational frequency-response models, fitted at every bin at once.

[TO] Sec. IV, [TO (7)–(12)] (Tacx & Oomen): around bin ``k`` the data of the window
``r = -N_W..N_W`` obey

    D_k(x) Y(k+r) = N_k(x) U(k+r) + M_k(x) + D_k(x) V(k+r),     D_k(0) = I,

in a local frequency variable ``x`` (zero at bin ``k``, scaled to ``|x| <= 1`` over the window).
Every bin is one small complex least-squares problem; here all of them are one batched QR
(or SVD), never a Python loop over bins and never the normal equations.

Layout of the per-window data: ``U (..., K, E, W, q)`` and ``Y (..., K, E, W, p)`` for ``K``
bins, ``E`` experiments and ``W = 2 N_W + 1`` window points; ``x (K, W)`` real.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from ._local_shared import LocalFit, fit_shared, kron_last, powers, promote, shared_result
from ._qr_split import SPLIT_AVAILABLE, fit_split


def _regressor(U, Y, x, n_num, n_den, n_trans, matrix_den):
    """Rows ``(E, W)`` of the linearized (Levy) equation shared by every output row.

    Columns: numerator ``U_j x^s`` (j major), transient ``delta_e x^s`` (e major) and, for the
    matrix denominator, ``-Y_l x^s`` for ``s >= 1`` (l major).
    """
    n_exp = U.shape[-3]
    xe = jnp.broadcast_to(x[:, None, :], (*x.shape[:1], n_exp, x.shape[-1]))  # (K, E, W)
    xe = jnp.broadcast_to(xe, (*U.shape[:-1],))  # (..., K, E, W)
    pn = powers(xe, n_num).astype(U.dtype)  # (..., K, E, W, n_num + 1)
    num = (U[..., :, None] * pn[..., None, :]).reshape(*U.shape[:-1], -1)
    pt = powers(xe, n_trans).astype(U.dtype)
    eye = jnp.eye(n_exp, dtype=U.dtype)[:, None, :, None]  # (E, 1, E, 1)
    trans = (eye * pt[..., None, :]).reshape(*U.shape[:-1], -1)
    cols = [num, trans]
    if matrix_den and n_den > 0:
        pd = powers(xe, n_den, first=1).astype(Y.dtype)
        cols.append(-(Y[..., :, None] * pd[..., None, :]).reshape(*Y.shape[:-1], -1))
    A = jnp.concatenate(cols, axis=-1)
    return A.reshape(*A.shape[:-3], -1, A.shape[-1])  # rows (E, W) flattened


@partial(jax.jit, static_argnames="solver")  # one program, not twenty eager ones per shape
def lstsq(A: ArrayLike, b: ArrayLike, solver: str = "qr") -> tuple[jax.Array, jax.Array, jax.Array]:
    """Column-scaled least squares ``min ||A t - b||`` per batch, with ``(A^H A)^{-1}``.

    ``A (..., m, n)``, ``b (..., m, k)``; ``solver`` is ``"qr"`` (Householder QR of the
    column-scaled ``A``) or ``"svd"`` (minimum-norm). Returns the solution ``(..., n, k)``, the
    inverse Gram matrix ``(A^H A)^{-1}`` (for covariances) and whether the scaled problem had
    full column rank.

    Returns
    -------
    t : jax.Array, shape (..., n, k)
        The least-squares solution.
    gram_inv : jax.Array, shape (..., n, n)
        ``(A^H A)^{-1}``, the parameter covariance per unit noise variance.
    full_rank : jax.Array of bool, shape (...)
        Whether the column-scaled ``A`` had full column rank.

    See Also
    --------
    local_fit : the local models fitted with it.
    jaxhinf.etfe, jaxhinf.h1 : the FRF estimates that solve with it.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf.kernels import lstsq
    >>> A = jnp.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    >>> b = jnp.array([[1.0], [2.0], [3.0]])
    >>> t, gram_inv, full_rank = lstsq(A, b)
    >>> jnp.round(t[:, 0], 8).tolist(), bool(full_rank)
    ([1.0, 2.0], True)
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


def _den_matrix(den, x):
    """``D(x) = sum_s D_s x^s`` with ``den (..., K, n_den + 1, p, p)`` and ``x (K, W)``."""
    px = powers(x, den.shape[-3] - 1).astype(den.dtype)  # (..., K, W, n_den + 1)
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
        pd = powers(x, n_den, first=1).astype(Y.dtype)  # (K, W, n_den)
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
) -> LocalFit:
    """Fit a local model at every bin ([TO (8)–(12)]; polynomial when ``n_den = 0``).

    The local rational model [TO (8)–(12)] of Tacx & Oomen [1]_ (with ``n_den = 0`` the local
    polynomial method), every bin one small least-squares problem, all in one batched QR.

    Parameters
    ----------
    U, Y : jax.Array, complex
        Windowed DFT data, ``U`` of shape ``(..., K, E, W, q)`` and ``Y`` of shape
        ``(..., K, E, W, p)``.
    x : jax.Array, real, shape (K, W)
        The scaled local frequency variable of each window (0 at the bin).
    n_num, n_den, n_trans : int
        Orders of ``N``, ``D`` and ``M`` in [TO (10)–(12)].
    denominator : {"matrix", "scalar"}, optional
        ``"matrix"`` (``D`` is ``p x p``, as in [TO (10)]) or ``"scalar"`` (``d I``). Default
        ``"matrix"``.
    sk_iterations : int, optional
        Sanathanan-Koerner re-weightings after the linearized (Levy) solution. Default 0.
    solver : {"qr", "svd"}, optional
        The least-squares solver. Default ``"qr"``.
    shared_run : tuple of int or None, optional
        ``(a, b)`` or ``None``: the bins ``a .. b-1`` have the same ``x`` (to rounding, see
        ``shared_window_run``) and are fitted with the ``x`` of bin ``a``, which makes the
        shared-regressor QR fit quicker. Ignored by the other fits.

    Returns
    -------
    fit : LocalFit
        A NamedTuple with ``num (..., K, n_num+1, p, q)``, ``den (..., K, n_den+1, p, p)``,
        ``trans (..., K, n_trans+1, E, p)``, ``noise_cov (..., K, p, p)``,
        ``frf_cov (..., K, p q, p q)`` (row-major ``vec``), ``full_rank (..., K)``.

    See Also
    --------
    LocalFit : the result's fields.
    local_frf : evaluates the fitted models between the lines.
    gather_windows : the windowed data ``U``, ``Y`` it takes.
    jaxhinf.lrm, jaxhinf.lpm : the user-facing local rational and polynomial methods.

    Notes
    -----
    Traced (under ``jit`` or ``vmap``) it is one jitted function. Called with arrays on the
    CPU, the shared-regressor QR fit (matrix denominator, no Sanathanan-Koerner step, ``"qr"``)
    runs as three jitted stages instead, the batched QR as the first operation of its own
    (``fit_split``); the results are the same.

    References
    ----------
    .. [1] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of
       local parametric models." Sec. IV, (8)–(13).

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> from jaxhinf.kernels import local_fit
    >>> x = jnp.tile(jnp.linspace(-1.0, 1.0, 7), (5, 1))    # 5 bins, windows of 7 lines
    >>> U = jax.random.normal(jax.random.key(0), (5, 1, 7, 1)) + 0j  # 1 experiment, 1 input
    >>> Y = (2 + 0.5 * x)[:, None, :, None] * U                      # G(x) = 2 + 0.5 x exactly
    >>> fit = local_fit(U, Y, x, n_num=1, n_den=0, n_trans=0)
    >>> jnp.round(fit.num[0, :, 0, 0].real, 8).tolist(), bool(fit.full_rank.all())
    ([2.0, 0.5], True)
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
    if shared and SPLIT_AVAILABLE:
        arrays = [a for a in (U, Y, x) if isinstance(a, jax.Array)]
        if (
            len(arrays) == 3
            and not any(isinstance(a, jax.core.Tracer) for a in arrays)
            and all(len(a.devices()) == 1 and a.devices() == U.devices() for a in arrays)
            and next(iter(U.devices())).platform == "cpu"
        ):
            return fit_split(U, Y, x, n_num, n_den, n_trans, run)
    return _local_fit(U, Y, x, **opts, run=run)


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
    U, Y, x = promote(U, Y, x)
    matrix_den = denominator == "matrix" or n_den == 0
    n_row = q * (n_num + 1) + n_exp * (n_trans + 1) + (p * n_den if matrix_den else 0)
    m = n_exp * width

    if matrix_den and sk_iterations == 0:
        # Every output row shares one regressor: one QR with p right-hand sides.
        if solver == "qr":
            shared = fit_shared(U, Y, x, n_num, n_den, n_trans, run)
            return shared_result(*shared, q, n_num, n_den, n_trans, n_exp, width)
        A = _regressor(U, Y, x, n_num, n_den, n_trans, True)
        b = Y.reshape(*Y.shape[:-3], m, p)
        theta, gram_inv, full_rank = lstsq(A, b, solver)
        resid = b - A @ theta
        noise_cov = jnp.swapaxes(resid, -1, -2) @ jnp.conj(resid) / (m - n_row)
        idx = np.arange(q) * (n_num + 1)  # the columns of N_0
        g0 = gram_inv[..., idx[:, None], idx[None, :]]
        num, trans, den = _unpack_row_params(theta, p, q, n_exp, n_num, n_den, n_trans, True)
        return LocalFit(num, den, trans, noise_cov, kron_last(noise_cov, g0), full_rank)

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
    return LocalFit(num, den, trans, noise_cov, frf_cov, full_rank)


@jax.jit
def local_frf(num: jax.Array, den: jax.Array, x: jax.Array) -> jax.Array:
    """Evaluate ``D(x)^{-1} N(x)`` [TO (8)]: ``num (..., K, a, p, q)``, ``den (..., K, b, p, p)``,
    ``x (..., K, M)`` -> ``(..., K, M, p, q)`` (batch dimensions broadcast).

    The local model of Tacx & Oomen [1]_ anywhere in its window, not only at the lines.

    Returns
    -------
    G : jax.Array, shape (..., K, M, p, q)
        The local models' response at the ``M`` points ``x`` of each bin.

    See Also
    --------
    local_fit : fits ``num`` and ``den``.
    local_descriptor : the same model as a descriptor system.
    jaxhinf.LocalModels : the user-facing models (``evaluate``, ``sigma_max``) built on it.
    jaxhinf.local_peak : the inter-grid peak, evaluated with it.

    References
    ----------
    .. [1] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of
       local parametric models." (8), (10)–(11).

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf.kernels import local_frf
    >>> num = jnp.array([[[[2.0]], [[0.5]]]])   # N(x) = 2 + 0.5 x at one bin
    >>> den = jnp.array([[[[1.0]]]])            # D(x) = 1
    >>> local_frf(num, den, jnp.array([[0.0, 1.0]]))[0, :, 0, 0].tolist()
    [2.0, 2.5]
    """
    pn = powers(x, num.shape[-3] - 1).astype(num.dtype)
    N = jnp.einsum("...kms,...ksij->...kmij", pn, num)
    if den.shape[-3] == 1:  # D = I
        return N
    return jnp.linalg.solve(_den_matrix(den, x), N)


@jax.jit  # one program: its dozens of scatters run eagerly cost a compilation each
def local_descriptor(num: jax.Array, den: jax.Array) -> tuple:
    """Descriptor realization ``C (x E - A)^{-1} B + 0`` of ``D(x)^{-1} N(x)`` ([TO (20)]).

    With ``c_s = D_s y - N_s u`` the model says ``sum_s x^s c_s = 0``. Horner's scheme
    ``h_d = c_d``, ``h_s = c_s + x h_{s+1}``, ``0 = c_0 + x h_1`` is a first-order (in ``x``)
    system in ``z = [h_1 .. h_d, y]`` of size ``p (d + 1)``, ``d = max(orders)``; its last block
    row is algebraic, so ``E`` is singular and improper (polynomial) models are covered too.
    This is the form (20) that [TO] Theorem 1 asks of a local model [1]_.

    Returns
    -------
    E, A, B, C, D : jax.Array
        ``(..., n, n)``, ``(..., n, n)``, ``(..., n, q)``, ``(..., p, n)`` and a zero
        ``(..., p, q)``, ``n = p (d + 1)``.

    See Also
    --------
    local_frf : the same model evaluated directly.
    segment_peak : the peak of such a descriptor model on a segment.
    jaxhinf.LocalModels : its ``descriptor()`` calls this kernel.
    jaxhinf.Descriptor : what that method returns.

    References
    ----------
    .. [1] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of
       local parametric models." Theorem 1, (8), (20).

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf.kernels import local_descriptor, local_frf
    >>> num = jnp.array([[[[1.0]], [[0.0]]]], complex)   # N(x) = 1, one bin
    >>> den = jnp.array([[[[1.0]], [[-2.0]]]], complex)  # D(x) = 1 - 2 x
    >>> E, A, B, C, D = local_descriptor(num, den)
    >>> x = 0.1
    >>> G = C[0] @ jnp.linalg.solve(x * E[0] - A[0], B[0]) + D[0]  # C (x E - A)^-1 B + D
    >>> G_direct = local_frf(num, den, jnp.full((1, 1), x))[0, 0]   # D(x)^-1 N(x)
    >>> round(float(G[0, 0].real), 6), round(float(G_direct[0, 0].real), 6)
    (1.25, 1.25)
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
