"""The iterative data-driven algorithm (IDDA), steps S1–S5 of Sec. IV."""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import check_choice, check_finite, check_positive_int
from .._errors import InputError, InputTypeError, NonFiniteError, ShapeError, UnstableSystemError
from .._result import result
from .._status import Status
from ._arx import butter_lowpass, fit_arx, lfilter, simulate_arx
from ._baselines import exact_cost
from ._closed_loop import (
    ClosedLoopData,
    check_rho,
    looks_unstable,
    paper_reference,
    run_closed_loop,
)
from ._gradient import active_set as _active_set
from ._gradient import cost_and_gradient, estimate_sensitivities
from ._nn import PAD, STRUCTURES, NNModel, train_narx

ARX_PREFILTER = 0.05  # x Nyquist; see idda's prefilter

# the statuses idda returns, with their messages (members of the one jaxhinf.Status)
STATUS = {
    s: s.message
    for s in (Status.CONVERGED, Status.MAX_ITER, Status.UNSTABLE, Status.NO_DECREASE, Status.FILTER)
}
"""The statuses :func:`idda` can return, with what each means: ``{Status: message}``.

The keys are :class:`jaxhinf.Status` members (``str`` subclasses, so ``res.status in STATUS``
and ``res.status == "max_iter"`` both work).

Examples
--------
>>> from jaxhinf import tuning
>>> sorted(str(s) for s in tuning.STATUS)
['converged', 'filter', 'max_iter', 'no_decrease', 'unstable']
>>> tuning.STATUS["max_iter"]
'stopped after n_iter iterations'
"""


@result
class ClosedLoopModels:
    """The NN closed-loop models of one iteration (S3).

    Attributes
    ----------
    model_y : ``M_ry`` (6), an :class:`NNModel` (or :class:`ARXModel`).
    model_u : ``M_ru`` (7), the same kind.
    error_y : (n_iter + 1,) ILC training-error norms of ``M_ry`` (Fig. 2).
    error_u : (n_iter + 1,) the same for ``M_ru``.

    Examples
    --------
    >>> import jax
    >>> from jaxhinf import plants, tuning
    >>> r = tuning.paper_reference()[:300]
    >>> d = tuning.run_closed_loop(plants.trms_vertical(), [0.012, 0.001], r)
    >>> m = tuning.identify_closed_loop(d, jax.random.PRNGKey(0))  # M_ry (6) and M_ru (7)
    >>> type(m.model_y).__name__, type(m.model_u).__name__, m.error_y.shape, m.error_u.shape
    ('NNModel', 'NNModel', (5,), (5,))
    """

    _summary = ("error_y", "error_u")

    model_y: NNModel
    model_u: NNModel
    error_y: jax.Array
    error_u: jax.Array


def _structure(structure) -> tuple:
    """``(n_out, r_lags of M_ry, r_lags of M_ru)`` from a name of ``STRUCTURES`` or a tuple."""
    if isinstance(structure, str):
        if structure not in STRUCTURES:
            raise InputError(
                f"structure must be one of {sorted(STRUCTURES)} or a tuple, got {structure!r}"
            )
        return STRUCTURES[structure]
    try:
        n_out, ry, ru = structure
        out = (int(n_out), tuple(int(v) for v in ry), tuple(int(v) for v in ru))
    except (TypeError, ValueError):
        raise InputError(
            f"structure must be a name or (n_out, r_lags_y, r_lags_u), got {structure!r}"
        ) from None
    if not (0 < out[0] <= PAD and all(0 <= v <= PAD for v in out[1] + out[2]) and out[1]
            and out[2]):  # fmt: skip
        raise InputError(f"structure lags must lie in 0..{PAD} (n_out >= 1), got {structure!r}")
    return out


def _padded(x, rest):
    return jnp.concatenate([jnp.full(PAD, rest, x.dtype), x])


def identify_closed_loop(
    data: ClosedLoopData,
    key,
    *,
    n_hidden: int = 6,
    n_iter: int = 4,
    Q: float = 0.0005,
    mode: str = "series",
    structure: str | tuple = "paper",
    scaling: str = "none",
    model: str = "nn",
    prefilter: float | None = None,
) -> ClosedLoopModels:
    """Train ``M_ry`` and ``M_ru`` on one normal experiment (S3, Sec. III-B, V-A).

    ``model="nn"`` (the paper's) trains the NARX networks (9) by norm-optimal ILC;
    ``model="arx"`` (beyond the paper) fits linear ARX models with the same regressors by
    least squares, optionally on data prefiltered by a Butterworth low-pass (see
    ``jaxhinf.tuning._arx``): deterministic, and on the twin rotor its gradient stays right
    near the optimum where the NN's does not.

    The loop is at rest before ``k = 0`` (``y = y(0)``, ``r = y(0)``, ``u = u_init``); these rest
    values pad the regressors.

    Parameters
    ----------
    data : the normal experiment.
    key : key of the hidden-weight initialization (split between the two models).
    n_hidden : hidden neurons (paper: 6).
    n_iter : ILC iterations (18).
    Q : increment penalty of (12) (paper: 0.0005).
    mode : ``"series"`` (the paper's) or ``"parallel"`` (free-run training), see
        :func:`train_narx`.
    structure : regressors, ``"paper"`` (Sec. V-A: 2 past outputs, ``M_ry`` one reference
        lag, ``M_ru`` two), ``"extended"`` (4 past outputs and 4 reference lags, the order
        of the twin-rotor loop) or a tuple ``(n_out, r_lags of M_ry, r_lags of M_ru)``.
    scaling : ``"none"`` (physical units, the paper's) or ``"standard"``, see
        :func:`train_narx`.
    model : ``"nn"`` or ``"arx"``.
    prefilter : ``None`` or the cutoff (fraction of the Nyquist frequency) of the 4th-order
        Butterworth low-pass applied to ``r``, ``y`` and ``u`` before the fit (``"arx"``;
        for ``"nn"`` it filters the training data the same way).

    Returns
    -------
    ClosedLoopModels
        For ``"arx"`` the error fields hold one entry, the free-run (simulation) error norm.

    Examples
    --------
    >>> import jax
    >>> from jaxhinf import plants, tuning
    >>> r = tuning.paper_reference()[:300]
    >>> d = tuning.run_closed_loop(plants.trms_vertical(), [0.012, 0.001], r)
    >>> m = tuning.identify_closed_loop(d, jax.random.PRNGKey(0))
    >>> m.error_y.shape, bool(m.error_y[-1] <= m.error_y[0])
    ((5,), True)
    """
    ky, ku = jax.random.split(key)
    y0 = data.y[0]
    structure = _structure(structure)
    if model not in ("nn", "arx"):
        raise InputError(f"model must be 'nn' or 'arx', got {model!r}")
    n_out, ry, ru = structure
    filt = None if prefilter is None else butter_lowpass(prefilter)
    if model == "arx":
        my = fit_arx(data.y, data.r, y0, y0, r_lags=ry, n_out=n_out, prefilter=filt)
        mu = fit_arx(data.u, data.r, data.u_init, y0, r_lags=ru, n_out=n_out, prefilter=filt)
        ey = jnp.linalg.norm(simulate_arx(my, data.r) - data.y)[None]
        eu = jnp.linalg.norm(simulate_arx(mu, data.r) - data.u)[None]
        return ClosedLoopModels(my, mu, ey, eu)
    if filt is not None:
        data = data._replace(
            r=y0 + lfilter(*filt, data.r - y0),
            y=y0 + lfilter(*filt, data.y - y0),
            u=data.u_init + lfilter(*filt, data.u - data.u_init),
        )
    r = _padded(data.r, y0)
    opts = {
        "n_out": n_out,
        "n_hidden": n_hidden,
        "n_iter": n_iter,
        "Q": Q,
        "mode": mode,
        "scaling": scaling,
    }
    ty = train_narx(_padded(data.y, y0), r, ky, r_lags=ry, **opts)
    tu = train_narx(_padded(data.u, data.u_init), r, ku, r_lags=ru, **opts)
    return ClosedLoopModels(ty.model, tu.model, ty.error_history, tu.error_history)


class _Config(NamedTuple):  # the static options of S3 (one compile per distinct value)
    n_hidden: int
    n_ilc: int
    Q: float
    nn_mode: str
    nn_structure: tuple
    nn_scaling: str
    second_order: str
    u_sensitivity: str
    model: str
    prefilter: float | None
    relative: bool


@partial(jax.jit, static_argnames=("cfg",))
def _step3(rho, data, key, penalty, nums, cfg):
    """S3: identify the models, estimate the sensitivities and the gradient (one compile).

    ``nums`` holds the numeric options as arrays (traced: the weights of J1, J2 and (24), the
    bounds, with ``+-inf`` for an absent one, and the steps share one executable).
    """
    models = identify_closed_loop(
        data,
        key,
        n_hidden=cfg.n_hidden,
        n_iter=cfg.n_ilc,
        Q=cfg.Q,
        mode=cfg.nn_mode,
        structure=cfg.nn_structure,
        scaling=cfg.nn_scaling,
        model=cfg.model,
        prefilter=cfg.prefilter,
    )
    sens = estimate_sensitivities(
        rho,
        data,
        models.model_y,
        models.model_u,
        mu_rel=nums["mu_rel"],
        second_order=cfg.second_order,
        epsilon=nums["epsilon"],
        Ts=nums["Ts"],
        u_sensitivity=cfg.u_sensitivity,
    )
    est = cost_and_gradient(
        data,
        sens,
        gamma_y=nums["gamma_y"],
        gamma_u=nums["gamma_u"],
        u_bounds=nums["u_bounds"],
        du_bounds=nums["du_bounds"],
        penalty=penalty,
        rho=rho,
        relative_step=nums["relative_step"] if cfg.relative else None,
    )
    return models, sens, est


@result(static=("status", "method", "cost"))
class IDDAResult:
    """Result of :func:`idda`; histories have one row per iterate ``rho_0 .. rho_n``.

    Attributes
    ----------
    rho : (2,) final controller parameters ``rho_n``.
    n_iterations : number of updates (S4) done, ``n``.
    n_experiments : closed-loop experiments spent (one normal experiment per iterate, plus
        those of rejected steps).
    status : :class:`jaxhinf.Status` ``"converged"``, ``"max_iter"``, ``"unstable"``,
        ``"no_decrease"`` or ``"filter"`` (a ``str``; messages in ``STATUS``).
    history_rho : (n + 1, 2) iterates.
    history_J_tilde : (n + 1,) measured augmented cost (29) at every iterate.
    history_J : (n + 1,) measured cost (36)/(37) without the penalty.
    history_phi : (n + 1,) penalty ``phi`` of (29).
    history_penalty : (n + 1,) penalty parameter ``p_j``.
    history_grad : (n + 1, 2) estimated gradient (26)+(31).
    history_grad_exact : (n + 1, 2) exact gradient (``jax.grad`` of the same simulated
        experiment, same noise); ``nan`` when not computed.
    grad_angle_deg : (n + 1,) angle between estimated and exact gradient, degrees.
    grad_rel_error : (n + 1,) ``||g_hat - g|| / ||g||``.
    history_max_du : (n + 1,) ``max_k |Delta u(k)|`` measured.
    history_max_u : (n + 1,) ``max_k |u(k)|`` measured.
    nn_error_y : (n + 1, n_ilc + 1) ILC training-error norms of ``M_ry`` per iterate.
    bfgs_resets : (n + 1,) True where the BFGS matrix was reset (the active set of
        ``active_set`` changed; always at ``j = 0``).
    data : the last normal experiment (:class:`ClosedLoopData`).
    method : ``"sd"`` or ``"bfgs"``.
    cost : ``"J1"``, ``"J2"`` or ``"custom"``.

    Examples
    --------
    >>> import jax
    >>> from jaxhinf import plants, tuning
    >>> plant = plants.trms_vertical()
    >>> res = tuning.idda(plant, [0.012, 0.001], tuning.paper_reference(), max_iter=1,
    ...                   key=jax.random.PRNGKey(0), nn_key=jax.random.PRNGKey(1), exact=False)
    >>> res.rho.shape, res.n_iterations, res.cost, res.method, res.status in tuning.STATUS
    ((2,), 1, 'J1', 'sd', True)
    """

    _summary = ("rho", "status", "n_iterations", "n_experiments", "method", "cost")

    rho: np.ndarray
    n_iterations: int
    n_experiments: int
    status: str
    history_rho: np.ndarray
    history_J_tilde: np.ndarray
    history_J: np.ndarray
    history_phi: np.ndarray
    history_penalty: np.ndarray
    history_grad: np.ndarray
    history_grad_exact: np.ndarray
    grad_angle_deg: np.ndarray
    grad_rel_error: np.ndarray
    history_max_du: np.ndarray
    history_max_u: np.ndarray
    nn_error_y: np.ndarray
    bfgs_resets: np.ndarray
    data: ClosedLoopData
    method: str
    cost: str


def _bounds(name, b):
    if b is None:
        return None
    b = tuple(float(v) for v in np.asarray(b, float).ravel())
    if len(b) != 2:
        raise ShapeError(f"{name} must be a pair (lower, upper), got {b!r}")
    if not np.all(np.isfinite(b)):
        raise InputError(f"{name} must be finite, got {b!r}")
    if not b[0] < b[1]:
        raise InputError(f"{name} must satisfy lower < upper, got lower={b[0]}, upper={b[1]}")
    return b


def _check_data(data, N):
    if not isinstance(data, ClosedLoopData):
        raise InputTypeError(f"experiment must return ClosedLoopData, got {type(data).__name__}")
    for name in ("y", "u", "du", "e"):
        x = getattr(data, name)
        if x.shape != (N,):
            raise ShapeError(f"the experiment's {name} must have shape ({N},), got {x.shape}")
        check_finite(f"the measured {name}", x)


def _angle(a, b):
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0 or not np.isfinite(na * nb):
        return np.nan
    return float(np.degrees(np.arccos(np.clip(a @ b / (na * nb), -1, 1))))


def idda(
    plant,
    rho0,
    r=None,
    *,
    cost: str = "J1",
    alpha: float = 1e4,
    sensitivity_step: float | None = 0.01,
    gamma_y=None,
    gamma_u=None,
    u_bounds=None,
    du_bounds=None,
    method: str = "sd",
    active_set: str = "block",
    step_size: float = 0.9,
    step_decay: float = 0.6,
    penalty_scale: float = 15.0,
    penalty_growth: float = 0.5,
    max_iter: int = 20,
    tol: float = 0.0,
    noise_std: float = 1e-3,
    key=None,
    nn_key=None,
    n_hidden: int = 6,
    n_ilc: int = 4,
    Q: float = 0.0005,
    nn_mode: str = "series",
    nn_structure: str | None = None,
    nn_scaling: str = "none",
    model: str = "nn",
    prefilter="auto",
    mu_rel: float = 0.01,
    second_order: str = "model",
    epsilon: float = 3.0,
    u_sensitivity: str = "model",
    gradient: str = "nn",
    exact: bool = True,
    experiment=None,
    y_limit: float = 1.0,
    max_backtracks: int = 8,
    safeguard: str = "none",
    safeguard_tol: float = 0.02,
) -> IDDAResult:
    """Tune the PI controller ``(rho1 + rho2 q^-1) / (1 - q^-1)`` by IDDA, steps S1–S5 (Sec. IV).

    S1: ``rho_0``, the bounds and the sequences ``gamma_j = step_size / (j + 1)^step_decay``,
    ``p_j = penalty_scale * j^penalty_growth``. S2: the normal experiment at ``rho_j``; the
    measured cost. S3: NN models ``M_ry``, ``M_ru`` trained by norm-optimal ILC (12)–(18), the
    perturbed references (5), the sensitivities (8), (32), second-order information and the
    gradient (26), (31). S4: ``rho_{j+1} = rho_j - gamma_j R_j^-1 grad`` (33) with ``R_j = I``
    (``"sd"``) or the BFGS inverse-Hessian estimate (``"bfgs"``), reset to ``I`` whenever the
    set of active constraints changes (Sec. V-C, see ``active_set``). S5: stop when ``||grad|| < tol``.

    A step whose experiment looks unstable (``y`` beyond ``y_limit`` or not settled) is halved
    up to ``max_backtracks`` times, each trial costing one experiment. Beyond the paper, the
    exact gradient of the same simulated experiment (``jax.grad``, same noise) is computed at
    every iterate to report the NN estimate's error (``exact=True``).

    Parameters
    ----------
    plant : plant of the closed-loop protocol, e.g. :func:`jaxhinf.plants.trms_vertical`.
    rho0 : (2,) initial controller; must stabilize the loop (checked on the first experiment).
    r : (N,) reference; ``None`` is :func:`paper_reference` for the plant's ``Ts``.
    cost : ``"J1"`` (36), ``"J2"`` (37) or ``"custom"`` (24) with ``gamma_y``, ``gamma_u``.
    alpha : weight of the sensitivity term of ``J2`` (paper: 10000).
    sensitivity_step : relative parameter change ``kappa`` whose output change the
        sensitivity terms of ``J2`` and ``"custom"`` weight: ``dy/d rho_h`` in (24), (37) is
        taken as ``kappa rho_h dy/d rho_h`` (see :func:`cost_and_gradient`). The default
        0.01 is the 1 % change of ``rho1`` of criterion (38), so the ``J2`` term is
        ``alpha / 2`` times (38) and the paper's ``alpha = 10000`` weighs it against ``J1``
        (``1e-4`` on the twin rotor). ``None`` takes the raw derivative, (37) literally: its
        term is then ``1 / (kappa rho1)^2 ~ 1e8`` times larger and ``alpha = 10000`` makes
        the first step destabilize the loop.
    gamma_y : diagonal of ``Gamma_y`` (2,) for ``cost="custom"``.
    gamma_u : diagonal of ``Gamma_u`` (2,) for ``cost="custom"``.
    u_bounds : ``(u_min, u_max)`` constraint on ``u`` (28), or ``None``.
    du_bounds : ``(du_min, du_max)`` constraint on ``Delta u = (u(k) - u(k-1)) / Ts``, or ``None``.
    method : ``"sd"`` (steepest descent (33)) or ``"bfgs"``.
    active_set : what counts as a change of the active constraint set that resets the BFGS
        matrix, ``"block"`` (the paper's: one of the four constraints of (29) switches
        between violated somewhere and satisfied everywhere) or ``"sample"`` (the set of
        violating samples; see :func:`active_set`).
    step_size : ``gamma_0``.
    step_decay : exponent of ``gamma_j``.
    penalty_scale : factor of ``p_j`` (paper: 15).
    penalty_growth : exponent of ``p_j`` (paper: 0.5).
    max_iter : maximum number of updates.
    tol : the ``tol_N`` of S5.
    noise_std : output-noise standard deviation of the experiments.
    key : ``jax.random`` key of the experiments' noise (iterate ``j`` uses ``fold_in(key, j)``).
    nn_key : key of the NN initializations (``fold_in(nn_key, j)`` at iterate ``j``).
    n_hidden : hidden neurons of the NNs (paper: 6).
    n_ilc : ILC training iterations per model.
    Q : increment penalty of the ILC (12) (paper: 0.0005).
    nn_mode : NN training mode, ``"parallel"`` or ``"series"`` (see :func:`train_narx`).
    nn_structure : regressors of the models, ``"paper"``, ``"extended"`` or a tuple (see
        :func:`identify_closed_loop`); ``None``: ``"paper"`` for ``model="nn"``,
        ``"extended"`` (the twin-rotor loop's order) for ``model="arx"``.
    nn_scaling : NN input scaling, ``"none"`` (the paper's) or ``"standard"`` (see
        :func:`train_narx`).
    model : closed-loop models of S3, ``"nn"`` (the paper's NARX networks (9)) or ``"arx"``
        (beyond the paper: linear ARX models on prefiltered data, see
        :func:`identify_closed_loop`).
    prefilter : low-pass cutoff (fraction of Nyquist) of the data the models are fitted to,
        ``None``, or ``"auto"``: none for ``"nn"``, ``0.05`` for ``"arx"`` (0.25 Hz at
        ``Ts = 0.1`` s, above the twin-rotor loop's bandwidth; it removes most of the noise
        bias of the least-squares fit, see ``examples/idda_trms.py``).
    mu_rel : reference change of (8) relative to ``max|r|``.
    second_order : ``"model"``, ``"paper"`` or ``"none"`` (see
        :func:`estimate_sensitivities`).
    epsilon : scale of the larger deviation of (22)–(23).
    u_sensitivity : ``"model"`` (``M_ru``, the paper's) or ``"controller"`` (the known PI law
        and ``M_ry``), see :func:`estimate_sensitivities`.
    gradient : ``"nn"`` (IDDA) or ``"exact"`` (the ``jax.grad`` baseline in the same loop).
    exact : compute the exact gradient at every iterate for the error report.
    experiment : optional callable ``(rho, r, key) -> ClosedLoopData`` replacing the
        simulated experiment (e.g. a real rig); then ``exact`` is ignored.
    y_limit : ``|y|`` beyond which an experiment counts as unstable.
    max_backtracks : step halvings tried after an unstable experiment (or a rejected one,
        see ``safeguard``), and before the experiment for a step that leaves
        ``|rho2| < |rho1|``.
    safeguard : ``"none"`` (the paper's: every step is taken) or ``"cost"`` (beyond the
        paper): a step whose measured augmented cost ``J + p_j phi`` exceeds the previous
        iterate's (at the same ``p_j``) by more than ``safeguard_tol`` (relative) is halved,
        one experiment per trial. The paper's step sequences overshoot on our plant when
        the gradient is accurate (the exact gradient of the constrained case destabilizes
        the loop without it).
    safeguard_tol : relative cost increase tolerated by the safeguard (the measured cost
        varies with the noise; 2 % is about 3 standard deviations of the difference of two
        experiments at 1 mrad on the twin rotor near the J1 optimum).

    Returns
    -------
    IDDAResult

    Raises
    ------
    UnstableSystemError
        If ``rho0`` does not stabilize the loop.
    NonFiniteError
        If an experiment returns NaN or Inf.

    Examples
    --------
    >>> import jax
    >>> from jaxhinf import plants, tuning
    >>> plant = plants.trms_vertical()
    >>> res = tuning.idda(plant, [0.012, 0.001], tuning.paper_reference(), max_iter=1,
    ...                   key=jax.random.PRNGKey(0), nn_key=jax.random.PRNGKey(1), exact=False)
    >>> res.history_rho.shape[1], res.status in tuning.STATUS
    (2, True)
    """
    _check_choices(cost=cost, method=method, active_set=active_set, u_sensitivity=u_sensitivity,
                   second_order=second_order, gradient=gradient, nn_mode=nn_mode, model=model,
                   safeguard=safeguard, nn_scaling=nn_scaling)  # fmt: skip
    _check_numbers(sensitivity_step, safeguard_tol, Q, step_size, noise_std, y_limit, mu_rel)
    if nn_structure is None:
        nn_structure = "paper" if model == "nn" else "extended"
    nn_structure = _structure(nn_structure)
    if isinstance(prefilter, str):
        check_choice("prefilter", prefilter, {"auto"})
        prefilter = None if model == "nn" else ARX_PREFILTER
    if prefilter is not None:
        butter_lowpass(prefilter)  # validates the cutoff
        prefilter = float(prefilter)
    max_iter = check_positive_int("max_iter", max_iter, minimum=0)
    max_backtracks = check_positive_int("max_backtracks", max_backtracks, minimum=0)
    check_positive_int("n_hidden", n_hidden)
    check_positive_int("n_ilc", n_ilc, minimum=0)
    rho = check_rho(rho0)
    if not abs(float(rho[1])) < abs(float(rho[0])):
        raise InputError(
            f"rho0 must satisfy |rho2| < |rho1| (the perturbed-reference filter (5) is "
            f"1 / (rho1 + rho2 q^-1)), got rho0={np.asarray(rho).tolist()}"
        )
    gy, gu = _cost_weights(cost, alpha, gamma_y, gamma_u)
    u_bounds, du_bounds = _bounds("u_bounds", u_bounds), _bounds("du_bounds", du_bounds)
    if (gy != (0.0, 0.0) or gu != (0.0, 0.0)) and second_order == "none":
        raise InputError(f'cost={cost!r} needs second-order information; second_order="none"')
    Ts = float(plant.Ts)
    r = paper_reference(Ts) if r is None else jnp.asarray(r, float)
    if r.ndim != 1 or r.shape[0] < 10:
        raise ShapeError(f"r must have shape (N,) with N >= 10, got shape {r.shape}")
    check_finite("r", r)
    key = jax.random.PRNGKey(0) if key is None else key
    nn_key = jax.random.PRNGKey(1) if nn_key is None else nn_key
    sens_on = gy != (0.0, 0.0) or gu != (0.0, 0.0)
    rel = None if (sensitivity_step is None or not sens_on) else float(sensitivity_step)
    cfg = _Config(n_hidden, n_ilc, float(Q), nn_mode, nn_structure, nn_scaling, second_order,
                  u_sensitivity, model, prefilter, sensitivity_step is not None)  # fmt: skip
    unbounded = (-np.inf, np.inf)
    nums = {
        "mu_rel": float(mu_rel), "epsilon": float(epsilon), "Ts": Ts, "gamma_y": gy,
        "gamma_u": gu, "u_bounds": u_bounds or unbounded, "du_bounds": du_bounds or unbounded,
        # with zero weights the relative step changes nothing: J1 shares J2's executable
        "relative_step": float(sensitivity_step) if sensitivity_step is not None else 1.0,
    }  # fmt: skip
    nums = jax.tree.map(lambda v: jnp.asarray(v, float), nums)
    use_exact = (exact or gradient == "exact") and experiment is None
    p_on = method == "bfgs" and (u_bounds is not None or du_bounds is not None)
    if gradient == "exact" and experiment is not None:
        raise InputError('gradient="exact" needs the simulated plant, not a custom experiment')

    def run(rho, j):
        k = jax.random.fold_in(key, j)
        if experiment is None:
            return run_closed_loop(plant, rho, r, k, noise_std)
        return experiment(rho, r, k)

    def exact_grad(rho, j, p):
        k = jax.random.fold_in(key, j)
        return np.asarray(
            jax.grad(exact_cost, argnums=1)(
                plant, rho, r, k, noise_std, gamma_y=gy, gamma_u=gu, penalty=p,
                u_bounds=u_bounds, du_bounds=du_bounds, relative_step=rel,
            )
        )  # fmt: skip

    def measured_cost(rho, j, p, est):
        # the cost the safeguard compares: the estimate's, or with the exact gradient the
        # exact cost of the same simulated experiment (J2's term then exact as well)
        if gradient != "exact":
            return float(est.J_tilde)
        k = jax.random.fold_in(key, j)
        return float(exact_cost(plant, rho, r, k, noise_std, gamma_y=gy, gamma_u=gu, penalty=p,
                                u_bounds=u_bounds, du_bounds=du_bounds, relative_step=rel))  # fmt: skip

    rows = {k: [] for k in ("rho", "Jt", "J", "phi", "p", "g", "gx", "mdu", "mu", "nn", "reset")}
    n_exp, status = 0, "max_iter"
    H, prev, data_last = np.eye(2), None, None
    j = 0
    while True:
        # S2: the normal experiment; an unstable one (or, with the cost safeguard, one whose
        # augmented cost rose) is retried with half the step, each trial one experiment
        p = penalty_scale * j**penalty_growth
        rho_prev = None if j == 0 else jnp.asarray(rows["rho"][-1])
        # the previous iterate's augmented cost at the current penalty parameter p_j
        J_ref = None
        if j > 0 and safeguard == "cost":
            J_ref = (measured_cost(rho_prev, j - 1, p, None) if gradient == "exact"
                     else rows["J"][-1] + p * rows["phi"][-1])  # fmt: skip
        why = None
        for attempt in range(max_backtracks + 1):
            if attempt > 0:
                rho = rho_prev + 0.5 * (rho - rho_prev)
            data = run(rho, j)
            n_exp += 1
            _check_data(data, r.shape[0])
            if looks_unstable(data, y_limit):
                if j == 0:
                    raise UnstableSystemError(
                        f"the initial controller rho0={np.asarray(rho).tolist()} does not "
                        f"stabilize the loop: the first experiment diverged or did not settle"
                    )
                why = Status.UNSTABLE
                continue
            # S3
            models, _, est = _step3(rho, data, jax.random.fold_in(nn_key, j), p, nums, cfg)
            if safeguard == "cost" and J_ref is not None:
                if measured_cost(rho, j, p, est) > J_ref * (1 + safeguard_tol):
                    why = Status.NO_DECREASE
                    continue
            why = None
            break
        if why is not None:
            status = why
            break
        if not abs(float(rho[1])) < abs(float(rho[0])):
            status = Status.FILTER
            break
        g_nn = np.asarray(est.grad)
        if not np.all(np.isfinite(g_nn)):
            raise NonFiniteError(f"the gradient estimate at iteration {j} is not finite")
        g_x = exact_grad(rho, j, p) if use_exact else np.full(2, np.nan)
        g = g_x if gradient == "exact" else g_nn
        if gradient == "exact":  # the penalty's share of the exact gradient
            g_phi = (exact_grad(rho, j, p + 1.0) - g_x) if p_on else np.zeros(2)
        else:
            g_phi = np.asarray(est.grad_phi)
        active = _active_set(np.asarray(est.active), active_set)
        reset = prev is None or active != prev[2]
        for name, v in (("rho", np.asarray(rho)), ("Jt", float(est.J_tilde)), ("J", float(est.J)),
                        ("phi", float(est.phi)), ("p", p), ("g", g_nn), ("gx", g_x),
                        ("mdu", float(jnp.max(jnp.abs(data.du)))),
                        ("mu", float(jnp.max(jnp.abs(data.u)))),
                        ("nn", np.asarray(models.error_y)), ("reset", reset)):  # fmt: skip
            rows[name].append(v)
        data_last = data
        # S5
        if np.linalg.norm(g) < tol:
            status = Status.CONVERGED
            break
        if j == max_iter:
            break
        # S4
        if method == "bfgs":
            H = np.eye(2) if reset else _bfgs_update(H, prev, np.asarray(rho), g, p)
            direction = H @ g
        else:
            direction = g
        prev = (np.asarray(rho), g, active, p, g_phi)
        step = -step_size / (j + 1) ** step_decay * np.asarray(direction)
        # a step that leaves |rho2| < |rho1| (the filter (5) unstable) is halved; no
        # experiment is spent on it
        for _ in range(max_backtracks):
            if abs(prev[0][1] + step[1]) < abs(prev[0][0] + step[0]):
                break
            step = 0.5 * step
        rho = jnp.asarray(prev[0] + step)
        j += 1
    return _result(rows, n_exp, status, data_last, method, cost)


def _result(rows: dict, n_exp: int, status, data_last, method: str, cost: str) -> IDDAResult:
    """The result from the per-iteration rows of :func:`idda`."""
    n = len(rows["rho"])
    if n == 0:  # pragma: no cover - the first experiment either raises or records
        raise RuntimeError("no iterate recorded")
    g_hat, g_ex = np.asarray(rows["g"]), np.asarray(rows["gx"])
    angles = np.array([_angle(a, b) for a, b in zip(g_hat, g_ex)])
    rel = np.linalg.norm(g_hat - g_ex, axis=1) / np.linalg.norm(g_ex, axis=1)
    return IDDAResult(
        rho=np.asarray(rows["rho"][-1]),
        n_iterations=n - 1,
        n_experiments=n_exp,
        status=status,
        history_rho=np.asarray(rows["rho"]),
        history_J_tilde=np.asarray(rows["Jt"]),
        history_J=np.asarray(rows["J"]),
        history_phi=np.asarray(rows["phi"]),
        history_penalty=np.asarray(rows["p"]),
        history_grad=g_hat,
        history_grad_exact=g_ex,
        grad_angle_deg=angles,
        grad_rel_error=rel,
        history_max_du=np.asarray(rows["mdu"]),
        history_max_u=np.asarray(rows["mu"]),
        nn_error_y=np.asarray(rows["nn"]),
        bfgs_resets=np.asarray(rows["reset"]),
        data=data_last,
        method=method,
        cost=cost,
    )


def _bfgs_update(H, prev, rho, g, p):
    """The BFGS inverse-Hessian update (S4) from the previous iterate ``prev``.

    The secant pair is taken on the current augmented cost: the previous gradient with the
    current penalty parameter ``p`` (it grows between iterations). A pair that fails the
    curvature condition leaves ``H`` unchanged.
    """
    g_prev = prev[1] + (p - prev[3]) * prev[4]
    s, yv = rho - prev[0], g - g_prev
    sy = float(s @ yv)
    if sy > 1e-12 * np.linalg.norm(s) * np.linalg.norm(yv):  # curvature condition
        V = np.eye(2) - np.outer(s, yv) / sy
        return V @ H @ V.T + np.outer(s, s) / sy
    return H


def _cost_weights(cost: str, alpha, gamma_y, gamma_u) -> tuple[tuple, tuple]:
    """The diagonal weights ``(gamma_y, gamma_u)`` of the cost (24)-(27)."""
    if cost == "J1":
        return (0.0, 0.0), (0.0, 0.0)
    if cost == "J2":
        return (float(alpha), 0.0), (0.0, 0.0)
    if gamma_y is None or gamma_u is None:
        raise InputError('cost="custom" needs gamma_y and gamma_u (diagonals, shape (2,))')
    gy, gu = (tuple(float(g) for g in np.ravel(x)) for x in (gamma_y, gamma_u))
    if len(gy) != 2 or len(gu) != 2 or min(gy + gu) < 0:
        raise ShapeError(f"gamma_y and gamma_u must be two values >= 0, got {gy}, {gu}")
    return gy, gu


_CHOICES = {
    "cost": {"J1", "J2", "custom"}, "method": {"sd", "bfgs"}, "active_set": {"block", "sample"},
    "u_sensitivity": {"model", "controller"}, "second_order": {"model", "paper", "none"},
    "gradient": {"nn", "exact"}, "nn_mode": {"parallel", "series"}, "model": {"nn", "arx"},
    "safeguard": {"none", "cost"}, "nn_scaling": {"none", "standard"},
}  # fmt: skip


def _check_choices(**values) -> None:
    for name, value in values.items():
        check_choice(name, value, _CHOICES[name])


def _check_numbers(sensitivity_step, safeguard_tol, Q, step_size, noise_std, y_limit, mu_rel):
    if sensitivity_step is not None and not (
        np.isfinite(sensitivity_step) and sensitivity_step > 0
    ):
        raise InputError(
            f"sensitivity_step must be None or a positive finite float, got {sensitivity_step!r}"
        )
    if not (np.isfinite(safeguard_tol) and safeguard_tol >= 0):
        raise InputError(f"safeguard_tol must be a finite float >= 0, got {safeguard_tol!r}")
    if not (np.isfinite(Q) and Q > 0):
        raise InputError(f"Q must be a positive finite float, got {Q!r}")
    for name, v in (("step_size", step_size), ("noise_std", noise_std + 1), ("y_limit", y_limit)):
        if not (np.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a positive finite float, got {v!r}")
    if not (0 < mu_rel < 1):
        raise InputError(f"mu_rel must be in (0, 1), got {mu_rel!r}")
