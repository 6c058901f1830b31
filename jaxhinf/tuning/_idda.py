"""The iterative data-driven algorithm (IDDA), [R] steps S1–S5 (Sec. IV), on a simulated plant.

The steps themselves are the ask/tell driver :class:`IDDA` (``_idda_asktell.py``); the option
groups are in ``_idda_options.py``, the result in ``_idda_result.py``.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from .._checks import check_positive_float
from .._errors import InputError
from ._baselines import exact_cost
from ._closed_loop import ClosedLoopData, Plant, paper_reference, run_closed_loop
from ._idda_asktell import IDDA
from ._idda_options import (
    CostOptions,
    ModelOptions,
    SafeguardOptions,
    StepOptions,
    legacy_options,
)
from ._idda_result import IDDAResult


def idda(
    plant: Plant,
    rho0: ArrayLike,
    r: ArrayLike | None = None,
    *,
    cost: CostOptions | str | None = None,
    steps: StepOptions | None = None,
    models: ModelOptions | None = None,
    safeguard: SafeguardOptions | str | None = None,
    noise_std: float = 1e-3,
    key: jax.Array | None = None,
    nn_key: jax.Array | None = None,
    exact: bool = True,
    experiment: Callable[[jax.Array, jax.Array, jax.Array], ClosedLoopData] | None = None,
    **legacy,
) -> IDDAResult:
    """Tune the PI controller ``(rho1 + rho2 q^-1) / (1 - q^-1)`` by IDDA, [R] steps S1–S5.

    The iterative data-driven algorithm of [R] Sec. IV [1]_. S1: ``rho_0``, the bounds and the
    sequences ``gamma_j = step_size / (j + 1)^step_decay``, ``p_j = penalty_scale *
    j^penalty_growth``. S2: the normal experiment at ``rho_j``; the measured cost. S3: NN
    models ``M_ry``, ``M_ru`` trained by norm-optimal ILC [R (12)–(18)], the perturbed
    references [R (5)], the sensitivities [R (8), (32)], second-order information and the
    gradient [R (26), (31)]. S4: ``rho_{j+1} = rho_j - gamma_j R_j^-1 grad`` [R (3), (33)] with
    ``R_j = I`` (``"sd"``) or the BFGS inverse-Hessian estimate (``"bfgs"``), reset to ``I``
    whenever the set of active constraints changes ([R] Sec. V-C, see
    ``StepOptions.active_set``). S5: stop when ``||grad|| < tol``.

    A step whose experiment looks unstable (``y`` beyond ``SafeguardOptions.y_limit`` or not
    settled) is halved up to ``max_backtracks`` times, each trial costing one experiment.
    Beyond the paper, the exact gradient of the same simulated experiment (``jax.grad``, same
    noise) is computed at every iterate to report the NN estimate's error (``exact=True``).

    Parameters
    ----------
    plant : object
        A hashable plant of the closed-loop protocol: ``x0`` (initial state), ``u0`` (the
        control that holds it), ``Ts`` (sample time), ``step(x, u) -> x_next`` and
        ``output(x) -> y`` (pure JAX functions), e.g. :func:`jaxhinf.plants.trms_vertical`.
    rho0 : array_like, shape (2,)
        Initial controller; must stabilize the loop (checked on the first experiment).
    r : array_like, shape (N,), optional
        Reference; ``None`` is :func:`paper_reference` for the plant's ``Ts``.
    cost : CostOptions or str, optional
        The cost and constraints (:class:`CostOptions`); a word is its ``kind``
        (``"J1"``, ``"J2"``, ``"custom"``). Default: J1 [R (36)], unconstrained.
    steps : StepOptions, optional
        The update rule and schedules of S1 and S4, ``max_iter`` and ``tol``
        (:class:`StepOptions`).
    models : ModelOptions, optional
        The closed-loop models and the gradient of S3 (:class:`ModelOptions`).
    safeguard : SafeguardOptions or str, optional
        What happens to a step whose experiment looks unstable or raised the cost
        (:class:`SafeguardOptions`); a word is its ``kind`` (``"none"``, ``"cost"``).
    noise_std : float, optional
        Output-noise standard deviation of the simulated experiments. Default 1e-3.
    key : jax.random key, optional
        Key of the experiments' noise (iterate ``j`` uses ``fold_in(key, j)``).
    nn_key : jax.random key, optional
        Key of the NN initializations (``fold_in(nn_key, j)`` at iterate ``j``).
    exact : bool, optional
        Compute the exact gradient at every iterate for the error report. Default True.
    experiment : callable, optional
        ``(rho, r, key) -> ClosedLoopData`` replacing the simulated experiment (e.g. a real
        rig); then ``exact`` is ignored. A rig that cannot be called back runs :class:`IDDA`.
    **legacy
        The flat keywords of the first signature (``alpha``, ``step_size``, ``max_iter``,
        ``model``, ``du_bounds``, ...; see ``LEGACY`` in ``jaxhinf/tuning/_idda_options.py``):
        still accepted with a :class:`FutureWarning` naming the group to write.

    Returns
    -------
    result : IDDAResult
        The final controller ``rho`` (2,), the status, the experiments spent and the history
        of every iterate (cost, gradient and its error, constraint margins).

    Raises
    ------
    UnstableSystemError
        If ``rho0`` does not stabilize the loop.
    NonFiniteError
        If an experiment returns NaN or Inf.

    See Also
    --------
    IDDA : the same steps one experiment at a time, for a rig that cannot be called back.
    IDDAResult : what it returns; ``history`` is an :class:`IDDAHistory`.
    CostOptions, StepOptions, ModelOptions, SafeguardOptions : the option groups.
    ift, spsa, BaselineResult : the baselines on the same closed-loop protocol, their result.
    exact_cost : the cost whose ``jax.grad`` is the exact gradient reported.

    References
    ----------
    .. [1] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity." Steps S1–S5,
       (5)–(8), (12)–(18), (22)–(33), (36)–(37).

    Examples
    --------
    >>> import jax
    >>> from jaxhinf import plants, tuning
    >>> plant = plants.trms_vertical()
    >>> res = tuning.idda(plant, [0.012, 0.001], tuning.paper_reference(),
    ...                   cost=tuning.CostOptions("J2", du_bounds=(-0.02, 0.02)),
    ...                   steps=tuning.StepOptions("bfgs", max_iter=1),
    ...                   key=jax.random.PRNGKey(0), nn_key=jax.random.PRNGKey(1), exact=False)
    >>> res.history.rho.shape, res.status_name in tuning.STATUS, res.method, res.cost
    ((2, 2), True, 'bfgs', 'J2')

    The cost per iteration on the paper's J1 problem (here with the ARX models of
    ``ModelOptions("arx")``, which need no NN training and make the figure quick):

    .. plot::

       import jax
       from jaxhinf import plants, tuning

       res = tuning.idda(plants.trms_vertical(), [0.012, 0.001],
                         models=tuning.ModelOptions("arx", second_order="none"),
                         steps=tuning.StepOptions(max_iter=8), key=jax.random.PRNGKey(0),
                         exact=False)
       J = res.history.J
       fig, ax = plt.subplots()
       ax.plot(np.arange(J.size), J, "o-")
       ax.set_xlabel("iteration j")
       ax.set_ylabel("measured cost J1")
       ax.set_title(f"IDDA, rho = [{res.rho[0]:.4f} {res.rho[1]:.4f}]")
    """
    groups = legacy_options("idda", {"cost": cost, "steps": steps, "models": models,
                                     "safeguard": safeguard}, legacy)  # fmt: skip
    check_positive_float("noise_std", noise_std, zero=True)
    if experiment is not None and groups["models"].gradient == "exact":
        raise InputError('gradient="exact" needs the simulated plant, not a custom experiment')
    Ts = float(plant.Ts)
    r = paper_reference(Ts) if r is None else jnp.asarray(r, float)
    key = jax.random.PRNGKey(0) if key is None else key
    gradient, cost_of = None, None
    if experiment is None and (exact or groups["models"].gradient == "exact"):
        c = groups["cost"]
        gy, gu = c.weights
        rel = c.sensitivity_step if c.sensitive else None

        def cost_of(rho, j, p):  # the exact augmented cost of iterate j's experiment
            return exact_cost(plant, rho, r, jax.random.fold_in(key, j), noise_std, gamma_y=gy,
                              gamma_u=gu, penalty=p, u_bounds=c.u_bounds,
                              du_bounds=c.du_bounds, relative_step=rel)  # fmt: skip

        def gradient(rho, j, p):
            return jax.grad(cost_of)(rho, j, p)

    drv = IDDA(rho0, r, Ts, **groups, nn_key=nn_key, exact_gradient=gradient,
               exact_cost=cost_of)  # fmt: skip
    while not drv.done:
        k = jax.random.fold_in(key, drv.iteration)
        rho = jnp.asarray(drv.ask())
        if experiment is None:
            drv.tell(run_closed_loop(plant, rho, r, k, noise_std))
        else:
            drv.tell(experiment(rho, r, k))
    return drv.result()
