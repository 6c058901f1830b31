"""[O14] Procedure 4: experiments on Delta_o through the closed loop, [O14 (30)-(31)]."""

from __future__ import annotations

import warnings
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._checks import check_choice
from .._errors import InputError, InputTypeError, ShapeError
from .._simulate import SIMULATION_METHODS, simulate
from .._system._statespace import StateSpace, SystemLike
from ._dual_youla import DualYoula, dual_youla
from ._four_block import four_block, plant_and_controller
from ._util import WeightLike, connect, inverse, mats, spectral_radius, ss


class ClosedLoopExperiment:
    """A simulated closed-loop experiment ``r -> (u, y)`` on a plant with a controller.

    The loop of [O14] Procedure 4, step 2 [1]_: ``u = r - C y_m``, ``y = P_o u``, measured
    ``y_m = y + v`` with white Gaussian sensor noise ``v`` that the controller also sees (so
    the noise circulates in the loop, as on hardware). Build it with
    :func:`closed_loop_experiment`; the constructor takes the closed-loop ``system`` below,
    the sizes ``p`` and ``q``, ``noise_std``, the noise ``key`` and the simulation ``method``.

    Attributes
    ----------
    system : StateSpace
        The closed loop, inputs ``[r; v]``, outputs ``[y_m; u]``.
    n_inputs, n_outputs : int
        ``q`` (``r``, ``u``) and ``p`` (``y``).
    noise_std : numpy.ndarray, shape (p,)
        Standard deviation of ``v`` per output.
    n_experiments : int
        Records run so far (every leading index of ``r`` is one).

    See Also
    --------
    closed_loop_experiment : builds it.
    DualYoulaExperiment : turns it into an experiment on ``Delta_o``.
    jaxhinf.power_iteration : the estimator that drives such experiments.
    jaxhinf.simulate : the simulation behind each record.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. Procedure 4.

    Examples
    --------
    >>> import jax.numpy as jnp, jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> exp = rb.closed_loop_experiment(P, C, noise_std=0.01)
    >>> u, y = exp(jnp.ones((5, 1, 100)))  # five noisy records
    >>> u.shape, y.shape, exp.n_experiments
    ((5, 1, 100), (5, 1, 100), 5)
    """

    def __init__(
        self,
        system: StateSpace,
        p: int,
        q: int,
        noise_std: np.ndarray,
        key: jax.Array,
        method: str = "scan",
    ):
        self.system = system
        self.method = method
        self.n_outputs, self.n_inputs = p, q
        self.noise_std = noise_std
        self._key = key
        self.n_experiments = 0

    def __call__(self, r: ArrayLike, key: jax.Array | None = None) -> tuple[jax.Array, jax.Array]:
        """Run the experiments: ``r`` (..., q, N) -> ``(u, y)``, (..., q, N) and (..., p, N).

        ``key`` draws the noise; without it a noisy experiment splits its own key, so that
        repeated calls see fresh noise (like repeated experiments on hardware).
        """
        r = jnp.asarray(r)
        if r.ndim < 2 or r.shape[-2] != self.n_inputs:
            raise ShapeError(f"r must have shape (..., {self.n_inputs}, N), got {r.shape}")
        batch, N = r.shape[:-2], r.shape[-1]
        if np.any(self.noise_std > 0):
            if key is None:
                self._key, key = jax.random.split(self._key)
            v = jax.random.normal(key, (*batch, self.n_outputs, N), r.dtype)
            v = v * jnp.asarray(self.noise_std, r.dtype)[:, None]
        else:
            v = jnp.zeros((*batch, self.n_outputs, N), r.dtype)
        z = simulate(self.system, jnp.concatenate([r, v], axis=-2), method=self.method)
        self.n_experiments += int(np.prod(batch)) if batch else 1
        return z[..., self.n_outputs :, :], z[..., : self.n_outputs, :]


def closed_loop_experiment(
    P_o: SystemLike,
    C: SystemLike,
    noise_std: ArrayLike = 0.0,
    key: jax.Array | None = None,
    method: str = "scan",
) -> ClosedLoopExperiment:
    """Closed-loop experiment ``r -> (u, y)`` of ``C`` on ``P_o`` ([O14] Procedure 4, step 2).

    The stand-in for the set-up in step 2 of [O14] Procedure 4 [1]_: ``C`` implemented on the
    true plant, ``r`` applied, ``u`` and the noisy ``y`` measured.

    Parameters
    ----------
    P_o : StateSpace, shape (p, q)
        The (true) plant.
    C : StateSpace, shape (q, p)
        The controller implemented.
    noise_std : float or array_like, optional
        Sensor-noise standard deviation, scalar or one per output (default 0).
    key : jax.Array or None, optional
        ``jax.random`` key of the noise (default ``None``: ``PRNGKey(0)``).
    method : str, optional
        Simulation method (:func:`jaxhinf.simulate`). Default ``"scan"``.

    Returns
    -------
    experiment : ClosedLoopExperiment
        ``exp(r)`` returns the measured ``(u, y)``; ``r`` enters at the plant input as in
        [O14] Procedure 4: noise-free, ``y = P_o (I + C P_o)^{-1} r``.

    See Also
    --------
    ClosedLoopExperiment : the experiment returned.
    DualYoulaExperiment : [O14 (30)-(31)] around it, an experiment on ``Delta_o``.
    WorstCaseResult : what the estimated ``gamma`` bounds, [O14 (28)].
    jaxhinf.power_iteration : estimates ``||Delta_o||_inf`` from such experiments.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. Procedure 4, (30)-(31).

    Examples
    --------
    >>> import jax.numpy as jnp, numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> u, y = rb.closed_loop_experiment(P, C)(jnp.ones((1, 3)))
    >>> np.round(np.asarray(u), 6).tolist(), np.round(np.asarray(y), 6).tolist()  # u = r - 0.4 y
    ([[1.0, 0.6, 0.56]], [[0.0, 1.0, 1.1]])
    """
    P_o, C = plant_and_controller(P_o, C, ("P_o", "C"))
    p, q = P_o.shape
    std = np.broadcast_to(np.asarray(noise_std, np.float64), (p,)).copy()
    if np.any(std < 0) or not np.all(np.isfinite(std)):
        raise InputError(f"noise_std must be finite and >= 0, got {noise_std!r}")
    T = four_block(P_o, C)  # [r2; r1] -> [y; u]
    # u = r + C (-(y + v)): the loop with r2 = -v, r1 = r; y_m = y + v
    E = np.zeros((p + q, q + p))
    E[:p, q:] = -np.eye(p)
    E[p:, :q] = np.eye(q)
    G = np.zeros((p + q, q + p))
    G[:p, q:] = np.eye(p)
    system = connect([T], np.zeros((p + q, p + q)), E, np.eye(p + q), G)
    key = jax.random.PRNGKey(0) if key is None else key
    return ClosedLoopExperiment(system, p, q, std, key, method=method)


class DualYoulaExperiment:
    """[O14] Procedure 4 as an experiment on ``Delta_o``: ``u_Delta -> y_Delta``.

    For ``u_Delta`` (..., q, N) and ``y_Delta`` (..., p, N): 1) ``r = (D^ + C N^) u_Delta``
    [O14 (30)]; 2) one closed-loop experiment on the true plant with ``C`` implemented,
    ``y = P_o (I + C P_o)^{-1} r`` (measured, noisy or hardware); 3) ``y_Delta = D_c^{-1}
    (y - P^ (I + C P^)^{-1} r)`` [O14 (31)] [1]_. Noise-free and from rest this is
    ``Delta_o u_Delta`` of [O14 (29)] exactly, for finite records too: every step is a causal
    LTI operator started at rest, so the lifted (Toeplitz) operators compose exactly.

    Parameters
    ----------
    P_hat : StateSpace, shape (p, q)
        Nominal model.
    C : StateSpace, shape (q, p)
        The controller implemented on the plant.
    experiment : callable
        The closed-loop experiment, any callable ``r (..., q, N) -> (u, y)`` (or ``-> y``),
        e.g. :func:`closed_loop_experiment` or hardware.
    W, V : StateSpace or array_like, optional
        The weights of [O14 (7)] that define the factorizations (see :func:`dual_youla`;
        ``None``, the default: identity).
    model_set : DualYoula or None, optional
        A set to use instead of building one from ``P_hat, C, W, V`` (then those are ignored:
        the filters use ``model_set.P_hat`` and ``model_set.C``).
    method : str, optional
        Simulation method of the filters (:func:`jaxhinf.simulate`), default ``"scan"``;
        ``"scan"`` compiles fastest, which matters when the experiment is driven from Python
        with a few shapes; ``"numpy"`` runs them as a plain numpy recursion and compiles
        nothing (one record at a time from Python, as a campaign command does: milliseconds
        instead of a compilation).

    Attributes
    ----------
    model_set : DualYoula
        The dual-Youla set.
    reference_filter : StateSpace, shape (q, q)
        ``D^ + C N^`` of [O14 (30)].
    nominal_filter : StateSpace, shape (p, q)
        ``P^ (I + C P^)^{-1}`` of [O14 (31)].
    output_filter : StateSpace, shape (p, p)
        ``D_c^{-1}`` of [O14 (31)].
    n_inputs, n_outputs : int
        ``q`` and ``p``: pass ``n_outputs=exp.n_outputs`` to :func:`jaxhinf.power_iteration`.
    n_experiments : int
        Closed-loop records run so far.

    See Also
    --------
    closed_loop_experiment : the simulated closed loop it wraps.
    jaxhinf.power_iteration : [O14] Procedure 2, which drives it.
    dual_youla : the model set whose ``Delta_o`` it measures.
    ClosedLoopExperiment : the experiment of step 2.

    Notes
    -----
    The filters of [O14 (30)] and [O14 (31)] have the poles of ``C``
    (``D^ + C N^ = D~_c^{-1}``): for an unstable controller they grow, and a warning says so.
    Use it with ``jaxhinf.power_iteration(exp, u0, n_outputs=exp.n_outputs)``: [O14]
    Procedure 2 then estimates ``||Delta_o||_inf`` through the closed loop, the ``gamma`` of
    [O14 (28)].

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. Procedures 2 and 4, (28)-(31).

    Examples
    --------
    >>> import jax, numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> P_hat = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> P_o = jh.StateSpace([[0.6]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> exp = rb.DualYoulaExperiment(P_hat, C, rb.closed_loop_experiment(P_o, C))
    >>> u = jax.random.normal(jax.random.PRNGKey(0), (1, 64))
    >>> d = exp.model_set.delta_from_plant(P_o)
    >>> float(np.max(np.abs(exp(u) - jh.simulate(d, u)))) < 1e-12  # [O14] Procedure 4 = Delta_o u
    True
    """

    def __init__(
        self,
        P_hat: SystemLike,
        C: SystemLike,
        experiment: Callable[[jax.Array], ArrayLike | tuple[ArrayLike, ArrayLike]],
        W: WeightLike = None,
        V: WeightLike = None,
        model_set: DualYoula | None = None,
        method: str = "scan",
    ):
        if model_set is None:
            model_set = dual_youla(P_hat, C, W, V)
        elif not isinstance(model_set, DualYoula):
            raise InputTypeError(f"model_set must be a DualYoula, got {type(model_set).__name__}")
        if not callable(experiment):
            raise InputTypeError(
                f"experiment must be a callable r -> (u, y), got {type(experiment).__name__}"
            )
        check_choice("method", method, (*SIMULATION_METHODS, "numpy"))
        self.model_set = model_set
        self.experiment = experiment
        P_hat, C = model_set.P_hat, model_set.C
        p, q = P_hat.shape
        self.n_outputs, self.n_inputs = p, q
        # (30): r = D^ u + C (N^ u), on the shared state of [N^; D^]
        nd = model_set.model.stacked
        K = np.zeros((q + p, p + q + q))
        K[q:, :p] = np.eye(p)  # C reads N^ u
        E = np.zeros((q + p, q))
        E[:q] = np.eye(q)
        F = np.zeros((q, p + q + q))
        F[:, p : p + q] = np.eye(q)
        F[:, p + q :] = np.eye(q)
        self.reference_filter = connect([nd, C], K, E, F, np.zeros((q, q)))
        A, B, Cm, D = mats(four_block(P_hat, C))
        self.nominal_filter = ss(A, B[:, p:], Cm[:p], D[:p, p:], P_hat.dt)
        A, B, Cm, D = mats(model_set.controller.stacked)  # [N_c; D_c]
        self.output_filter = inverse(ss(A, B, Cm[q:], D[q:], P_hat.dt))
        rho = max(spectral_radius(mats(f)[0]) for f in (self.reference_filter, self.output_filter))
        if rho >= 1:
            warnings.warn(
                f"the filters of Procedure 4 (30)-(31) are unstable (spectral radius {rho:.4g}): "
                "C has poles on or outside the unit circle; long records will grow",
                RuntimeWarning,
                stacklevel=2,
            )
        # r and D_c^{-1} P^ (I + C P^)^{-1} r from u_Delta in one simulation: fewer compiled
        # shapes when the experiment is driven from Python (power_iteration's plain-callable path)
        nq = self.reference_filter.n_outputs
        blocks = [self.reference_filter, self.nominal_filter, self.output_filter]
        K = np.zeros((q + q + p, q + p + p))
        K[q : 2 * q, :q] = np.eye(q)
        K[2 * q :, q : q + p] = np.eye(p)
        E = np.zeros((q + q + p, q))
        E[:q] = np.eye(q)
        F = np.zeros((nq + p, q + p + p))
        F[:q, :q] = np.eye(q)
        F[q:, q + p :] = np.eye(p)
        self._input_side = connect(blocks, K, E, F, np.zeros((q + p, q)))
        self.method = method
        self.n_experiments = 0

    def __call__(self, u: ArrayLike) -> jax.Array | np.ndarray:
        """``y_Delta`` (..., p, N) for ``u_Delta`` (..., q, N) by [O14 (30)] and [O14 (31)]."""
        u = jnp.asarray(u)
        if u.ndim < 2 or u.shape[-2] != self.n_inputs:
            raise ShapeError(f"u_Delta must have shape (..., {self.n_inputs}, N), got {u.shape}")
        ra = self._filter(self._input_side, u)
        r, a = ra[..., : self.n_inputs, :], ra[..., self.n_inputs :, :]
        out = self.experiment(r)
        y = out[1] if isinstance(out, tuple | list) else out
        y = jnp.asarray(y)
        expected = r.shape[:-2] + (self.n_outputs, r.shape[-1])
        if y.shape != expected:
            raise ShapeError(
                f"the closed-loop experiment returned y of shape {y.shape} for r of shape "
                f"{r.shape}; expected {expected}"
            )
        self.n_experiments += int(np.prod(r.shape[:-2])) if r.ndim > 2 else 1
        # (31) by linearity: D_c^{-1} y - D_c^{-1} P^ (I + C P^)^{-1} r, the second term
        # computed with r above
        return self._filter(self.output_filter, y) - a

    def _filter(self, sys, u):
        if self.method != "numpy":
            return simulate(sys, u, method=self.method)
        return _lsim_numpy(sys, np.asarray(u))


def _lsim_numpy(sys, u: np.ndarray) -> np.ndarray:
    """``sys`` applied to ``u`` (..., q, N) from rest: ``x+ = A x + B u, y = C x + D u``, by a
    numpy recursion over the samples (every record of the batch at once)."""
    A, B, C, D = (np.asarray(M, dtype=np.result_type(u.dtype, float)) for M in mats(sys))
    batch, N = u.shape[:-2], u.shape[-1]
    flat = u.reshape((-1,) + u.shape[-2:])  # (b, q, N)
    x = np.zeros((flat.shape[0], A.shape[0]), A.dtype)
    y = np.empty((flat.shape[0], C.shape[0], N), A.dtype)
    for t in range(N):
        ut = flat[:, :, t]
        y[:, :, t] = x @ C.T + ut @ D.T
        x = x @ A.T + ut @ B.T
    return y.reshape(batch + y.shape[-2:])
