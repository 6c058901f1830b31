"""The four-block closed loop T(P, C) of [O14 (8)] and the control criterion [O14 (7)]."""

from __future__ import annotations

import numpy as np

from .._errors import ShapeError
from .._hinf import hinf_norm
from .._result import result
from .._system._statespace import StateSpace, SystemLike
from ._util import (
    WeightLike,
    cascade,
    check_system,
    check_weight,
    connect,
    mats,
    spectral_radius,
)


def plant_and_controller(
    P: SystemLike, C: SystemLike, names: tuple[str, str] = ("P", "C")
) -> tuple[StateSpace, StateSpace]:
    P = check_system(names[0], P)
    C = check_system(names[1], C, P.dt)
    p, q = P.shape
    if C.shape != (q, p):
        raise ShapeError(
            f"{names[1]} must map the {p} outputs of {names[0]} to its {q} inputs, i.e. have "
            f"shape ({q}, {p}); got {C.shape}"
        )
    return P, C


def four_block(P: SystemLike, C: SystemLike) -> StateSpace:
    """The four-block closed loop ``T(P, C) = [P; I] (I + C P)^{-1} [C  I]`` of [O14 (8)].

    The four closed-loop maps of the loop of [O14] Fig. 3 at once: the process sensitivity,
    the complementary sensitivity, the sensitivity and the control sensitivity, whose weighted
    norm is the control criterion [O14 (7)] [1]_.

    Parameters
    ----------
    P : StateSpace, shape (p, q)
        Discrete-time plant (any system :func:`jaxhinf.as_statespace` accepts).
    C : StateSpace, shape (q, p)
        Discrete-time controller with the same sample time.

    Returns
    -------
    T : StateSpace, shape (p + q, p + q)
        Inputs ``[r2; r1]`` (``r2`` a reference added to the measured output, ``r1`` the
        input disturbance ``d`` of [O14] Fig. 3), outputs ``[y; u]``; its states are those of
        ``P`` and ``C`` stacked.

    See Also
    --------
    weighted_four_block : ``W T(P, C) V``, the system whose norm is the criterion.
    criterion : its weighted H-infinity norm, ``J(P, C)``.
    internally_stable : whether the loop is stable (the poles of ``T``).

    Notes
    -----
    Sign convention (negative feedback, as in [O14 (8)] and [O14] Fig. 7):
    ``u = r1 + C (r2 - y)``, ``y = P u``. Then ``u = (I + C P)^{-1} (C r2 + r1)`` and
    ``y = P u``, which is [O14 (8)]. The realization has the stacked states of ``P`` and
    ``C``; its state matrix is the closed-loop matrix, so its poles are the closed-loop poles
    and it is stable exactly when the loop is internally stable (for stabilizable and
    detectable realizations of ``P`` and ``C``).

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (7)-(8), Fig. 3.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> T = rb.four_block(P, C)
    >>> T.shape  # [r2; r1] -> [y; u]
    (2, 2)
    >>> round(float(jh.freqresp(T, [0.0])[0, 1, 1].real), 6)  # (1 + C P)^-1 at z = 1: 1/1.8
    0.555556
    """
    P, C = plant_and_controller(P, C)
    p, q = P.shape
    # blocks [P, C]: block inputs v = [u_P; e_C], outputs [y_P; c]; external w = [r2; r1]
    K = np.zeros((q + p, p + q))
    K[:q, p:] = np.eye(q)  # u_P = r1 + c
    K[q:, :p] = -np.eye(p)  # e_C = r2 - y
    E = np.zeros((q + p, p + q))
    E[:q, p:] = np.eye(q)
    E[q:, :p] = np.eye(p)
    F = np.zeros((p + q, p + q))
    F[:p, :p] = np.eye(p)  # y
    F[p:, p:] = np.eye(q)  # u = r1 + c
    G = np.zeros((p + q, p + q))
    G[p:, p:] = np.eye(q)
    return connect([P, C], K, E, F, G)


def internally_stable(P: SystemLike, C: SystemLike) -> bool:
    """Whether the loop of [O14 (8)] is internally stable (closed-loop poles in ``|z| < 1``).

    Parameters
    ----------
    P : StateSpace, shape (p, q)
        Plant, in the loop of :func:`four_block`.
    C : StateSpace, shape (q, p)
        Controller (same sample time).

    Returns
    -------
    stable : bool
        ``True`` when every pole of :func:`four_block`'s realization (the closed-loop poles)
        lies strictly inside the unit circle.

    See Also
    --------
    four_block : the closed loop whose poles are checked.
    criterion : ``J(P, C)``, ``inf`` exactly when this is ``False``.
    CriterionResult : carries the same verdict as ``stable``.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[1.5]], [[1.0]], [[1.0]], [[0.0]])  # unstable plant
    >>> rb.internally_stable(P, jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[1.0]]))
    True
    """
    return spectral_radius(mats(four_block(P, C))[0]) < 1.0


@result
class CriterionResult:
    """The control criterion ``J = ||W T(P, C) V||_inf`` of [O14 (7)].

    Attributes
    ----------
    value : float
        ``J``; ``inf`` when the loop is not internally stable.
    stable : bool
        Whether the loop ``(P, C)`` is internally stable.
    frequency : float
        Frequency of the peak, rad/sample (``nan`` if unstable).
    frequency_hz : float
        The same in Hz (``dt`` of the systems).
    spectral_radius : float
        Largest closed-loop pole modulus (``>= 1`` means unstable).

    See Also
    --------
    criterion : which returns it.
    internally_stable : the ``stable`` verdict alone.
    weighted_four_block : the system whose norm ``value`` is.
    jaxhinf.HinfResult : the plain H-infinity norm result behind it.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> res = rb.criterion(P, C)  # J = ||T(P, C)||_inf of [O14 (7)]
    >>> round(float(res.value), 6), res.stable, round(float(res.spectral_radius), 3)
    (1.765135, True, 0.1)
    """

    _summary = ("value", "stable", "frequency_hz", "spectral_radius")

    value: float
    stable: bool
    frequency: float
    frequency_hz: float
    spectral_radius: float


def weighted_four_block(
    P: SystemLike, C: SystemLike, W: WeightLike = None, V: WeightLike = None
) -> StateSpace:
    """``W T(P, C) V`` as one system (the weighted closed loop of [O14 (7)]).

    ``W`` and ``V`` are ``(p + q) x (p + q)`` stable weights: ``None`` (identity), a matrix or
    a system, e.g. ``W = diag(W2, W1^{-1})``, ``V = diag(W2^{-1}, W1)`` of [O14] Sec. II-C
    [1]_.

    Parameters
    ----------
    P : StateSpace, shape (p, q)
        Plant.
    C : StateSpace, shape (q, p)
        Controller (same sample time).
    W, V : StateSpace or array_like, optional
        ``(p + q) x (p + q)`` weights on the outputs ``[y; u]`` and the inputs ``[r2; r1]``
        of ``T`` (``None``, the default: identity; a matrix; or a system).

    Returns
    -------
    M : StateSpace, shape (p + q, p + q)
        The cascade ``V``, :func:`four_block`, ``W`` (its order is the sum of theirs); its
        H-infinity norm is ``J(P, C)``.

    See Also
    --------
    four_block : the unweighted ``T(P, C)``.
    criterion : the norm of this system, by SLICOT.
    dual_youla : the model set whose ``M22`` is this system.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (7)-(8), Sec. II-C.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> rb.weighted_four_block(P, C, W=[[2.0, 0], [0, 1.0]]).shape
    (2, 2)
    """
    P, C = plant_and_controller(P, C)
    n = sum(P.shape)
    W = check_weight("W", W, n, P.dt)
    V = check_weight("V", V, n, P.dt)
    return cascade(V, four_block(P, C), W)


def criterion(
    P: SystemLike, C: SystemLike, W: WeightLike = None, V: WeightLike = None
) -> CriterionResult:
    """The control criterion ``J(P, C) = ||W T(P, C) V||_inf`` of [O14 (7)], by SLICOT AB13DD.

    The performance of a controller ``C`` on a plant ``P`` in the loop-shaping form of
    [O14] Sec. II-C [1]_; [O14] Table I lists it for the model (``J(P^, C)``).

    Parameters
    ----------
    P : StateSpace, shape (p, q)
        Plant.
    C : StateSpace, shape (q, p)
        Controller (same sample time).
    W, V : StateSpace or array_like, optional
        ``(p + q) x (p + q)`` stable weights on the outputs ``[y; u]`` and the inputs
        ``[r2; r1]`` of ``T`` (``None``, the default: identity; a matrix; or a system).

    Returns
    -------
    result : CriterionResult
        ``value`` is ``J`` (with the peak's ``frequency`` and ``frequency_hz``); ``value`` is
        ``inf`` and ``stable`` is ``False`` when the loop is not internally stable: the closed
        loop then has no finite H-infinity norm (it is not returned as a number).

    See Also
    --------
    CriterionResult : the fields returned.
    weighted_four_block : the system whose norm this is.
    internally_stable : the stability check alone.
    jaxhinf.hinf_norm : the H-infinity norm of any system.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (7)-(8), Sec. II-C, Table I.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> res = rb.criterion(P, C)
    >>> res.stable, round(float(res.value), 6)
    (True, 1.765135)
    >>> rb.criterion(P, jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[-2.0]])).value  # unstable loop
    inf
    """
    M = weighted_four_block(P, C, W, V)
    T = four_block(P, C)
    rho = spectral_radius(mats(T)[0])
    if rho >= 1.0:
        return CriterionResult(float("inf"), False, float("nan"), float("nan"), rho)
    res = hinf_norm(M, method="slicot")
    return CriterionResult(
        float(res.gamma), True, float(res.frequency), float(res.frequency_hz), rho
    )
