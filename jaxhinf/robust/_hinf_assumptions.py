"""The standard assumptions of the H-infinity synthesis (SLICOT SB10AD), checked before it runs:
stabilizability and detectability through the control channels, full-rank feedthroughs, and no
invariant zeros of the off-diagonal blocks on the unit circle."""

from __future__ import annotations

import numpy as np

from .._errors import (
    IllPosedError,
    ShapeError,
)
from .._system._statespace import StateSpace
from ._util import mats


def matrix_rank(M, tol=1e-9) -> int:
    if M.size == 0:
        return 0
    s = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(s > tol * max(1.0, s[0])))


def _invariant_zeros(A, B, C, D) -> tuple[np.ndarray, int]:
    """Finite invariant zeros of ``(A, B, C, D)`` and the normal rank (SLICOT AB08ND)."""
    from slycot import ab08nd

    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    out = ab08nd(n, m, p, A, B, C, D)
    nu, rank, Af, Bf = out[0], out[1], out[8], out[9]
    if nu == 0:
        return np.zeros(0, complex), int(rank)
    import scipy.linalg

    z = scipy.linalg.eigvals(Af[:nu, :nu], Bf[:nu, :nu])
    return z[np.isfinite(z)], int(rank)


def check_hinf_assumptions(G: StateSpace, n_meas: int, n_con: int, tol: float = 1e-7) -> None:
    """Raise :class:`~jaxhinf.IllPosedError` unless the discrete H-infinity problem is regular.

    The standard assumptions (those of SLICOT SB10DD / SB10AD, [1]_ Sec. 14.1 / 17.1) for
    ``G = [A, [B1 B2]; [C1; C2], [[D11, D12], [D21, D22]]]``: (A1) ``(A, B2)`` stabilizable,
    ``(C2, A)`` detectable; (A2) ``D12`` full column rank, ``D21`` full row rank; (A3)/(A4)
    ``G12`` and ``G21`` have no invariant zeros on the unit circle (and full normal rank).
    Additionally the bilinear map used by :func:`hinf_controller` needs no pole at ``z = -1``
    and ``G12(-1)``/``G21(-1)`` of full rank (the ``D12``/``D21`` of the continuous problem).

    Parameters
    ----------
    G : StateSpace
        Discrete generalized plant ``[w; u] -> [z; y]``.
    n_meas : int
        Number of measurements (the last outputs ``y``).
    n_con : int
        Number of control inputs (the last inputs ``u``).
    tol : float, optional
        Relative rank tolerance; also the distance from the unit circle below which a mode
        counts as not asymptotically stable. Default 1e-7.

    Raises
    ------
    IllPosedError
        Naming the first assumption that fails (nothing is returned when all hold).
    ShapeError
        If ``n_meas`` or ``n_con`` do not fit the plant's sizes.

    See Also
    --------
    hinf_controller : runs this check before SLICOT SB10AD.
    SynthesisResult : what a synthesis that passes returns.
    robust_synthesis : its K-steps are checked the same way.
    four_block_generalized_plant : a plant that passes for any weights that penalize ``u``.

    References
    ----------
    .. [1] K. Zhou, J. C. Doyle and K. Glover, "Robust and Optimal Control," Prentice Hall,
       1996. Secs. 14.1, 17.1.

    Examples
    --------
    >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> rb.check_hinf_assumptions(rb.four_block_generalized_plant(P), 1, 1)  # passes
    >>> bad = rb.four_block_generalized_plant(P, W=np.diag([1.0, 0.0]))  # no control penalty
    >>> try:
    ...     rb.check_hinf_assumptions(bad, 1, 1)
    ... except ValueError as err:
    ...     print(str(err)[:40])
    D12 (2 x 1) must have full column rank 1
    """
    A, B, C, D = mats(G)
    n = A.shape[0]
    nw, nz = B.shape[1] - n_con, C.shape[0] - n_meas
    if n_con < 1 or n_meas < 1 or nw < n_meas or nz < n_con:
        raise ShapeError(
            f"need 1 <= n_con <= outputs - n_meas and 1 <= n_meas <= inputs - n_con; got "
            f"n_con={n_con}, n_meas={n_meas} for a plant with {B.shape[1]} inputs and "
            f"{C.shape[0]} outputs"
        )
    B1, B2, C1, C2 = B[:, :nw], B[:, nw:], C[:nz], C[nz:]
    D12, D21 = D[:nz, nw:], D[nz:, :nw]
    if matrix_rank(D12, tol) < n_con:
        raise IllPosedError(
            f"D12 ({nz} x {n_con}) must have full column rank {n_con} (rank {matrix_rank(D12, tol)}): "
            "every control input must be penalized directly in z (the H-infinity problem is "
            "singular; SB10 would not return a meaningful controller)"
        )
    if matrix_rank(D21, tol) < n_meas:
        raise IllPosedError(
            f"D21 ({n_meas} x {nw}) must have full row rank {n_meas} (rank {matrix_rank(D21, tol)}): "
            "every measurement must be corrupted directly by w (singular H-infinity problem)"
        )
    lam = np.linalg.eigvals(A) if n else np.zeros(0)
    for mu in lam[np.abs(lam) >= 1 - tol]:
        if matrix_rank(np.hstack([A - mu * np.eye(n), B2]), tol) < n:
            raise IllPosedError(
                f"(A, B2) is not stabilizable: the mode at z = {mu:.6g} (|z| = {abs(mu):.6g}) "
                "cannot be moved by the control input"
            )
        if matrix_rank(np.vstack([A - mu * np.eye(n), C2]), tol) < n:
            raise IllPosedError(
                f"(C2, A) is not detectable: the mode at z = {mu:.6g} (|z| = {abs(mu):.6g}) "
                "is not seen by the measurement"
            )
    for name, (Bx, Cx, Dx, k) in {
        "G12 (from u to z)": (B2, C1, D12, n_con),
        "G21 (from w to y)": (B1, C2, D21, n_meas),
    }.items():
        zeros, rank = _invariant_zeros(A, Bx, Cx, Dx)
        if rank < k:
            raise IllPosedError(f"{name} has normal rank {rank} < {k}: the problem is singular")
        on = zeros[np.abs(np.abs(zeros) - 1) < 1e-6]
        if on.size:
            raise IllPosedError(
                f"{name} has invariant zeros on the unit circle ({on[:3]}): the H-infinity "
                "problem has no optimal solution with a stabilizing controller (assumption A3/A4)"
            )
    if n and np.min(np.abs(lam + 1)) < 1e-8:
        raise IllPosedError("the generalized plant has a pole at z = -1: the bilinear map fails")
