"""Conditioned realizations of a local model for the KYP LMI ([TO] Sec. V, [TO (20)]).

The companion/Horner realization of a local rational model is badly conditioned; the LMI of
:mod:`jaxhinf._local._kyp` is solved on, in this order of preference, a modal realization (the
singular part of ``E`` removed first when that is an index-1 elimination, rows and states
scaled), a complex Schur one, or the descriptor itself with diagonal equilibration, each
checked against the original transfer function on the segment.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Realization(NamedTuple):
    """A conditioned realization ``C (x E - A)^{-1} B + D`` of ``G`` in ``x = (xi - c) / h``,
    divided by ``scale`` (so its peak over ``x`` in ``[-1, 1]`` is about 1)."""

    E: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    kind: str
    error: float  # max relative difference from the original transfer function, sampled


def _transfer(E, A, B, C, D, x):
    Z = x[:, None, None] * E - A
    return C @ np.linalg.solve(Z, np.broadcast_to(B, (len(x), *B.shape))) + D


def _eliminate_singular_E(E, A, B, C, D):
    """Index-1 elimination of the algebraic part of ``x E z = A z + B u`` (``None`` if not)."""
    U, s, Vh = np.linalg.svd(E)
    tol = 1e-12 * max(s[0], 1e-300)
    r = int(np.sum(s > tol))
    n = E.shape[0]
    if r == n:
        return np.linalg.solve(E, A), np.linalg.solve(E, B), C, D
    V = Vh.conj().T
    At = U.conj().T @ A @ V
    Bt = U.conj().T @ B
    Ct = C @ V
    A11, A12, A21, A22 = At[:r, :r], At[:r, r:], At[r:, :r], At[r:, r:]
    if r == 0 or np.linalg.cond(A22) > 1e10:
        return None  # higher index: a polynomial (improper) part; keep the descriptor
    X = np.linalg.solve(A22, np.hstack([A21, Bt[r:]]))
    Ar = A11 - A12 @ X[:, :r]
    Br = Bt[:r] - A12 @ X[:, r:]
    Cr = Ct[:, :r] - Ct[:, r:] @ X[:, :r]
    Dr = D - Ct[:, r:] @ X[:, r:]
    Sinv = 1 / s[:r]
    return Sinv[:, None] * Ar, Sinv[:, None] * Br, Cr, Dr


def _equilibrate(E, A, B, C):
    """Diagonal row and column scaling of the pencil (a few sweeps of max-norm balancing)."""
    n = A.shape[0]
    for _ in range(4):
        rows = np.sqrt(np.max(np.abs(np.hstack([A, E, B])), axis=1))
        rows = np.where(rows > 0, rows, 1.0)
        A, E, B = A / rows[:, None], E / rows[:, None], B / rows[:, None]
        cols = np.sqrt(np.max(np.abs(np.vstack([A, E, C])), axis=0))
        cols = np.where(cols > 0, cols, 1.0)
        A, E, C = A / cols, E / cols, C / cols
    return E, A, B, C, n


def realizations(E, A, B, C, D, lo, hi, scale):
    """Candidate realizations for the LMI, best conditioned first (see the module docstring)."""
    E, A, B, C, D = (np.asarray(X, complex) for X in (E, A, B, C, D))
    c, h = (lo + hi) / 2, (hi - lo) / 2
    E1, A1 = h * E, A - c * E
    C1, D1 = C / scale, D / scale
    x = np.linspace(-1, 1, 33)
    G0 = _transfer(E1, A1, B, C1, D1, x)
    g0 = max(np.max(np.abs(G0)), 1e-300)
    out = []

    def add(kind, Ek, Ak, Bk, Ck, Dk):
        err = float(np.max(np.abs(_transfer(Ek, Ak, Bk, Ck, Dk, x) - G0)) / g0)
        if np.isfinite(err):
            out.append(Realization(Ek, Ak, Bk, Ck, Dk, kind, err))

    std = _eliminate_singular_E(E1, A1, B, C1, D1)
    if std is not None:
        As, Bs, Cs, Ds = std
        n = As.shape[0]
        lam, V = np.linalg.eig(As)
        if np.linalg.cond(V) < 1e8:
            Bm = np.linalg.solve(V, Bs)
            Cm = Cs @ V
            # Scale row i of the diagonal pencil by rho_i and state i by sigma_i so that
            # max(|E_ii|, |A_ii|) = 1 (far poles of local models reach |lambda| ~ 1e4 in the
            # scaled variable and break the solver otherwise) and |rho b_i| = |sigma c_i|.
            nb = np.linalg.norm(Bm, axis=1)
            nc = np.linalg.norm(Cm, axis=0)
            ratio = np.where((nb > 0) & (nc > 0), nc / np.where(nb > 0, nb, 1), 1.0)
            size = np.maximum(1.0, np.abs(lam))
            rho = np.sqrt(ratio / size)
            sigma = np.sqrt(1 / (size * ratio))
            add("modal", np.diag(rho * sigma), np.diag(rho * sigma * lam), Bm * rho[:, None],
                Cm * sigma, Ds)  # fmt: skip
        import scipy.linalg

        T, Z = scipy.linalg.schur(As, output="complex")
        Et, At, Bt, Ct, _ = _equilibrate(np.eye(n, dtype=complex), T, Z.conj().T @ Bs, Cs @ Z)
        schur = (Et, At, Bt, Ct, Ds)
    Ee, Ae, Be, Ce, _ = _equilibrate(E1, A1, B, C1)
    add("descriptor", Ee, Ae, Be, Ce, D1)
    if std is not None:
        add("schur", *schur)
    return out
