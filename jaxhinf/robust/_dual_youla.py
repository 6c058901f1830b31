"""The dual-Youla model set [O14 (27)], Delta_o of [O14 (29)] and the worst-case bound [O14 (28)].

Oomen, van der Maas, Rojas, Hjalmarsson 2014 ([O14]), Sec. IV-C, with the factorizations of
Oomen & Bosgra 2012 ([20] there; see ``_coprime``).
"""

from __future__ import annotations

import numpy as np

from .._errors import InputError, ShapeError, UnstableSystemError
from .._hinf import hinf_norm
from .._result import result
from .._system._statespace import StateSpace, SystemLike
from ._coprime import (
    CoprimeFactorization,
    robust_control_relevant_factorization,
    weighted_normalized_factorization,
    weighted_normalized_lcf,
)
from ._four_block import CriterionResult, criterion, plant_and_controller, weighted_four_block
from ._util import (
    WeightLike,
    cascade,
    check_system,
    check_weight,
    connect,
    mats,
    spectral_radius,
    ss,
    swap,
)


@result
class WorstCaseResult:
    """Worst-case performance ``J_WC(P, C) = sup_{||Delta||_inf <= gamma} J(P(Delta), C)``.

    ``J_WC`` of [O14 (26)] for the controller the dual-Youla set was built with, bounded from
    above by [O14 (28)] and from below by samples on the boundary of the set [1]_.

    Attributes
    ----------
    nominal : float
        ``J(P^, C)``.
    gamma : float
        The uncertainty size.
    bound : float
        ``J(P^, C) + gamma``, the right-hand side of [O14 (28)].
    lft_bound : float
        ``||M22|| + gamma ||M21|| ||M12||`` from the LFT [O14 (26)] with ``M11 = 0`` (SLICOT
        norms of the factors); equals ``bound`` when ``M21`` is inner and ``M12`` co-inner.
    sampled : float
        ``max_k J(P(Delta_k), C)`` over the sampled ``Delta_k`` on ``||Delta|| = gamma``, a
        lower bound of ``J_WC``.
    values : numpy.ndarray, shape (n_samples,)
        ``J(P(Delta_k), C)``.
    n_samples : int
        Number of sampled ``Delta``.

    See Also
    --------
    dual_youla : the set whose ``worst_case`` method returns this.
    random_delta : the boundary samples behind ``sampled``.
    closed_loop_experiment : measure ``gamma`` through the closed loop instead.
    worst_case_performance : ``J_WC`` of any other controller on the same set.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (26), (28).

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> wc = rb.dual_youla(P, C).worst_case(0.3, n_samples=6)  # [O14 (26)], bound (28)
    >>> round(wc.nominal, 4), round(wc.bound, 4), bool(wc.sampled <= wc.bound + 1e-9), wc.n_samples
    (1.7651, 2.0651, True, 6)
    """

    _summary = ("gamma", "nominal", "bound", "lft_bound", "sampled", "n_samples")

    nominal: float
    gamma: float
    bound: float
    lft_bound: float
    sampled: float
    values: np.ndarray
    n_samples: int


def _random_stable(rng, p, q, dt, max_order=3) -> StateSpace:
    n = int(rng.integers(1, max_order + 1))
    A = rng.standard_normal((n, n))
    A *= rng.uniform(0.2, 0.97) / max(spectral_radius(A), 1e-12)
    return ss(
        A, rng.standard_normal((n, q)), rng.standard_normal((p, n)), rng.standard_normal((p, q)), dt
    )


def _partial_isometry(rng, p, q) -> np.ndarray:
    """A real ``p x q`` matrix whose singular values are all 1."""
    U, _, Vt = np.linalg.svd(rng.standard_normal((p, q)), full_matrices=False)
    return U @ Vt


def random_delta(
    gamma: float, p: int, q: int, dt: float, n: int, seed: int = 0
) -> list[StateSpace]:
    """``n`` random stable ``p x q`` systems with H-infinity norm exactly ``gamma``.

    Even entries are constant ``gamma U`` (``U`` with all singular values 1), odd entries
    random stable systems of order 1 to 3 scaled by SLICOT to ``||Delta||_inf = gamma``: the
    boundary of the set of [O14 (10)] on which [O14 (28)] is tested.

    Parameters
    ----------
    gamma : float
        The norm of every sample.
    p, q : int
        The shape of ``Delta`` (the plant's).
    dt : float
        Sample time.
    n : int
        Number of samples.
    seed : int, optional
        Seed of the numpy generator. Default 0.

    Returns
    -------
    deltas : list of StateSpace
        ``n`` discrete-time ``(p, q)`` systems with sample time ``dt``, each of H-infinity norm
        ``gamma`` (static ones at even indices, dynamic ones of order 1 to 3 at odd indices).

    See Also
    --------
    DualYoula : ``plant(Delta)`` turns each sample into a plant of the set.
    WorstCaseResult : the sampled worst case they give.
    worst_case_performance : samples them for any controller.
    jaxhinf.hinf_norm : the norm each sample is scaled to.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> ds = rb.random_delta(0.5, 2, 1, 1.0, 4)
    >>> [round(float(jh.hinf_norm(d).gamma), 9) for d in ds]
    [0.5, 0.5, 0.5, 0.5]
    """
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        if k % 2 == 0:
            D = gamma * _partial_isometry(rng, p, q)
            out.append(ss(np.zeros((0, 0)), np.zeros((0, q)), np.zeros((p, 0)), D, dt))
        else:
            d = _random_stable(rng, p, q, dt)
            A, B, C, D = mats(d)
            s = gamma / float(hinf_norm(d, method="slicot").gamma)
            out.append(ss(A, B, s * C, s * D, dt))
    return out


class DualYoula:
    """The dual-Youla model set [O14 (27)] around ``P^`` for a controller ``C``.

    ``P(Delta) = (N^ + D_c Delta)(D^ - N_c Delta)^{-1}`` with ``{N^, D^}`` the
    robust-control-relevant factorization of ``P^`` and ``{N_c, D_c}`` the
    ``(W_u, W_y)``-normalized factorization of ``C`` [1]_, [2]_; build it with
    :func:`dual_youla`, which passes ``P_hat, C, W, V``, the factorizations ``model``,
    ``controller``, ``controller_left`` and the ``nominal`` criterion to the constructor.

    Attributes
    ----------
    P_hat, C, W, V : StateSpace
        The model, the controller and the weights of [O14 (7)].
    model : CoprimeFactorization
        ``{N^, D^}`` of ``P^`` (Bezout partners ``N~_c, D~_c``).
    controller : CoprimeFactorization
        ``{N_c, D_c}``, right, ``C = N_c D_c^{-1}``, ``W [D_c; -N_c]`` inner.
    controller_left : CoprimeFactorization
        ``{N~_c, D~_c}``, left, ``C = D~_c^{-1} N~_c``, ``[N~_c, D~_c] V`` co-inner.
    nominal : CriterionResult
        ``J(P^, C)``.

    See Also
    --------
    dual_youla : builds it.
    random_delta : samples of ``Delta`` on the boundary ``||Delta||_inf = gamma``.
    DualYoulaExperiment : experiments on ``Delta_o`` of this set through the closed loop.
    uncertain_generalized_plant : the set as an LFT for other controllers.

    Notes
    -----
    With ``C = N_c D_c^{-1}``, ``D(Delta) + C N(Delta) = D^ + C N^`` does not depend on
    ``Delta``, hence the four-block closed loop is affine in ``Delta``:
    ``T(P(Delta), C) = T(P^, C) + [D_c; -N_c] Delta (D^ + C N^)^{-1} [C, I]``, and with
    ``D^ + C N^ = D~_c^{-1}``: ``W T V = M22 + M21 Delta M12`` with ``M22 = W T(P^, C) V``,
    ``M21 = W [D_c; -N_c]`` (inner), ``M12 = [N~_c, D~_c] V`` (co-inner), ``M11 = 0``. So
    ``J(P(Delta), C) <= J(P^, C) + ||Delta||_inf``, which is [O14 (28)]; every ``P(Delta)``
    with a stable ``Delta`` is stabilized by ``C``.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (26)-(29), Sec. IV-C.
    .. [2] T. Oomen and O. Bosgra, "System identification for achieving robust performance,"
       Automatica 48(9):1975-1987, 2012 (ref. [20] of [O14]). Def. 4, Sec. 3.3.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> dy = rb.dual_youla(P, C)
    >>> dy.shape, dy.controller.D.shape, dy.model.N.shape  # Delta is p x q; D_c p x p; N^ p x q
    ((1, 1), (1, 1), (1, 1))
    """

    def __init__(
        self,
        P_hat: StateSpace,
        C: StateSpace,
        W: StateSpace,
        V: StateSpace,
        model: CoprimeFactorization,
        controller: CoprimeFactorization,
        controller_left: CoprimeFactorization,
        nominal: CriterionResult,
    ):
        self.P_hat, self.C, self.W, self.V = P_hat, C, W, V
        self.model: CoprimeFactorization = model
        self.controller: CoprimeFactorization = controller
        self.controller_left: CoprimeFactorization = controller_left
        self.nominal: CriterionResult = nominal

    @property
    def shape(self) -> tuple[int, int]:
        """``(p, q)``: ``Delta`` has the plant's shape."""
        return self.P_hat.shape

    @property
    def dt(self) -> float:
        return self.P_hat.dt

    def _dc_nc(self) -> StateSpace:
        """``[D_c; N_c]`` with shared states (input ``p``, outputs ``p + q``)."""
        p, q = self.shape
        A, B, C, D = mats(self.controller.stacked)  # [N_c; D_c]
        order = list(range(q, q + p)) + list(range(q))
        return ss(A, B, C[order], D[order], self.dt)

    def _check_delta(self, Delta: SystemLike) -> StateSpace:
        Delta = check_system("Delta", Delta, self.dt)
        if Delta.shape != self.shape:
            raise ShapeError(f"Delta must have shape {self.shape} (the plant's), got {Delta.shape}")
        if spectral_radius(mats(Delta)[0]) >= 1:
            raise UnstableSystemError(
                "Delta must be stable (the model set (10) has Delta in RH_inf)"
            )
        return Delta

    def plant(self, Delta: SystemLike) -> StateSpace:
        """``P(Delta) = (N^ + D_c Delta)(D^ - N_c Delta)^{-1}`` of [O14 (27)].

        Parameters
        ----------
        Delta : StateSpace, shape (p, q)
            Stable discrete-time system (or anything ``as_statespace`` accepts).

        Returns
        -------
        P : StateSpace, shape (p, q)
            The plant; a realization of order ``n(N^) + n(Delta) + n(N_c)`` whose hidden modes
            (common zeros of the coprime numerator and denominator) are stable.

        Examples
        --------
        >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
        >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
        >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
        >>> dy = rb.dual_youla(P, C)
        >>> zero = jh.StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[0.0]])
        >>> bool(np.allclose(jh.freqresp(dy.plant(zero), [0.3]), jh.freqresp(P, [0.3])))
        True
        """
        Delta = self._check_delta(Delta)
        p, q = self.shape
        nd = self.model.stacked  # [N^; D^]: input q, outputs p + q
        dcnc = self._dc_nc()  # [D_c; N_c]: input p, outputs p + q
        # blocks [nd, Delta, dcnc]: inputs [g; g; delta], outputs [n^; d^; delta; dc; nc]
        n_in, n_out = q + q + p, p + q + p + p + q
        K = np.zeros((n_in, n_out))
        K[2 * q :, p + q : p + q + p] = np.eye(p)  # dcnc reads delta
        E = np.zeros((n_in, q))
        E[:q] = np.eye(q)
        E[q : 2 * q] = np.eye(q)
        F = np.zeros((p + q, n_out))
        F[:p, :p] = np.eye(p)  # numerator n^ + D_c delta
        F[:p, 2 * p + q : 3 * p + q] = np.eye(p)
        F[p:, p : p + q] = np.eye(q)  # denominator d^ - N_c delta
        F[p:, 3 * p + q :] = -np.eye(q)
        S = connect([nd, Delta, dcnc], K, E, F, np.zeros((p + q, q)))
        # P = numerator * denominator^{-1}: swap input g with the denominator output
        Pd = swap(S, inputs=range(q), outputs=range(p, p + q))  # inputs [den], outputs [num; g]
        A, B, C, D = mats(Pd)
        return ss(A, B, C[:p], D[:p], self.dt)

    def delta_from_plant(self, P_o: SystemLike) -> StateSpace:
        """``Delta_o = D_c^{-1} (I + P_o C)^{-1} (P_o - P^) D^`` of [O14 (29)], as a stable system.

        Realized as ``(D_c + P_o N_c)^{-1} (P_o D^ - N^)``, a loop around ``P_o`` whose state
        matrix is the closed-loop matrix of ``(P_o, C)`` together with that of ``[N^; D^]``:
        no inverse of ``D_c`` or ``D^`` (which may be unstable) is formed.

        Parameters
        ----------
        P_o : StateSpace, shape (p, q)
            Plant (the true system) with the model's sample time.

        Returns
        -------
        Delta_o : StateSpace, shape (p, q)
            ``Delta_o`` with ``plant(Delta_o) = P_o``; its H-infinity norm is the smallest
            ``gamma`` of a set [O14 (10)] that holds ``P_o``.

        Raises
        ------
        UnstableSystemError
            If ``C`` does not stabilize ``P_o`` (then no stable ``Delta_o`` exists: ``P_o`` is
            outside every dual-Youla set of ``(P^, C)``).

        Examples
        --------
        >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
        >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
        >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
        >>> dy = rb.dual_youla(P, C)
        >>> P_o = jh.StateSpace([[0.6]], [[1.0]], [[1.0]], [[0.0]])
        >>> d = dy.delta_from_plant(P_o)
        >>> bool(np.allclose(jh.freqresp(dy.plant(d), [0.2, 1.0]), jh.freqresp(P_o, [0.2, 1.0])))
        True
        """
        P_o = check_system("P_o", P_o, self.dt)
        p, q = self.shape
        if P_o.shape != (p, q):
            raise ShapeError(f"P_o must have shape {(p, q)} like P_hat, got {P_o.shape}")
        nd = self.model.stacked  # input v; outputs [n^ (p); d^ (q)]
        # D_c delta + (N_c delta) read as: given dc, the delta that produces it, and nc
        dc_inv = swap(self._dc_nc(), inputs=range(p), outputs=range(p))  # in [dc]; out [nc; delta]
        # blocks [nd, dc_inv, P_o]: inputs [v; e; u_o], outputs [n^; d^; nc; delta; y_o]
        n_in, n_out = q + p + q, p + q + q + p + p
        K = np.zeros((n_in, n_out))
        K[q : q + p, n_out - p :] = np.eye(p)  # e = y_o - n^
        K[q : q + p, :p] = -np.eye(p)
        K[q + p :, p : p + q] = np.eye(q)  # u_o = d^ - nc
        K[q + p :, p + q : p + 2 * q] = -np.eye(q)
        E = np.zeros((n_in, q))
        E[:q] = np.eye(q)
        F = np.zeros((p, n_out))
        F[:, p + 2 * q : 2 * p + 2 * q] = np.eye(p)
        Delta = connect([nd, dc_inv, P_o], K, E, F, np.zeros((p, q)))
        rho = spectral_radius(mats(Delta)[0])
        if rho >= 1:
            raise UnstableSystemError(
                f"C does not stabilize P_o (closed-loop spectral radius {rho:.6g} >= 1): P_o is "
                "not in any dual-Youla set (27) of (P_hat, C)"
            )
        return Delta

    def generalized_plant(self) -> StateSpace:
        """``M^`` of [O14 (26)]: ``[z_Delta; z] = M^ [w_Delta; w]``, ``w_Delta = Delta z_Delta``.

        ``M11 = 0``, ``M12 = [N~_c, D~_c] V`` (co-inner), ``M21 = W [D_c; -N_c]`` (inner),
        ``M22 = W T(P^, C) V``; ``F_u(M^, Delta) = W T(P(Delta), C) V`` ([O14] Fig. 7).

        Returns
        -------
        M : StateSpace
            ``(q + p + q) x (p + p + q)``: inputs ``[w_Delta (p); w (p + q)]``, outputs
            ``[z_Delta (q); z (p + q)]``.

        Examples
        --------
        >>> import jaxhinf as jh, jaxhinf.robust as rb
        >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
        >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
        >>> rb.dual_youla(P, C).generalized_plant().shape  # [z_Delta (q); z (p+q)]
        (3, 3)
        """
        M12, M21, M22 = self.factors()
        p, q = self.shape
        m = p + q
        # blocks [M12, M21, M22]: inputs [w; w_Delta; w], outputs [z_Delta; z21; z22]
        K = np.zeros((m + p + m, q + m + m))
        E = np.zeros((m + p + m, p + m))
        E[:m, p:] = np.eye(m)
        E[m : m + p, :p] = np.eye(p)
        E[m + p :, p:] = np.eye(m)
        F = np.zeros((q + m, q + m + m))
        F[:q, :q] = np.eye(q)
        F[q:, q : q + m] = np.eye(m)
        F[q:, q + m :] = np.eye(m)
        return connect([M12, M21, M22], K, E, F, np.zeros((q + m, p + m)))

    def factors(self) -> tuple[StateSpace, StateSpace, StateSpace]:
        """``(M12, M21, M22)`` of :meth:`generalized_plant` as separate systems."""
        p, q = self.shape
        M12 = cascade(self.V, self.controller_left.stacked)
        perm = np.zeros((p + q, q + p))
        perm[:p, q:] = np.eye(p)
        perm[p:, :q] = -np.eye(q)
        A, B, C, D = mats(self.controller.stacked)
        M21 = cascade(ss(A, B, perm @ C, perm @ D, self.dt), self.W)
        M22 = weighted_four_block(self.P_hat, self.C, self.W, self.V)
        return M12, M21, M22

    def bound(self, gamma: float) -> float:
        """``J(P^, C) + gamma``, the right-hand side of [O14 (28)]."""
        return float(self.nominal.value) + float(gamma)

    def criterion(self, Delta: SystemLike) -> CriterionResult:
        """``J(P(Delta), C) = ||W T(P(Delta), C) V||_inf`` of [O14 (7)]."""
        return criterion(self.plant(Delta), self.C, self.W, self.V)

    def worst_case(self, gamma: float, n_samples: int = 100, seed: int = 0) -> WorstCaseResult:
        """``J_WC`` of [O14 (26)]: sampled on ``||Delta||_inf = gamma`` and bounded by the LFT.

        Parameters
        ----------
        gamma : float
            Uncertainty size (``gamma`` of [O14 (10)], e.g. ``||Delta_o||_inf``).
        n_samples : int, optional
            Number of ``Delta`` from :func:`random_delta`. Default 100.
        seed : int, optional
            Seed of the numpy generator. Default 0.

        Returns
        -------
        result : WorstCaseResult
            ``J(P^, C)``, the bound [O14 (28)] ``J(P^, C) + gamma``, the LFT bound and the
            sampled lower bound ``max_k J(P(Delta_k), C)`` with every sample's value.

        Examples
        --------
        >>> import jaxhinf as jh, jaxhinf.robust as rb
        >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
        >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
        >>> wc = rb.dual_youla(P, C).worst_case(0.3, n_samples=6)
        >>> bool(wc.sampled <= wc.bound + 1e-9), round(wc.lft_bound - wc.bound, 9)
        (True, 0.0)
        """
        if not (isinstance(gamma, int | float | np.floating) and gamma >= 0):
            raise InputError(f"gamma must be a float >= 0, got {gamma!r}")
        p, q = self.shape
        deltas = random_delta(float(gamma), p, q, self.dt, n_samples, seed)
        values = np.array([self.criterion(d).value for d in deltas])
        M12, M21, M22 = self.factors()
        norms = [float(hinf_norm(M, method="slicot").gamma) for M in (M12, M21, M22)]
        return WorstCaseResult(
            nominal=float(self.nominal.value),
            gamma=float(gamma),
            bound=self.bound(gamma),
            lft_bound=norms[2] + float(gamma) * norms[1] * norms[0],
            sampled=float(np.max(values)) if values.size else float("nan"),
            values=values,
            n_samples=int(n_samples),
        )


def dual_youla(
    P_hat: SystemLike, C: SystemLike, W: WeightLike = None, V: WeightLike = None
) -> DualYoula:
    """The dual-Youla model set [O14 (27)] with the factorizations that give the bound [O14 (28)].

    Step II of [O14] Procedure 3: the set ``P(Delta) = (N^ + D_c Delta)(D^ - N_c Delta)^{-1}``
    around the model, with ``J(P(Delta), C) <= J(P^, C) + ||Delta||_inf`` for the controller
    ``C`` it was built with, and ``Delta_o`` [O14 (29)] of the true plant, the system whose
    norm [O14] Procedure 2 estimates through the closed loop of [O14] Procedure 4 [1]_, [2]_.

    Parameters
    ----------
    P_hat : StateSpace, shape (p, q)
        Discrete-time nominal model.
    C : StateSpace, shape (q, p)
        Controller (``C^exp``) that internally stabilizes ``P_hat``.
    W, V : StateSpace or array_like, optional
        ``(p + q) x (p + q)`` stable, minimum-phase weights of [O14 (7)] (``None``, the
        default: identity), e.g. ``W = diag(W2, W1^{-1})``, ``V = diag(W2^{-1}, W1)`` of
        [O14] Sec. II-C.

    Returns
    -------
    model_set : DualYoula
        The set, with ``{N^, D^}`` the robust-control-relevant factorization of ``P_hat`` and
        ``{N_c, D_c}`` the ``(W_u, W_y)``-normalized factorization of ``C`` (Oomen & Bosgra
        2012, Sec. 3.3 and Def. 4) and the nominal ``J(P^, C)``.

    Raises
    ------
    UnstableSystemError
        If ``C`` does not internally stabilize ``P_hat``.

    See Also
    --------
    DualYoula : the set: ``plant``, ``delta_from_plant``, ``worst_case``.
    DualYoulaExperiment : [O14] Procedure 4, experiments on ``Delta_o`` of this set.
    robust_control_relevant_factorization : the model's factorization ``{N^, D^}``.
    weighted_normalized_factorization : the controller's factorization ``{N_c, D_c}``.
    control_relevant_fit : the nominal model ``P^`` of Step I.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. Procedure 3, (26)-(29), Sec. IV-C.
    .. [2] T. Oomen and O. Bosgra, "System identification for achieving robust performance,"
       Automatica 48(9):1975-1987, 2012 (ref. [20] of [O14]). Def. 4, Sec. 3.3.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> dy = rb.dual_youla(P, C)
    >>> round(dy.bound(0.1) - dy.nominal.value, 12)  # [O14 (28)]: J(P^, C) + gamma
    0.1

    The bound [O14 (28)] for a 2-state model of the 4-state two-mass system: ``gamma`` is the
    norm of ``Delta_o`` [O14 (29)], ``J(P_o, C)`` stays below ``J(P^, C) + gamma``:

    >>> import numpy as np
    >>> P_o = jh.plants.two_mass()
    >>> P_hat = rb.balanced_truncation(P_o, 2)
    >>> C = jh.StateSpace(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), 0.3 * np.eye(2),
    ...                   dt=P_o.dt)  # a static gain
    >>> dy = rb.dual_youla(P_hat, C)
    >>> res = jh.hinf_norm(dy.delta_from_plant(P_o))  # ||Delta_o||_inf, at the 2nd resonance
    >>> round(float(res.gamma), 3), round(float(res.frequency_hz), 1)
    (0.542, 39.6)
    >>> round(float(rb.criterion(P_o, C).value), 2), round(dy.bound(float(res.gamma)), 2)
    (1.85, 2.38)

    The singular values of that ``Delta_o`` over frequency: the model keeps the first
    resonance (8 Hz), so the model error is the second one (39.6 Hz), which the norm ``gamma``
    of the set covers at every frequency:

    .. plot::

       P_o = jh.plants.two_mass()
       P_hat = jh.robust.balanced_truncation(P_o, 2)
       C = jh.StateSpace(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)),
                         0.3 * np.eye(2), dt=P_o.dt)
       delta = jh.robust.dual_youla(P_hat, C).delta_from_plant(P_o)
       f = np.logspace(0, np.log10(499), 400)
       sv = np.linalg.svd(np.asarray(jh.freqresp(delta, f, unit="Hz")), compute_uv=False)
       plt.loglog(f, sv[:, 0], label="sigma_1(Delta_o)")
       plt.loglog(f, sv[:, 1], label="sigma_2(Delta_o)")
       plt.axhline(float(jh.hinf_norm(delta).gamma), color="k", ls=":", label="gamma")
       plt.xlabel("frequency [Hz]")
       plt.ylabel("singular value")
       plt.ylim(1e-6, 2)
       plt.legend(loc="lower left")
    """
    P_hat, C = plant_and_controller(P_hat, C, ("P_hat", "C"))
    p, q = P_hat.shape
    W = check_weight("W", W, p + q, P_hat.dt)
    V = check_weight("V", V, p + q, P_hat.dt)
    nominal = criterion(P_hat, C, W, V)
    if not nominal.stable:
        raise UnstableSystemError(
            "C does not internally stabilize P_hat (closed-loop spectral radius "
            f"{nominal.spectral_radius:.6g} >= 1)"
        )
    controller = weighted_normalized_factorization(C, W=W)
    controller_left = weighted_normalized_lcf(C, V=V)
    model = robust_control_relevant_factorization(P_hat, C, V=V)
    return DualYoula(P_hat, C, W, V, model, controller, controller_left, nominal)
