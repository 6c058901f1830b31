"""IDDA one experiment at a time: the ask/tell driver that :func:`idda` and a rig both run."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._checks import check_finite
from .._errors import (
    InputError,
    InputTypeError,
    NonFiniteError,
    OrderError,
    ShapeError,
    UnstableSystemError,
)
from .._status import Status
from ._closed_loop import ClosedLoopData, check_rho, looks_unstable
from ._gradient import active_set as _active_set
from ._gradient import cost_and_gradient, estimate_sensitivities
from ._idda_options import (
    CostOptions,
    ModelOptions,
    SafeguardOptions,
    StepOptions,
    option_group,
)
from ._idda_result import IDDAHistory, IDDAResult
from ._identify import identify_closed_loop


class _Config(NamedTuple):  # the static options of S3 (one compile per distinct value)
    n_hidden: int
    n_ilc: int
    Q: float
    mode: str
    structure: tuple
    scaling: str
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
    models = identify_closed_loop(data, key, n_hidden=cfg.n_hidden, n_iter=cfg.n_ilc, Q=cfg.Q,
                                  mode=cfg.mode, structure=cfg.structure, scaling=cfg.scaling,
                                  model=cfg.model, prefilter=cfg.prefilter)  # fmt: skip
    sens = estimate_sensitivities(
        rho, data, models.model_y, models.model_u, mu_rel=nums["mu_rel"],
        second_order=cfg.second_order, epsilon=nums["epsilon"], Ts=nums["Ts"],
        u_sensitivity=cfg.u_sensitivity,
    )  # fmt: skip
    est = cost_and_gradient(
        data, sens, gamma_y=nums["gamma_y"], gamma_u=nums["gamma_u"],
        u_bounds=nums["u_bounds"], du_bounds=nums["du_bounds"], penalty=penalty, rho=rho,
        relative_step=nums["relative_step"] if cfg.relative else None,
    )  # fmt: skip
    return models, est


class Secant(NamedTuple):
    """The BFGS memory of S4: what the previous iterate leaves for the next update."""

    rho: np.ndarray  # (2,) the previous iterate
    grad: np.ndarray  # (2,) its gradient, at its penalty parameter
    active: object  # its active constraint set (see active_set)
    penalty: float  # its p_j
    grad_phi: np.ndarray  # (2,) the penalty's gradient, to move grad to another p_j


def bfgs_update(H: np.ndarray, prev: Secant, rho: np.ndarray, g: np.ndarray, p: float):
    """The BFGS inverse-Hessian update (S4) from the previous iterate ``prev``.

    The secant pair is taken on the current augmented cost: the previous gradient with the
    current penalty parameter ``p`` (it grows between iterations). A pair that fails the
    curvature condition leaves ``H`` unchanged.
    """
    g_prev = prev.grad + (p - prev.penalty) * prev.grad_phi
    s, yv = rho - prev.rho, g - g_prev
    sy = float(s @ yv)
    if sy > 1e-12 * np.linalg.norm(s) * np.linalg.norm(yv):  # curvature condition
        V = np.eye(2) - np.outer(s, yv) / sy
        return V @ H @ V.T + np.outer(s, s) / sy
    return H


def _check_data(data, N: int) -> None:
    if not isinstance(data, ClosedLoopData):
        raise InputTypeError(f"experiment must return ClosedLoopData, got {type(data).__name__}")
    for name in ("y", "u", "du", "e"):
        x = getattr(data, name)
        if x.shape != (N,):
            raise ShapeError(f"the experiment's {name} must have shape ({N},), got {x.shape}")
        check_finite(f"the measured {name}", x)


class IDDA:
    """IDDA ([R] steps S1–S5, Sec. IV) as an ask/tell driver: the caller runs every experiment.

    ``ask()`` gives the controller ``rho`` of the next closed-loop experiment with the
    reference ``r``; ``tell(data)`` reports what the loop measured (a :class:`ClosedLoopData`);
    the driver trains the models, estimates the gradient, takes the step (halving it after an
    unstable or, with the cost safeguard, a rejected experiment) until ``done``.
    :func:`idda` is this loop around a simulated plant; it gives the same result. The steps
    are those of [1]_: S2 is the experiment the caller runs, S3 (models, perturbed references
    [R (5)], gradient [R (8), (26), (31)]) and S4 (the step [R (3), (33)]) run in ``tell``.

    Parameters
    ----------
    rho0 : array_like, shape (2,)
        The initial controller; must stabilize the loop and satisfy ``|rho2| < |rho1|``.
    r : array_like, shape (N,)
        The reference of every experiment.
    Ts : float
        The sampling period [s].
    cost, steps, models, safeguard : option groups
        :class:`CostOptions`, :class:`StepOptions`, :class:`ModelOptions`,
        :class:`SafeguardOptions` (defaults: the paper's J1 run); as in :func:`idda`, a word
        for ``cost`` or ``safeguard`` is the group's ``kind``.
    nn_key : jax.random key, optional
        Key of the NN initializations (``fold_in(nn_key, j)`` at iterate ``j``); default
        ``PRNGKey(1)``.
    exact_gradient : callable, optional
        ``(rho, j, p) -> (2,)`` the exact gradient of the augmented cost ``J + p phi`` of
        iterate ``j``'s experiment (on a simulated plant: ``jax.grad`` of
        :func:`exact_cost`); recorded beside the estimate, and used in its place with
        ``ModelOptions(gradient="exact")``.
    exact_cost : callable, optional
        ``(rho, j, p) -> float`` the exact augmented cost of the same experiment; needed (with
        ``exact_gradient``) by ``gradient="exact"``.

    See Also
    --------
    idda : the same loop around a simulated plant, in one call.
    IDDAResult : what :meth:`result` returns.
    run_closed_loop : a simulated experiment to tell, and its :class:`ClosedLoopData`.
    CostOptions, StepOptions, ModelOptions, SafeguardOptions : the option groups.

    References
    ----------
    .. [1] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity." Steps S1–S5,
       (3), (5)–(8), (26)–(33).

    Examples
    --------
    >>> import jax
    >>> from jaxhinf import plants, tuning
    >>> plant = plants.trms_vertical()
    >>> r = tuning.paper_reference()
    >>> drv = tuning.IDDA([0.012, 0.001], r, plant.Ts, steps=tuning.StepOptions(max_iter=1))
    >>> while not drv.done:  # a rig would run these experiments
    ...     key = jax.random.fold_in(jax.random.PRNGKey(0), drv.iteration)
    ...     drv.tell(tuning.run_closed_loop(plant, drv.ask(), r, key, 1e-3))
    >>> res = drv.result()
    >>> res.n_iterations, res.n_experiments, str(res.status_name)
    (1, 2, 'max_iter')
    """

    def __init__(
        self,
        rho0: ArrayLike,
        r: ArrayLike,
        Ts: float,
        *,
        cost: CostOptions | str | None = None,
        steps: StepOptions | None = None,
        models: ModelOptions | None = None,
        safeguard: SafeguardOptions | str | None = None,
        nn_key: jax.Array | None = None,
        exact_gradient: Callable[[jax.Array, int, float], ArrayLike] | None = None,
        exact_cost: Callable[[jax.Array, int, float], ArrayLike] | None = None,
    ):
        self.cost = option_group("cost", cost)
        self.steps = option_group("steps", steps)
        self.models = option_group("models", models)
        self.safeguard = option_group("safeguard", safeguard)
        rho = check_rho(rho0)
        if not abs(float(rho[1])) < abs(float(rho[0])):
            raise InputError(
                f"rho0 must satisfy |rho2| < |rho1| (the perturbed-reference filter (5) is "
                f"1 / (rho1 + rho2 q^-1)), got rho0={np.asarray(rho).tolist()}"
            )
        if self.cost.sensitive and self.models.second_order == "none":
            raise InputError(
                f'cost={self.cost.kind!r} needs second-order information; second_order="none"'
            )
        r = jnp.asarray(r, float)
        if r.ndim != 1 or r.shape[0] < 10:
            raise ShapeError(f"r must have shape (N,) with N >= 10, got shape {r.shape}")
        check_finite("r", r)
        if not (np.isfinite(Ts) and Ts > 0):
            raise InputError(f"Ts must be a positive finite float, got {Ts!r}")
        if self.models.gradient == "exact" and (exact_gradient is None or exact_cost is None):
            raise InputError(
                'gradient="exact" needs the simulated plant (exact_gradient and exact_cost), '
                "not a custom experiment"
            )
        self._N = int(r.shape[0])
        self._nn_key = jax.random.PRNGKey(1) if nn_key is None else nn_key
        self._exact_gradient, self._exact_cost = exact_gradient, exact_cost
        m, c = self.models, self.cost
        self._cfg = _Config(m.n_hidden, m.n_ilc, m.Q, m.mode, m.regressors, m.scaling,
                            m.second_order, m.u_sensitivity, m.model, m.cutoff,
                            c.sensitivity_step is not None)  # fmt: skip
        (gy, gu), unbounded = c.weights, (-np.inf, np.inf)
        nums = {
            "mu_rel": m.mu_rel, "epsilon": m.epsilon, "Ts": float(Ts), "gamma_y": gy,
            "gamma_u": gu, "u_bounds": c.u_bounds or unbounded,
            "du_bounds": c.du_bounds or unbounded,
            # with zero weights the relative step changes nothing: J1 shares J2's executable
            "relative_step": c.sensitivity_step if c.sensitivity_step is not None else 1.0,
        }  # fmt: skip
        self._nums = jax.tree.map(lambda v: jnp.asarray(v, float), nums)
        self._rho = np.asarray(rho, float)
        self._rows: list[dict] = []
        self._n_exp, self._j, self._status = 0, 0, Status.RUNNING
        self._H, self._prev, self._data_last, self._notes = np.eye(2), None, None, ()
        self._begin_iterate()

    # ------------------------------------------------------------------ protocol
    @property
    def done(self) -> bool:
        """True once a stopping rule has fired (no more experiments are needed)."""
        return self._status is not Status.RUNNING

    @property
    def iteration(self) -> int:
        """The iterate ``j`` the next experiment belongs to (a retried step keeps its ``j``)."""
        return self._j

    @property
    def n_experiments(self) -> int:
        """Experiments told so far."""
        return self._n_exp

    def ask(self) -> np.ndarray:
        """The controller ``(rho1, rho2)`` of the next experiment (run it with the reference)."""
        if self.done:
            raise OrderError(f"IDDA has finished ({self._status.message})")
        return self._rho.copy()

    def tell(self, data: ClosedLoopData) -> None:
        """Report the closed-loop experiment run with the controller last asked for."""
        if self.done:
            raise OrderError("IDDA has finished; no experiment was asked for")
        _check_data(data, self._N)
        self._n_exp += 1
        j, rho = self._j, jnp.asarray(self._rho)
        if looks_unstable(data, self.safeguard.y_limit):
            if j == 0:
                raise UnstableSystemError(
                    f"the initial controller rho0={self._rho.tolist()} does not stabilize the "
                    "loop: the first experiment diverged or did not settle"
                )
            return self._retry(Status.UNSTABLE)
        models, est = _step3(rho, data, jax.random.fold_in(self._nn_key, j), self._p,
                             self._nums, self._cfg)  # fmt: skip
        if self._J_ref is not None and self._measured_cost(est) > self._J_ref * (
            1 + self.safeguard.tol
        ):
            return self._retry(Status.NO_DECREASE)
        self._accept(data, models, est)

    def result(self) -> IDDAResult:
        """The run so far (final once ``done``; ``status`` ``RUNNING`` before)."""
        if not self._rows:
            raise OrderError("no experiment has been accepted yet; tell() one first")
        return IDDAResult(
            rho=self._rows[-1]["rho"], n_iterations=len(self._rows) - 1,
            n_experiments=self._n_exp, status=self._status.code,
            history=IDDAHistory.from_rows(self._rows), data=self._data_last,
            method=self.steps.method, cost=self.cost.kind, notes=self._notes,
        )  # fmt: skip

    # ------------------------------------------------------------------ the steps
    def _begin_iterate(self) -> None:
        """S2's set-up of iterate ``j``: its penalty parameter and the cost to beat."""
        j = self._j
        self._p = self.steps.penalty(j)
        self._attempt = 0
        self._rho_prev = None if j == 0 else self._rows[-1]["rho"]
        self._J_ref = None  # the previous iterate's augmented cost at the current p_j
        if j > 0 and self.safeguard.kind == "cost":
            last = self._rows[-1]
            self._J_ref = (
                float(self._exact_cost(jnp.asarray(self._rho_prev), j - 1, self._p))
                if self.models.gradient == "exact"
                else last["J"] + self._p * last["phi"]
            )

    def _measured_cost(self, est) -> float:
        # the cost the safeguard compares: the estimate's, or with the exact gradient the
        # exact cost of the same simulated experiment (J2's term then exact as well)
        if self.models.gradient != "exact":
            return float(est.J_tilde)
        return float(self._exact_cost(jnp.asarray(self._rho), self._j, self._p))

    def _retry(self, why: Status) -> None:
        """The step is halved (one more experiment), or the run ends after the last halving."""
        self._attempt += 1
        if self._attempt > self.safeguard.max_backtracks:
            what = "looked unstable" if why is Status.UNSTABLE else "raised the cost"
            self._finish(why, f"every step from iterate {self._j - 1} {what}, after "
                              f"{self.safeguard.max_backtracks} halvings")  # fmt: skip
            return
        self._rho = self._rho_prev + 0.5 * (self._rho - self._rho_prev)

    def _finish(self, status: Status, note: str) -> None:
        self._status, self._notes = status, (note,)

    def _accept(self, data: ClosedLoopData, models, est) -> None:
        j, rho, p = self._j, self._rho, self._p
        if not abs(rho[1]) < abs(rho[0]):
            self._finish(Status.FILTER, f"the step from iterate {j - 1} left |rho2| < |rho1|")
            return
        g_nn = np.asarray(est.grad)
        if not np.all(np.isfinite(g_nn)):
            raise NonFiniteError(f"the gradient estimate at iteration {j} is not finite")
        exact = self._exact_gradient
        g_x = np.full(2, np.nan) if exact is None else np.asarray(exact(jnp.asarray(rho), j, p))
        if self.models.gradient == "exact":
            g = g_x
            penalized = self.steps.method == "bfgs" and self.cost.constrained
            g_phi = (np.asarray(exact(jnp.asarray(rho), j, p + 1.0)) - g_x if penalized
                     else np.zeros(2))  # fmt: skip  # the penalty's share of the exact gradient
        else:
            g, g_phi = g_nn, np.asarray(est.grad_phi)
        active = _active_set(np.asarray(est.active), self.steps.active_set)
        reset = self._prev is None or active != self._prev.active
        self._rows.append({
            "rho": rho.copy(), "J_tilde": float(est.J_tilde), "J": float(est.J),
            "phi": float(est.phi), "penalty": p, "grad": g_nn, "grad_exact": g_x,
            "max_du": float(jnp.max(jnp.abs(data.du))), "max_u": float(jnp.max(jnp.abs(data.u))),
            "nn_error_y": np.asarray(models.error_y), "bfgs_reset": reset,
        })  # fmt: skip
        self._data_last = data
        if np.linalg.norm(g) < self.steps.tol:  # S5
            self._finish(Status.CONVERGED, f"||grad|| < tol = {self.steps.tol:g} at iterate {j}")
            return
        if j == self.steps.max_iter:
            self._finish(Status.MAX_ITER, f"stopped after max_iter = {j} updates")
            return
        # S4
        direction = g
        if self.steps.method == "bfgs":
            self._H = np.eye(2) if reset else bfgs_update(self._H, self._prev, rho, g, p)
            direction = self._H @ g
        self._prev = Secant(rho.copy(), g, active, p, g_phi)
        step = -self.steps.gamma(j) * np.asarray(direction)
        # a step that leaves |rho2| < |rho1| (the filter (5) unstable) is halved; no
        # experiment is spent on it
        for _ in range(self.safeguard.max_backtracks):
            if abs(rho[1] + step[1]) < abs(rho[0] + step[0]):
                break
            step = 0.5 * step
        self._rho = rho + step
        self._j += 1
        self._begin_iterate()
