"""Gradient estimates from perturbed references [R (5)–(8)], second-order information
[R (19)–(23)], the reduced-sensitivity cost [R (24)–(27)] and the quadratic penalty of the
constraints [R (28)–(32)]."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._errors import InputError
from .._result import result
from ._arx import ARXModel, simulate_arx
from ._closed_loop import ClosedLoopData
from ._nn import PAD, NNModel, simulate_model


@result
class Sensitivities:
    """Estimated derivatives of the closed-loop signals with respect to ``rho``.

    What :func:`estimate_sensitivities` returns and :func:`cost_and_gradient` consumes: the
    sensitivity functions [R (25)] and second derivatives [R (27)] of one normal experiment.

    Attributes
    ----------
    dr : jax.Array, shape (2, N)
        Perturbed-reference directions ``delta r_h`` of [R (5)] for ``delta rho_h = 1``.
    mu : jax.Array, shape (2,)
        Scalings ``mu_h`` of [R (8)] actually used.
    dy : jax.Array, shape (2, N)
        ``d y / d rho_h`` [R (8)].
    du : jax.Array, shape (2, N)
        ``d u / d rho_h`` [R (8)].
    ddu : jax.Array, shape (2, N)
        ``d Delta u / d rho_h`` [R (32)].
    d2y : jax.Array, shape (2, 2, N)
        ``d^2 y / d rho_i d rho_j`` (zeros when not requested).
    d2u : jax.Array, shape (2, 2, N)
        ``d^2 u / d rho_i d rho_j`` (zeros when not requested).

    See Also
    --------
    estimate_sensitivities : the function that returns it.
    cost_and_gradient : the cost and gradient computed from it.
    perturbed_references : the directions ``dr``.
    CostEstimate : the cost and gradient built on it.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf import tuning
    >>> N = 4  # two controller parameters, four samples
    >>> z = jnp.zeros((2, N))
    >>> sens = tuning.Sensitivities(dr=z, mu=jnp.ones(2), dy=jnp.ones((2, N)), du=z,
    ...     ddu=z, d2y=jnp.zeros((2, 2, N)), d2u=jnp.zeros((2, 2, N)))
    >>> sens.dy.shape, sens.d2y.shape
    ((2, 4), (2, 2, 4))
    """

    dr: jax.Array
    mu: jax.Array
    dy: jax.Array
    du: jax.Array
    ddu: jax.Array
    d2y: jax.Array
    d2u: jax.Array


def controller_filter(rho: jax.Array, s: jax.Array, h: int) -> jax.Array:
    """``F_h s = (D_h / (rho1 + rho2 q^-1)) s`` with ``D_1 = 1``, ``D_2 = q^-1``, from rest.

    The relative derivative ``H^-1 dH/d rho_h`` of the PI controller; solving (5) for a linear
    controller gives ``delta r_h = F_h e delta rho_h``.
    """
    d = s if h == 0 else jnp.concatenate([jnp.zeros(1, s.dtype), s[:-1]])

    def body(prev, dk):
        x = (dk - rho[1] * prev) / rho[0]
        return x, x

    return jax.lax.scan(body, jnp.zeros((), s.dtype), d)[1]


def perturbed_references(rho: jax.Array, e: jax.Array) -> jax.Array:
    """[R (5)] for the PI controller: ``rho1 dr(k) + rho2 dr(k-1) = dC/d rho_h``, i.e. ``F_h e``.

    ``dC/d rho_1 = e(k)``, ``dC/d rho_2 = e(k-1)``, ``dC/dr(k) = rho1``, ``dC/dr(k-1) = rho2``:
    the reference deviation that moves ``u`` as a change of ``rho_h`` would [1]_.

    Parameters
    ----------
    rho : jax.Array, shape (2,)
        Controller parameters; ``|rho2 / rho1| < 1`` keeps the filter stable.
    e : jax.Array, shape (N,)
        Measured control error of the nominal experiment.

    Returns
    -------
    dr : jax.Array, shape (2, N)
        Row ``h`` the reference deviation equivalent to ``delta rho_h = 1`` (the
        ``delta r_h`` of [R (5)]; :func:`estimate_sensitivities` scales it by ``mu_h``).

    See Also
    --------
    estimate_sensitivities : the models' response to these references, [R (8)].
    Sensitivities : ``dr`` stores them.
    cost_and_gradient : the gradient they lead to.

    References
    ----------
    .. [1] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity."
       (4)–(5).

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf import tuning
    >>> dr = tuning.perturbed_references(jnp.array([0.5, 0.25]), jnp.array([1.0, 0.0, 0.0]))
    >>> [round(float(v), 3) for v in dr[0]]
    [2.0, -1.0, 0.5]
    """
    return jnp.stack([controller_filter(rho, e, 0), controller_filter(rho, e, 1)])


def _pad(x: jax.Array, rest) -> jax.Array:
    return jnp.concatenate([jnp.full(PAD, rest, x.dtype), x])


def _model_filter(model: NNModel, r: jax.Array, rest_out, rest_r):
    init = jnp.full(PAD, rest_out, r.dtype)

    def sim(dr):
        return simulate_model(model, _pad(r + dr, rest_r), init)

    return sim


def _directional(sim, nominal, x, amplitude):
    # (8) with mu chosen so that the reference moves by ``amplitude`` at most: small enough for
    # the first-order analysis, large enough to stay clear of rounding
    mu = amplitude / jnp.maximum(jnp.max(jnp.abs(x)), 1e-300)
    return (sim(mu * x) - nominal) / mu, mu


def estimate_sensitivities(
    rho: ArrayLike,
    data: ClosedLoopData,
    model_y: NNModel | ARXModel | Callable[[jax.Array, jax.Array], jax.Array],
    model_u: NNModel | ARXModel | Callable[[jax.Array, jax.Array], jax.Array],
    *,
    mu_rel: float = 0.01,
    second_order: str = "model",
    epsilon: float = 3.0,
    Ts: float = 0.1,
    u_sensitivity: str = "model",
) -> Sensitivities:
    """Sensitivities of ``y``, ``u``, ``Delta u`` to ``rho`` from the models, [R (5)–(8), (32)].

    The perturbed references ``r + mu_h delta r_h`` [R (5)] are filtered through the models
    (free run) and differenced against the nominal reference [R (8)] [1]_; ``mu_h`` makes the
    largest reference change ``mu_rel * max|r|``. ``model_y``, ``model_u`` are :class:`NNModel`
    or any callables ``(r (N,), rest) -> (N,)`` with the same meaning (e.g. an exact linear
    model).

    Second-order information:

    * ``"model"`` (default): ``d^2 y / d rho_i d rho_j = -T[F_j s_i + F_i s_j]`` with ``s_i``
      the first-order sensitivities, ``F_h`` the controller filter of [R (5)] and ``T`` the model's
      response linearized along the nominal reference, the same for ``u`` with ``M_ru``. This
      is the exact second derivative of a closed loop with a time-varying linearization and a
      linear controller, obtained "via simulation using the closed-loop identified models"
      ([R] Sec. III-C) with no experiment.
    * ``"paper"``: [R (22)–(23)] literally: a larger deviation ``epsilon mu_h delta r_h``, and the
      cross terms from ``epsilon mu (delta r_i + delta r_j)``. It measures only the curvature
      of the closed loop in the reference: on a linear closed loop it is zero whatever the true
      second derivative (see the tests).
    * ``"none"``: skip (zeros).

    Parameters
    ----------
    rho : array_like, shape (2,)
        Controller parameters of the nominal experiment.
    data : ClosedLoopData
        The nominal experiment.
    model_y : NNModel, ARXModel or callable
        Identified map ``r -> y`` [R (6)].
    model_u : NNModel, ARXModel or callable
        Identified map ``r -> u`` [R (7)].
    mu_rel : float, optional
        Reference change of [R (8)] relative to ``max|r|``. Default 0.01.
    second_order : {"model", "paper", "none"}, optional
        The second-order information (see above). Default ``"model"``.
    epsilon : float, optional
        The ``epsilon > 1`` of [R (22)–(23)] (``"paper"`` only). Default 3.
    Ts : float, optional
        Sample time, the ``delta t`` of [R (32)]. Default 0.1.
    u_sensitivity : {"model", "controller"}, optional
        ``"model"`` (the default; the paper's [R (8)]: ``d u / d rho`` from ``M_ru``) or
        ``"controller"``: from the known controller and ``d y / d rho``,
        ``d/d rho_h [u(k) - u(k-1)] = e(k - h) - rho1 dy_h(k) - rho2 dy_h(k-1)``. The
        constraint samples of ``Delta u`` sit at the reference step, a transient of a few
        samples that ``M_ru`` (fitted to all ``N``) models poorly; there ``e`` dominates and is
        measured.

    Returns
    -------
    sens : Sensitivities
        The directions ``dr``, scalings ``mu``, first derivatives ``dy``, ``du``, ``ddu``
        (``(2, N)`` each) and second derivatives ``d2y``, ``d2u`` (``(2, 2, N)``).

    See Also
    --------
    perturbed_references : the reference directions it filters through the models.
    identify_closed_loop : the models ``model_y``, ``model_u``.
    cost_and_gradient : the cost and gradient from the sensitivities.
    Sensitivities : the result's fields.

    References
    ----------
    .. [1] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity."
       (5)–(8), (20)–(23), (32), Sec. III-C.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> from jaxhinf import plants, tuning
    >>> plant, r = plants.trms_vertical(), tuning.paper_reference()[:300]
    >>> d = tuning.run_closed_loop(plant, [0.012, 0.001], r, jax.random.PRNGKey(0), 1e-3)
    >>> m = tuning.identify_closed_loop(d, jax.random.PRNGKey(1))
    >>> s = tuning.estimate_sensitivities(jnp.array([0.012, 0.001]), d, m.model_y, m.model_u,
    ...                                   second_order="none")
    >>> s.dy.shape, s.du.shape
    ((2, 300), (2, 300))
    """
    if u_sensitivity not in ("model", "controller"):
        raise InputError(f"u_sensitivity must be 'model' or 'controller', got {u_sensitivity!r}")
    rho = jnp.asarray(rho, float)
    r = data.r
    y_rest, u_rest = data.y[0], data.u_init
    sim_y = _as_filter(model_y, r, y_rest, y_rest)
    sim_u = _as_filter(model_u, r, u_rest, y_rest)
    amplitude = mu_rel * jnp.max(jnp.abs(r))
    dr = perturbed_references(rho, data.e)
    zero = jnp.zeros_like(r)
    ybar, ubar = sim_y(zero), sim_u(zero)
    dy, mus = zip(*(_directional(sim_y, ybar, dr[h], amplitude) for h in range(2)))
    dy = jnp.stack(dy)
    if u_sensitivity == "controller":
        du = _controller_du(rho, data.e, dy)
    else:
        du = jnp.stack([_directional(sim_u, ubar, dr[h], amplitude)[0] for h in range(2)])
    ddu = jnp.diff(du, axis=1, prepend=jnp.zeros((2, 1), du.dtype)) / Ts  # (32)
    d2y = jnp.zeros((2, 2) + r.shape, r.dtype)
    d2u = jnp.zeros_like(d2y)
    if second_order == "model":
        for i in range(2):
            for j in range(i, 2):
                x = -(controller_filter(rho, dy[i], j) + controller_filter(rho, dy[j], i))
                hy = _directional(sim_y, ybar, x, amplitude)[0]
                hu = _directional(sim_u, ubar, x, amplitude)[0]
                d2y = d2y.at[i, j].set(hy).at[j, i].set(hy)
                d2u = d2u.at[i, j].set(hu).at[j, i].set(hu)
    elif second_order == "paper":
        d2y, d2u = _second_order_paper(
            sim_y, sim_u, ybar, ubar, dr, jnp.stack(mus), dy, du, epsilon
        )
    return Sensitivities(dr=dr, mu=jnp.stack(mus), dy=dy, du=du, ddu=ddu, d2y=d2y, d2u=d2u)


def _controller_du(rho, e, dy):
    """``d u / d rho_h`` from the known controller: ``u(k) - u(k-1) = rho1 e(k) + rho2 e(k-1)``.

    ``d/d rho_h [u(k) - u(k-1)] = e(k - h) - rho1 dy_h(k) - rho2 dy_h(k-1)`` (``e = r - y``, the
    loop at rest before ``k = 0``), summed over ``k``.
    """

    def lag(x):
        return jnp.concatenate([jnp.zeros(x.shape[:-1] + (1,), x.dtype), x[..., :-1]], axis=-1)

    inc = jnp.stack([e, lag(e)]) - rho[0] * dy - rho[1] * lag(dy)
    return jnp.cumsum(inc, axis=1)


def _as_filter(model, r, rest_out, rest_r):
    if isinstance(model, NNModel):
        return _model_filter(model, r, rest_out, rest_r)
    if isinstance(model, ARXModel):
        return lambda dr: simulate_arx(model, r + dr)
    return lambda dr: model(r + dr, rest_out)


def _second_order_paper(sim_y, sim_u, ybar, ubar, dr, mu, dy, du, epsilon):
    """(22)–(23): second-order Taylor models fitted to larger perturbations of the reference."""
    d2 = []
    for sim, nominal, first in ((sim_y, ybar, dy), (sim_u, ubar, du)):
        step = epsilon * mu
        diag = [
            2 * (sim(step[h] * dr[h]) - nominal - first[h] * step[h]) / step[h] ** 2
            for h in range(2)
        ]
        # both parameters perturbed at once: the remainder after the first- and pure
        # second-order terms is the mixed term h_12 d rho_1 d rho_2
        both = sim(step[0] * dr[0] + step[1] * dr[1]) - nominal
        both = both - first[0] * step[0] - first[1] * step[1]
        both = both - 0.5 * diag[0] * step[0] ** 2 - 0.5 * diag[1] * step[1] ** 2
        cross = both / (step[0] * step[1])
        d2.append(jnp.stack([jnp.stack([diag[0], cross]), jnp.stack([cross, diag[1]])]))
    return d2[0], d2[1]


@result
class CostEstimate:
    """Augmented cost [R (29)] and its gradient [R (31)] at one iterate.

    What :func:`cost_and_gradient` returns; :class:`IDDA` records it in the history.

    Attributes
    ----------
    J_tilde : jax.Array, shape ()
        ``J + p phi``, the cost the search minimizes.
    J : jax.Array, shape ()
        The cost [R (2)]/[R (24)] without the penalty.
    phi : jax.Array, shape ()
        The penalty ``phi`` of [R (29)].
    grad : jax.Array, shape (2,)
        Gradient [R (26)] + [R (31)] of ``J_tilde``.
    grad_phi : jax.Array, shape (2,)
        Gradient of the penalty ``phi`` alone (``grad = dJ + penalty grad_phi``; BFGS forms
        its secant pairs on one penalty parameter with it).
    active : jax.Array of bool, shape (4, N)
        Boolean mask of violated constraints (``u`` upper, lower, ``Delta u`` upper, lower);
        :func:`active_set` reduces it to the set of active constraints whose changes reset
        the BFGS matrix.

    See Also
    --------
    cost_and_gradient : the function that returns it.
    Sensitivities : what it is computed from.
    active_set : the active constraint set of ``active``.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf import tuning
    >>> N = 4
    >>> data = tuning.ClosedLoopData(r=jnp.ones(N), y=jnp.zeros(N), u=jnp.zeros(N),
    ...     du=jnp.array([0.0, 0.03, 0.0, 0.0]), e=jnp.ones(N), u_init=jnp.zeros(()))
    >>> z = jnp.zeros((2, N))
    >>> sens = tuning.Sensitivities(dr=z, mu=jnp.ones(2), dy=jnp.ones((2, N)), du=z,
    ...     ddu=jnp.ones((2, N)), d2y=jnp.zeros((2, 2, N)), d2u=jnp.zeros((2, 2, N)))
    >>> c = tuning.cost_and_gradient(data, sens, du_bounds=(-0.02, 0.02), penalty=10.0)
    >>> isinstance(c, tuning.CostEstimate), float(c.J), c.grad.shape, c.active.shape
    (True, 0.5, (2,), (4, 4))
    """

    _summary = ("J", "J_tilde", "phi", "active")

    J_tilde: jax.Array
    J: jax.Array
    phi: jax.Array
    grad: jax.Array
    grad_phi: jax.Array
    active: jax.Array


def constraint_values(u, du, u_bounds, du_bounds):
    """``q(rho)`` of [R (29)] as a (4, N) array; an absent bound gives ``+inf`` (never violated)."""
    inf = jnp.full_like(u, jnp.inf)
    ulo, uhi = (-jnp.inf, jnp.inf) if u_bounds is None else u_bounds
    dlo, dhi = (-jnp.inf, jnp.inf) if du_bounds is None else du_bounds
    q = jnp.stack([uhi - u, u - ulo, dhi - du, du - dlo])
    return jnp.where(jnp.isfinite(q), q, inf)


def active_set(active: ArrayLike, definition: str = "block") -> tuple:
    """The set of active constraints of [R (29)] whose changes reset the BFGS matrix ([R] Sec. V-C).

    ``"block"`` (default): which of the four constraints ``u <= u_max``, ``u >= u_min``,
    ``Delta u <= Delta u_max``, ``Delta u >= Delta u_min`` is violated somewhere in the
    experiment. This is the paper's "one or more constraints become active/inactive": the
    penalty term of [R (29)] switches on or off, so the augmented cost the BFGS matrix
    approximates changes. ``"sample"``: the set of violating samples ``m = 1..4N``; with
    measurement noise the samples at the bound flip at every experiment, so the matrix would
    reset at every iteration and BFGS would reduce to steepest descent.

    Parameters
    ----------
    active : array_like of bool, shape (4, N)
        The boolean mask ``CostEstimate.active``.
    definition : {"block", "sample"}, optional
        Which set (see above). Default ``"block"``.

    Returns
    -------
    active : tuple of bool
        Four entries (``"block"``) or ``4N`` (``"sample"``), True where active; hashable, so
        two iterations' sets compare with ``==``.

    See Also
    --------
    CostEstimate : its ``active`` mask is the input.
    StepOptions : ``active_set`` picks the definition for IDDA.
    cost_and_gradient : the penalty whose active constraints these are.

    Examples
    --------
    >>> import numpy as np
    >>> from jaxhinf import tuning
    >>> mask = np.zeros((4, 5), bool); mask[2, 1] = True
    >>> tuning.active_set(mask)
    (False, False, True, False)
    >>> sum(tuning.active_set(mask, "sample"))
    1
    """
    a = np.asarray(active, bool)
    if a.ndim != 2 or a.shape[0] != 4:
        raise InputError(f"active must be a (4, N) boolean mask, got shape {a.shape}")
    if definition == "block":
        return tuple(bool(v) for v in a.any(axis=1))
    if definition == "sample":
        return tuple(bool(v) for v in a.ravel())
    raise InputError(f"definition must be 'block' or 'sample', got {definition!r}")


def cost_and_gradient(
    data: ClosedLoopData,
    sens: Sensitivities,
    *,
    gamma_y: tuple[float, float] | ArrayLike = (0.0, 0.0),
    gamma_u: tuple[float, float] | ArrayLike = (0.0, 0.0),
    u_bounds: tuple[float, float] | ArrayLike | None = None,
    du_bounds: tuple[float, float] | ArrayLike | None = None,
    penalty: float = 0.0,
    rho: ArrayLike | None = None,
    relative_step: ArrayLike | None = None,
) -> CostEstimate:
    """The estimated cost [R (24)] with penalty [R (29)] and its gradient [R (26), (30)–(31)].

    ``J = 1/(2N) sum[e^2 + dy^T Gamma_y dy + du^T Gamma_u du]`` with diagonal ``Gamma``;
    ``J1`` [R (36)] is ``Gamma = 0`` and ``J2`` [R (37)] is ``Gamma_y = diag(alpha, 0)``. The
    gradient is ``1/N sum[-e dy + d2y^T Gamma_y dy + d2u^T Gamma_u du]``: [R (26)] with
    ``e = r - y`` (the paper's (26) writes ``+e``, which holds for ``e = y - y^d``) [1]_. The
    penalty ``phi = 1/2 sum max(0, -q)^2`` over the ``4N`` constraints on ``u`` and
    ``Delta u`` has the gradient ``-sum max(0, -q) dq/d rho`` [R (31)], ``dq/d rho`` from the
    sensitivities.

    With ``relative_step = kappa`` the sensitivity terms weight the output (control) change
    caused by a relative parameter change ``kappa``: ``dy/d rho_h`` is replaced by
    ``kappa rho_h dy/d rho_h``, i.e. ``Gamma_h`` by ``Gamma_h kappa^2 rho_h^2``; the gradient
    then has the extra term ``Gamma_h kappa^2 rho_h / N sum dy_h^2``. With ``kappa = 0.01``
    the ``J2`` term is ``alpha / 2`` times the sensitivity criterion [R (38)] (to first order),
    which makes the paper's ``alpha = 10000`` a weight of the same size as ``J1``.

    Parameters
    ----------
    data : ClosedLoopData
        The nominal experiment.
    sens : Sensitivities
        Its estimated :class:`Sensitivities`.
    gamma_y : array_like, shape (2,), optional
        Diagonal of ``Gamma_y``. Default ``(0.0, 0.0)``.
    gamma_u : array_like, shape (2,), optional
        Diagonal of ``Gamma_u``. Default ``(0.0, 0.0)``.
    u_bounds : tuple of float or None, optional
        ``(u_min, u_max)`` or ``None`` (the default, unbounded).
    du_bounds : tuple of float or None, optional
        ``(du_min, du_max)`` on ``Delta u = (u(k) - u(k-1)) / Ts``, or ``None`` (the default).
    penalty : float, optional
        The penalty parameter ``p_j`` of [R (29)]. Default 0.
    rho : array_like, shape (2,), optional
        Controller parameters of the experiment; needed with ``relative_step``.
    relative_step : float or None, optional
        ``None`` (the default; raw derivatives, [R (24)] literally) or the relative parameter
        change ``kappa > 0`` whose output change the sensitivity terms weight.

    Returns
    -------
    est : CostEstimate
        The augmented cost ``J_tilde``, its parts ``J`` and ``phi``, the gradient ``grad``
        (2,), the penalty's gradient ``grad_phi`` (2,) and the ``(4, N)`` mask ``active`` of
        violated constraints.

    See Also
    --------
    estimate_sensitivities : the sensitivities ``sens``.
    CostEstimate : the result's fields.
    exact_cost : the same cost on a simulated experiment, whose ``jax.grad`` is exact.
    CostOptions : the weights and bounds IDDA passes here.

    References
    ----------
    .. [1] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity."
       (24)–(32), (36)–(38).

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf import tuning
    >>> N = 4
    >>> data = tuning.ClosedLoopData(r=jnp.ones(N), y=jnp.zeros(N), u=jnp.zeros(N),
    ...     du=jnp.array([0.0, 0.03, 0.0, 0.0]), e=jnp.ones(N), u_init=jnp.zeros(()))
    >>> z = jnp.zeros((2, N))
    >>> sens = tuning.Sensitivities(dr=z, mu=jnp.ones(2), dy=jnp.ones((2, N)), du=z,
    ...     ddu=jnp.ones((2, N)), d2y=jnp.zeros((2, 2, N)), d2u=jnp.zeros((2, 2, N)))
    >>> c = tuning.cost_and_gradient(data, sens, du_bounds=(-0.02, 0.02), penalty=10.0)
    >>> float(c.J), round(float(c.phi), 8), [round(float(g), 4) for g in c.grad]
    (0.5, 5e-05, [-0.9, -0.9])
    """
    gy, gu = jnp.asarray(gamma_y, float), jnp.asarray(gamma_u, float)
    N = data.e.shape[0]
    e = data.e
    extra = jnp.zeros(2)
    if relative_step is not None:
        if rho is None:
            raise InputError("relative_step needs rho, the controller of the experiment")
        kappa = relative_step
        if not isinstance(kappa, jax.core.Tracer):  # checked where it is a number
            kappa = float(kappa)
            if not (np.isfinite(kappa) and kappa > 0):
                raise InputError(
                    f"relative_step must be a positive finite float, got {relative_step!r}"
                )
        rho = jnp.asarray(rho, float)
        w = (kappa * rho) ** 2
        # d/d rho_h of Gamma_h kappa^2 rho_h^2 / (2N) sum dy_h^2
        extra = kappa**2 * rho * (gy * jnp.sum(sens.dy**2, 1) + gu * jnp.sum(sens.du**2, 1)) / N
        gy, gu = gy * w, gu * w
    J = (jnp.sum(e**2) + jnp.sum(gy[:, None] * sens.dy**2) + jnp.sum(gu[:, None] * sens.du**2)) / (
        2 * N
    )
    grad = (
        -(sens.dy @ e)
        + jnp.einsum("i,in,ihn->h", gy, sens.dy, sens.d2y)
        + jnp.einsum("i,in,ihn->h", gu, sens.du, sens.d2u)
    ) / N + extra
    q = constraint_values(data.u, data.du, u_bounds, du_bounds)
    viol = jnp.maximum(0.0, -q)
    phi = 0.5 * jnp.sum(viol**2)
    # dq/d rho: -du, +du, -ddu, +ddu for the four constraint blocks (29)
    dq = jnp.stack([-sens.du, sens.du, -sens.ddu, sens.ddu], axis=1)  # (2, 4, N)
    grad_phi = -jnp.einsum("hcn,cn->h", dq, viol)  # (30)–(31)
    return CostEstimate(
        J_tilde=J + penalty * phi,
        J=J,
        phi=phi,
        grad=grad + penalty * grad_phi,
        grad_phi=grad_phi,
        active=viol > 0,
    )
