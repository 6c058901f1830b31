"""Coprime factorizations: normalized (Riccati), weighted-normalized and robust-control-relevant.

Discrete-time state-space formulas. Everything is built on one Riccati-based step, the
inner-outer factorization of a stable tall system ``G = G_i G_o`` (``G_i`` inner, ``G_o`` outer
with a stable inverse), and on realizations that share states instead of multiplying systems,
so that the orders stay small and no spurious (possibly unstable) hidden modes appear.

References
----------
[OB12] T. Oomen, O. Bosgra, "System identification for achieving robust performance",
    Automatica 48(9):1975-1987, 2012 (ref. [20] of Oomen et al. 2014): Def. 4 (the
    (W_u, W_y)-normalized coprime factorization of the controller) and Sec. 3.3 (the
    robust-control-relevant coprime factorization of the model), used in [O14 (27)-(28)].
[ZDG96] K. Zhou, J. C. Doyle, K. Glover, "Robust and Optimal Control", Prentice Hall, 1996,
    Sec. 5.4 (coprime factorizations by state feedback, Bezout identities), Sec. 13.6/21.5
    (normalized coprime factorizations, inner-outer factorizations).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .._errors import InputError, ShapeError, SolverError, UnstableSystemError
from .._result import result
from .._system._statespace import StateSpace, SystemLike
from ._util import (
    WeightLike,
    cascade,
    check_system,
    check_weight,
    connect,
    gain,
    mats,
    spectral_radius,
    ss,
    swap,
    transpose,
)


@result(static=("side",))
class CoprimeFactorization:
    """A coprime factorization with its Bezout partners.

    Attributes
    ----------
    N, D : StateSpace
        The numerator and denominator factors (stable): ``P = N D^{-1}`` for
        ``side="right"``, ``P = D^{-1} N`` for ``side="left"``.
    X, Y : StateSpace
        Stable Bezout partners, ``X N + Y D = I`` (right) or ``N X + D Y = I`` (left), which
        certify coprimeness.
    stacked : StateSpace
        ``[N; D]`` (right) or ``[N, D]`` (left) as one realization with shared states (the
        realization the factors ``N`` and ``D`` are read from).
    side : {"right", "left"}
        Which side the factorization is on.

    See Also
    --------
    normalized_rcf, normalized_lcf : the normalized factorizations.
    weighted_normalized_factorization : the controller's ``{N_c, D_c}`` of [O14 (27)].
    robust_control_relevant_factorization : the model's ``{N^, D^}`` of [O14 (27)].
    dual_youla : the model set built from two of them.

    Examples
    --------
    >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[1.2]], [[1.0]], [[1.0]], [[0.0]])  # unstable
    >>> f = rb.normalized_rcf(P)                               # P = N D^-1, both stable
    >>> w = np.linspace(0, np.pi, 5)
    >>> G = jh.freqresp(f.N, w) / jh.freqresp(f.D, w)
    >>> stable = bool(jh.is_stable(f.N) and jh.is_stable(f.D))
    >>> f.side, stable, bool(np.allclose(G, jh.freqresp(P, w)))
    ('right', True, True)
    """

    _summary = ("side", "stacked")

    N: StateSpace
    D: StateSpace
    X: StateSpace
    Y: StateSpace
    stacked: StateSpace
    side: str


def _rows(sys: StateSpace, rows) -> StateSpace:
    A, B, C, D = mats(sys)
    return ss(A, B, C[rows], D[rows], sys.dt)


def _right(stacked: StateSpace, p: int, X: StateSpace, Y: StateSpace) -> CoprimeFactorization:
    n_out = stacked.n_outputs
    return CoprimeFactorization(
        _rows(stacked, slice(0, p)), _rows(stacked, slice(p, n_out)), X, Y, stacked, "right"
    )


def _left_from_right(f: CoprimeFactorization) -> CoprimeFactorization:
    """``P^T = N' D'^{-1}`` with ``X' N' + Y' D' = I`` gives ``P = D'^T^{-1} N'^T`` (left)."""
    return CoprimeFactorization(
        transpose(f.N),
        transpose(f.D),
        transpose(f.X),
        transpose(f.Y),
        transpose(f.stacked),
        "left",
    )


def _dare(A, B, Q, R, S, what: str) -> np.ndarray:
    try:
        X = scipy.linalg.solve_discrete_are(A, B, Q, R, s=S)
    except (np.linalg.LinAlgError, ValueError) as err:
        raise SolverError(
            f"{what}: the discrete Riccati equation has no stabilizing solution ({err}); "
            "check stabilizability/detectability and that there are no zeros on the unit circle"
        ) from err
    return (X + X.T) / 2


def _spectral_gain(A, B, X, S_cross, R) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``F = -(R + B^T X B)^{-1} (B^T X A + S^T)`` and ``H`` with ``H^T H = R + B^T X B``."""
    Rx = R + B.T @ X @ B
    Rx = (Rx + Rx.T) / 2
    F = -np.linalg.solve(Rx, B.T @ X @ A + S_cross.T)
    w, U = np.linalg.eigh(Rx)
    if np.min(w) <= 0:
        raise SolverError("the spectral factor is singular (R + B^T X B is not positive definite)")
    H = U @ np.diag(np.sqrt(w)) @ U.T  # symmetric square root
    return F, H, Rx


def _state_feedback_rcf(P: StateSpace) -> tuple[StateSpace, np.ndarray, np.ndarray]:
    """Normalized right coprime factorization ``[N; D]`` of ``P`` and its ``F``, ``Z``.

    Minimizing ``sum |y|^2 + |u|^2`` for ``x+ = A x + B u``, ``y = C x + D u`` gives the
    stabilizing ``X`` of ``X = A^T X A + C^T C - (A^T X B + C^T D)(I + D^T D + B^T X B)^{-1}
    (B^T X A + D^T C)``. With ``F`` the optimal gain and ``Z = (I + D^T D + B^T X B)^{-1/2}``,
    ``[N; D] = [C + D F; F] (zI - A - B F)^{-1} B Z + [D; I] Z`` is inner: the three
    discrete-time inner equations (ZDG96 Lemma 21.17) are the Riccati equation, ``F`` and ``Z``.
    """
    A, B, C, D = mats(P)
    q = B.shape[1]
    R = np.eye(q) + D.T @ D
    if P.n_states:
        X = _dare(A, B, C.T @ C, R, C.T @ D, "normalized coprime factorization")
    else:
        X = np.zeros((0, 0))
    F, H, _ = _spectral_gain(A, B, X, C.T @ D, R)
    Z = np.linalg.inv(H)
    stacked = ss(A + B @ F, B @ Z, np.vstack([C + D @ F, F]), np.vstack([D @ Z, Z]), P.dt)
    return stacked, F, Z


def _bezout_state_feedback(P: StateSpace, F, Z, L) -> tuple[StateSpace, StateSpace]:
    """``X N + Y D = I`` for ``[N; D]`` of :func:`_state_feedback_rcf`.

    ``v = Z^{-1} (u - F x)``, with ``x`` rebuilt from ``(u, y)`` by the observer
    ``x^+ = (A + L C) x + (B + L D) u - L y``, which is exact from rest; ``A + L C`` stable.
    """
    A, B, C, D = mats(P)
    Zi = np.linalg.inv(Z)
    AL = A + L @ C
    X = ss(AL, -L, -Zi @ F, np.zeros((Zi.shape[0], C.shape[0])), P.dt)
    Y = ss(AL, B + L @ D, -Zi @ F, Zi, P.dt)
    return X, Y


def normalized_rcf(P: SystemLike) -> CoprimeFactorization:
    """Normalized right coprime factorization ``P = N D^{-1}``, ``N^* N + D^* D = I``.

    By the discrete-time Riccati formulas ([1]_ Sec. 21.5, in discrete time: the stabilizing
    solution of the Riccati equation of ``min sum |y|^2 + |u|^2`` gives the state feedback
    that makes ``[N; D]`` inner); the Bezout partners use the observer gain of
    :func:`normalized_lcf`.

    Parameters
    ----------
    P : StateSpace, shape (p, q)
        Discrete-time system, stabilizable and detectable.

    Returns
    -------
    factorization : CoprimeFactorization
        ``side="right"``: ``N`` (p, q), ``D`` (q, q), both stable with ``[N; D]`` inner, and
        ``X`` (q, p), ``Y`` (q, q) with ``X N + Y D = I``.

    See Also
    --------
    normalized_lcf : the left factorization ``P = D^{-1} N``.
    weighted_normalized_factorization : the same with ``W [D; -N]`` inner.
    CoprimeFactorization : the fields returned.

    References
    ----------
    .. [1] K. Zhou, J. C. Doyle and K. Glover, "Robust and Optimal Control," Prentice Hall,
       1996. Sec. 5.4 (Bezout identities), Sec. 21.5.

    Examples
    --------
    >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[1.2]], [[1.0]], [[1.0]], [[0.0]])  # unstable
    >>> f = rb.normalized_rcf(P)
    >>> G = jh.freqresp(f.stacked, np.linspace(0, np.pi, 5))  # [N; D] on the unit circle
    >>> bool(np.allclose(np.einsum("kij,kil->kjl", G.conj(), G), 1.0))
    True
    """
    P = check_system("P", P)
    stacked, F, Z = _state_feedback_rcf(P)
    _, _, L = _dual_gain(P)
    X, Y = _bezout_state_feedback(P, F, Z, L)
    return _right(stacked, P.n_outputs, X, Y)


def _dual_gain(P: StateSpace):
    """The normalized RCF of ``P^T``; ``L = F'^T`` makes ``A + L C`` stable."""
    Pt = transpose(P)
    stacked, F, Z = _state_feedback_rcf(Pt)
    return stacked, (F, Z), F.T


def normalized_lcf(P: SystemLike) -> CoprimeFactorization:
    """Normalized left coprime factorization ``P = D^{-1} N``, ``N N^* + D D^* = I``.

    The transpose of the normalized right factorization of ``P^T`` (:func:`normalized_rcf`).

    Parameters
    ----------
    P : StateSpace, shape (p, q)
        Discrete-time system, stabilizable and detectable.

    Returns
    -------
    factorization : CoprimeFactorization
        ``side="left"``: ``N`` (p, q), ``D`` (p, p), both stable with ``[N, D]`` co-inner,
        and ``X`` (q, p), ``Y`` (p, p) with ``N X + D Y = I``.

    See Also
    --------
    normalized_rcf : the right factorization ``P = N D^{-1}``.
    weighted_normalized_lcf : the same with ``[N, D] V`` co-inner.
    CoprimeFactorization : the fields returned.

    Examples
    --------
    >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[1.2]], [[1.0]], [[1.0]], [[0.0]])
    >>> f = rb.normalized_lcf(P)
    >>> G = jh.freqresp(f.stacked, np.linspace(0, np.pi, 5))  # [N, D] on the unit circle
    >>> bool(np.allclose(G @ np.conj(np.swapaxes(G, -1, -2)), 1.0))
    True
    """
    P = check_system("P", P)
    return _left_from_right(normalized_rcf(transpose(P)))


def _inner_outer(G: StateSpace, what: str):
    """Inner-outer factorization of a stable tall ``G = G_i G_o`` by a Riccati equation.

    The stabilizing ``X`` of the Riccati equation of ``min sum |G v|^2`` with ``Q = C^T C``,
    ``R = D^T D``, ``S = C^T D`` gives ``F`` and ``H`` (``H^T H = R + B^T X B``); then
    ``G_o = (A, B, -H F, H)`` is outer (its inverse ``(A + B F, B H^{-1}, F, H^{-1})`` is
    stable) and ``G_i = G G_o^{-1} = (A + B F, B H^{-1}, C + D F, D H^{-1})`` is inner. Needs
    ``G`` stable with full column rank on the unit circle.
    """
    A, B, C, D = mats(G)
    if spectral_radius(A) >= 1:
        raise UnstableSystemError(f"{what}: the system to factor must be stable")
    X = _dare(A, B, C.T @ C, D.T @ D, C.T @ D, what) if G.n_states else np.zeros((0, 0))
    F, H, _ = _spectral_gain(A, B, X, C.T @ D, D.T @ D)
    return F, H


def _weighted_rcf(K: StateSpace, S: StateSpace, what: str) -> CoprimeFactorization:
    """Right coprime factorization ``[N; D]`` of ``K`` with ``S [N; D]`` inner.

    Start from the normalized ``[N0; D0]`` (state ``x0``), factor ``G = S [N0; D0]`` into
    ``G_i G_o`` and take ``[N; D] = [N0; D0] G_o^{-1}``. That product needs no new states: the
    first block of the state of ``G_o^{-1}`` (states ``[x0; x_S]`` of ``G``) obeys the same
    recursion as ``x0`` driven by the output of ``G_o^{-1}``, so from rest they coincide and
    ``[N; D] = (A_G + B_G F, B_G H^{-1}, [C0, 0] + D0 F, D0 H^{-1})``.
    """
    nd0, F0, Z0 = _state_feedback_rcf(K)
    _, _, L0 = _dual_gain(K)
    X0, Y0 = _bezout_state_feedback(K, F0, Z0, L0)
    G = cascade(nd0, S)
    F, H = _inner_outer(G, what)
    AG, BG, _, _ = mats(G)
    A0, _, C0, D0 = mats(nd0)
    Hi = np.linalg.inv(H)
    C0x = np.hstack([C0, np.zeros((C0.shape[0], AG.shape[0] - A0.shape[0]))])
    stacked = ss(AG + BG @ F, BG @ Hi, C0x + D0 @ F, D0 @ Hi, K.dt)
    # Bezout: (G_o X0) N + (G_o Y0) D = G_o (X0 N0 + Y0 D0) G_o^{-1} = I
    Go = ss(AG, BG, -H @ F, H, K.dt)
    return _right(stacked, K.n_outputs, cascade(X0, Go), cascade(Y0, Go))


def _weights(name_y, W_y, name_u, W_u, W, name, p, q, dt) -> StateSpace:
    if W is not None:
        if W_y is not None or W_u is not None:
            raise InputError(f"give either {name} or ({name_y}, {name_u}), not both")
        return check_weight(name, W, p + q, dt)
    Wy = check_weight(name_y, W_y, p, dt)
    Wu = check_weight(name_u, W_u, q, dt)
    return connect(
        [Wy, Wu], np.zeros((p + q, p + q)), np.eye(p + q), np.eye(p + q), np.zeros((p + q,) * 2)
    )


def weighted_normalized_factorization(
    C: SystemLike, W_u: WeightLike = None, W_y: WeightLike = None, *, W: WeightLike = None
) -> CoprimeFactorization:
    """The ``(W_u, W_y)``-normalized right coprime factorization ``C = N_c D_c^{-1}`` [OB12].

    ``{N_c, D_c}`` is a right coprime factorization of the controller with ``W [D_c; -N_c]``
    inner [1]_ (Def. 4), ``W = diag(W_y, W_u)`` the output weight of [O14 (7)] (in [O14]
    Sec. II-C: ``W_y = W2``, ``W_u = W1^{-1}``). This is the factor ``M21 = W [D_c; -N_c]``
    through which ``Delta_u`` enters the weighted closed loop in the dual-Youla set
    [O14 (27)] [2]_; being inner, it does not amplify ``Delta_u``, which is half of the bound
    [O14 (28)].

    Parameters
    ----------
    C : StateSpace, shape (q, p)
        Discrete-time controller (stabilizable and detectable).
    W_u : StateSpace or array_like, optional
        ``(q, q)`` stable, minimum-phase weight on the plant input ``u`` (``None``, the
        default: identity).
    W_y : StateSpace or array_like, optional
        ``(p, p)`` stable, minimum-phase weight on the plant output ``y`` (``None``, the
        default: identity).
    W : StateSpace or array_like, optional
        A full ``(p + q) x (p + q)`` weight on ``[y; u]`` instead of ``diag(W_y, W_u)``
        (keyword-only; not together with ``W_u``, ``W_y``).

    Returns
    -------
    factorization : CoprimeFactorization
        ``side="right"``: ``N`` = ``N_c`` (q, p), ``D`` = ``D_c`` (p, p), with
        ``W [D_c; -N_c]`` inner; for identity weights, the normalized right coprime
        factorization of ``C``.

    See Also
    --------
    normalized_rcf : the unweighted normalized factorization.
    weighted_normalized_lcf : the left, input-weighted counterpart ``{N~_c, D~_c}``.
    robust_control_relevant_factorization : the model's half of [O14 (27)].
    dual_youla : the model set that uses both.

    References
    ----------
    .. [1] T. Oomen and O. Bosgra, "System identification for achieving robust performance,"
       Automatica 48(9):1975-1987, 2012 (ref. [20] of [O14]). Def. 4.
    .. [2] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (7), (27)-(28).

    Examples
    --------
    >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> C = jh.StateSpace([[0.5]], [[1.0]], [[0.3]], [[0.2]])
    >>> Wy = jh.StateSpace([[0.8]], [[1.0]], [[0.5]], [[2.0]])
    >>> f = rb.weighted_normalized_factorization(C, W_u=[[0.5]], W_y=Wy)
    >>> w = np.linspace(0, np.pi, 7)
    >>> Wyf = jh.freqresp(Wy, w)
    >>> g = np.concatenate([Wyf @ jh.freqresp(f.D, w), 0.5 * jh.freqresp(f.N, w)], 1)
    >>> bool(np.allclose(np.einsum("kij,kil->kjl", g.conj(), g), 1.0))  # inner
    True
    """
    C = check_system("C", C)
    q, p = C.shape
    Wt = _weights("W_y", W_y, "W_u", W_u, W, "W", p, q, C.dt)
    # the stacked factors are [N_c; D_c]; W acts on [D_c; -N_c]
    perm = np.zeros((p + q, q + p))
    perm[:p, q:] = np.eye(p)
    perm[p:, :q] = -np.eye(q)
    S = cascade(gain(perm, C.dt), Wt)
    return _weighted_rcf(C, S, "(W_u, W_y)-normalized factorization of C")


def weighted_normalized_lcf(
    C: SystemLike, V_y: WeightLike = None, V_u: WeightLike = None, *, V: WeightLike = None
) -> CoprimeFactorization:
    """The left coprime factorization ``C = D~_c^{-1} N~_c`` with ``[N~_c, D~_c] V`` co-inner.

    ``V = diag(V_y, V_u)`` is the input weight of [O14 (7)] on ``[r2; r1]``. This factor is
    ``M12 = [N~_c, D~_c] V``, through which the exogenous inputs reach ``Delta_u`` in the
    dual-Youla set; being co-inner it does not amplify, the other half of [O14 (28)]. It
    defines the robust-control-relevant factorization of the model, see
    :func:`robust_control_relevant_factorization`.

    Parameters
    ----------
    C : StateSpace, shape (q, p)
        Discrete-time controller.
    V_y : StateSpace or array_like, optional
        ``(p, p)`` weight on ``r2`` (``None``, the default: identity).
    V_u : StateSpace or array_like, optional
        ``(q, q)`` weight on ``r1`` (``None``, the default: identity).
    V : StateSpace or array_like, optional
        A full ``(p + q) x (p + q)`` input weight instead of ``diag(V_y, V_u)`` (keyword-only;
        not together with ``V_y``, ``V_u``).

    Returns
    -------
    factorization : CoprimeFactorization
        ``side="left"``: ``N`` = ``N~_c`` (q, p), ``D`` = ``D~_c`` (q, q), with
        ``[N~_c, D~_c] V`` co-inner.

    See Also
    --------
    weighted_normalized_factorization : the right, output-weighted counterpart.
    robust_control_relevant_factorization : the model factorization it defines.
    normalized_lcf : the unweighted left factorization.

    Examples
    --------
    >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> C = jh.StateSpace([[0.5]], [[1.0]], [[0.3]], [[0.2]])
    >>> f = rb.weighted_normalized_lcf(C, V_y=[[3.0]])
    >>> g = jh.freqresp(f.stacked, np.linspace(0, np.pi, 7)) @ np.diag([3.0, 1.0])
    >>> bool(np.allclose(g @ np.conj(np.swapaxes(g, -1, -2)), 1.0))  # co-inner
    True
    """
    C = check_system("C", C)
    q, p = C.shape
    Vt = _weights("V_y", V_y, "V_u", V_u, V, "V", p, q, C.dt)
    # [N~, D~] V co-inner  <=>  V^T [N~^T; D~^T] inner, a right factorization of C^T
    right = _weighted_rcf(transpose(C), transpose(Vt), "V-normalized factorization of C")
    return _left_from_right(right)


def robust_control_relevant_factorization(
    P_hat: SystemLike, C: SystemLike, V: WeightLike = None
) -> CoprimeFactorization:
    """The robust-control-relevant right coprime factorization of the model [OB12, Sec. 3.3].

    ``[N^; D^] = [P^; I] (D~_c + N~_c P^)^{-1}``, with ``{N~_c, D~_c}`` the left coprime
    factorization of ``C`` for which ``[N~_c, D~_c] V`` is co-inner
    (:func:`weighted_normalized_lcf`). Then ``D^ + C N^ = D~_c^{-1}``, so the factor of the
    dual-Youla set [O14 (27)] that carries the exogenous inputs to ``Delta_u``,
    ``(D^ + C N^)^{-1} [C, I] V = [N~_c, D~_c] V``, is co-inner, which with
    :func:`weighted_normalized_factorization` gives the bound [O14 (28)] [1]_, [2]_.

    Parameters
    ----------
    P_hat : StateSpace, shape (p, q)
        Nominal model.
    C : StateSpace, shape (q, p)
        Controller that internally stabilizes ``P_hat``.
    V : StateSpace or array_like, optional
        ``(p + q) x (p + q)`` input weight of [O14 (7)] (``None``, the default: identity).

    Returns
    -------
    factorization : CoprimeFactorization
        ``side="right"``: ``N`` = ``N^`` (p, q), ``D`` = ``D^`` (q, q); the Bezout partners
        are the controller factors, ``X = N~_c``, ``Y = D~_c`` (``N~_c N^ + D~_c D^ = I``).

    Raises
    ------
    UnstableSystemError
        If ``C`` does not internally stabilize ``P_hat``.

    See Also
    --------
    weighted_normalized_factorization : the controller's half of [O14 (27)].
    weighted_normalized_lcf : the left factorization of ``C`` it is built from.
    CoprimeFactorization : the fields returned.
    dual_youla : the model set built on it.

    Notes
    -----
    Realized as the closed loop of ``P^`` with the controller written as
    ``N~_c y + D~_c u = g``: its state matrix is the closed-loop matrix (order of ``P^`` plus
    that of the factorization), so the factors are stable exactly when the loop is.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (27)-(28), Sec. IV-C.
    .. [2] T. Oomen and O. Bosgra, "System identification for achieving robust performance,"
       Automatica 48(9):1975-1987, 2012 (ref. [20] of [O14]). Sec. 3.3.

    Examples
    --------
    >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[1.2]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.7]])
    >>> f = rb.robust_control_relevant_factorization(P, C)
    >>> w = np.linspace(0.1, 3, 4)
    >>> P_fac = jh.freqresp(f.N, w) / jh.freqresp(f.D, w)
    >>> bool(np.allclose(P_fac, jh.freqresp(P, w)))
    True
    """
    P_hat = check_system("P_hat", P_hat)
    C = check_system("C", C, P_hat.dt)
    p, q = P_hat.shape
    if C.shape != (q, p):
        raise ShapeError(
            f"C must have shape ({q}, {p}) for P_hat of shape {P_hat.shape}, got {C.shape}"
        )
    Vt = check_weight("V", V, p + q, P_hat.dt)
    lcf = weighted_normalized_lcf(C, V=Vt)
    # N~ y + D~ u = g, solved for u: inputs [y; g], output u
    ctrl = swap(lcf.stacked, inputs=range(p, p + q), outputs=range(q))
    K = np.zeros((q + p + q, p + q))
    K[:q, p:] = np.eye(q)  # plant input = u
    K[q : q + p, :p] = np.eye(p)  # controller reads y
    E = np.zeros((q + p + q, q))
    E[q + p :] = np.eye(q)  # g
    stacked = connect([P_hat, ctrl], K, E, np.eye(p + q), np.zeros((p + q, q)))
    if spectral_radius(mats(stacked)[0]) >= 1:
        raise UnstableSystemError(
            "C does not internally stabilize P_hat (closed-loop spectral radius "
            f"{spectral_radius(mats(stacked)[0]):.6g} >= 1)"
        )
    return _right(stacked, p, lcf.N, lcf.D)
