"""The generalized plants of the H-infinity syntheses: the four-block problem [O14 (7)] of a
nominal model and the uncertain plant of the dual-Youla set [O14 (27)] ([O14] Sec. VI)."""

from __future__ import annotations

import numpy as np

from .._errors import (
    InputTypeError,
)
from .._system._statespace import StateSpace, SystemLike
from ._dual_youla import DualYoula
from ._util import WeightLike, check_system, check_weight, connect, swap


def four_block_generalized_plant(
    P_hat: SystemLike, W: WeightLike = None, V: WeightLike = None
) -> StateSpace:
    """Generalized plant of ``min_C ||W T(P^, C) V||_inf``: ``F_l(G, C) = W T(P^, C) V``.

    Inputs ``[w (p + q); c (q)]`` (``V w = [r2; r1]``, ``c`` the controller output), outputs
    ``[z (p + q); e (p)]`` with ``z = W [y; u]``, ``u = r1 + c``, ``y = P^ u`` and the
    measurement ``e = r2 - y``; with ``c = C e`` this is the loop of [O14 (8)].

    Parameters
    ----------
    P_hat : StateSpace, shape (p, q)
        Discrete-time model.
    W, V : StateSpace or array_like, optional
        ``(p + q) x (p + q)`` weights of [O14 (7)] (``None``, the default: identity; a matrix
        or a stable system).

    Returns
    -------
    G : StateSpace
        ``(p + q + p) x (p + q + q)`` generalized plant (states of ``V``, ``P_hat`` and
        ``W``); its last ``q`` inputs are the control, its last ``p`` outputs the measurement.

    See Also
    --------
    hinf_synthesis : the synthesis on this plant.
    hinf_controller : any generalized plant's H-infinity controller.
    weighted_four_block : ``F_l(G, C)`` for a given ``C``.
    uncertain_generalized_plant : the same with the model set's ``Delta`` channel.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> rb.four_block_generalized_plant(P).shape
    (3, 3)
    """
    P_hat = check_system("P_hat", P_hat)
    p, q = P_hat.shape
    m = p + q
    Wb = check_weight("W", W, m, P_hat.dt)
    Vb = check_weight("V", V, m, P_hat.dt)
    # block outputs [wt (m); y (p); z (m)], block inputs [vV (m); u (q); vW (m)]
    K = np.zeros((m + q + m, m + p + m))
    K[m : m + q, p:m] = np.eye(q)  # u = r1 (+ c)
    K[m + q : m + q + p, m : m + p] = np.eye(p)  # W reads y
    K[m + q + p :, p:m] = np.eye(q)  # and u
    E = np.zeros((m + q + m, m + q))
    E[:m, :m] = np.eye(m)
    E[m : m + q, m:] = np.eye(q)
    E[m + q + p :, m:] = np.eye(q)
    F = np.zeros((m + p, m + p + m))
    F[:m, m + p :] = np.eye(m)
    F[m:, :p] = np.eye(p)  # e = r2 - y
    F[m:, m : m + p] = -np.eye(p)
    return connect([Vb, P_hat, Wb], K, E, F, np.zeros((m + p, m + q)))


def uncertain_generalized_plant(model_set: DualYoula) -> StateSpace:
    """Generalized plant of ``W T(P(Delta), C) V`` for any controller ``C`` on the set [O14 (27)].

    Inputs ``[w_Delta (p); w (p + q); c (q)]``, outputs ``[z_Delta (q); z (p + q); e (p)]``
    with ``w_Delta = Delta z_Delta``: ``y = N^ g + D_c w_Delta``, ``u = D^ g - N_c w_Delta``,
    ``z_Delta = g`` (so ``P(Delta) = (N^ + D_c Delta)(D^ - N_c Delta)^{-1}``), ``u = r1 + c``,
    ``e = r2 - y``, ``z = W [y; u]``, ``V w = [r2; r1]``. Closing ``c = C^exp e`` gives the
    ``M^`` of :meth:`DualYoula.generalized_plant` (``M11 = 0``); any other ``C`` gives an LFT
    with ``M11 != 0``, whose robust stability and performance [O14 (26)] need mu.

    Parameters
    ----------
    model_set : DualYoula
        The model set, from :func:`dual_youla`.

    Returns
    -------
    G : StateSpace
        ``(q + p + q + p) x (p + p + q + q)`` generalized plant, inputs
        ``[w_Delta; w; c]`` and outputs ``[z_Delta; z; e]`` as above.

    See Also
    --------
    robust_synthesis : the D-K iteration on this plant.
    worst_case_performance : the skewed-mu bound of ``F_l(G, C)``.
    DualYoula : the model set it encodes.
    four_block_generalized_plant : the plant without ``Delta``.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> rb.uncertain_generalized_plant(rb.dual_youla(P, C)).shape
    (4, 4)
    """
    if not isinstance(model_set, DualYoula):
        raise InputTypeError(
            f"model_set must be a DualYoula (jaxhinf.robust.dual_youla), got {type(model_set).__name__}"
        )
    p, q = model_set.shape
    m = p + q
    nd = model_set.model.stacked  # g -> [n^; d^]
    dcnc = model_set._dc_nc()  # w_Delta -> [dc; nc]
    Kc = np.zeros((q + p, p + q + p + q))
    E = np.zeros((q + p, q + p))
    E[:q, :q] = np.eye(q)
    E[q:, q:] = np.eye(p)
    F = np.zeros((p + q, p + q + p + q))
    F[:p, :p] = np.eye(p)  # y = n^ + dc
    F[:p, p + q : p + q + p] = np.eye(p)
    F[p:, p : p + q] = np.eye(q)  # u = d^ - nc
    F[p:, p + q + p :] = -np.eye(q)
    S = connect([nd, dcnc], Kc, E, F, np.zeros((p + q, q + p)))  # [g; w_Delta] -> [y; u]
    H = swap(S, inputs=range(q), outputs=range(p, p + q))  # [w_Delta; u] -> [y; g]
    Wb, Vb = model_set.W, model_set.V
    # block outputs [wt (m); y (p); g (q); z (m)], block inputs [vV (m); wD (p); u (q); vW (m)]
    n_in, n_out = m + p + q + m, m + p + q + m
    K = np.zeros((n_in, n_out))
    K[m + p : m + p + q, p:m] = np.eye(q)  # u = r1 (+ c)
    K[m + p + q : m + p + q + p, m : m + p] = np.eye(p)  # W reads y
    K[m + p + q + p :, p:m] = np.eye(q)  # and u
    E = np.zeros((n_in, p + m + q))
    E[:m, p : p + m] = np.eye(m)  # V reads w
    E[m : m + p, :p] = np.eye(p)  # w_Delta
    E[m + p : m + p + q, p + m :] = np.eye(q)  # c
    E[m + p + q + p :, p + m :] = np.eye(q)
    F = np.zeros((q + m + p, n_out))
    F[:q, m + p : m + p + q] = np.eye(q)  # z_Delta = g
    F[q : q + m, m + p + q :] = np.eye(m)  # z
    F[q + m :, :p] = np.eye(p)  # e = r2 - y
    F[q + m :, m : m + p] = -np.eye(p)
    return connect([Vb, H, Wb], K, E, F, np.zeros((q + m + p, p + m + q)))


# -- guarded H-infinity synthesis --------------------------------------------------------------
