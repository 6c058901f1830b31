"""Global H-infinity estimate from local models: the maximum [TO (5)] of their peaks [TO (4)].

Tacx & Oomen, [TO (4)-(5)] and [TO] Sec. V: ``gamma~ = max_k gamma_k`` with ``gamma_k`` the
peak of the ``k``-th local model over its validity range [TO (13)]. The paper computes every
``gamma_k`` by an LMI bisection; here the batched level-set path computes all of them at once,
and the LMI (one SDP per model, verified) certifies only the models whose peak is within
``prune_rtol`` of the global maximum. For every other model the level test already proves
``gamma_k <= fast_k (1 + 1e-10) < (1 - prune_rtol) max``, so the certified global bound is the
larger of the certified ``gamma_k`` and those.
"""

from __future__ import annotations

import time
import warnings
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .._checks import check_choice
from .._errors import InputError, InputTypeError, NonFiniteError, ShapeError
from .._result import result
from .._status import Status
from ._executor import run_lmis
from ._linf import finite_frequency_linf
from ._models import LocalModels, from_variable
from ._peak import local_peak

if TYPE_CHECKING:
    from concurrent.futures import Executor


@result(static=("method", "notes"))
class LocalHinfResult:
    """H-infinity estimate from local models (returned by :func:`hinf_from_local_models`).

    Attributes
    ----------
    gamma : numpy.ndarray, shape (...)
        The estimate ``max_k gamma_k`` [TO (5)]; for the LMI methods the certified upper bound of
        the local models' peak (a bound on the models, not on the system: how well they fit is
        what :func:`model_sensitivity` and :func:`periodicity_test` look at).
        Models from a rank-deficient local regression (``models.full_rank`` False: a line the
        input does not excite) are left out, with status ``"rank-deficient"`` and a warning;
        ``nan`` when no model is left.
    gamma_lower : numpy.ndarray, shape (...)
        ``max_k`` of the attained peaks (a lower bound of [TO (5)]).
    bin : numpy.ndarray of int, shape (...)
        Index of the model attaining ``gamma``.
    frequency : numpy.ndarray, shape (...)
        Where, rad/sample.
    frequency_hz : numpy.ndarray or None, shape (...)
        Where, in Hz when the models know ``dt``, else ``None``.
    gamma_k : numpy.ndarray, shape (..., K)
        Every local model's finite-frequency peak [TO (4)]: certified upper bounds where
        ``certified``, the fast path's value elsewhere.
    frequency_k : numpy.ndarray, shape (..., K)
        Where each ``gamma_k`` is attained, rad/sample.
    gamma_at_grid, frequency_at_grid : numpy.ndarray, shape (...)
        The traditional estimate: ``max_k sigma_max`` of the local models' FRF
        (``models.frf``) at the bins only: the models' value at the lines, not the measured
        FRF (:func:`etfe`).
    certified : numpy.ndarray of bool, shape (..., K)
        Which ``gamma_k`` carry a verified LMI certificate.
    status : numpy.ndarray of int, shape (..., K)
        Per model, :class:`~jaxhinf.Status` codes (``status_name`` gives the words; see
        :class:`jaxhinf.LinfResult`); ``PRUNED`` for models the LMI methods skipped because
        their peak is far below the maximum, ``RANK_DEFICIENT`` for those left out.
    n_certified : int
        LMIs that were solved and verified.
    method : {"fast", "grid", "lmi", "bisection"}
        The ``method`` of :func:`hinf_from_local_models` that computed it.
    stats : dict
        ``n_solves``, ``solve_time`` (solver seconds), ``n_lmi`` (models given to the LMI),
        ``realizations`` (how many of each kind), ``failures``.
    time : float
        Wall-clock seconds.
    notes : tuple of str
        Free text: one line per model the LMIs could not solve (what every realization and
        solver answered).

    See Also
    --------
    hinf_from_local_models : which returns it.
    LocalPeakResult : the gridded peak of :func:`local_peak` (no bounds).
    LinfResult : one model's peak with its bounds (:func:`finite_frequency_linf`).
    RecordsEstimate : the estimate from raw records, which holds one as ``local``.

    Examples
    --------
    >>> import jax, numpy as np
    >>> import jaxhinf as jh
    >>> sys = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> ms = jh.multisine(128, np.arange(1, 64), key=jax.random.key(0))
    >>> U, Y = jh.dft(ms.u, ms.bins), jh.dft(jh.simulate(sys, ms.u), ms.bins)
    >>> models = jh.lrm(U, Y, 3, (1, 1, 1), frequency=2 * np.pi * ms.bins / 128)
    >>> est = jh.hinf_from_local_models(models)  # the global estimate [TO (5)], level sets
    >>> round(float(est.gamma), 4), est.gamma_k.shape, int(est.bin)  # the norm, 2, is at w = 0
    (1.9988, (63,), 0)
    >>> bool(est.gamma_at_grid < est.gamma)  # the first line is at 2 pi / 128, not at 0
    True
    >>> str(est.status_name[est.bin]), int(est.status[est.bin]) == jh.Status.CONVERGED.code
    ('converged', True)
    """

    _summary = ("gamma", "gamma_lower", "frequency", "status", "n_certified", "method")

    gamma: np.ndarray
    gamma_lower: np.ndarray
    bin: np.ndarray
    frequency: np.ndarray
    frequency_hz: np.ndarray | None
    gamma_k: np.ndarray
    frequency_k: np.ndarray
    gamma_at_grid: np.ndarray
    frequency_at_grid: np.ndarray
    certified: np.ndarray
    status: np.ndarray
    n_certified: int
    method: str
    stats: dict
    time: float
    notes: tuple = ()

    @property
    def status_name(self) -> np.ndarray:
        """``status`` as words (a str array of the same shape)."""
        return Status.names(self.status)


def hinf_from_local_models(
    models: LocalModels,
    method: str = "fast",
    *,
    prune_rtol: float = 1e-2,
    certify_all: bool = False,
    rtol: float | None = None,
    executor: str | Executor | None = "auto",
) -> LocalHinfResult:
    """Global H-infinity estimate [TO (5)] from local models, each peak [TO (4)] on its range.

    ``gamma = max_k gamma_k`` [1]_: every local model's finite-frequency peak ``gamma_k`` over
    its validity range [TO (13)], the largest of them the estimate. Between the lines a
    resonance the DFT grid misses is found (``gamma_at_grid`` is the traditional at-grid
    value).

    Parameters
    ----------
    models : LocalModels
        From :func:`jaxhinf.lrm` or :func:`jaxhinf.lpm`. Batched models (leading dimensions,
        e.g. Monte Carlo runs) are allowed for ``"fast"`` and ``"grid"``.
    method : {"fast", "grid", "lmi", "bisection"}
        ``"fast"`` (default): batched level sets (:func:`jaxhinf.finite_frequency_linf`);
        ``"grid"``: the sub-grid of :func:`jaxhinf.local_peak`; ``"lmi"``: the fast path, then
        [TO] Theorem 1 as one verified SDP for the models within ``prune_rtol`` of the maximum;
        ``"bisection"``: the same with [TO] Algorithm 1.
    prune_rtol : float, optional
        Relative distance from the maximum within which models get an LMI (default 1e-2).
    certify_all : bool, optional
        Give every model an LMI (the paper's route; slow). Default False.
    rtol : float, optional
        Passed to :func:`jaxhinf.finite_frequency_linf`.
    executor : str, Executor or None, optional
        Where the LMIs run: ``"auto"`` (default: a spawn process pool for more than 8 LMIs),
        ``"serial"`` or ``None`` (in this process), or a ``concurrent.futures.Executor``.

    Returns
    -------
    result : LocalHinfResult
        The estimate ``gamma`` [TO (5)] and where (rad/sample; Hz with ``dt``), every model's
        peak ``gamma_k`` and status, the certificates of the LMI methods, and the at-grid
        value ``gamma_at_grid`` for comparison.

    See Also
    --------
    lrm, lpm : the local models it takes.
    local_peak, finite_frequency_linf : each model's peak [TO (4)], by gridding or with bounds.
    LocalHinfResult : what it returns.
    model_sensitivity, ModelSensitivity : whether the estimate depends on the model choice.
    hinf_norm, power_iteration : the model-based truth; the time-domain data-driven estimate.

    Notes
    -----
    The figure: a lightly damped resonance between two lines of a period of 128 samples. The
    lines (the FRF the data give) miss the peak; each local model, drawn over its validity
    range, follows the true ``sigma_max`` between the lines, and the estimate lands on the
    true peak (``method="grid"`` here, the quickest to compile; the default finds the same).

    .. plot::

       w0, r = 2 * np.pi * 13.5 / 128, 0.98              # a resonance between lines 13 and 14
       sys = jh.StateSpace([[2 * r * np.cos(w0), -r**2], [1, 0]], [[1], [0]], [[0, 0.05]], [[0]])
       wf = np.linspace(0, np.pi, 64 * 16 + 1)           # a fine grid; every 16th point is a line
       Gf = jh.freqresp(sys, wf)[:, 0, 0]                # the true FRF (sigma_max = |G|)
       w, G = wf[16:-16:16], Gf[16:-16:16]               # the lines 1 .. 63 of a period of 128
       U = np.exp(2j * np.pi * np.random.default_rng(0).random((1, 1, 63)))  # a multisine
       models = jh.lrm(U, G * U, 4, (2, 2, 2), frequency=w)  # its steady-state response
       est = jh.hinf_from_local_models(models, method="grid")
       wk = models.validity_grid(9)                      # each model over its validity range
       plt.plot(wf, abs(Gf), "k--", lw=1, zorder=3, label="true sigma_max")
       plt.plot(wk.T, models.sigma_max(wk).T, "C0", lw=2)
       plt.plot([], [], "C0", lw=2, label="local models between the lines")
       plt.plot(w, abs(G), "o", color="C1", label=f"at the lines: {float(est.gamma_at_grid):.3g}")
       plt.plot(est.frequency, est.gamma, "r*", ms=12, zorder=4,
                label=f"global estimate: {float(est.gamma):.4g}")
       plt.xlim(w0 - 0.3, w0 + 0.6)
       plt.xlabel("frequency (rad/sample)")
       plt.ylabel("gain")
       plt.legend(loc="upper right")

    References
    ----------
    .. [1] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of
       local parametric models." (4)-(5), (13), Theorem 1, Algorithm 1.

    Examples
    --------
    >>> import jax, numpy as np
    >>> import jaxhinf as jh
    >>> w0, zeta = 2 * np.pi * 27.5 / 256, 0.01    # a resonance between lines 27 and 28
    >>> csys = jh.StateSpace([[0, 1], [-w0**2, -2 * zeta * w0]], [[0], [w0**2]], [[1, 0]],
    ...                      [[0]], dt=None)
    >>> sys = jh.c2d(csys, 1.0)
    >>> ms = jh.multisine(256, np.arange(1, 128), key=jax.random.key(0))
    >>> y = jh.simulate(sys, ms.u)
    >>> m = jh.lrm(jh.dft(ms.u, ms.bins), jh.dft(y, ms.bins), 4, (2, 2, 2),
    ...            frequency=2 * np.pi * ms.bins / 256)
    >>> est = jh.hinf_from_local_models(m, method="lmi")
    >>> true = jh.hinf_norm(sys).gamma
    >>> bool(abs(est.gamma / true - 1) < 1e-6), bool(est.gamma_at_grid < 0.8 * true)
    (True, True)
    >>> round(float(est.gamma), 3), round(float(true), 3), round(float(est.gamma_at_grid), 2)
    (49.059, 49.059, 23.93)
    >>> int(est.n_certified) >= 1, str(est.status_name[est.bin])
    (True, 'certified')
    """
    check_choice("method", method, ("fast", "grid", "lmi", "bisection"))
    if not isinstance(models, LocalModels):
        raise InputTypeError(
            f"models must be jaxhinf.LocalModels (from lrm/lpm), got {type(models)}"
        )
    if not (0 <= prune_rtol < 1):
        raise InputError(f"prune_rtol must be in [0, 1), got {prune_rtol}")
    start = time.perf_counter()
    frf = np.asarray(models.frf)
    batch = frf.shape[:-3]
    if method in ("lmi", "bisection") and batch:
        raise ShapeError(
            f"method={method!r} takes one set of local models (no batch dimensions), got a "
            f"batch of shape {batch}; loop over it or use method='fast'"
        )
    _check_models_finite(models)
    # a rank-deficient local regression (e.g. a line the input does not excite) has no
    # estimate: its model is excluded from both maxima and flagged (status "rank-deficient")
    bad = ~np.broadcast_to(np.asarray(models.full_rank, bool), frf.shape[:-2])
    at_grid = np.where(bad, -np.inf, np.linalg.svd(frf, compute_uv=False)[..., 0])
    kg = np.argmax(at_grid, axis=-1)
    freq = np.asarray(models.frequency)
    stats = dict(n_solves=0, solve_time=0.0, n_lmi=0, realizations={}, failures=0)
    if method == "grid":
        r = local_peak(models)
        gk = np.asarray(r.gamma_k)
        return _result(models, gk, gk, np.asarray(r.frequency_k), np.zeros(gk.shape, bool),
                       np.full(gk.shape, Status.SAMPLED.code, np.int32), at_grid, kg, method,
                       stats, start)  # fmt: skip
    d = models.descriptor()
    fast = finite_frequency_linf(d.E, d.A, d.B, d.C, d.D, d.lower, d.upper, "fast", rtol=rtol)
    gk = np.where(bad, np.nan, np.asarray(fast.gamma))
    wk = np.asarray(from_variable(fast.xi, freq, np.asarray(models.spacing), models.variable))
    status = np.asarray(fast.status).copy()
    notes = ()
    certified = np.zeros(gk.shape, bool)
    upper_k = np.asarray(fast.upper).copy()
    if method in ("lmi", "bisection"):
        finite = np.isfinite(gk)
        top = np.max(np.where(finite, gk, -np.inf))
        pick = np.flatnonzero(finite & ((gk >= (1 - prune_rtol) * top) | certify_all))
        pick = pick[np.argsort(-gk[pick])]
        # the fast path's values are the lower bounds: no second fast pass on the subset
        Xs = [np.asarray(X) for X in (d.E, d.A, d.B, d.C, d.D)]
        lo, hi = np.asarray(d.lower), np.asarray(d.upper)
        jobs = [tuple(X[i] for X in Xs) + (lo[i], hi[i], gk[i]) for i in pick]
        mode = "direct" if method == "lmi" else "bisection"
        solves = run_lmis(jobs, mode, None if rtol is None else float(rtol), executor)
        lmi = _stack_solves(solves)
        status[finite] = Status.PRUNED.code
        status[pick] = lmi.status
        notes = tuple(f"model {i}: {s.note}" for i, s in zip(pick, solves) if s.note)
        certified[pick] = lmi.certified
        upper_k[pick] = lmi.upper
        stats.update(
            n_solves=int(np.sum(lmi.n_solves)),
            solve_time=float(np.sum(lmi.solve_time)),
            n_lmi=int(pick.size),
            failures=int(np.sum(~lmi.certified)),
            realizations={k: int(np.sum(lmi.realization == k)) for k in set(lmi.realization)},
        )
        # certified models report their bound; pruned ones keep the level-set value
        gk = np.where(certified, upper_k, gk)
    return _result(models, gk, np.asarray(fast.gamma), wk, certified, status, at_grid, kg,
                   method, stats, start, notes)  # fmt: skip


def _stack_solves(solves):
    class _S(NamedTuple):
        status: np.ndarray
        certified: np.ndarray
        upper: np.ndarray
        n_solves: np.ndarray
        solve_time: np.ndarray
        realization: np.ndarray

    return _S(
        np.array([s.status for s in solves], np.int32),
        np.array([s.certified for s in solves], bool),
        np.array([s.gamma for s in solves], float),
        np.array([s.n_solves for s in solves], int),
        np.array([s.solve_time for s in solves], float),
        np.array([s.realization for s in solves], dtype=object),
    )


def _check_models_finite(models):
    frf = np.asarray(models.frf)
    finite = np.all(np.isfinite(frf), axis=(-2, -1))
    if not np.all(finite):
        k = int(np.argwhere(~finite)[0][-1])
        raise NonFiniteError(
            f"models: {int(np.sum(~finite))} local model(s) are not finite (nan or inf), the "
            f"first at bin {k}; the data given to lrm/lpm must be finite"
        )


def _result(models, gk, lower_k, wk, certified, status, at_grid, kg, method, stats, start,
            notes=()):
    bad = ~np.broadcast_to(np.asarray(models.full_rank, bool), gk.shape)
    if np.any(bad):
        gk, lower_k = np.where(bad, np.nan, gk), np.where(bad, np.nan, lower_k)
        status = np.where(bad, Status.RANK_DEFICIENT.code, status).astype(np.int32)
        certified = certified & ~bad
        warnings.warn(
            f"{int(np.sum(bad))} of {bad.size} local model(s) come from a rank-deficient "
            "regression (lines the input does not excite, or too few experiments): they are "
            "left out of the estimate (status 'rank-deficient')",
            RuntimeWarning,
            stacklevel=3,
        )
    none = np.all(bad, axis=-1)
    at_grid = np.where(np.isfinite(at_grid), at_grid, np.nan)
    safe = np.where(np.isnan(gk), -np.inf, gk)
    k = np.argmax(safe, axis=-1)
    take = lambda X: np.take_along_axis(X, k[..., None], -1)[..., 0]  # noqa: E731
    freq = np.asarray(models.frequency)
    w = take(np.broadcast_to(wk, gk.shape))
    dt = models.dt
    lower = np.max(np.where(np.isnan(lower_k), -np.inf, lower_k), axis=-1)
    return LocalHinfResult(
        gamma=np.where(none, np.nan, take(gk)),
        gamma_lower=np.where(none, np.nan, lower),
        bin=k,
        frequency=w,
        frequency_hz=None if dt is None else w / (2 * np.pi * dt),
        gamma_k=gk,
        frequency_k=wk,
        gamma_at_grid=np.where(none, np.nan, np.max(np.where(bad, -np.inf, at_grid), axis=-1)),
        frequency_at_grid=freq[kg],
        certified=certified,
        status=status,
        n_certified=int(np.sum(certified)),
        method=method,
        stats=stats,
        time=time.perf_counter() - start,
        notes=notes,
    )
