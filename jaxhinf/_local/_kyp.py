"""Finite-frequency L-infinity norm of a local model by the generalized KYP lemma (CVXPY).

Tacx & Oomen, [TO] Sec. V: for ``G(xi) = C (xi E - A)^{-1} B + D`` on the segment
``[r_min, r_max]`` (the curve ``Lambda(Phi, Psi)`` of [TO (17)] with ``Phi`` [TO (18)] and
``Psi`` [TO (19)]), [TO] Theorem 1 says ``sup sigma_max(G) < gamma`` on the segment exactly
when Hermitian ``P``, ``Q`` exist with ``Q > 0`` [TO (22)] and

    F = [A B; E 0]^* (Phi (x) P + Psi (x) Q) [A B; E 0] + [C D; 0 I]^* diag(I, -gamma^2 I) [C D; 0 I] < 0

[TO (23)] (Iwasaki & Hara 2005, the generalized KYP lemma). ``F`` is linear in
``(P, Q, gamma^2)``, so besides [TO] Algorithm 1 (bisection on ``gamma`` over feasibility
problems) the smallest ``gamma^2`` is one SDP. This is the only module of jaxhinf that uses CVXPY.

How it is made reliable (the companion/Horner realizations of local models are badly
conditioned, and a bare solver status is not a proof):

* the variable is centred and scaled so the segment is ``[-1, 1]`` (then ``Psi = diag(-1, 1)``)
  and ``G`` is divided by a lower bound of its peak, so ``gamma`` is about 1 and the
  strictness margins are relative;
* the realization is, in this order of preference, modal (the singular part of ``E`` removed
  first when that is an index-1 elimination), complex Schur, or the descriptor itself with
  diagonal equilibration; each is checked against the original transfer function;
* the SDP is built once per shape with ``cp.Parameter`` s (DPP: ``F`` is written as
  ``K_P vec(P) + K_Q vec(Q) + f_0 - gamma^2 g`` with Kronecker coefficient matrices as the
  parameters) and re-solved for every model;
* every answer is verified in numpy: ``Q`` positive definite and ``F`` negative definite at the
  reported ``gamma`` (raised by at most 1e-6 relative if the interior-point solution sits on the
  boundary); a failed check or a status other than optimal moves to the next realization and
  then to the next solver (Clarabel, then SCS). What still fails is reported, never returned
  as a number.
"""

from __future__ import annotations

import threading
import time
import warnings

import numpy as np

from .._result import result
from .._status import Status
from ._realizations import Realization, realizations

# Strictness margin of (23) in the normalized problem (segment [-1, 1], peak about 1):
# F <= -eps I, first with eps = 1e-10, then 1e-8 if the answer does not verify. It costs about
# eps |P| in gamma^2 (below 1e-7 relative in our tests) and keeps the interior-point solution
# off the boundary. Q >= 0 is imposed as is; a Q on the boundary to solver accuracy is shifted
# by twice its smallest eigenvalue before the check (and F re-checked with it).
MARGINS = (1e-10, 1e-8)
# F(t) decreases with t: the smallest of these raises that makes F(t) < 0 is the answer
_BUMPS = (0.0, *np.geomspace(1e-10, 1e-6, 14))
_RAISES = (1e-8, 1e-7, 1e-6)  # gamma^2 raises for the interior-certificate retry
_SOLVERS = ("CLARABEL", "SCS")
_WARNINGS_LOCK = threading.Lock()


#: The realizations an LMI is solved on, by integer code (``"none"``: no LMI solved).
REALIZATIONS = ("none", "modal", "schur", "descriptor")


@result(static=("status", "realization", "solver", "note"))
class LmiSolve:
    """One LMI answer for one model: ``gamma`` and how it was obtained."""

    _summary = ("gamma", "certified", "status", "realization", "solver", "n_solves")

    gamma: float  # certified upper bound (nan if not certified)
    certified: bool
    status: int  # a Status code: CERTIFIED, CERTIFIED_WIDE, INFEASIBLE or FAILED
    realization: str
    solver: str
    n_solves: int
    solve_time: float
    max_eig_F: float
    min_eig_Q: float
    realization_error: float
    note: str = ""  # for FAILED: every realization and solver tried, and what each answered


# ----------------------------------------------------------------------------------------------
# the SDP, built once per shape


# One cache per thread: a problem's parameters are set, then solved; threads of an executor
# (a thread pool, dask's in-process workers) must not share them.
_LOCAL = threading.local()


def _problem(n: int, p: int, q: int, mode: str):
    """The DPP problem of (22)-(23) for state dimension ``n`` (cached per thread)."""
    key = (n, p, q, mode)
    cache = _LOCAL.__dict__.setdefault("problems", {})
    if key in cache:
        return cache[key]
    import cvxpy as cp

    m = n + q
    KP = cp.Parameter((m * m, n * n), complex=True)
    KQ = cp.Parameter((m * m, n * n), complex=True)
    f0 = cp.Parameter(m * m, complex=True)
    P = cp.Variable((n, n), hermitian=True)
    Q = cp.Variable((n, n), hermitian=True)
    g = np.zeros((m, m))
    g[n:, n:] = np.eye(q)
    lin = cp.reshape(KP @ cp.vec(P, order="F") + KQ @ cp.vec(Q, order="F") + f0, (m, m), order="F")
    eps = cp.Parameter(nonneg=True)
    if mode == "direct":  # min gamma^2
        t = cp.Variable()
        objective, margin = cp.Minimize(t), eps
    elif mode == "margin":  # at a fixed gamma, the most negative F (an interior certificate)
        t = cp.Parameter(nonneg=True)
        margin = cp.Variable()
        objective = cp.Maximize(margin)
    else:  # Algorithm 1's feasibility problem at a fixed gamma
        t = cp.Parameter(nonneg=True)
        objective, margin = cp.Minimize(0), eps
    F = lin - t * g
    F = (F + F.H) / 2
    constraints = [Q >> 0, F << -margin * np.eye(m)]
    if mode == "margin":
        constraints.append(margin <= 1)
    prob = cp.Problem(objective, constraints)
    cache[key] = (prob, KP, KQ, f0, P, Q, t, eps)
    return cache[key]


def lmi_data(E, A, B, C, D):
    """``K_P, K_Q, f_0``: ``vec(F) = K_P vec(P) + K_Q vec(Q) + f_0 - gamma^2 vec(g)`` for the
    segment ``[-1, 1]`` (``Psi = diag(-1, 1)``), column-major ``vec``."""
    n, q = B.shape
    M1 = np.hstack([A, B])
    M2 = np.hstack([E, np.zeros((n, q), complex)])

    def kron(X, Y):  # vec(X^H P Y) = (Y^T kron X^H) vec(P)
        return np.kron(Y.T, X.conj().T)

    KP = 1j * kron(M1, M2) - 1j * kron(M2, M1)  # Phi (x) P with Phi = [[0, j], [-j, 0]] (18)
    KQ = -kron(M1, M1) + kron(M2, M2)  # Psi (x) Q with Psi = diag(-1, 1) (19) on [-1, 1]
    CD = np.hstack([C, D])
    return KP, KQ, (CD.conj().T @ CD).flatten(order="F")


def lmi_matrix(R: Realization, P, Q, t):
    """``F(gamma^2 = t)`` of (23) in numpy for given ``P``, ``Q`` (the verification)."""
    n, q = R.B.shape
    KP, KQ, f0 = lmi_data(R.E, R.A, R.B, R.C, R.D)
    m = n + q
    F = (KP @ P.flatten(order="F") + KQ @ Q.flatten(order="F") + f0).reshape((m, m), order="F")
    F[n:, n:] -= t * np.eye(q)
    return (F + F.conj().T) / 2


def _verify(R, P, Q, t):
    """Smallest ``t' >= t`` (up to 1e-6 relative) with ``Q > 0`` and ``F(t') < 0``, or None."""
    if P is None or Q is None or t is None or not np.all(np.isfinite(P)) or not np.isfinite(t):
        return None, np.nan, np.nan
    P = (P + P.conj().T) / 2
    Q = (Q + Q.conj().T) / 2
    n, q = R.B.shape
    qmin = float(np.linalg.eigvalsh(Q)[0])
    if qmin <= 0:  # on the boundary of Q >= 0 to solver accuracy: shift Q, F is re-checked
        Q = Q + (2 * abs(qmin) + 1e-12) * np.eye(n)
        qmin = float(np.linalg.eigvalsh(Q)[0])
    F0 = lmi_matrix(R, P, Q, 0.0)
    fmax = np.nan
    for bump in _BUMPS:
        tb = t * (1 + bump) + bump
        F = F0.copy()
        F[n:, n:] -= tb * np.eye(q)
        fmax = float(np.linalg.eigvalsh(F)[-1])
        if fmax < 0 and qmin > 0:
            return tb, fmax, qmin
    return None, fmax, qmin


# Clarabel's accuracy for the tightening solves near the peak, where the certificate's margin
# is of the order of the bracket width asked for (its defaults are 1e-8)
_TIGHT = {"CLARABEL": dict(tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11)}


def _solve(R: Realization, mode: str, t_fixed: float | None, solver: str, margin: float,
           tight: bool = False):  # fmt: skip
    import cvxpy as cp

    n, q = R.B.shape
    p = R.C.shape[0]
    prob, KP, KQ, f0, P, Q, t, eps = _problem(n, p, q, mode)
    KP.value, KQ.value, f0.value = lmi_data(R.E, R.A, R.B, R.C, R.D)
    if mode != "direct":
        t.value = t_fixed
    if mode != "margin":
        eps.value = margin
    start = time.perf_counter()
    try:
        # "may be inaccurate": every answer is verified here. catch_warnings swaps a
        # process-wide filter list, so two threads inside it at once would restore each other's
        # and let the warning through: one solve at a time holds it.
        with _WARNINGS_LOCK, warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver, **(_TIGHT.get(solver, {}) if tight else {}))
        status = prob.status
    except cp.error.SolverError as err:
        status = f"solver_error ({err})"
    elapsed = time.perf_counter() - start
    tv = t.value if mode == "direct" else t_fixed
    tv = None if tv is None else float(tv)
    return status, P.value, Q.value, tv, elapsed


def _attempts(reals):
    """Clarabel on every realization (and margin), then SCS: the retry policy."""
    for solver in _SOLVERS:
        if solver not in _installed_solvers():
            continue
        for R in reals:
            for margin in MARGINS if solver == "CLARABEL" else MARGINS[-1:]:
                yield R, solver, margin


def _with_retries(reals, mode, t_fixed=None):
    """Solve by :func:`_attempts` until one answer verifies; returns a dict."""
    tried, n_solves, spent = [], 0, 0.0
    infeasible = 0
    for R, solver, margin in _attempts(reals):
        status, P, Q, t, dt = _solve(R, mode, t_fixed, solver, margin)
        n_solves += 1
        spent += dt
        if status in ("infeasible", "infeasible_inaccurate"):
            infeasible += 1
            tried.append(f"{R.kind}/{solver}: {status}")
            if status == "infeasible":
                return dict(ok=False, infeasible=True, R=R, solver=solver, n=n_solves,
                            time=spent, tried=tried, fmax=np.nan, qmin=np.nan)  # fmt: skip
            continue
        tv, fmax, qmin = _verify(R, P, Q, t) if status.startswith("optimal") else (None,) * 3
        if tv is None and mode == "direct" and status.startswith("optimal") and t is not None:
            # the optimum sits on the boundary: look for an interior certificate just above it
            for delta in _RAISES:
                st2, P, Q, _, dt = _solve(R, "margin", t * (1 + delta), solver, margin)
                n_solves += 1
                spent += dt
                if st2.startswith("optimal"):
                    tv, fmax, qmin = _verify(R, P, Q, t * (1 + delta))
                    if tv is not None:
                        break
        if tv is not None:
            return dict(ok=True, t=tv, R=R, solver=solver, n=n_solves, time=spent,
                        fmax=fmax, qmin=qmin, tried=tried)  # fmt: skip
        tried.append(f"{R.kind}/{solver}/eps={margin:g}: {status}, not verified")
    return dict(ok=False, infeasible=infeasible > 0, R=reals[0] if reals else None, solver="",
                n=n_solves, time=spent, tried=tried, fmax=np.nan, qmin=np.nan)  # fmt: skip


_SOLVER_CACHE: list = []


def _installed_solvers():
    if not _SOLVER_CACHE:
        import cvxpy as cp

        _SOLVER_CACHE.extend(cp.installed_solvers())
    return _SOLVER_CACHE


#: Default relative width of the certified bracket ``[lower, gamma]`` for ``mode="direct"``.
WIDTH_RTOL = 1e-6
#: Default stopping width of Algorithm 1 (``mode="bisection"``).
BISECTION_RTOL = 1e-7


def lmi_peak(E, A, B, C, D, lo, hi, lower, *, mode="direct", rtol=None) -> LmiSolve:
    """Certified upper bound of the peak of one model on ``[lo, hi]`` by Theorem 1.

    ``lower`` is a lower bound of the peak (an attained value, e.g. from the level-set or grid
    path; it normalizes the problem). ``mode="direct"`` minimizes ``gamma^2`` in one SDP;
    ``mode="bisection"`` is the paper's Algorithm 1: feasibility problems on ``gamma``, bracket
    ``[lower, 2 lower]`` (``lower`` is infeasible by Lemma 1; the upper end doubles until
    feasible), stopped when ``(gamma_u - gamma_l) <= rtol gamma_l``; the answer is the
    verified ``gamma_u``.

    ``rtol`` (default :data:`WIDTH_RTOL` for ``"direct"``, :data:`BISECTION_RTOL` for
    ``"bisection"``) is the relative width of ``[lower, gamma]`` worked to: a certified
    ``gamma`` above ``lower (1 + rtol)`` is tightened by interior certificates at
    ``lower (1 + f rtol)``, ``f = 0.25, 0.5, 0.9``, solved at Clarabel tolerances of 1e-11
    (:func:`_tighten`). What is guaranteed is the certificate (``lower <= peak <= gamma``); the
    width is reached when the solver's accuracy allows it, and the status says which:
    ``"certified"`` (width within ``rtol``) or ``"certified-wide"`` (a verified bound, wider).
    """
    rtol = (WIDTH_RTOL if mode == "direct" else BISECTION_RTOL) if rtol is None else float(rtol)
    scale = float(lower) if np.isfinite(lower) and lower > 0 else 1.0
    reals = realizations(E, A, B, C, D, lo, hi, scale)
    reals = [R for R in reals if R.error <= 1e-8] or reals[-1:]
    normalized = np.isfinite(lower) and lower > 0  # then the lower bound is 1
    if mode == "direct":
        r = _with_retries(reals, "direct")
        if r["ok"] and normalized:
            r = _tighten(r, rtol)
        return _result(r, scale, r["n"], r["time"], rtol if normalized else None)
    # Algorithm 1
    lo_g, hi_g, n, spent, best = 1.0, 2.0, 0, 0.0, None
    for _ in range(60):  # find a feasible upper end
        r = _with_retries(reals, "feasibility", hi_g**2)
        n, spent = n + r["n"], spent + r["time"]
        if r["ok"]:
            best = r
            break
        lo_g, hi_g = hi_g, 2 * hi_g
    else:
        return _result(r, scale, n, spent)
    while hi_g - lo_g > rtol * lo_g:
        mid = (lo_g + hi_g) / 2
        r = _with_retries(reals, "feasibility", mid**2)
        n, spent = n + r["n"], spent + r["time"]
        if r["ok"]:
            hi_g, best = mid, r
        else:
            lo_g = mid
    if normalized:
        best = _tighten(dict(best, n=0, time=0.0), rtol)
        n, spent = n + best["n"], spent + best["time"]
    return _result(best, scale, n, spent, rtol if normalized else None)


def _tighten(r: dict, rtol: float) -> dict:
    """Lower a certified ``t = gamma^2`` (normalized: the lower bound is 1) toward ``(1 + rtol)^2``.

    The lemma is lossless, so interior certificates exist at any ``gamma`` above the peak; at
    ``1 + f rtol`` their margin is about ``f rtol``, which the default solver tolerances may not
    resolve, hence the tighter ones. Every candidate is verified in numpy (:func:`_verify`).
    """
    if r["t"] <= (1 + rtol) ** 2:
        return r
    for f in (0.25, 0.5, 0.9):
        target = (1 + f * rtol) ** 2
        st, P, Q, _, dt = _solve(r["R"], "margin", target, r["solver"], 0.0, tight=True)
        r = dict(r, n=r["n"] + 1, time=r["time"] + dt)
        tv = _verify(r["R"], P, Q, target) if st.startswith("optimal") else None
        if tv is not None and tv[0] is not None and tv[0] < r["t"]:
            r.update(t=tv[0], fmax=tv[1], qmin=tv[2])
            if r["t"] <= (1 + rtol) ** 2:
                break
    return r


def _result(r, scale, n_solves, spent, rtol=None) -> LmiSolve:
    R = r["R"]
    kind, err = (R.kind, R.error) if R is not None else ("none", np.nan)
    if r["ok"]:
        wide = rtol is not None and r["t"] > (1 + rtol) ** 2 * (1 + 1e-15)
        status = Status.CERTIFIED_WIDE if wide else Status.CERTIFIED
        return LmiSolve(float(np.sqrt(r["t"]) * scale), True, status.code, kind, r["solver"],
                        n_solves, spent, r["fmax"], r["qmin"], err)  # fmt: skip
    if r.get("infeasible"):
        status, note = Status.INFEASIBLE, ""
    else:
        status, note = Status.FAILED, "; ".join(r["tried"])
    return LmiSolve(np.nan, False, status.code, kind, r["solver"], n_solves, spent, r["fmax"],
                    r["qmin"], err, note)  # fmt: skip


def lmi_peak_batch(jobs, mode="direct", rtol=None):
    """:func:`lmi_peak` for a list of ``(E, A, B, C, D, lo, hi, lower)`` (an executor's unit)."""
    return [lmi_peak(*job, mode=mode, rtol=rtol) for job in jobs]
