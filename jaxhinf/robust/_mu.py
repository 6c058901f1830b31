"""Robust performance of the dual-Youla model set: the skewed-mu bound and D-K iteration.

[O14 (26)-(28)]: ``J_WC`` is bounded on a frequency grid by the skewed structured
singular value of the LFT of the uncertain generalized plant, with D scalings, and
:func:`robust_synthesis` alternates H-infinity synthesis and the scalings.
"""

from __future__ import annotations

import numpy as np

from .._errors import (
    InputError,
    InputTypeError,
    ShapeError,
    SolverError,
    UnstableSystemError,
)
from .._result import result
from .._system._interconnect import lft
from .._system._statespace import StateSpace, SystemLike
from ._dual_youla import DualYoula, random_delta
from ._four_block import criterion, internally_stable
from ._generalized_plants import uncertain_generalized_plant
from ._hinf_synthesis import hinf_controller
from ._util import check_system, freqresp_at, mats, ss


def _grid(model_set: DualYoula, C: StateSpace, n_grid: int, M=None) -> np.ndarray:
    from .._hinf import frequency_grid

    systems = (model_set.P_hat, C) if M is None else (model_set.P_hat, C, M)
    poles = [np.linalg.eigvals(mats(s)[0]) for s in systems if s.n_states]
    poles = np.concatenate(poles) if poles else np.zeros(0, complex)
    return np.unique(np.clip(frequency_grid(poles.astype(complex), True, n_grid), 0, np.pi))


def _beta_per_freq(Mf, p, q, gamma, d):
    """Per frequency, the smallest ``beta`` with ``||diag(gamma d, 1/beta) M diag(1/d, 1)|| <= 1``.

    ``d`` is a scalar or one D-scale per frequency; ``inf`` where even ``beta = inf`` fails
    (the robust-stability row ``T = [gamma M11, gamma d M12]`` has norm ``>= 1``). With the
    performance row ``B = [M21 / d, M22]``, ``||[T; B / beta]|| <= 1`` is
    ``B^H B / beta^2 <= I - T^H T``, so ``beta = sigma_max(B (I - T^H T)^{-1/2})`` in closed
    form (one Hermitian eigendecomposition and one norm per frequency, all frequencies at
    once; a bisection on ``beta`` took about a hundred SVD passes).
    """
    d = np.broadcast_to(np.asarray(d, np.float64), Mf.shape[:1])[:, None, None]
    T = np.concatenate([gamma * Mf[:, :q, :p], gamma * d * Mf[:, :q, p:]], axis=2)
    B = np.concatenate([Mf[:, q:, :p] / d, Mf[:, q:, p:]], axis=2)
    n = T.shape[2]
    A = np.eye(n) - np.conj(np.swapaxes(T, 1, 2)) @ T
    w, V = np.linalg.eigh(A)
    ok = w[:, 0] > 0
    # (I - T^H T)^{-1/2} on the frequencies where it exists
    root = np.where(ok[:, None], 1.0 / np.sqrt(np.where(ok[:, None], w, 1.0)), 0.0)
    L = (V * root[:, None, :]) @ np.conj(np.swapaxes(V, 1, 2))
    beta = np.linalg.svd(B @ L, compute_uv=False)[:, 0]
    return np.where(ok, beta, np.inf)


def _golden(f, a, b, n=30):
    """Vectorized golden-section minimization of ``f(x) -> (K,)`` over ``x`` in ``[a, b]``."""
    g = (np.sqrt(5) - 1) / 2
    for _ in range(n):
        c, e = b - g * (b - a), a + g * (b - a)
        left = f(c) < f(e)
        a, b = np.where(left, a, c), np.where(left, e, b)
    x = 0.5 * (a + b)
    return x, f(x)


def _best_static_d(Mf, p, q, gamma):
    """One frequency-independent ``d``: coarse scan then golden section in ``log d``."""

    def beta(x):  # x: scalar log d -> the grid bound max_k beta_k
        return float(np.max(_beta_per_freq(Mf, p, q, gamma, np.exp(x))))

    xs = np.linspace(-8.0, 8.0, 17)
    vals = np.array([beta(x) for x in xs])
    k = int(np.argmin(vals))
    x, v = _golden(
        lambda x: np.array([beta(float(x[0]))]),
        np.array([xs[max(k - 1, 0)]]),
        np.array([xs[min(k + 1, 16)]]),
    )
    if vals[k] <= v[0]:
        return float(np.exp(xs[k])), float(vals[k])
    return float(np.exp(x[0])), float(v[0])


def _mu_bound_grid(Mf, p, q, gamma):
    """Per-frequency skewed-mu upper bound (one scalar D-scale optimized at each frequency)."""
    K = Mf.shape[0]
    xs = np.linspace(-8.0, 8.0, 17)
    vals = np.stack([_beta_per_freq(Mf, p, q, gamma, np.exp(x)) for x in xs])  # (17, K)
    k = np.argmin(vals, axis=0)
    a, b = xs[np.maximum(k - 1, 0)], xs[np.minimum(k + 1, 16)]
    _, v = _golden(lambda x: _beta_per_freq(Mf, p, q, gamma, np.exp(x)), a, b)
    return float(np.max(np.minimum(v, vals[k, np.arange(K)])))


@result
class RobustPerformance:
    """``J_WC(P, C)`` of [O14 (26)] for a controller on a dual-Youla set, ``||Delta|| <= gamma``.

    Attributes
    ----------
    nominal : float
        The nominal performance ``J(P^, C)`` of [O14 (7)].
    gamma : float
        The size of the set, ``||Delta||_inf <= gamma``.
    sampled : float
        ``max J(P(Delta), C)`` over ``n_samples`` ``Delta`` with ``||Delta|| = gamma``
        (:func:`jaxhinf.robust.random_delta`): a lower bound of ``J_WC``; ``inf`` when a
        sample is destabilized.
    mu_bound : float
        The skewed-mu upper bound of ``J_WC`` on the frequency grid with a scalar D-scale
        optimized at every frequency (``inf`` when robust stability fails on the grid); an
        upper bound up to the grid.
    static_bound : float
        The same bound with one frequency-independent D-scale (the one the D-K iteration
        uses).
    robust_stability : float
        ``gamma * max_w sigma_max(M11)`` on the grid; ``< 1`` means every ``P(Delta)`` is
        stabilized (small gain).
    stable_samples : float
        Fraction of the sampled ``P(Delta)`` that the controller stabilizes.

    See Also
    --------
    worst_case_performance : which returns it.
    RobustSynthesisResult : holds the one of ``C^RP``.
    WorstCaseResult : the same for ``C^exp``, with the bound [O14 (28)].

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> r = rb.worst_case_performance(rb.dual_youla(P, C), C, 0.1, n_samples=4, n_grid=40)
    >>> bool(r.sampled <= r.mu_bound + 1e-6), bool(r.robust_stability < 1)
    (True, True)
    >>> round(r.nominal, 4), r.gamma, round(r.sampled, 3), round(r.mu_bound, 3)  # tight here
    (1.7651, 0.1, 1.848, 1.848)
    """

    _summary = ("gamma", "nominal", "mu_bound", "static_bound", "robust_stability")

    nominal: float
    gamma: float
    sampled: float
    mu_bound: float
    static_bound: float
    robust_stability: float
    stable_samples: float


@result
class RobustSynthesisResult:
    """The D-K iteration of :func:`robust_synthesis`.

    Attributes
    ----------
    controller : StateSpace
        ``C^RP`` (the iterate with the smallest ``static_bound``).
    performance : RobustPerformance
        The robust performance of ``C^RP``.
    d_scale : float
        The static D-scale of the last D-step.
    history : list of tuple
        ``(iteration, hinfsyn gamma, static bound)`` per K-step (the bound is a message
        string when that K-step failed).

    See Also
    --------
    robust_synthesis : which returns it.
    RobustPerformance : the type of ``performance``.
    SynthesisResult : the nominal counterpart, ``C^NP``.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> dy = rb.dual_youla(P, C)
    >>> res = rb.robust_synthesis(dy, 0.2, n_iter=1, n_grid=40, n_samples=4)  # D-K
    >>> res.controller.n_inputs, type(res.performance).__name__, len(res.history) >= 1
    (1, 'RobustPerformance', True)
    """

    _summary = ("controller", "d_scale", "performance")

    controller: StateSpace
    performance: RobustPerformance
    d_scale: float
    history: list


# -- robust performance: skewed-mu bound and D-K iteration ---------------------------------


def worst_case_performance(
    model_set: DualYoula,
    C: SystemLike,
    gamma: float,
    *,
    n_samples: int = 40,
    n_grid: int = 200,
    seed: int = 0,
) -> RobustPerformance:
    """``J_WC(P, C) = sup_{||Delta|| <= gamma} J(P(Delta), C)`` of [O14 (26)], from both sides.

    The model set is the dual-Youla set [O14 (27)] built with ``C^exp`` (``model_set``) [1]_;
    ``C`` is any
    controller. The lower bound samples ``Delta`` on ``||Delta||_inf = gamma``
    (:func:`jaxhinf.robust.random_delta`, each ``P(Delta)`` by :meth:`DualYoula.plant`, each
    ``J`` by SLICOT). The upper bound closes ``C`` around :func:`uncertain_generalized_plant`,
    ``M = F_l(G, C) = [[M11, M12], [M21, M22]]``, and takes the skewed structured singular
    value of robust performance with ``Delta`` fixed to size ``gamma`` ([2]_ Sec. 8.10):
    ``J_WC <= beta`` if ``sigma_max(diag(gamma d, 1/beta) M diag(1/d, 1)) <= 1`` (full complex
    ``Delta`` and performance block: the D-scaled upper bound of mu), on the grid. For
    ``C = C^exp``, ``M11 = 0`` and the bound is [O14 (28)]'s ``J(P^, C) + gamma`` or smaller.

    Parameters
    ----------
    model_set : DualYoula
        The model set (built with ``C^exp``).
    C : StateSpace, shape (q, p)
        Controller to evaluate (it must stabilize ``P^``; or anything
        :func:`jaxhinf.as_statespace` accepts).
    gamma : float
        Uncertainty size ``||Delta_u||_inf <= gamma``.
    n_samples : int, optional
        Number of boundary samples of ``Delta``. Default 40.
    n_grid : int, optional
        Size of the frequency grid of the mu bound (refined around the poles). Default 200.
    seed : int, optional
        Seed of the ``Delta`` samples. Default 0.

    Returns
    -------
    performance : RobustPerformance
        ``J(P^, C)``, the sampled lower bound and the grid upper bounds (``mu_bound``,
        ``static_bound``) of ``J_WC``, the robust-stability margin and the fraction of stable
        samples.

    See Also
    --------
    RobustPerformance : the fields returned.
    robust_synthesis : the controller that minimizes the upper bound.
    uncertain_generalized_plant : the LFT that is closed with ``C``.
    random_delta : the samples of the lower bound.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (26)-(28), Sec. VI-A.
    .. [2] S. Skogestad and I. Postlethwaite, "Multivariable Feedback Control," 2nd ed.,
       Wiley, 2005. Sec. 8.10.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> r = rb.worst_case_performance(rb.dual_youla(P, C), C, 0.1, n_samples=4, n_grid=40)
    >>> bool(r.sampled <= r.mu_bound + 1e-6 <= r.nominal + 0.1 + 1e-6)
    True
    """
    if not isinstance(model_set, DualYoula):
        raise InputTypeError(f"model_set must be a DualYoula, got {type(model_set).__name__}")
    C = check_system("C", C, model_set.dt)
    p, q = model_set.shape
    if C.shape != (q, p):
        raise ShapeError(f"C must have shape {(q, p)}, got {C.shape}")
    if not (isinstance(gamma, int | float | np.floating) and gamma >= 0):
        raise InputError(f"gamma must be a float >= 0, got {gamma!r}")
    nominal = criterion(model_set.P_hat, C, model_set.W, model_set.V)
    if not nominal.stable:
        raise UnstableSystemError("C does not stabilize the nominal model P_hat")
    values, stable = [], []
    for dlt in random_delta(float(gamma), p, q, model_set.dt, n_samples, seed):
        Pd = model_set.plant(dlt)
        ok = internally_stable(Pd, C)
        stable.append(ok)
        values.append(criterion(Pd, C, model_set.W, model_set.V).value if ok else np.inf)
    M = lft(uncertain_generalized_plant(model_set), C)
    w = _grid(model_set, C, n_grid, M)
    Mf = freqresp_at(M, np.exp(1j * w))
    rs = float(gamma * np.max(np.linalg.svd(Mf[:, :q, :p], compute_uv=False)[:, 0]))
    mu = _mu_bound_grid(Mf, p, q, float(gamma)) if rs < 1 else np.inf
    static = _best_static_d(Mf, p, q, float(gamma))[1] if rs < 1 else np.inf
    return RobustPerformance(
        nominal=float(nominal.value),
        gamma=float(gamma),
        sampled=float(np.max(values)) if values else float("nan"),
        mu_bound=float(mu),
        static_bound=float(static),
        robust_stability=rs,
        stable_samples=float(np.mean(stable)) if stable else float("nan"),
    )


def robust_synthesis(
    model_set: DualYoula,
    gamma: float,
    *,
    n_iter: int = 4,
    n_grid: int = 200,
    n_samples: int = 40,
    timeout: float = 60.0,
    seed: int = 0,
) -> RobustSynthesisResult:
    """A robust controller ``C^RP`` for the dual-Youla set: D-K iteration with static D-scales.

    Minimizes (an upper bound of) ``J_WC(P, C)`` [O14 (26)] over the model set ``{P(Delta) :
    ||Delta_u||_inf <= gamma}`` [O14 (27)], which gives ``C^RP`` of [O14] Table I [1]_. With
    ``G`` of :func:`uncertain_generalized_plant` and ``M = F_l(G, C)``, ``J_WC(P, C) <= beta``
    whenever
    ``||diag(gamma d, 1/beta) M diag(1/d, 1)||_inf <= 1`` for some ``d > 0`` (the skewed-mu
    upper bound with a scalar, frequency-independent D-scale; full-block ``Delta``).

    K-step: for fixed ``(d, beta)``, the H-infinity-optimal ``C`` of the scaled plant
    (:func:`hinf_controller`); D-step: for fixed ``C``, the ``(d, beta)`` with the smallest
    ``beta`` on the frequency grid (golden-section search in ``log d``, bisection in
    ``beta``). Starts from ``d = 1`` and ``beta = J(P^, C^exp) + gamma`` [O14 (28)]. Each step
    can only lower the grid bound; the iteration keeps the best controller. It is a local
    method (the joint problem is not convex; [2]_ Sec. 8.12) and a static ``D`` is more
    conservative than the frequency-dependent scales of a full D-K iteration (the skewed-mu
    synthesis of [O14] Sec. VI-A).

    Parameters
    ----------
    model_set : DualYoula
        The model set from :func:`dual_youla` (built with ``C^exp``).
    gamma : float
        Uncertainty size (e.g. ``||Delta_o||_inf``).
    n_iter : int, optional
        D-K iterations. Default 4.
    n_grid : int, optional
        Frequency-grid size of the D-step and the bounds. Default 200.
    n_samples : int, optional
        ``Delta`` samples of the reported :class:`RobustPerformance`. Default 40.
    timeout : float, optional
        Seconds per SB10AD call. Default 60.
    seed : int, optional
        Seed of the ``Delta`` samples. Default 0.

    Returns
    -------
    result : RobustSynthesisResult
        ``C^RP`` (the iterate with the smallest grid bound), its :class:`RobustPerformance`,
        the last D-scale and the history of the K-steps.

    See Also
    --------
    RobustSynthesisResult : the fields returned.
    worst_case_performance : the bounds of ``J_WC`` for any controller.
    check_hinf_assumptions : checked before each K-step's SB10AD call.
    hinf_synthesis : ``C^NP``, the nominal counterpart.
    uncertain_generalized_plant : the plant of the K-steps.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (26)-(28), Sec. VI-A, Table I.
    .. [2] S. Skogestad and I. Postlethwaite, "Multivariable Feedback Control," 2nd ed.,
       Wiley, 2005. Secs. 8.10, 8.12.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> dy = rb.dual_youla(P, C)
    >>> res = rb.robust_synthesis(dy, 0.2, n_iter=1, n_grid=40, n_samples=4)
    >>> bool(res.performance.static_bound <= dy.bound(0.2) + 1e-6)
    True
    >>> round(res.performance.static_bound, 3), round(dy.bound(0.2), 3)  # C^RP vs [O14 (28)]
    (1.675, 1.965)
    """
    if not isinstance(model_set, DualYoula):
        raise InputTypeError(f"model_set must be a DualYoula, got {type(model_set).__name__}")
    if not (isinstance(gamma, int | float | np.floating) and gamma > 0):
        raise InputError(f"gamma must be a float > 0, got {gamma!r}")
    if not (isinstance(n_iter, int) and n_iter >= 1):
        raise InputError(f"n_iter must be an integer >= 1, got {n_iter!r}")
    p, q = model_set.shape
    m = p + q
    gamma = float(gamma)
    G = uncertain_generalized_plant(model_set)
    A, B, Cg, D = mats(G)
    best_C = model_set.C
    w = _grid(model_set, best_C, n_grid)
    z = np.exp(1j * w)
    d, best = _best_static_d(freqresp_at(lft(G, best_C), z), p, q, gamma)
    beta = best
    history = []
    for it in range(n_iter):
        if not np.isfinite(beta):
            beta = float(model_set.nominal.value) + gamma
        So = np.diag(np.concatenate([np.full(q, gamma * d), np.full(m, 1.0 / beta), np.ones(p)]))
        Si = np.diag(np.concatenate([np.full(p, 1.0 / d), np.ones(m + q)]))
        Gs = ss(A, B @ Si, So @ Cg, So @ D @ Si, G.dt)
        try:
            K, g, _ = hinf_controller(Gs, p, q, timeout=timeout)
        except SolverError as err:
            history.append((it, float("nan"), f"K-step failed: {err}"))
            break
        Mf = freqresp_at(lft(G, K), z)
        d_new, b_new = _best_static_d(Mf, p, q, gamma)
        history.append((it, float(g), float(b_new)))
        if b_new < best:
            best, best_C = b_new, K
        d, beta = d_new, b_new
    perf = worst_case_performance(
        model_set, best_C, gamma, n_samples=n_samples, n_grid=n_grid, seed=seed
    )
    return RobustSynthesisResult(best_C, perf, float(d), history)
