"""Step 1 of the nominal fit: a common-denominator Sanathanan-Koerner fit of ``P^ = B(z) / a(z)``
to a frequency response, iterated in the partial-fraction basis of vector fitting.

[SK63], [GS99], [Gus06], [HD06] of :mod:`jaxhinf.robust._nominal`: each iteration solves a linear
least-squares problem for the residues and the denominator in the basis of the current poles,
and the next poles are the zeros of that denominator (reflected into the unit disc).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg

from .._errors import SolverError
from .._system._statespace import StateSpace
from ._util import mats, ss

#: Poles of the Sanathanan-Koerner iterates are kept in ``|z| <= RADIUS_MAX``: a pole on (or,
#: to rounding, on) the unit circle would make a basis function ``1 / (z - p)`` unbounded on the
#: grid. ``1 - 1e-8`` is below the damping of any plant these fits are for (the AVIS model's
#: lightest pole has radius ``1 - 9.3e-5``) and keeps ``|z - p| >= 1e-8`` on the unit circle.
RADIUS_MAX = 1.0 - 1e-8


class SKFit(NamedTuple):
    """``N(z) = D + sum_i phi_i(z) R_i`` with the real pole basis ``phi = (zI - A)^-1 b``."""

    A: np.ndarray  # (n, n) real block diagonal: the poles
    b: np.ndarray  # (n,)
    R: np.ndarray  # (n, p, q) coefficients
    D: np.ndarray  # (p, q)
    error: float  # sum_k ||L_k (P_k - N_k) R_k||_F^2, the linearized weighted error
    n_reflected: int
    n_clamped: int
    iterations: int
    converged: bool
    status: str


def _pole_basis(poles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Real ``(A, b)``: ``(zI - A)^{-1} b`` spans ``1 / (z - p)`` for the (conjugate-closed) poles.

    A real pole ``p`` is the block ``[p]`` with ``b = 1``; a pair ``p, conj(p)`` the block
    ``[[Re p, Im p], [-Im p, Re p]]`` with ``b = [2, 0]`` (the real and imaginary parts of
    ``2 / (z - p)``), so every coefficient of the fit is real.
    """
    blocks, bs = [], []
    for p in poles[poles.imag == 0].real:
        blocks.append(np.array([[p]]))
        bs.append([1.0])
    for p in poles[poles.imag > 0]:
        blocks.append(np.array([[p.real, p.imag], [-p.imag, p.real]]))
        bs.append([2.0, 0.0])
    if not blocks:
        return np.zeros((0, 0)), np.zeros(0)
    return scipy.linalg.block_diag(*blocks), np.concatenate(bs)


def _basis(A: np.ndarray, b: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``phi(z_k) = (z_k I - A)^{-1} b`` at every grid point, ``(K, n)``."""
    n = A.shape[0]
    if n == 0:
        return np.zeros((z.size, 0), complex)
    rhs = np.broadcast_to(b.astype(complex), (z.size, n))[..., None]
    return np.linalg.solve(z[:, None, None] * np.eye(n) - A, rhs)[..., 0]


def _inside(poles: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Reflect poles outside the unit disc to ``1 / conj(p)``, clamp radii to ``RADIUS_MAX``.

    Reflection keeps ``|a(e^{jw})|`` up to a constant, so it leaves the next iteration's weights
    unchanged; the clamp moves a pole at most ``1e-8`` radially. Conjugate pairs stay exact.
    """
    r = np.abs(poles)
    out = r > 1.0
    poles = np.where(out, 1.0 / np.conj(np.where(out, poles, 1.0)), poles)
    r = np.abs(poles)
    clamp = r > RADIUS_MAX
    poles = np.where(clamp, poles * (RADIUS_MAX / np.where(clamp, r, 1.0)), poles)
    return poles, int(np.sum(out)), int(np.sum(clamp))


def _start_poles(w: np.ndarray, n: int) -> np.ndarray:
    """Lightly damped pairs at log-spaced angles across the grid (one real pole if n is odd)."""
    beta = np.geomspace(max(np.min(w), 1e-6), np.max(w), max(n // 2, 1))[: n // 2]
    pairs = np.exp(-beta / 100) * np.exp(1j * beta)
    real = [np.exp(-np.sqrt(max(np.min(w), 1e-6) * np.max(w)))] * (n % 2)
    return np.concatenate([np.asarray(real, complex), pairs, np.conj(pairs)])


def _real_lstsq(M: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, float]:
    """Column-scaled real least squares of the complex system ``M x = rhs`` (``x`` real)."""
    Mr = np.concatenate([M.real, M.imag])
    br = np.concatenate([rhs.real, rhs.imag])
    scale = np.linalg.norm(Mr, axis=0)
    scale[~(scale > 0)] = 1.0
    x = scipy.linalg.lstsq(Mr / scale, br, lapack_driver="gelsy", check_finite=False)[0] / scale
    return x, float(np.sum((Mr @ x - br) ** 2))


def _denominator_step(Phi, GP, num_cols, rhs):
    """``c`` of the next denominator ``a / a_prev = 1 + c^T phi``, relaxed as in [Gus06].

    The relaxed iteration fits ``sigma = d0 + c^T phi`` with ``d0`` free and the normalization
    ``Re sum_k sigma_k = K`` (one more row) instead of ``d0 = 1``, which converges faster and
    to a better fit; ``c / d0`` is the monic step. Where the solution has ``|d0| < 1e-8`` the
    normalization is degenerate and the plain step (``d0 = 1``) is used.
    """
    K, n = Phi.shape
    Phi1 = np.concatenate([np.ones((K, 1)), Phi], axis=1)
    cols = (Phi1[:, :, None] * GP[:, None, :]).transpose(0, 2, 1).reshape(rhs.size, n + 1)
    row = np.zeros((1, cols.shape[1] + num_cols.shape[1]))
    row[0, : n + 1] = np.sum(Phi1, axis=0).real
    wgt = np.linalg.norm(GP) / K  # the row weighs like one frequency's data
    M = np.concatenate([np.concatenate([cols, num_cols], axis=1), wgt * row])
    theta, _ = _real_lstsq(M, np.concatenate([np.zeros(rhs.size), [wgt * K]]))
    if abs(theta[0]) >= 1e-8:
        return theta[1 : n + 1] / theta[0]
    theta, _ = _real_lstsq(np.concatenate([cols[:, 1:], num_cols], axis=1), rhs)
    return theta[:n]


def sk_fit(P, z, L, R, n, n_iter, tol) -> SKFit:
    """Common-denominator Sanathanan-Koerner fit [SK63] of ``P ~ N(z) / a(z)`` in pole form.

    Iteration ``j`` minimizes ``sum_k ||L_k (a_k P_k - N_k) R_k||_F^2 / |a_prev,k|^2`` over the
    denominator ``a`` (monic, degree ``n``) and the numerator. In the basis ``1 / (z - p_i)``
    at the poles ``p_i`` of ``a_prev`` (the barycentric form of SK, which is vector fitting
    [GS99], [HD06]), ``a / a_prev = 1 + sum_i c_i phi_i(z)`` and ``N / a_prev`` are linear in
    the real unknowns, and the weight ``1 / |a_prev|`` is never evaluated. (The monomial form
    ``1 + sum_j alpha_j z^-j`` with roots clustered near ``z = 1``, as a wide log grid gives,
    lost every digit to cancellation: ``|a_prev|`` came out as rounding noise or exactly 0, and
    the outcome depended on the CPU.) The denominator step is relaxed [Gus06]
    (:func:`_denominator_step`). The zeros of ``1 + c^T (zI - A)^{-1} b`` are the eigenvalues
    of ``A - b c^T``, the next poles, reflected into the unit disc and clamped to
    ``RADIUS_MAX`` (:func:`_inside`). The poles of every iterate get their least-squares
    numerator and the iterate with the smallest weighted error is returned (SK is not a
    descent method); a step whose solve or eigenvalues are not finite is rejected, the
    iteration stops and ``status`` says so.
    """
    K, p, q = P.shape
    # vec(L X R) = (R^T kron L) vec(X), vec column-major
    G = np.einsum("kji,kab->kiajb", R, L).reshape(K, -1, p * q)  # (K, m*m, p*q)
    vecP = np.swapaxes(P, 1, 2).reshape(K, p * q)
    GP = np.einsum("krl,kl->kr", G, vecP)  # (K, m*m)
    rhs = -GP.reshape(-1)

    def numerator_columns(Phi):  # -Psi_kj G_k for Psi = [1, Phi]: (K m*m, (n + 1) p q)
        Psi = np.concatenate([np.ones((K, 1)), Phi], axis=1)
        cols = -(Psi[:, :, None, None] * G[:, None, :, :])  # (K, n + 1, mm, pq)
        return np.swapaxes(cols, 1, 2).reshape(rhs.size, -1)

    poles, n_reflected, n_clamped = _inside(_start_poles(np.angle(z), n))
    best, status, converged, it = None, "ok", n == 0, 0
    while True:
        A, b = _pole_basis(poles)
        Phi = _basis(A, b, z)
        theta, err = _real_lstsq(numerator_columns(Phi), rhs)
        if not np.all(np.isfinite(theta)):
            status = f"Sanathanan-Koerner iteration {it}: non-finite numerator, step rejected"
            break
        if best is None or err < best.error:
            coef = np.swapaxes(theta.reshape(n + 1, q, p), 1, 2)  # vec was column-major
            best = SKFit(A, b, coef[1:], coef[0], err, 0, 0, it, False, "ok")
        if converged or it == n_iter:
            break
        it += 1
        c = _denominator_step(Phi, GP, numerator_columns(Phi), rhs)
        try:
            new = np.linalg.eigvals(A - np.outer(b, c)) if np.all(np.isfinite(c)) else None
        except np.linalg.LinAlgError:
            new = None
        if new is None or not np.all(np.isfinite(new)):
            status = f"Sanathanan-Koerner iteration {it}: non-finite denominator, step rejected"
            break
        # the relative change of the denominator on the grid: |a / a_prev - 1| = |c^T phi|
        converged = float(np.max(np.abs(Phi @ c))) < tol
        poles, nr, nc = _inside(new)  # LAPACK returns exact conjugate pairs of a real matrix
        n_reflected, n_clamped = n_reflected + nr, n_clamped + nc
    if best is None:
        raise SolverError(f"the Sanathanan-Koerner fit failed: {status}")
    return best._replace(n_reflected=n_reflected, n_clamped=n_clamped, iterations=it,
                         converged=converged, status=status)  # fmt: skip


def pole_form_ss(fit: SKFit, dt) -> StateSpace:
    """``D + sum_i phi_i(z) R_i`` as ``(A kron I_q, b kron I_q, [R_1 ... R_n], D)``.

    ``(zI - A kron I_q)^{-1} (b kron I_q) = phi(z) kron I_q``; for ``p < q`` the transpose is
    realized (``n p`` states instead of ``n q``) and transposed back.
    """
    n = fit.A.shape[0]
    p, q = fit.D.shape
    if n == 0:
        return ss(np.zeros((0, 0)), np.zeros((0, q)), np.zeros((p, 0)), fit.D, dt)
    if p < q:
        A, B, C, D = mats(pole_form_ss(fit._replace(R=np.swapaxes(fit.R, 1, 2), D=fit.D.T), dt))
        return ss(A.T, C.T, B.T, D.T, dt)
    A = np.kron(fit.A, np.eye(q))
    B = np.kron(fit.b[:, None], np.eye(q))
    return ss(A, B, np.hstack(list(fit.R)), fit.D, dt)
