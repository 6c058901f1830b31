"""The four-block closed loop T(P, C) of (8) and the control criterion (7) of Oomen et al. 2014."""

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
    """The four-block closed loop ``T(P, C) = [P; I] (I + C P)^{-1} [C  I]`` of (8).

    Parameters
    ----------
    P : (p, q) discrete-time plant (any system :func:`jaxhinf.as_statespace` accepts).
    C : (q, p) discrete-time controller with the same sample time.

    Returns
    -------
    StateSpace
        ``(p + q) x (p + q)``: inputs ``[r2; r1]`` (``r2`` a reference added to the measured
        output, ``r1`` the input disturbance ``d`` of Fig. 3), outputs ``[y; u]``.

    Notes
    -----
    Sign convention (negative feedback, as in (8) and Fig. 7): ``u = r1 + C (r2 - y)``,
    ``y = P u``. Then ``u = (I + C P)^{-1} (C r2 + r1)`` and ``y = P u``, which is (8). The
    realization has the stacked states of ``P`` and ``C``; its state matrix is the closed-loop
    matrix, so its poles are the closed-loop poles and it is stable exactly when the loop is
    internally stable (for stabilizable and detectable realizations of ``P`` and ``C``).

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> T = rb.four_block(P, C)
    >>> T.shape  # [r2; r1] -> [y; u]
    (2, 2)
    >>> round(float(jh.freqresp(T, [0.0])[0, 1, 1].real), 6)  # (1 + C P)^{-1} at z = 1: 1 / (1 + 0.8)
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
    """Whether the feedback loop of (8) is internally stable (closed-loop poles in ``|z| < 1``).

    Parameters
    ----------
    P : (p, q) plant; C : (q, p) controller (same sample time), in the loop of
        :func:`four_block`.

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
    """The control criterion ``J = ||W T(P, C) V||_inf`` of (7).

    Attributes
    ----------
    value : ``J``; ``inf`` when the loop is not internally stable.
    stable : whether the loop ``(P, C)`` is internally stable.
    frequency : frequency of the peak, rad/sample (``nan`` if unstable).
    frequency_hz : the same in Hz (``dt`` of the systems).
    spectral_radius : largest closed-loop pole modulus (``>= 1`` means unstable).

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> res = rb.criterion(P, C)  # J = ||T(P, C)||_inf of (7)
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
    """``W T(P, C) V`` as one system (the weighted closed loop of (7)).

    ``W`` and ``V`` are ``(p + q) x (p + q)`` stable weights: ``None`` (identity), a matrix or
    a system, e.g. ``W = diag(W2, W1^{-1})``, ``V = diag(W2^{-1}, W1)`` of Sec. II-C.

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
    """The control criterion ``J(P, C) = ||W T(P, C) V||_inf`` of (7), by SLICOT AB13DD.

    Parameters
    ----------
    P : (p, q) plant; C : (q, p) controller (same sample time).
    W, V : ``(p + q) x (p + q)`` stable weights on the outputs ``[y; u]`` and the inputs
        ``[r2; r1]`` of ``T`` (``None``: identity; a matrix; or a system).

    Returns
    -------
    CriterionResult
        ``value`` is ``inf`` and ``stable`` is ``False`` when the loop is not internally
        stable: the closed loop then has no finite H-infinity norm (it is not returned as a
        number).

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
