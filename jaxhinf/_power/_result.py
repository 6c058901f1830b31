"""The result of a power iteration, from the state machine's state; the configuration checks.

Shared by the functional driver (:func:`power_iteration`) and the ask/tell driver
(:class:`PowerIteration`): both build their configuration with :func:`make_config` and report
with :func:`result_from_state`.
"""

from __future__ import annotations

import math
import warnings

import jax
import numpy as np

from .._checks import check_choice, check_positive_int
from .._errors import InputError
from .._result import result
from .._status import Status
from . import _core as core
from . import _record_length
from ._convergence import convergence as _convergence
from ._warnings import result_warnings as _warnings


@result(static=("method",))
class PowerIterationResult:
    """Result of :func:`power_iteration` (batch dimensions of ``u0`` lead every field).

    The estimate of the finite-time norm [O14 (12)] by the power iterations of [1]_, with the
    worst-case input found and the diagnostics that say whether the estimate can be trusted.

    ``warnings`` (a property, not a field) gives the verdicts of the diagnostics below as
    sentences.

    Attributes
    ----------
    gamma : jax.Array, shape (...)
        Final estimate of ``||Delta||_i2`` [O14 (12)], the finite-time norm at ``N``, which
        tends to the H-infinity norm from below as ``N`` grows (see ``shortfall``). SISO
        ``"paper"`` ([O14] Procedure 1): the norm ratio ``||y|| / ||u||`` of the last experiment,
        not the Rayleigh quotient [O14 (17)] (see ``paper_history`` and the Notes of
        :func:`power_iteration`).
    history : jax.Array, shape (..., n_iter)
        The estimate after every iteration, ``nan`` after the stop.
    paper_history : jax.Array, shape (..., n_iter)
        The published estimator after every iteration: [O14 (17)] with its sign for SISO
        ``"paper"`` (it oscillates when the iterate mixes ``+sigma`` and ``-sigma``),
        [O14 (22)] for MIMO ``"paper"`` (equal to ``history``), ``nan`` for ``"lanczos"``.
    u : jax.Array, shape (..., q, N)
        Worst-case input found, scaled to the input constraint [O14 (23)].
    y : jax.Array, shape (..., p, N)
        The output ``Delta u`` measured for it.
    input_direction : jax.Array, shape (..., q)
        Share of the energy of ``u`` in every input channel.
    output_direction : jax.Array, shape (..., p)
        Share of the energy of ``y`` in every output channel.
    frequency : jax.Array, shape (...)
        Dominant frequency of ``u`` (rad/sample), the peak of its periodogram; the worst-case
        frequency only once ``frequency_stable``.
    frequency_hz : jax.Array, shape (...)
        The same in Hz when the experiment's sample time is known, else ``nan``.
    frequency_history : jax.Array, shape (..., n_iter)
        The dominant frequency (rad/sample) after every iteration.
    n_iterations : jax.Array of int, shape (...)
        Iterations done (operator products).
    n_experiments : jax.Array of int, shape (...)
        Experiments spent (1 per SISO iteration, ``1 + p q`` per MIMO one).
    n_samples : jax.Array of int, shape (...)
        Samples spent (experiments times ``N``).
    status : jax.Array of int, shape (...)
        Termination code, see ``STATUS_MESSAGES``.
    oscillating : jax.Array of bool, shape (...)
        SISO ``"paper"`` only: [O14 (17)] is below the norm ratio of the same experiment (the
        iterate mixes the eigenvectors of ``+sigma`` and ``-sigma``; ``gamma`` is not affected,
        ``paper_history`` is).
    residual : jax.Array, shape (...)
        ``lanczos`` only: norm of ``M u - theta u`` for the top Ritz pair.
    converged : jax.Array of bool, shape (...)
        ``status`` is ``converged`` (the ``rtol`` rule fired), or ``error_estimate`` is at most
        ``CONVERGENCE_RTOL`` (1 %) and the dominant frequency stayed within one frequency bin
        over the last ``CONVERGENCE_WINDOW`` (3) iterations.
    relative_change : jax.Array, shape (...)
        Largest relative change of the estimate between consecutive iterations over the last
        ``CONVERGENCE_WINDOW`` iterations (``inf`` before there are that many). A power
        iteration moves slowly while still far off (the singular values near a peak cluster as
        ``N`` grows), so a small change alone does not mean converged.
    error_estimate : jax.Array, shape (...)
        Estimated relative distance of ``gamma`` from the value the iteration converges to:
        twice the geometric (Aitken) extrapolation of the last two changes (the tail of an
        error falling like ``1 / n``, as it does when singular values cluster), the last change
        when the changes alternate (noise), ``inf`` when they grow. A heuristic, not a bound: on
        the random resonant systems of the tests it is within a factor of 5 of the true error.
        ``"lanczos"``: the residual bound of the top Ritz value, ``residual / gamma``
        (``residual / (2 gamma^2)`` MIMO), the distance to *an* eigenvalue, usually well above
        the true error.
    frequency_stable : jax.Array of bool, shape (...)
        The dominant frequency stayed within one bin (``2 pi / N``) over the last
        ``CONVERGENCE_WINDOW`` iterations.
    shortfall : jax.Array, shape (...)
        Estimated ``1 - ||Delta||_i2 / ||G||_oo``, how far below the H-infinity norm the
        finite-time norm at this ``N`` lies, from the lag of ``y`` behind ``u`` and a one-pole
        model of the peak (the rule and its table: "Record length" in the power-iteration
        concept page); ``warnings`` names records too short for the peak (shortfall above 1 %).
    method : {"paper", "lanczos"}
        ``"paper"`` or ``"lanczos"``.

    See Also
    --------
    power_iteration : the estimation that returns it.
    PowerIteration : the ask/tell driver, whose ``result()`` returns it.
    Status, STATUS_MESSAGES : what the ``status`` codes mean.
    HinfResult : the model-based norm to compare ``gamma`` with.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven H∞
       norm estimation of multivariable systems with application to robust active vibration
       isolation," IEEE Trans. Control Syst. Technol., 2014, doi:10.1109/TCST.2014.2303047.
       Procedures 1 and 2, (12), (17), (22), (23).

    Examples
    --------
    >>> import jax
    >>> import jaxhinf as jh
    >>> exp = jh.Experiment.from_system(jh.plants.two_mass(), 1024)
    >>> u0 = jax.random.normal(jax.random.key(0), (2, 1024))
    >>> res = jh.power_iteration(exp, u0, n_iter=30, method="lanczos")
    >>> round(float(res.gamma), 3), res.u.shape, int(res.n_experiments)  # N = 1024 is short
    (1.337, (2, 1024), 150)
    >>> str(jh.Status.from_code(res.status)), jh.STATUS_MESSAGES[int(res.status)]
    ('max_iter', 'stopped after n_iter iterations')
    >>> res.history.shape, round(float(res.frequency_hz), 1)
    ((30,), 7.8)
    """

    gamma: jax.Array
    history: jax.Array
    paper_history: jax.Array
    u: jax.Array
    y: jax.Array
    input_direction: jax.Array
    output_direction: jax.Array
    frequency: jax.Array
    frequency_hz: jax.Array
    frequency_history: jax.Array
    n_iterations: jax.Array
    n_experiments: jax.Array
    n_samples: jax.Array
    status: jax.Array
    oscillating: jax.Array
    residual: jax.Array
    converged: jax.Array
    relative_change: jax.Array
    error_estimate: jax.Array
    frequency_stable: jax.Array
    shortfall: jax.Array
    method: str

    _summary = ("gamma", "converged", "error_estimate", "status", "frequency_hz", "shortfall",
                "method")  # fmt: skip

    @property
    def status_name(self) -> np.ndarray:
        """``status`` as words (a str array of the same shape): ``converged``, ``max_iter`` ..."""
        return Status.names(self.status)

    @property
    def warnings(self) -> tuple[str, ...]:
        """What could make ``gamma`` wrong, as sentences (empty when nothing is known to).

        Not converged (with the change over the last iterations and the budget that stopped
        it), dominant frequency not settled, record too short for the peak, a non-finite
        experiment. A batch of results gives one sentence per verdict with its count. Traced
        results (inside ``jit``) have none.
        """
        return _warnings(self)


STATUS_MESSAGES = core.STATUS_MESSAGES
"""What each termination code of the power iterations means: ``{code: message}``.

The ``status`` field of :class:`PowerIterationResult` (and of Monte Carlo results) is one of
these integer codes, the :attr:`Status.code` of ``running``, ``converged``, ``max_iter``,
``max_experiments``, ``max_samples`` and ``nonfinite`` (0-5, in that fixed order: saved
campaigns store them); :meth:`Status.from_code` gives the :class:`Status` member.

See Also
--------
- :class:`Status`: the status words, their codes and their messages.
- :class:`PowerIterationResult`: whose ``status`` field holds these codes.
- :data:`jaxhinf.kernels.STATUS_WORDS`: the one table of codes the kernels share.

Examples
--------
>>> import jaxhinf as jh
>>> sorted(jh.STATUS_MESSAGES)
[0, 1, 2, 3, 4, 5]
>>> jh.STATUS_MESSAGES[2], str(jh.Status.from_code(2))
('stopped after n_iter iterations', 'max_iter')
"""


def result_from_state(
    state: core.State, cfg: core.Config, dt: float | None
) -> PowerIterationResult:
    """Assemble the user-facing result (pure; works on batched states, numpy or JAX)."""
    xp = core.namespace(state.u_best, state.level)
    mu = core.scaling(state.u_best, state.level, cfg)  # one per (batched) estimation
    u = mu[..., None, None] * state.u_best
    y = mu[..., None, None] * state.y_best
    eu = xp.sum(u**2, axis=-1)
    ey = xp.sum(y**2, axis=-1)
    w = core.dominant_frequency(u)
    converged, change, error, stable = _convergence(state, cfg)
    return PowerIterationResult(
        gamma=state.gamma,
        history=state.history,
        paper_history=state.paper_history,
        u=u,
        y=y,
        input_direction=eu / xp.sum(eu, axis=-1, keepdims=True),
        output_direction=ey
        / xp.maximum(xp.sum(ey, axis=-1, keepdims=True), xp.finfo(ey.dtype).tiny),
        frequency=w,
        frequency_hz=w / (2 * np.pi * dt) if dt else xp.full_like(w, xp.nan),
        frequency_history=state.frequency_history,
        n_iterations=state.iteration,
        n_experiments=state.n_experiments,
        n_samples=state.n_experiments * cfg.N,
        status=state.status,
        oscillating=state.oscillating,
        residual=state.residual,
        converged=converged,
        relative_change=change,
        error_estimate=error,
        frequency_stable=stable,
        shortfall=_record_length.shortfall(u, y),
        method=cfg.method,
    )


def make_config(
    n_inputs,
    n_outputs,
    N,
    method,
    n_iter,
    krylov_dim,
    constraint,
    rtol,
    max_experiments,
    max_samples,
) -> core.Config:
    """Check the options and build the static configuration (shared with the ask/tell driver)."""
    check_choice("method", method, core.METHODS)
    if constraint in core.RENAMED_CONSTRAINTS:
        new = core.RENAMED_CONSTRAINTS[constraint]
        warnings.warn(f"constraint={constraint!r} is now called {new!r} (as on the command "
                      f"line); {constraint!r} will be removed", FutureWarning, stacklevel=3)  # fmt: skip
        constraint = new
    check_choice("constraint", constraint, core.CONSTRAINTS)
    n_iter = check_positive_int("n_iter", n_iter)
    krylov_dim = check_positive_int("krylov_dim", krylov_dim, minimum=2)
    if not (isinstance(rtol, int | float) and rtol >= 0):
        raise InputError(f"rtol must be a float >= 0, got {rtol!r}")
    max_experiments = (
        2**31 - 1
        if max_experiments is None
        else check_positive_int("max_experiments", max_experiments)
    )
    max_samples = (
        float("inf")
        if max_samples is None
        else float(check_positive_int("max_samples", max_samples))
    )
    return core.Config(
        n_inputs=n_inputs,
        n_outputs=n_outputs,
        N=N,
        method=method,
        n_iter=n_iter,
        krylov_dim=krylov_dim,
        constraint=constraint,
        rtol=float(rtol),
        max_experiments=max_experiments,
        max_samples=max_samples,
    )


def check_resolution(N: int, resolution, dt) -> None:
    """Error if records of ``N`` samples cannot resolve ``resolution`` (Hz if ``dt`` known)."""
    if resolution is None:
        return
    bin_width = 1.0 / (N * dt) if dt else 2 * np.pi / N
    unit = "Hz" if dt else "rad/sample"
    if not resolution > 0:
        raise InputError(f"resolution must be > 0, got {resolution!r}")
    if bin_width > resolution:
        need = math.ceil((1.0 / (resolution * dt)) if dt else 2 * np.pi / resolution)
        raise InputError(
            f"N = {N} samples give a frequency resolution of {bin_width:.4g} {unit}, coarser than "
            f"the requested resolution {resolution:.4g} {unit}; use N >= {need}"
        )
