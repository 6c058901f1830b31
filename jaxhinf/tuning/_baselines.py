"""Baselines beside IDDA: the exact gradient by ``jax.grad``, IFT and SPSA.

The exact gradient differentiates the simulated experiment itself (same noise realization),
which only a differentiable plant allows; IFT (Hjalmarsson, Gevers, Gunnarsson, Lequin, IEEE
Control Systems Magazine 18(4), 1998) estimates it from one extra closed-loop experiment per
iteration; SPSA (Spall & Cristion, IEEE TAC 43(9), 1998) from two cost evaluations.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._checks import check_positive_int
from .._errors import UnstableSystemError
from .._result import result
from ._closed_loop import Plant, check_rho, looks_unstable, run_closed_loop, simulate_loop
from ._gradient import constraint_values, controller_filter


@partial(
    jax.jit,
    static_argnames=("plant", "gamma_y", "gamma_u", "u_bounds", "du_bounds", "relative_step"),
)
def _exact_cost(
    plant, rho, r, noise, gamma_y, gamma_u, penalty, u_bounds, du_bounds, relative_step
):
    def signals(rho):
        d = simulate_loop(plant, rho, r, noise)
        return d.y, d.u

    d = simulate_loop(plant, rho, r, noise)
    N = r.shape[0]
    J = jnp.sum(d.e**2)
    if any(float(g) != 0 for g in (*gamma_y, *gamma_u)):
        dy, du = jax.jacfwd(signals)(rho)  # (N, 2) each: the exact sensitivities (25)
        gy, gu = jnp.array(gamma_y), jnp.array(gamma_u)
        if relative_step is not None:  # output change for a relative change of rho
            w = (relative_step * rho) ** 2
            gy, gu = gy * w, gu * w
        J = J + jnp.sum(gy * dy**2) + jnp.sum(gu * du**2)
    J = J / (2 * N)
    q = constraint_values(d.u, d.du, u_bounds, du_bounds)
    phi = 0.5 * jnp.sum(jnp.maximum(0.0, -q) ** 2)
    return J + penalty * phi


def exact_cost(
    plant: Plant,
    rho: ArrayLike,
    r: ArrayLike,
    key: jax.Array | None = None,
    noise_std: float = 0.0,
    *,
    gamma_y: tuple[float, float] | ArrayLike = (0.0, 0.0),
    gamma_u: tuple[float, float] | ArrayLike = (0.0, 0.0),
    penalty: float = 0.0,
    u_bounds: tuple[float, float] | None = None,
    du_bounds: tuple[float, float] | None = None,
    relative_step: float | None = None,
) -> jax.Array:
    """The augmented cost [R (24)] + [R (29)] of one simulated experiment, differentiable.

    With the same ``key`` it is the cost IDDA measures, so ``jax.grad`` of it is the exact
    gradient the NN estimate [R (26), (31)] approximates (the sensitivities [R (25)] in
    [R (24)] come from ``jax.jacfwd`` of the simulator) [1]_.

    Parameters
    ----------
    plant : object
        A hashable plant of the closed-loop protocol: ``x0`` (initial state), ``u0`` (the
        control that holds it), ``Ts`` (sample time), ``step(x, u) -> x_next`` and
        ``output(x) -> y`` (pure JAX functions), e.g. :func:`jaxhinf.plants.trms_vertical`.
    rho : array_like, shape (2,)
        Controller parameters.
    r : array_like, shape (N,)
        Reference.
    key : jax.Array or None, optional
        Noise key of the experiment (``None``: noise-free, the default).
    noise_std : float, optional
        Output-noise standard deviation. Default 0.
    gamma_y : array_like, shape (2,), optional
        Diagonal of ``Gamma_y`` in [R (24)]. Default ``(0.0, 0.0)``.
    gamma_u : array_like, shape (2,), optional
        Diagonal of ``Gamma_u`` in [R (24)]. Default ``(0.0, 0.0)``.
    penalty : float, optional
        Penalty parameter ``p`` of [R (29)]. Default 0.
    u_bounds : tuple of float or None, optional
        ``(u_min, u_max)`` or ``None`` (the default, unbounded).
    du_bounds : tuple of float or None, optional
        ``(du_min, du_max)`` or ``None`` (the default, unbounded).
    relative_step : float or None, optional
        ``None`` (the default) or ``kappa``: the sensitivities are ``kappa rho_h d/d rho_h``
        (see :func:`cost_and_gradient`).

    Returns
    -------
    J_tilde : jax.Array, shape ()
        ``J + penalty phi`` of the experiment (``J`` is ``J1`` [R (36)] for zero weights),
        differentiable in ``rho`` and ``r``.

    See Also
    --------
    cost_and_gradient : the estimate of the same cost from measured data.
    idda : reports ``jax.grad`` of it beside the estimate (``exact=True``).
    ift, spsa : the baselines that estimate the gradient from experiments.
    CostOptions : the weights and bounds of IDDA's cost.

    References
    ----------
    .. [1] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity."
       (24)–(26), (29), (31), (36).

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> from jaxhinf import plants, tuning
    >>> plant, r = plants.trms_vertical(), tuning.paper_reference()[:300]
    >>> rho = jnp.array([0.012, 0.001])
    >>> print(f"{float(tuning.exact_cost(plant, rho, r)):.3e}")  # noise-free J1
    4.878e-04
    >>> g = jax.grad(lambda p: tuning.exact_cost(plant, p, r))(rho)  # the exact gradient
    >>> [round(float(v), 4) for v in g]
    [-0.03, -0.0292]
    """
    r = jnp.asarray(r, float)
    noise = jnp.zeros_like(r) if key is None else noise_std * jax.random.normal(key, r.shape)
    return _exact_cost(
        plant,
        jnp.asarray(rho, float),
        r,
        noise,
        tuple(float(g) for g in gamma_y),
        tuple(float(g) for g in gamma_u),
        penalty,
        None if u_bounds is None else tuple(map(float, u_bounds)),
        None if du_bounds is None else tuple(map(float, du_bounds)),
        None if relative_step is None else float(relative_step),
    )


@result(static=("method",))
class BaselineResult:
    """Result of :func:`ift` and :func:`spsa`.

    The baselines' counterpart of :class:`IDDAResult`: the iterates and their cost, for a
    comparison by iterations or by experiments spent.

    Attributes
    ----------
    rho : numpy.ndarray, shape (2,)
        Final controller parameters.
    history_rho : numpy.ndarray, shape (n_iter + 1, 2)
        Iterates.
    history_J : numpy.ndarray, shape (n_iter + 1,)
        Cost ``J1`` measured at every iterate (noise-free evaluation for SPSA's iterates,
        measured for IFT's nominal experiments).
    n_experiments : int
        Closed-loop experiments spent (IFT: 2 per iteration + the final one; SPSA: 2 per
        iteration + the final one).
    method : {"ift", "spsa"}
        The baseline that produced it.

    See Also
    --------
    ift : Iterative Feedback Tuning, which returns it.
    spsa : simultaneous perturbation stochastic approximation, which returns it.
    idda : the method they are compared with; it returns an :class:`IDDAResult`.

    Examples
    --------
    >>> import jax
    >>> from jaxhinf import plants, tuning
    >>> res = tuning.ift(plants.trms_vertical(), [0.012, 0.001], tuning.paper_reference()[:300],
    ...                  n_iter=2, key=jax.random.PRNGKey(0))
    >>> res.method, res.rho.shape, res.history_J.shape, res.n_experiments
    ('ift', (2,), (3,), 5)
    """

    _summary = ("rho", "n_experiments", "method")

    rho: np.ndarray
    history_rho: np.ndarray
    history_J: np.ndarray
    n_experiments: int
    method: str


def ift(
    plant: Plant,
    rho0: ArrayLike,
    r: ArrayLike,
    *,
    n_iter: int = 10,
    step_size: float = 0.9,
    step_decay: float = 0.6,
    beta: float = 0.1,
    gauss_newton: bool = True,
    noise_std: float = 1e-3,
    key: jax.Array | None = None,
) -> BaselineResult:
    """Iterative Feedback Tuning of ``J1`` [R (36)] for the PI controller (Hjalmarsson et al.).

    IFT [1]_, the baseline of [2]_. Per iteration: the normal experiment ``r -> y1`` and one
    gradient experiment with the
    reference ``r + beta e1`` (the special experiment of IFT, scaled by ``beta`` so that the
    nonlinear plant stays near its trajectory). ``dy/d rho_h = F_h (y2 - y1) / beta`` with the
    controller filter ``F_h = H^-1 dH/d rho_h``; the step is ``-gamma_j R^-1 grad`` with the
    Gauss–Newton ``R = 1/N sum dy dy^T`` (or ``I``).

    Parameters
    ----------
    plant : object
        A hashable plant of the closed-loop protocol: ``x0`` (initial state), ``u0`` (the
        control that holds it), ``Ts`` (sample time), ``step(x, u) -> x_next`` and
        ``output(x) -> y`` (pure JAX functions), e.g. :func:`jaxhinf.plants.trms_vertical`.
    rho0 : array_like, shape (2,)
        Initial controller parameters.
    r : array_like, shape (N,)
        Reference.
    n_iter : int, optional
        Number of iterations. Default 10.
    step_size : float, optional
        ``gamma_0`` of ``gamma_j = gamma_0 / (j + 1)^step_decay``. Default 0.9.
    step_decay : float, optional
        Exponent of the step sequence. Default 0.6.
    beta : float, optional
        Scale of the gradient experiment's reference deviation. Default 0.1.
    gauss_newton : bool, optional
        Use the Gauss–Newton ``R`` (else steepest descent). Default True.
    noise_std : float, optional
        Output-noise standard deviation of the experiments. Default 1e-3.
    key : jax.Array or None, optional
        ``jax.random`` key of the noise (``None``: ``jax.random.PRNGKey(0)``).

    Returns
    -------
    result : BaselineResult
        The final ``rho`` (2,), the iterates, the measured ``J1`` at each and the experiments
        spent (two per iteration and the final one).

    See Also
    --------
    idda : the NN-based tuning that needs no gradient experiment.
    spsa : the other baseline, from two cost evaluations per iteration.
    BaselineResult : the result's fields.
    exact_cost : the exact cost and gradient on a simulated plant.

    References
    ----------
    .. [1] H. Hjalmarsson, M. Gevers, S. Gunnarsson and O. Lequin, "Iterative feedback
       tuning: theory and applications," IEEE Control Systems Magazine 18(4), 1998.
    .. [2] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity." (3), (36).

    Examples
    --------
    >>> import jax
    >>> from jaxhinf import plants, tuning
    >>> res = tuning.ift(plants.trms_vertical(), [0.012, 0.001], tuning.paper_reference()[:300],
    ...                  n_iter=2, key=jax.random.PRNGKey(0))
    >>> res.n_experiments, bool(res.history_J[-1] < res.history_J[0])
    (5, True)
    """
    n_iter = check_positive_int("n_iter", n_iter)
    rho = check_rho(rho0)
    r = jnp.asarray(r, float)
    key = jax.random.PRNGKey(0) if key is None else key
    rhos, Js, n_exp = [np.asarray(rho)], [], 0
    for j in range(n_iter + 1):
        k1, k2 = jax.random.split(jax.random.fold_in(key, j))
        d1 = run_closed_loop(plant, rho, r, k1, noise_std)
        n_exp += 1
        if looks_unstable(d1, 1.0):
            if j == 0:
                raise UnstableSystemError(f"the initial controller rho0={list(rho0)} is unstable")
            break
        Js.append(float(0.5 * jnp.mean(d1.e**2)))
        if j == n_iter:
            break
        d2 = run_closed_loop(plant, rho, r + beta * d1.e, k2, noise_std)
        n_exp += 1
        dy = jnp.stack([controller_filter(rho, (d2.y - d1.y) / beta, h) for h in range(2)])
        N = r.shape[0]
        grad = -(dy @ d1.e) / N
        R = dy @ dy.T / N if gauss_newton else jnp.eye(2)
        rho = rho - step_size / (j + 1) ** step_decay * jnp.linalg.solve(R, grad)
        rhos.append(np.asarray(rho))
    rhos = np.asarray(rhos[: len(Js)])
    return BaselineResult(rhos[-1], rhos, np.asarray(Js), n_exp, "ift")


def spsa(
    plant: Plant,
    rho0: ArrayLike,
    r: ArrayLike,
    *,
    n_iter: int = 20,
    a: float = 0.5,
    c: float = 1e-3,
    A: float = 2.0,
    alpha: float = 0.602,
    gamma: float = 0.101,
    noise_std: float = 1e-3,
    key: jax.Array | None = None,
) -> BaselineResult:
    """Simultaneous perturbation stochastic approximation of ``J1`` [R (36)] (Spall's gains).

    SPSA [1]_ as a baseline beside IDDA [2]_.

    ``g_j = (J(rho + c_j Delta) - J(rho - c_j Delta)) / (2 c_j) Delta^-1`` with Rademacher
    ``Delta``, ``rho <- rho - a_j g_j``, ``a_j = a / (j + 1 + A)^alpha``,
    ``c_j = c / (j + 1)^gamma``: two experiments per iteration.

    Parameters
    ----------
    plant : object
        A hashable plant of the closed-loop protocol: ``x0`` (initial state), ``u0`` (the
        control that holds it), ``Ts`` (sample time), ``step(x, u) -> x_next`` and
        ``output(x) -> y`` (pure JAX functions), e.g. :func:`jaxhinf.plants.trms_vertical`.
    rho0 : array_like, shape (2,)
        Initial controller parameters.
    r : array_like, shape (N,)
        Reference.
    n_iter : int, optional
        Number of iterations. Default 20.
    a : float, optional
        Gain numerator. Default 0.5.
    c : float, optional
        Perturbation size numerator. Default 1e-3.
    A : float, optional
        Stability constant of the gain sequence. Default 2.
    alpha : float, optional
        Decay exponent of ``a_j``. Default 0.602.
    gamma : float, optional
        Decay exponent of ``c_j``. Default 0.101.
    noise_std : float, optional
        Output-noise standard deviation of the experiments. Default 1e-3.
    key : jax.Array or None, optional
        ``jax.random`` key (noise and perturbations; ``None``: ``jax.random.PRNGKey(0)``).

    Returns
    -------
    result : BaselineResult
        The final ``rho`` (2,), the iterates, the noise-free ``J1`` at each and the
        experiments spent (two per iteration and the final one).

    See Also
    --------
    idda : the NN-based tuning it is compared with.
    ift : the other baseline, with one gradient experiment per iteration.
    BaselineResult : the result's fields.

    References
    ----------
    .. [1] J. C. Spall and J. A. Cristion, IEEE Trans. Autom. Control 43(9), 1998.
    .. [2] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity." (36).

    Examples
    --------
    >>> import jax
    >>> from jaxhinf import plants, tuning
    >>> res = tuning.spsa(plants.trms_vertical(), [0.012, 0.001], tuning.paper_reference()[:300],
    ...                   n_iter=3, key=jax.random.PRNGKey(0))
    >>> res.n_experiments, res.history_rho.shape
    (7, (4, 2))
    """
    n_iter = check_positive_int("n_iter", n_iter)
    rho = check_rho(rho0)
    r = jnp.asarray(r, float)
    key = jax.random.PRNGKey(0) if key is None else key

    def J(rho, k):
        return float(0.5 * jnp.mean(run_closed_loop(plant, rho, r, k, noise_std).e ** 2))

    rhos, Js, n_exp = [np.asarray(rho)], [J(rho, None)], 0
    for j in range(n_iter):
        kd, kp, km = jax.random.split(jax.random.fold_in(key, j), 3)
        delta = 2.0 * jax.random.bernoulli(kd, 0.5, (2,)) - 1.0
        cj, aj = c / (j + 1) ** gamma, a / (j + 1 + A) ** alpha
        g = (J(rho + cj * delta, kp) - J(rho - cj * delta, km)) / (2 * cj) / delta
        n_exp += 2
        rho = rho - aj * g
        rhos.append(np.asarray(rho))
        Js.append(J(rho, None))
    return BaselineResult(np.asarray(rho), np.asarray(rhos), np.asarray(Js), n_exp + 1, "spsa")
