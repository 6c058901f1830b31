"""Finite-frequency L-infinity norm of descriptor models on a segment: fast, grid, or LMI.

``finite_frequency_linf`` computes [TO (4)] (Tacx & Oomen), ``sup sigma_max(C (xi E - A)^{-1} B
+ D)`` over real ``xi`` in ``[r_min, r_max]``, for one model or a batch:

* ``"fast"``: the batched level-set method of :func:`jaxhinf.kernels.segment_peak` (global
  maximum with an eigenvalue-based upper bound), continued only for the models that need more
  than one level test;
* ``"grid"``: samples, the poles' real parts and golden-section refinement (no bound);
* ``"lmi"``: [TO] Theorem 1 as one SDP that minimizes ``gamma^2``, verified in numpy (a
  certified upper bound), the fast path's value as the lower bound;
* ``"bisection"``: [TO] Algorithm 1 on the same LMI.

LMIs run through any ``concurrent.futures.Executor`` (a spawn process pool by default for more
than 8 of them; a ``dask.distributed`` client's ``get_executor()`` works too).
"""

from __future__ import annotations

import time
import warnings
from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .. import kernels
from .._checks import check_choice, check_positive_int
from .._errors import InputError, NonFiniteError, ShapeError
from .._result import result
from .._serial import serialized
from .._status import Status
from ._executor import run_lmis
from ._kyp import REALIZATIONS

if TYPE_CHECKING:
    from concurrent.futures import Executor


@result(static=("method", "notes"))
class LinfResult:
    """Finite-frequency L-infinity norm of one model or a batch (from
    :func:`finite_frequency_linf`).

    Attributes
    ----------
    gamma : numpy.ndarray, shape (...)
        The answer: for ``"fast"`` and ``"grid"`` the peak found (an attained value); for
        ``"lmi"`` and ``"bisection"`` the certified upper bound (``nan`` where not certified).
        ``inf`` where a pole lies on the segment.
    lower : numpy.ndarray, shape (...)
        An attained value of ``sigma_max`` (a lower bound of the peak).
    upper : numpy.ndarray, shape (...)
        An upper bound: the LMI's (verified ``Q > 0``, ``F < 0``) for the LMI methods, the final
        level test's for ``"fast"`` (``nan`` where none).
    xi : numpy.ndarray, shape (...)
        Where ``lower`` is attained.
    certified : numpy.ndarray of bool, shape (...)
        Whether ``upper`` comes from a verified LMI certificate.
    status : numpy.ndarray of int, shape (...)
        :class:`~jaxhinf.Status` codes (``status_name`` gives the words): ``CONVERGED`` (the
        fast method), ``SAMPLED`` (grid), ``CERTIFIED`` (``CERTIFIED_WIDE``: certified, but the
        bracket ``[lower, gamma]`` is wider than ``rtol``); ``POLE`` (a pole on the segment:
        the norm is infinite), ``INFEASIBLE`` (the LMI has no solution at any ``gamma``),
        ``MAX_ITER``, ``NONFINITE``, or ``FAILED`` (``notes`` says what each realization and
        solver answered).
    realization : numpy.ndarray of int, shape (...)
        The realization the LMI was solved on, a code of ``REALIZATIONS`` (``"none"``,
        ``"modal"``, ``"schur"``, ``"descriptor"``; ``realization_name`` gives the words).
    n_solves : numpy.ndarray of int, shape (...)
        SDP solves per model (0 for the fast and grid methods).
    solve_time : numpy.ndarray, shape (...)
        Solver seconds per model.
    method : {"fast", "grid", "lmi", "bisection"}
        The ``method`` of :func:`finite_frequency_linf` that computed it.
    notes : tuple of str
        Free text: one line per model the LMI methods could not solve (its index and what
        every realization and solver answered).
    time : float
        Wall-clock seconds of the whole call.

    See Also
    --------
    finite_frequency_linf : which returns it.
    LocalHinfResult : the same per local model, and their maximum [TO (5)].

    Examples
    --------
    >>> import numpy as np
    >>> import jaxhinf as jh
    >>> E, A = np.eye(1), np.array([[0.2 + 0.01j]])  # 1 / (xi - 0.2 - 0.01j): peak 100 at 0.2
    >>> B, C, D = np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))
    >>> r = jh.finite_frequency_linf(E, A, B, C, D, -1.0, 1.0)
    >>> round(float(r.gamma), 6), round(float(r.xi), 6), str(r.status_name), r.method
    (100.0, 0.2, 'converged', 'fast')
    >>> int(r.status) == jh.Status.CONVERGED.code
    True
    """

    _summary = ("gamma", "status", "certified", "n_solves", "method")

    gamma: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    xi: np.ndarray
    certified: np.ndarray
    status: np.ndarray
    realization: np.ndarray
    n_solves: np.ndarray
    solve_time: np.ndarray
    method: str
    time: float
    notes: tuple = ()

    @property
    def status_name(self) -> np.ndarray:
        """``status`` as words (a str array of the same shape)."""
        return Status.names(self.status)

    @property
    def realization_name(self) -> np.ndarray:
        """``realization`` as words (a str array of the same shape)."""
        return np.array(REALIZATIONS)[np.asarray(self.realization, int)]


def _as_models(E, A, B, C, D, r_min, r_max):
    arrs = [np.asarray(X) for X in (E, A, B, C, D)]
    for name, X in zip("EABCD", arrs):
        if X.ndim < 2:
            raise ShapeError(f"{name} must be a (..., rows, columns) matrix, got shape {X.shape}")
    E, A, B, C, D = arrs
    n = A.shape[-1]
    if A.shape[-2] != n or E.shape[-2:] != (n, n):
        raise ShapeError(f"E and A must be (..., n, n) of one n, got {E.shape} and {A.shape}")
    q, p = B.shape[-1], C.shape[-2]
    if B.shape[-2] != n or C.shape[-1] != n or D.shape[-2:] != (p, q):
        raise ShapeError(
            f"expected B (..., {n}, q), C (..., p, {n}), D (..., p, q); got B {B.shape}, "
            f"C {C.shape}, D {D.shape}"
        )
    lo, hi = np.asarray(r_min, float), np.asarray(r_max, float)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise NonFiniteError("r_min and r_max must be finite")
    if np.any(lo >= hi):
        raise InputError(f"r_min must be below r_max, got r_min={lo} and r_max={hi}")
    for name, X in zip("EABCD", arrs):
        if not np.all(np.isfinite(X)):
            raise NonFiniteError(f"{name} has non-finite entries (nan or inf)")
    try:
        batch = np.broadcast_shapes(*(X.shape[:-2] for X in arrs), lo.shape, hi.shape)
    except ValueError as err:
        raise ShapeError(f"the batch dimensions do not broadcast: {err}") from None
    E, A, B, C, D = (np.broadcast_to(X, (*batch, *X.shape[-2:])) for X in arrs)
    return E, A, B, C, D, np.broadcast_to(lo, batch), np.broadcast_to(hi, batch), batch


@serialized
def _fast(E, A, B, C, D, lo, hi, rtol, n_grid, n_refine, max_iter):
    """Level sets for all models; only those that need more than one test go on."""
    model, g, x, scale, c, h, flag = kernels.segment_setup(E, A, B, C, D, lo, hi, n_grid, n_refine)
    g, x, done, count, singular = kernels.segment_levels(model, g, x, flag != 0, rtol, 1)
    todo = np.flatnonzero(~np.asarray(done).reshape(-1))
    if todo.size and max_iter > 1:
        # continue the few that are not done, padded to a power of two (few compilations)
        size = 1 << int(np.ceil(np.log2(todo.size)))
        pick = jnp.asarray(np.concatenate([todo, np.full(size - todo.size, todo[0])]))
        flat = lambda X, k: X.reshape((-1, *X.shape[X.ndim - k :]))  # noqa: E731
        sub = tuple(flat(X, 2)[pick] for X in model)
        g2, x2, done2, count2, sing2 = kernels.segment_levels(
            sub, flat(g, 0)[pick], flat(x, 0)[pick], flat(done, 0)[pick], rtol, max_iter - 1
        )
        sel = pick[: todo.size]
        k = slice(0, todo.size)
        g = flat(g, 0).at[sel].set(g2[k]).reshape(g.shape)
        x = flat(x, 0).at[sel].set(x2[k]).reshape(x.shape)
        done = flat(done, 0).at[sel].set(done2[k]).reshape(done.shape)
        count = flat(count, 0).at[sel].add(count2[k]).reshape(count.shape)
        singular = flat(singular, 0).at[sel].set(sing2[k]).reshape(singular.shape)
    gamma, xi, upper, status = kernels.segment_finish(g, x, done, singular, scale, c, h, flag, rtol)
    return tuple(np.asarray(v) for v in (gamma, xi, upper, status))


def _grid(E, A, B, C, D, lo, hi, n_grid, n_refine):
    _, g, x, scale, c, h, flag = kernels.segment_setup(E, A, B, C, D, lo, hi, n_grid, n_refine)
    gamma, xi, _, status = kernels.segment_finish(
        g, x, jnp.ones(g.shape, bool), jnp.zeros(g.shape, bool), scale, c, h, flag, 0.0
    )
    return np.asarray(gamma), np.asarray(xi), np.asarray(status)


def finite_frequency_linf(
    E: ArrayLike,
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    D: ArrayLike,
    r_min: ArrayLike,
    r_max: ArrayLike,
    method: str = "fast",
    *,
    rtol: float | None = None,
    n_grid: int = 16,
    n_refine: int = 40,
    max_iter: int = 30,
    executor: str | Executor | None = "auto",
) -> LinfResult:
    """Finite-frequency L-infinity norm [TO (4)] of ``C (xi E - A)^{-1} B + D`` on a segment.

    [TO] Sec. V [1]_: the peak of ``sigma_max`` over the real segment ``[r_min, r_max]``, by
    level sets, a grid, or the generalized-KYP LMI [TO (22)-(23)] of [TO] Theorem 1 (one SDP,
    or the bisection of [TO] Algorithm 1). ``E`` may be singular (descriptor and polynomial
    models).

    Parameters
    ----------
    E, A : array_like, shape (..., n, n)
        The pencil ``xi E - A`` (complex allowed; ``E`` may be singular).
    B : array_like, shape (..., n, q)
        The input matrix (complex allowed).
    C : array_like, shape (..., p, n)
        The output matrix (complex allowed).
    D : array_like, shape (..., p, q)
        The feedthrough (complex allowed).
    r_min, r_max : float or array_like
        The segment [TO (13)] of the real variable ``xi``: floats or ``(...)`` arrays that
        broadcast with the models' batch dimensions.
    method : {"fast", "grid", "lmi", "bisection"}
        ``"fast"`` (default): the batched level-set method of
        :func:`jaxhinf.kernels.segment_peak` (global maximum with an eigenvalue-based upper
        bound), continued only for the models that need more than one level test;
        ``"grid"``: samples, the poles' real parts and golden-section refinement (no bound);
        ``"lmi"``: [TO] Theorem 1 as one SDP that minimizes ``gamma^2``, verified in numpy (a
        certified upper bound), the fast path's value as the lower bound; ``"bisection"``:
        [TO] Algorithm 1 on the same LMI. The LMI methods solve one model at a time (through
        ``executor``) and also run the fast path for the lower bound.
    rtol : float, optional
        ``"fast"``: relative tolerance of the final level test (default 1e-10);
        ``"lmi"``: the relative width of the certified bracket ``[lower, gamma]`` worked to
        (default 1e-6); ``"bisection"``: the stopping width of [TO] Algorithm 1 (default 1e-7),
        also worked to afterwards. The certificate is guaranteed, the width is not (it is
        reached when the SDP solver's accuracy allows): ``status`` is ``"certified"`` within
        ``rtol`` and ``"certified-wide"`` for a verified but wider bracket.
    n_grid, n_refine, max_iter : int, optional
        First-estimate samples, golden-section steps, level-set steps (defaults 16, 40, 30).
    executor : str, Executor or None, optional
        Where the LMIs run: ``"auto"`` (default: a spawn process pool for more than 8 models,
        else in this process), ``"serial"`` or ``None`` (in this process), or any
        ``concurrent.futures.Executor`` (a ``dask.distributed`` client's ``get_executor()``
        works too).

    Returns
    -------
    result : LinfResult
        Per model (shape ``(...)``): the peak ``gamma`` and where (``xi``), its lower and upper
        bounds, whether ``certified``, the ``status`` and the solver statistics.

    See Also
    --------
    LinfResult : what it returns.
    hinf_from_local_models : the maximum [TO (5)] of these peaks over all local models.
    local_peak : the peaks of local models by gridding, without a bound.
    lrm, lpm : local models; ``models.descriptor()`` gives ``E, A, B, C, D`` and the segments.
    hinf_norm : the H-infinity norm of a state-space model (the whole frequency axis).

    References
    ----------
    .. [1] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of
       local parametric models." (4), Lemma 1, (13)-(23), Theorem 1, Algorithm 1.

    Examples
    --------
    >>> import numpy as np
    >>> import jaxhinf as jh
    >>> # G(xi) = 1 / (xi - (0.2 + 0.01j)): peak 1 / 0.01 = 100 at xi = 0.2
    >>> E, A = np.eye(1), np.array([[0.2 + 0.01j]])
    >>> B, C, D = np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))
    >>> r = jh.finite_frequency_linf(E, A, B, C, D, -1.0, 1.0)
    >>> bool(abs(r.gamma - 100) < 1e-8), bool(abs(r.xi - 0.2) < 1e-6), str(r.status_name)
    (True, True, 'converged')
    >>> r = jh.finite_frequency_linf(E, A, B, C, D, -1.0, 1.0, method="lmi")
    >>> bool(r.certified), bool(100 <= r.gamma <= 100 * (1 + 1e-6))
    (True, True)
    """
    check_choice("method", method, ("fast", "grid", "lmi", "bisection"))
    check_positive_int("n_grid", n_grid)
    check_positive_int("max_iter", max_iter)
    if n_refine < 0:
        raise InputError(f"n_refine must be >= 0, got {n_refine}")
    start = time.perf_counter()
    E, A, B, C, D, lo, hi, batch = _as_models(E, A, B, C, D, r_min, r_max)
    zeros_i = np.zeros(batch, int)
    nan = np.full(batch, np.nan)
    if method == "grid":
        gamma, xi, st = _grid(E, A, B, C, D, lo, hi, max(n_grid, 64), n_refine)
        # the level-set kernels store the codes of the one status table
        status = np.where(st == Status.CONVERGED.code, Status.SAMPLED.code, st).astype(np.int32)
        res = LinfResult(gamma, gamma, nan, xi, np.zeros(batch, bool), status, zeros_i.copy(),
                         zeros_i, nan.copy(), method, 0.0)  # fmt: skip
        return _finish(res, start)
    r_fast = 1e-10 if (rtol is None or method != "fast") else float(rtol)
    gamma, xi, upper, st = _fast(E, A, B, C, D, lo, hi, r_fast, n_grid, n_refine, max_iter)
    status = np.asarray(st).astype(np.int32)
    if method == "fast":
        res = LinfResult(gamma, gamma, upper, xi, np.zeros(batch, bool), status, zeros_i.copy(),
                         zeros_i, nan.copy(), method, 0.0)  # fmt: skip
        return _finish(res, start)
    # LMI methods: one job per model with a finite lower bound
    mode = "direct" if method == "lmi" else "bisection"
    flat = [X.reshape((-1, *X.shape[len(batch) :])) for X in (E, A, B, C, D)]
    lo_f, hi_f, low_f = lo.reshape(-1), hi.reshape(-1), gamma.reshape(-1)
    st_f = status.reshape(-1)
    solvable = (Status.CONVERGED.code, Status.MAX_ITER.code)
    idx = [i for i in range(low_f.size) if st_f[i] in solvable]
    jobs = [tuple(X[i] for X in flat) + (lo_f[i], hi_f[i], low_f[i]) for i in idx]
    solves = run_lmis(jobs, mode, None if rtol is None else float(rtol), executor)
    up = np.full(low_f.size, np.nan)
    cert = np.zeros(low_f.size, bool)
    st_out = st_f.copy()
    real = np.zeros(low_f.size, np.int32)
    ns = np.zeros(low_f.size, int)
    stime = np.zeros(low_f.size)
    notes = []
    for i, s in zip(idx, solves):
        up[i], cert[i], st_out[i], ns[i], stime[i] = (
            s.gamma, s.certified, s.status, s.n_solves, s.solve_time,
        )  # fmt: skip
        real[i] = REALIZATIONS.index(s.realization)
        if s.note:
            notes.append(f"model {i}: {s.note}")
    gamma_out = np.where(st_f == Status.POLE.code, np.inf, up)
    res = LinfResult(gamma_out.reshape(batch), gamma, up.reshape(batch), xi,
                     cert.reshape(batch), st_out.reshape(batch), real.reshape(batch),
                     ns.reshape(batch), stime.reshape(batch), method, 0.0,
                     tuple(notes))  # fmt: skip
    return _finish(res, start)


def _finish(res: LinfResult, start: float) -> LinfResult:
    st = np.atleast_1d(res.status).reshape(-1)
    n_pole = int(np.sum(st == Status.POLE.code))
    if n_pole:
        warnings.warn(
            f"{n_pole} model(s) have a pole on the segment: their finite-frequency norm is "
            "infinite",
            RuntimeWarning,
            stacklevel=3,
        )
    n_infeasible = int(np.sum(st == Status.INFEASIBLE.code))
    if n_infeasible:
        warnings.warn(
            f"{n_infeasible} LMI(s) are infeasible at every gamma (the norm is not finite on the "
            "segment, or the model is ill-posed)",
            RuntimeWarning,
            stacklevel=3,
        )
    unsolved = (Status.FAILED.code, Status.NONFINITE.code, Status.MAX_ITER.code)
    bad = st[np.isin(st, unsolved)]
    if bad.size:
        first = res.notes[0] if res.notes else str(Status.from_code(bad[0]))
        warnings.warn(f"{bad.size} model(s) not solved: {first}", RuntimeWarning, stacklevel=3)
    return res.replace(time=time.perf_counter() - start)
