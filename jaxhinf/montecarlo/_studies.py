"""Ready-made studies ``key -> dict`` for :func:`jaxhinf.montecarlo.run` (and the CLI).

Each factory checks its arguments once, builds what every realization shares (the experiment,
the initial input, the excitation) outside the study, and returns a pure function of the noise
key, so one realization is exactly what a user would run by hand with that key.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._checks import check_choice, check_positive_int
from .._errors import InputError
from .._experiment import Experiment
from .._power._core import STATUS_NAMES
from .._power._functional import power_iteration
from .._status import Status
from .._system._statespace import SystemLike, as_statespace


def power_iteration_study(
    system: SystemLike,
    N: int,
    *,
    n_iter: int = 10,
    method: str = "paper",
    noise_std: ArrayLike | None = None,
    snr: ArrayLike | None = None,
    u0: ArrayLike | None = None,
    seed: int = 0,
    **kwargs: Any,
) -> Callable[[jax.Array], dict[str, jax.Array]]:
    """One noisy power-iteration estimate of ``||Delta||_i2`` per key (Oomen et al. 2014).

    The data-driven estimate of [1]_ ([O14] Procedures 1 and 2), repeated over noise
    realizations: its bias and spread at a given noise level and experiment length.

    Parameters
    ----------
    system : StateSpace or system-like
        The discrete-time ``Delta`` (anything :func:`jaxhinf.as_statespace` accepts).
    N : int
        Samples per experiment.
    n_iter : int, optional
        Iterations, as in :func:`jaxhinf.power_iteration`. Default 10.
    method : {"paper", "lanczos"}, optional
        As in :func:`jaxhinf.power_iteration` (``"paper"``, the default: [O14] Procedures 1/2
        with estimators [O14 (17)]/[O14 (22)]; ``"lanczos"``).
    noise_std, snr : array_like or None, optional
        The output noise of :meth:`jaxhinf.Experiment.from_system` (one of them is needed).
    u0 : array_like, shape (q, N), optional
        Initial input shared by all realizations (default: white noise drawn from ``seed``),
        so the realizations differ by their noise only.
    seed : int, optional
        Seed of the default ``u0``. Default 0.
    **kwargs
        Further keyword arguments of :func:`jaxhinf.power_iteration` (``constraint``,
        ``level``, ``krylov_dim``, ...).

    Returns
    -------
    study : callable
        ``key -> {"gamma", "status", "converged", "n_experiments", "n_samples"}``, pure, for
        :func:`run` (``converged``: the result's own ``converged`` where it has one, else
        ``status`` is ``converged``; the summary counts it beside the status).

    See Also
    --------
    jaxhinf.power_iteration : the estimator of one realization.
    lrm_peak_study : the local-model estimate of the same norm, per key.
    run : runs a study over many keys.
    run_config : the same study from a config file.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. Procedures 1 and 2, (12)–(22).

    Examples
    --------
    >>> import jax, jaxhinf as jh
    >>> g = jh.StateSpace([[1.6, -0.8], [1.0, 0.0]], [[1.0], [0.0]], [[0.1, 0.05]], [[0.0]], dt=1)
    >>> study = jh.montecarlo.power_iteration_study(g, 256, n_iter=20, method="lanczos",
    ...                                             noise_std=0.01)
    >>> res = jh.montecarlo.run(study, 64, key=jax.random.key(0), progress=False)
    >>> truth = jh.hinf_norm(g).gamma                                # 1.6395 (SLICOT)
    >>> print(f"{res.results['gamma'].mean():.3f}")  # mean of 64, within 1 % of the truth
    1.630
    >>> bool(abs(res.results["gamma"].mean() / truth - 1) < 0.01)
    True
    """
    sys = as_statespace(system)
    N = check_positive_int("N", N)
    n_iter = check_positive_int("n_iter", n_iter)
    check_choice("method", method, ("paper", "lanczos"))
    if noise_std is None and snr is None:
        raise InputError("a Monte Carlo noise study needs noise_std= or snr=")
    exp = Experiment.from_system(sys, N, noise_std=noise_std, snr=snr, key=jax.random.key(0))
    if u0 is None:
        u0 = jax.random.normal(jax.random.key(seed), (sys.n_inputs, N), sys.A.dtype)
    u0 = jnp.asarray(u0)
    if u0.shape != (sys.n_inputs, N):
        raise InputError(f"u0 must have shape ({sys.n_inputs}, {N}), got {u0.shape}")

    def study(key):
        r = power_iteration(exp, u0, n_iter=n_iter, method=method, key=key, throw=False, **kwargs)
        converged = getattr(r, "converged", None)
        if converged is None:
            converged = r.status == Status.CONVERGED.code
        return {
            "gamma": r.gamma,
            "status": r.status,
            "converged": jnp.asarray(converged, bool),
            "n_experiments": r.n_experiments,
            "n_samples": r.n_samples,
        }

    # trace one realization now: a bad keyword fails here, not inside the sharded run
    jax.eval_shape(study, jax.random.key(0))
    study.labels = {"status": dict(STATUS_NAMES)}  # the summary names the codes
    return study


def lrm_peak_study(
    system: SystemLike,
    N: int,
    *,
    noise_std: float,
    n_window: int = 8,
    orders: tuple[int, int, int] = (2, 2, 2),
    bins: Sequence[int] | ArrayLike | None = None,
    seed: int = 0,
    n_grid: int = 32,
) -> Callable[[jax.Array], dict[str, jax.Array]]:
    """One LRM fit and its inter-grid peak per key (Tacx & Oomen, [TO (8)–(13)] and [TO (5)]).

    One period of an orthogonal random-phase multisine (``bins``: excited lines, default
    ``1 .. N/2 - 1``) is applied from rest to ``system`` (a transient in every experiment),
    white output noise of ``noise_std`` is added, the local rational models are fitted at every
    bin with :func:`jaxhinf.lrm` and :func:`jaxhinf.local_peak` gives the inter-grid peak (the
    dense-sub-grid estimate of [TO (5)]) and the at-grid peak: the estimator of [1]_ over
    noise realizations.

    Parameters
    ----------
    system : StateSpace or system-like
        The discrete-time system (anything :func:`jaxhinf.as_statespace` accepts).
    N : int
        Samples of the one period applied.
    noise_std : float
        Standard deviation of the white output noise.
    n_window : int, optional
        Window half-width ``N_W`` of :func:`jaxhinf.lrm`. Default 8.
    orders : tuple of int, optional
        ``(N_N, N_D, N_M)`` of :func:`jaxhinf.lrm`. Default ``(2, 2, 2)``.
    bins : array_like of int, optional
        The excited lines (default ``1 .. N/2 - 1``).
    seed : int, optional
        Seed of the multisine's random phases (shared by all realizations). Default 0.
    n_grid : int, optional
        Sub-grid points per validity range of :func:`jaxhinf.local_peak`. Default 32.

    Returns
    -------
    study : callable
        ``key -> {"gamma_inter", "gamma_grid", "frequency"}``: the inter-grid and the at-grid
        peak of one realization and the frequency of the first (rad/sample); pure, for
        :func:`run`.

    See Also
    --------
    power_iteration_study : the power-iteration estimate of the same norm, per key.
    jaxhinf.power_iteration : the time-domain estimator it is compared with.
    jaxhinf.lrm : the local rational models of one realization.
    jaxhinf.local_peak : their inter-grid peak.
    run : runs a study over many keys.

    References
    ----------
    .. [1] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of
       local parametric models." (4)–(13).

    Examples
    --------
    >>> import jax, numpy as np, jaxhinf as jh
    >>> w0, zeta = 2 * np.pi * 27.5 / 256, 0.01          # a resonance between two lines
    >>> g = jh.c2d(jh.StateSpace([[0.0, 1.0], [-w0**2, -2 * zeta * w0]], [[0.0], [w0**2]],
    ...                          [[1.0, 0.0]], [[0.0]], dt=None), 1.0)
    >>> study = jh.montecarlo.lrm_peak_study(g, 256, noise_std=0.01)
    >>> res = jh.montecarlo.run(study, 16, key=jax.random.key(0), progress=False)
    >>> truth = jh.hinf_norm(g).gamma                             # 49.06
    >>> print(f"{res.results['gamma_inter'].mean():.1f}")        # inter-grid: the truth
    49.1
    >>> print(f"{res.results['gamma_grid'].mean():.1f}")         # at the grid: half of it
    23.9
    >>> bool(abs(res.results["gamma_inter"].mean() / truth - 1) < 0.01)    # inter-grid
    True
    """
    from .._local._fit import lrm
    from .._local._peak import local_peak
    from .._signals import dft, multisine
    from .._simulate import simulate

    sys = as_statespace(system)
    N = check_positive_int("N", N)
    bins = np.arange(1, N // 2) if bins is None else np.asarray(bins)
    ms = multisine(N, bins, n_inputs=sys.n_inputs, key=jax.random.key(seed))
    y0 = simulate(sys, ms.u)
    U = dft(ms.u, ms.bins)
    w = 2 * np.pi * np.asarray(ms.bins) / N
    if not noise_std > 0:
        raise InputError(f"noise_std must be > 0, got {noise_std!r}")

    def study(key):
        y = y0 + noise_std * jax.random.normal(key, y0.shape, y0.dtype)
        models = lrm(U, dft(y, ms.bins), n_window, orders, frequency=w)
        peak = local_peak(models, n_grid=n_grid)
        return {"gamma_inter": peak.gamma, "gamma_grid": peak.gamma_at_grid,
                "frequency": peak.frequency}  # fmt: skip

    jax.eval_shape(study, jax.random.key(0))
    return study
