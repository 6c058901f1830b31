"""H-infinity and robust controller synthesis for Table I of Oomen et al. 2014 (Sec. VI-A).

* :func:`hinf_synthesis`: ``C^NP = argmin_C ||W T(P^, C) V||_inf``, the weighted four-block
  problem (7)-(8) for the nominal model, by SLICOT SB10AD (the routine ``control.hinfsyn``
  wraps), after a bilinear map of the discrete problem to continuous time and back.
* :func:`robust_synthesis`: a controller ``C^RP`` that reduces the worst-case criterion
  ``J_WC`` (26) over the dual-Youla set (27) with ``||Delta_u||_inf <= gamma``, by a D-K
  iteration on the skewed-mu upper bound with static (frequency-independent) D-scales.
* :func:`worst_case_performance`: ``J_WC(P, C)`` of any controller on a dual-Youla set, sampled
  on ``||Delta|| = gamma`` (a lower bound) and bounded above by the skewed-mu upper bound of
  the LFT on a frequency grid.

SB10AD is never called unguarded: the assumptions of the H-infinity problem (rank of
``D12``/``D21``, stabilizability/detectability, no invariant zeros on the unit circle) are
checked first, and the routine runs in a separate Python process with a timeout (it was seen
to spin at 100 % CPU for minutes on an ill-posed problem instead of failing).

References
----------
[ZDG96] K. Zhou, J. C. Doyle, K. Glover, "Robust and Optimal Control", 1996: Ch. 14 and 17
    (H-infinity synthesis, its assumptions, loop shifting of ``D22``), Ch. 11 (mu and its
    D-scaled upper bound), Sec. 21.1 (the bilinear map preserves the H-infinity norm).
[SP05] S. Skogestad, I. Postlethwaite, "Multivariable Feedback Control", 2nd ed., 2005,
    Sec. 8.12 (D-K iteration), Sec. 8.10 (robust performance as a structured singular value).
[OB12] T. Oomen, O. Bosgra, "System identification for achieving robust performance",
    Automatica 48(9):1975-1987, 2012 (the dual-Youla set and its skewed-mu robust
    performance problem, ref. [20] of Oomen et al. 2014).
"""

from __future__ import annotations

import io
import subprocess
import sys
from typing import NamedTuple

import numpy as np

from .._errors import (
    IllPosedError,
    InputError,
    InputTypeError,
    ShapeError,
    SolverError,
    UnstableSystemError,
)
from .._interconnect import lft
from .._system import StateSpace
from ._dual_youla import DualYoula, random_delta
from ._four_block import CriterionResult, criterion, internally_stable
from ._nominal import _fr
from ._util import check_system, check_weight, connect, mats, spectral_radius, ss, swap

# The worker imports only numpy and slycot (python-control costs 2 s to import, and the
# parent's JAX threads must not be forked): matrices in on stdin, the controller out on stdout.
_WORKER = r"""
import io, sys
import numpy as np
from slycot import sb10ad
d = np.load(io.BytesIO(sys.stdin.buffer.read()))
A, B, C, D = d["A"], d["B"], d["C"], d["D"]
try:
    out = sb10ad(A.shape[0], B.shape[1], C.shape[0], int(d["ncon"]), int(d["nmeas"]), 1e100,
                 A, B, C, D)
except Exception as err:
    sys.stderr.write(f"{type(err).__name__}: {err}")
    sys.exit(3)
buf = io.BytesIO()
np.savez(buf, gamma=out[0], Ak=out[1], Bk=out[2], Ck=out[3], Dk=out[4], rcond=out[9])
sys.stdout.buffer.write(buf.getvalue())
"""


class SynthesisResult(NamedTuple):
    """An H-infinity-optimal controller of the weighted four-block problem.

    Attributes
    ----------
    controller : ``C^NP`` (q, p), discrete, in the loop of (8) (``u = C (r2 - y) + r1``).
    gamma : the H-infinity level SB10AD reached (``||W T(P^, C) V||_inf`` of the loop).
    criterion : ``J(P^, C^NP)`` by SLICOT AB13DD, the independent check of ``gamma``.
    generalized_plant : the plant of :func:`four_block_generalized_plant`.
    rcond : SB10AD's reciprocal condition estimates (control and measurement transformations,
        X- and Y-Riccati equations).
    """

    controller: StateSpace
    gamma: float
    criterion: CriterionResult
    generalized_plant: StateSpace
    rcond: np.ndarray


class RobustPerformance(NamedTuple):
    """``J_WC(P, C)`` of (26) for a controller on a dual-Youla set with ``||Delta|| <= gamma``.

    Attributes
    ----------
    nominal : ``J(P^, C)``.
    gamma : the uncertainty size.
    sampled : ``max J(P(Delta), C)`` over ``n_samples`` ``Delta`` with ``||Delta|| = gamma``
        (:func:`jaxhinf.robust.random_delta`): a lower bound of ``J_WC``; ``inf`` when a
        sample is destabilized.
    mu_bound : the skewed-mu upper bound of ``J_WC`` on the frequency grid with a scalar
        D-scale optimized at every frequency (``inf`` when robust stability fails on the
        grid); an upper bound up to the grid.
    static_bound : the same bound with one frequency-independent D-scale (the one the D-K
        iteration uses).
    robust_stability : ``gamma * max_w sigma_max(M11)`` on the grid; ``< 1`` means every
        ``P(Delta)`` is stabilized (small gain).
    stable_samples : fraction of the sampled ``P(Delta)`` that the controller stabilizes.
    """

    nominal: float
    gamma: float
    sampled: float
    mu_bound: float
    static_bound: float
    robust_stability: float
    stable_samples: float


class RobustSynthesisResult(NamedTuple):
    """The D-K iteration of :func:`robust_synthesis`.

    Attributes
    ----------
    controller : ``C^RP`` (the iterate with the smallest ``static_bound``).
    performance : :class:`RobustPerformance` of ``C^RP``.
    d_scale : the static D-scale of the last D-step.
    history : ``(iteration, hinfsyn gamma, static bound)`` per K-step.
    """

    controller: StateSpace
    performance: RobustPerformance
    d_scale: float
    history: list


# -- the generalized plants ----------------------------------------------------------------


def four_block_generalized_plant(P_hat, W=None, V=None) -> StateSpace:
    """Generalized plant of ``min_C ||W T(P^, C) V||_inf``: ``F_l(G, C) = W T(P^, C) V``.

    Inputs ``[w (p + q); c (q)]`` (``V w = [r2; r1]``, ``c`` the controller output), outputs
    ``[z (p + q); e (p)]`` with ``z = W [y; u]``, ``u = r1 + c``, ``y = P^ u`` and the
    measurement ``e = r2 - y``; with ``c = C e`` this is the loop of (8).

    Parameters
    ----------
    P_hat : (p, q) discrete-time model.
    W, V : ``(p + q) x (p + q)`` weights of (7) (``None``, a matrix or a stable system).

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> rb.four_block_generalized_plant(P).shape
    (3, 3)
    """
    P_hat = check_system("P_hat", P_hat)
    p, q = P_hat.shape
    m = p + q
    Wb = check_weight("W", W, m, P_hat.dt)
    Vb = check_weight("V", V, m, P_hat.dt)
    # block outputs [wt (m); y (p); z (m)], block inputs [vV (m); u (q); vW (m)]
    K = np.zeros((m + q + m, m + p + m))
    K[m : m + q, p:m] = np.eye(q)  # u = r1 (+ c)
    K[m + q : m + q + p, m : m + p] = np.eye(p)  # W reads y
    K[m + q + p :, p:m] = np.eye(q)  # and u
    E = np.zeros((m + q + m, m + q))
    E[:m, :m] = np.eye(m)
    E[m : m + q, m:] = np.eye(q)
    E[m + q + p :, m:] = np.eye(q)
    F = np.zeros((m + p, m + p + m))
    F[:m, m + p :] = np.eye(m)
    F[m:, :p] = np.eye(p)  # e = r2 - y
    F[m:, m : m + p] = -np.eye(p)
    return connect([Vb, P_hat, Wb], K, E, F, np.zeros((m + p, m + q)))


def uncertain_generalized_plant(model_set: DualYoula) -> StateSpace:
    """Generalized plant of ``W T(P(Delta), C) V`` for any controller ``C`` on the set (27).

    Inputs ``[w_Delta (p); w (p + q); c (q)]``, outputs ``[z_Delta (q); z (p + q); e (p)]``
    with ``w_Delta = Delta z_Delta``: ``y = N^ g + D_c w_Delta``, ``u = D^ g - N_c w_Delta``,
    ``z_Delta = g`` (so ``P(Delta) = (N^ + D_c Delta)(D^ - N_c Delta)^{-1}``), ``u = r1 + c``,
    ``e = r2 - y``, ``z = W [y; u]``, ``V w = [r2; r1]``. Closing ``c = C^exp e`` gives the
    ``M^`` of :meth:`DualYoula.generalized_plant` (``M11 = 0``); any other ``C`` gives an LFT
    with ``M11 != 0``, whose robust stability and performance (26) need mu.

    Parameters
    ----------
    model_set : :class:`DualYoula` from :func:`dual_youla`.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> rb.uncertain_generalized_plant(rb.dual_youla(P, C)).shape
    (4, 4)
    """
    if not isinstance(model_set, DualYoula):
        raise InputTypeError(
            f"model_set must be a DualYoula (jaxhinf.robust.dual_youla), got {type(model_set).__name__}"
        )
    p, q = model_set.shape
    m = p + q
    nd = model_set.model.stacked  # g -> [n^; d^]
    dcnc = model_set._dc_nc()  # w_Delta -> [dc; nc]
    Kc = np.zeros((q + p, p + q + p + q))
    E = np.zeros((q + p, q + p))
    E[:q, :q] = np.eye(q)
    E[q:, q:] = np.eye(p)
    F = np.zeros((p + q, p + q + p + q))
    F[:p, :p] = np.eye(p)  # y = n^ + dc
    F[:p, p + q : p + q + p] = np.eye(p)
    F[p:, p : p + q] = np.eye(q)  # u = d^ - nc
    F[p:, p + q + p :] = -np.eye(q)
    S = connect([nd, dcnc], Kc, E, F, np.zeros((p + q, q + p)))  # [g; w_Delta] -> [y; u]
    H = swap(S, inputs=range(q), outputs=range(p, p + q))  # [w_Delta; u] -> [y; g]
    Wb, Vb = model_set.W, model_set.V
    # block outputs [wt (m); y (p); g (q); z (m)], block inputs [vV (m); wD (p); u (q); vW (m)]
    n_in, n_out = m + p + q + m, m + p + q + m
    K = np.zeros((n_in, n_out))
    K[m + p : m + p + q, p:m] = np.eye(q)  # u = r1 (+ c)
    K[m + p + q : m + p + q + p, m : m + p] = np.eye(p)  # W reads y
    K[m + p + q + p :, p:m] = np.eye(q)  # and u
    E = np.zeros((n_in, p + m + q))
    E[:m, p : p + m] = np.eye(m)  # V reads w
    E[m : m + p, :p] = np.eye(p)  # w_Delta
    E[m + p : m + p + q, p + m :] = np.eye(q)  # c
    E[m + p + q + p :, p + m :] = np.eye(q)
    F = np.zeros((q + m + p, n_out))
    F[:q, m + p : m + p + q] = np.eye(q)  # z_Delta = g
    F[q : q + m, m + p + q :] = np.eye(m)  # z
    F[q + m :, :p] = np.eye(p)  # e = r2 - y
    F[q + m :, m : m + p] = -np.eye(p)
    return connect([Vb, H, Wb], K, E, F, np.zeros((q + m + p, p + m + q)))


# -- guarded H-infinity synthesis --------------------------------------------------------------


def _rank(M, tol=1e-9) -> int:
    if M.size == 0:
        return 0
    s = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(s > tol * max(1.0, s[0])))


def _invariant_zeros(A, B, C, D) -> tuple[np.ndarray, int]:
    """Finite invariant zeros of ``(A, B, C, D)`` and the normal rank (SLICOT AB08ND)."""
    from slycot import ab08nd

    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    out = ab08nd(n, m, p, A, B, C, D)
    nu, rank, Af, Bf = out[0], out[1], out[8], out[9]
    if nu == 0:
        return np.zeros(0, complex), int(rank)
    import scipy.linalg

    z = scipy.linalg.eigvals(Af[:nu, :nu], Bf[:nu, :nu])
    return z[np.isfinite(z)], int(rank)


def check_hinf_assumptions(G: StateSpace, n_meas: int, n_con: int, tol: float = 1e-7) -> None:
    """Raise :class:`~jaxhinf.IllPosedError` unless the discrete H-infinity problem is regular.

    The standard assumptions (those of SLICOT SB10DD / SB10AD, [ZDG96] Sec. 14.1 / 17.1) for
    ``G = [A, [B1 B2]; [C1; C2], [[D11, D12], [D21, D22]]]``: (A1) ``(A, B2)`` stabilizable,
    ``(C2, A)`` detectable; (A2) ``D12`` full column rank, ``D21`` full row rank; (A3)/(A4)
    ``G12`` and ``G21`` have no invariant zeros on the unit circle (and full normal rank).
    Additionally the bilinear map used by :func:`hinf_controller` needs no pole at ``z = -1``
    and ``G12(-1)``/``G21(-1)`` of full rank (the ``D12``/``D21`` of the continuous problem).

    Parameters
    ----------
    G : discrete generalized plant ``[w; u] -> [z; y]``.
    n_meas : number of measurements (the last outputs ``y``).
    n_con : number of control inputs (the last inputs ``u``).
    tol : relative rank tolerance; also the distance from the unit circle below which a mode
        counts as not asymptotically stable.

    Examples
    --------
    >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> rb.check_hinf_assumptions(rb.four_block_generalized_plant(P), 1, 1)  # passes
    >>> bad = rb.four_block_generalized_plant(P, W=np.diag([1.0, 0.0]))  # no control penalty
    >>> try:
    ...     rb.check_hinf_assumptions(bad, 1, 1)
    ... except ValueError as err:
    ...     print(str(err)[:40])
    D12 (2 x 1) must have full column rank 1
    """
    A, B, C, D = mats(G)
    n = A.shape[0]
    nw, nz = B.shape[1] - n_con, C.shape[0] - n_meas
    if n_con < 1 or n_meas < 1 or nw < n_meas or nz < n_con:
        raise ShapeError(
            f"need 1 <= n_con <= outputs - n_meas and 1 <= n_meas <= inputs - n_con; got "
            f"n_con={n_con}, n_meas={n_meas} for a plant with {B.shape[1]} inputs and "
            f"{C.shape[0]} outputs"
        )
    B1, B2, C1, C2 = B[:, :nw], B[:, nw:], C[:nz], C[nz:]
    D12, D21 = D[:nz, nw:], D[nz:, :nw]
    if _rank(D12, tol) < n_con:
        raise IllPosedError(
            f"D12 ({nz} x {n_con}) must have full column rank {n_con} (rank {_rank(D12, tol)}): "
            "every control input must be penalized directly in z (the H-infinity problem is "
            "singular; SB10 would not return a meaningful controller)"
        )
    if _rank(D21, tol) < n_meas:
        raise IllPosedError(
            f"D21 ({n_meas} x {nw}) must have full row rank {n_meas} (rank {_rank(D21, tol)}): "
            "every measurement must be corrupted directly by w (singular H-infinity problem)"
        )
    lam = np.linalg.eigvals(A) if n else np.zeros(0)
    for mu in lam[np.abs(lam) >= 1 - tol]:
        if _rank(np.hstack([A - mu * np.eye(n), B2]), tol) < n:
            raise IllPosedError(
                f"(A, B2) is not stabilizable: the mode at z = {mu:.6g} (|z| = {abs(mu):.6g}) "
                "cannot be moved by the control input"
            )
        if _rank(np.vstack([A - mu * np.eye(n), C2]), tol) < n:
            raise IllPosedError(
                f"(C2, A) is not detectable: the mode at z = {mu:.6g} (|z| = {abs(mu):.6g}) "
                "is not seen by the measurement"
            )
    for name, (Bx, Cx, Dx, k) in {
        "G12 (from u to z)": (B2, C1, D12, n_con),
        "G21 (from w to y)": (B1, C2, D21, n_meas),
    }.items():
        zeros, rank = _invariant_zeros(A, Bx, Cx, Dx)
        if rank < k:
            raise IllPosedError(f"{name} has normal rank {rank} < {k}: the problem is singular")
        on = zeros[np.abs(np.abs(zeros) - 1) < 1e-6]
        if on.size:
            raise IllPosedError(
                f"{name} has invariant zeros on the unit circle ({on[:3]}): the H-infinity "
                "problem has no optimal solution with a stabilizing controller (assumption A3/A4)"
            )
    if n and np.min(np.abs(lam + 1)) < 1e-8:
        raise IllPosedError("the generalized plant has a pole at z = -1: the bilinear map fails")


def _d2c(A, B, C, D):
    """Bilinear map ``s = (z - 1)/(z + 1)``: ``G_c(s) = G_d((1 + s)/(1 - s))`` (norm preserved)."""
    n = A.shape[0]
    M = np.linalg.inv(np.eye(n) + A)
    return (A - np.eye(n)) @ M, np.sqrt(2) * M @ B, np.sqrt(2) * C @ M, D - C @ M @ B


def _c2d(A, B, C, D):
    """The inverse map ``z = (1 + s)/(1 - s)``."""
    n = A.shape[0]
    M = np.linalg.inv(np.eye(n) - A)
    return (np.eye(n) + A) @ M, np.sqrt(2) * M @ B, np.sqrt(2) * C @ M, D + C @ M @ B


def _run_sb10ad(A, B, C, D, n_con, n_meas, timeout):
    buf = io.BytesIO()
    np.savez(buf, A=A, B=B, C=C, D=D, ncon=n_con, nmeas=n_meas)
    try:
        proc = subprocess.run(
            # -P: the current directory is not put on the worker's sys.path, so a slycot.py
            # (or numpy.py) lying there is never imported and run
            [sys.executable, "-P", "-c", _WORKER], input=buf.getvalue(), capture_output=True,
            timeout=timeout, check=False,
        )  # fmt: skip
    except subprocess.TimeoutExpired as err:  # subprocess.run has killed the child
        raise SolverError(
            f"SLICOT SB10AD did not finish within {timeout} s (killed); the problem is probably "
            "ill-conditioned or near-singular: check the weights (D12, D21) and the plant"
        ) from err
    if proc.returncode != 0:
        raise SolverError(
            f"SLICOT SB10AD failed: {proc.stderr.decode(errors='replace').strip()[-500:]}"
        )
    out = np.load(io.BytesIO(proc.stdout))
    return (float(out["gamma"]), out["Ak"], out["Bk"], out["Ck"], out["Dk"], out["rcond"])


def hinf_controller(G, n_meas: int, n_con: int, *, timeout: float = 60.0):
    """Guarded discrete H-infinity synthesis: ``K`` minimizing ``||F_l(G, K)||_inf``.

    Checks :func:`check_hinf_assumptions`, maps ``G`` to continuous time by the bilinear map
    ``s = (z - 1)/(z + 1)`` (which maps the unit circle onto the imaginary axis, so norms,
    stability and the LFT are preserved), removes ``D22`` by loop shifting ([ZDG96] Sec. 17.2),
    runs SLICOT SB10AD (gamma iteration, as ``control.hinfsyn``; python-control 0.10.2 calls
    SB10AD for every system, ignoring its sample time) in a subprocess killed after
    ``timeout`` seconds, undoes the loop shift and maps the controller back.

    Parameters
    ----------
    G : discrete generalized plant ``[w; u] -> [z; y]``; ``u`` its last ``n_con`` inputs and
        ``y`` its last ``n_meas`` outputs; ``K`` maps ``y`` to ``u`` (``u = K y``, the
        convention of :func:`jaxhinf.lft`).
    timeout : seconds before the solver process is killed and :class:`SolverError` raised.

    Returns
    -------
    (K, gamma, rcond)

    Raises
    ------
    IllPosedError
        If an assumption fails (before any solver call).
    SolverError
        If SB10AD fails, times out, or returns a controller that does not stabilize ``G``.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> K, gam, _ = rb.hinf_controller(rb.four_block_generalized_plant(P), 1, 1)
    >>> bool(abs(gam - float(jh.hinf_norm(jh.lft(rb.four_block_generalized_plant(P), K)).gamma)) < 1e-3 * gam)
    True
    """
    G = check_system("G", G)
    if not (isinstance(timeout, int | float) and timeout > 0):
        raise InputError(f"timeout must be a number of seconds > 0, got {timeout!r}")
    if G.n_states == 0:
        raise InputError(
            "G has no states (a static plant with static weights): SLICOT SB10AD needs a dynamic "
            "generalized plant; give P_hat or the weights dynamics"
        )
    check_hinf_assumptions(G, n_meas, n_con)
    A, B, C, D = mats(G)
    Ac, Bc, Cc, Dc = _d2c(A, B, C, D)
    nz, nw = C.shape[0] - n_meas, B.shape[1] - n_con
    D22 = Dc[nz:, nw:].copy()
    Dc0 = Dc.copy()
    Dc0[nz:, nw:] = 0.0
    for name, M, k in (("D12", Dc0[:nz, nw:], n_con), ("D21", Dc0[nz:, :nw], n_meas)):
        if _rank(M) < k:  # G12(-1) / G21(-1) singular: the continuous problem is singular
            raise IllPosedError(f"the bilinear-mapped {name} is rank deficient (zero at z = -1)")
    gam, Ak, Bk, Ck, Dk, rcond = _run_sb10ad(Ac, Bc, Cc, Dc0, n_con, n_meas, timeout)
    # loop shift: the controller was designed for y0 = y - D22 u
    Mi = np.linalg.inv(np.eye(n_con) + Dk @ D22)
    Ak, Bk, Ck, Dk = (
        Ak - Bk @ D22 @ Mi @ Ck,
        Bk - Bk @ D22 @ Mi @ Dk,
        Mi @ Ck,
        Mi @ Dk,
    )
    if Ak.shape[0] and np.min(np.abs(np.linalg.eigvals(np.eye(Ak.shape[0]) - Ak))) < 1e-10:
        raise SolverError(
            "the controller has a pole at s = 1 (z = infinity): improper in discrete time"
        )
    Kd = ss(*_c2d(Ak, Bk, Ck, Dk), G.dt) if Ak.shape[0] else ss(Ak, Bk, Ck, Dk, G.dt)
    cl = lft(G, Kd)
    rho = spectral_radius(mats(cl)[0])
    if rho >= 1:
        raise SolverError(f"SB10AD returned a controller that does not stabilize G (rho={rho:.6g})")
    return Kd, gam, np.asarray(rcond)


def hinf_synthesis(P_hat, W=None, V=None, *, timeout: float = 60.0) -> SynthesisResult:
    """``C^NP = argmin_C ||W T(P^, C) V||_inf``, the nominal controller of Table I.

    Parameters
    ----------
    P_hat : (p, q) discrete-time model; W, V : ``(p + q) x (p + q)`` weights of (7) (``None``,
        a matrix or a stable system); a weight whose feedthrough leaves a control input
        unpenalized makes the problem singular and is rejected.
    timeout : seconds allowed to SB10AD (see :func:`hinf_controller`).

    Returns
    -------
    SynthesisResult
        ``gamma`` (SB10AD) and ``criterion`` (AB13DD on the closed loop of (8)) agree up to
        SB10AD's gamma-iteration tolerance.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> res = rb.hinf_synthesis(P)
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> bool(res.criterion.value < rb.criterion(P, C).value), res.criterion.stable
    (True, True)
    """
    P_hat = check_system("P_hat", P_hat)
    p, q = P_hat.shape
    G = four_block_generalized_plant(P_hat, W, V)
    K, gam, rcond = hinf_controller(G, p, q, timeout=timeout)
    J = criterion(P_hat, K, W, V)
    return SynthesisResult(K, gam, J, G, rcond)


# -- robust performance: skewed-mu bound and D-K iteration ---------------------------------


def _grid(model_set: DualYoula, C: StateSpace, n_grid: int, M=None) -> np.ndarray:
    from .._hinf import _frequency_grid

    systems = (model_set.P_hat, C) if M is None else (model_set.P_hat, C, M)
    poles = [np.linalg.eigvals(mats(s)[0]) for s in systems if s.n_states]
    poles = np.concatenate(poles) if poles else np.zeros(0, complex)
    return np.unique(np.clip(_frequency_grid(poles.astype(complex), True, n_grid), 0, np.pi))


def _beta_per_freq(Mf, p, q, gamma, d):
    """Per frequency, the smallest ``beta`` with ``||diag(gamma d, 1/beta) M diag(1/d, 1)|| <= 1``.

    ``d`` is a scalar or one D-scale per frequency; ``inf`` where even ``beta = inf`` fails
    (the robust-stability row ``T = [gamma M11, gamma d M12]`` has norm ``>= 1``). With the
    performance row ``B = [M21 / d, M22]``, ``||[T; B / beta]|| <= 1`` is
    ``B^H B / beta^2 <= I - T^H T``, so ``beta = sigma_max(B (I - T^H T)^{-1/2})`` in closed
    form (one Hermitian eigendecomposition and one norm per frequency, all frequencies at
    once; a bisection on ``beta`` took about a hundred SVD passes).
    """
    d = np.broadcast_to(np.asarray(d, np.float64), Mf.shape[:1])[:, None, None]
    T = np.concatenate([gamma * Mf[:, :q, :p], gamma * d * Mf[:, :q, p:]], axis=2)
    B = np.concatenate([Mf[:, q:, :p] / d, Mf[:, q:, p:]], axis=2)
    n = T.shape[2]
    A = np.eye(n) - np.conj(np.swapaxes(T, 1, 2)) @ T
    w, V = np.linalg.eigh(A)
    ok = w[:, 0] > 0
    # (I - T^H T)^{-1/2} on the frequencies where it exists
    root = np.where(ok[:, None], 1.0 / np.sqrt(np.where(ok[:, None], w, 1.0)), 0.0)
    L = (V * root[:, None, :]) @ np.conj(np.swapaxes(V, 1, 2))
    beta = np.linalg.svd(B @ L, compute_uv=False)[:, 0]
    return np.where(ok, beta, np.inf)


def _golden(f, a, b, n=30):
    """Vectorized golden-section minimization of ``f(x) -> (K,)`` over ``x`` in ``[a, b]``."""
    g = (np.sqrt(5) - 1) / 2
    for _ in range(n):
        c, e = b - g * (b - a), a + g * (b - a)
        left = f(c) < f(e)
        a, b = np.where(left, a, c), np.where(left, e, b)
    x = 0.5 * (a + b)
    return x, f(x)


def _best_static_d(Mf, p, q, gamma):
    """One frequency-independent ``d``: coarse scan then golden section in ``log d``."""

    def beta(x):  # x: scalar log d -> the grid bound max_k beta_k
        return float(np.max(_beta_per_freq(Mf, p, q, gamma, np.exp(x))))

    xs = np.linspace(-8.0, 8.0, 17)
    vals = np.array([beta(x) for x in xs])
    k = int(np.argmin(vals))
    x, v = _golden(
        lambda x: np.array([beta(float(x[0]))]),
        np.array([xs[max(k - 1, 0)]]),
        np.array([xs[min(k + 1, 16)]]),
    )
    if vals[k] <= v[0]:
        return float(np.exp(xs[k])), float(vals[k])
    return float(np.exp(x[0])), float(v[0])


def _mu_bound_grid(Mf, p, q, gamma):
    """Per-frequency skewed-mu upper bound (one scalar D-scale optimized at each frequency)."""
    K = Mf.shape[0]
    xs = np.linspace(-8.0, 8.0, 17)
    vals = np.stack([_beta_per_freq(Mf, p, q, gamma, np.exp(x)) for x in xs])  # (17, K)
    k = np.argmin(vals, axis=0)
    a, b = xs[np.maximum(k - 1, 0)], xs[np.minimum(k + 1, 16)]
    _, v = _golden(lambda x: _beta_per_freq(Mf, p, q, gamma, np.exp(x)), a, b)
    return float(np.max(np.minimum(v, vals[k, np.arange(K)])))


def worst_case_performance(
    model_set: DualYoula,
    C,
    gamma: float,
    *,
    n_samples: int = 40,
    n_grid: int = 200,
    seed: int = 0,
) -> RobustPerformance:
    """``J_WC(P, C) = sup_{||Delta|| <= gamma} J(P(Delta), C)`` of (26), bounded from both sides.

    The model set is the dual-Youla set (27) built with ``C^exp`` (``model_set``); ``C`` is any
    controller. The lower bound samples ``Delta`` on ``||Delta||_inf = gamma``
    (:func:`jaxhinf.robust.random_delta`, each ``P(Delta)`` by :meth:`DualYoula.plant`, each
    ``J`` by SLICOT). The upper bound closes ``C`` around :func:`uncertain_generalized_plant`,
    ``M = F_l(G, C) = [[M11, M12], [M21, M22]]``, and takes the skewed structured singular
    value of robust performance with ``Delta`` fixed to size ``gamma`` ([SP05] Sec. 8.10):
    ``J_WC <= beta`` if ``sigma_max(diag(gamma d, 1/beta) M diag(1/d, 1)) <= 1`` (full complex
    ``Delta`` and performance block: the D-scaled upper bound of mu), on the grid. For
    ``C = C^exp``, ``M11 = 0`` and the bound is (28)'s ``J(P^, C) + gamma`` or smaller.

    Parameters
    ----------
    model_set : :class:`DualYoula` (built with ``C^exp``).
    C : (q, p) controller to evaluate (it must stabilize ``P^``).
    gamma : uncertainty size ``||Delta_u||_inf <= gamma``.
    n_samples : number of boundary samples of ``Delta``.
    n_grid : size of the frequency grid of the mu bound (refined around the poles).
    seed : seed of the ``Delta`` samples.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> r = rb.worst_case_performance(rb.dual_youla(P, C), C, 0.1, n_samples=4, n_grid=40)
    >>> bool(r.sampled <= r.mu_bound + 1e-6 <= r.nominal + 0.1 + 1e-6)
    True
    """
    if not isinstance(model_set, DualYoula):
        raise InputTypeError(f"model_set must be a DualYoula, got {type(model_set).__name__}")
    C = check_system("C", C, model_set.dt)
    p, q = model_set.shape
    if C.shape != (q, p):
        raise ShapeError(f"C must have shape {(q, p)}, got {C.shape}")
    if not (isinstance(gamma, int | float | np.floating) and gamma >= 0):
        raise InputError(f"gamma must be a float >= 0, got {gamma!r}")
    nominal = criterion(model_set.P_hat, C, model_set.W, model_set.V)
    if not nominal.stable:
        raise UnstableSystemError("C does not stabilize the nominal model P_hat")
    values, stable = [], []
    for dlt in random_delta(float(gamma), p, q, model_set.dt, n_samples, seed):
        Pd = model_set.plant(dlt)
        ok = internally_stable(Pd, C)
        stable.append(ok)
        values.append(criterion(Pd, C, model_set.W, model_set.V).value if ok else np.inf)
    M = lft(uncertain_generalized_plant(model_set), C)
    w = _grid(model_set, C, n_grid, M)
    Mf = _fr(M, np.exp(1j * w))
    rs = float(gamma * np.max(np.linalg.svd(Mf[:, :q, :p], compute_uv=False)[:, 0]))
    mu = _mu_bound_grid(Mf, p, q, float(gamma)) if rs < 1 else np.inf
    static = _best_static_d(Mf, p, q, float(gamma))[1] if rs < 1 else np.inf
    return RobustPerformance(
        nominal=float(nominal.value),
        gamma=float(gamma),
        sampled=float(np.max(values)) if values else float("nan"),
        mu_bound=float(mu),
        static_bound=float(static),
        robust_stability=rs,
        stable_samples=float(np.mean(stable)) if stable else float("nan"),
    )


def robust_synthesis(
    model_set: DualYoula,
    gamma: float,
    *,
    n_iter: int = 4,
    n_grid: int = 200,
    n_samples: int = 40,
    timeout: float = 60.0,
    seed: int = 0,
) -> RobustSynthesisResult:
    """A robust controller ``C^RP`` for the dual-Youla set: D-K iteration with static D-scales.

    Minimizes (an upper bound of) ``J_WC(P, C)`` (26) over the model set ``{P(Delta) :
    ||Delta_u||_inf <= gamma}`` (27). With ``G`` of :func:`uncertain_generalized_plant` and
    ``M = F_l(G, C)``, ``J_WC(P, C) <= beta`` whenever
    ``||diag(gamma d, 1/beta) M diag(1/d, 1)||_inf <= 1`` for some ``d > 0`` (the skewed-mu
    upper bound with a scalar, frequency-independent D-scale; full-block ``Delta``).

    K-step: for fixed ``(d, beta)``, the H-infinity-optimal ``C`` of the scaled plant
    (:func:`hinf_controller`); D-step: for fixed ``C``, the ``(d, beta)`` with the smallest
    ``beta`` on the frequency grid (golden-section search in ``log d``, bisection in
    ``beta``). Starts from ``d = 1`` and ``beta = J(P^, C^exp) + gamma`` (28). Each step can
    only lower the grid bound; the iteration keeps the best controller. It is a local method
    (the joint problem is not convex) and a static ``D`` is more conservative than the
    frequency-dependent scales of a full D-K iteration (the paper's skewed-mu synthesis).

    Parameters
    ----------
    model_set : :class:`DualYoula` from :func:`dual_youla` (built with ``C^exp``).
    gamma : uncertainty size (e.g. ``||Delta_o||_inf``).
    n_iter : D-K iterations. n_grid : frequency-grid size of the D-step and the bounds.
    n_samples : ``Delta`` samples of the reported :class:`RobustPerformance`.
    timeout : seconds per SB10AD call.
    seed : seed of the ``Delta`` samples.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    >>> dy = rb.dual_youla(P, C)
    >>> res = rb.robust_synthesis(dy, 0.2, n_iter=1, n_grid=40, n_samples=4)
    >>> bool(res.performance.static_bound <= dy.bound(0.2) + 1e-6)
    True
    """
    if not isinstance(model_set, DualYoula):
        raise InputTypeError(f"model_set must be a DualYoula, got {type(model_set).__name__}")
    if not (isinstance(gamma, int | float | np.floating) and gamma > 0):
        raise InputError(f"gamma must be a float > 0, got {gamma!r}")
    if not (isinstance(n_iter, int) and n_iter >= 1):
        raise InputError(f"n_iter must be an integer >= 1, got {n_iter!r}")
    p, q = model_set.shape
    m = p + q
    gamma = float(gamma)
    G = uncertain_generalized_plant(model_set)
    A, B, Cg, D = mats(G)
    best_C = model_set.C
    w = _grid(model_set, best_C, n_grid)
    z = np.exp(1j * w)
    d, best = _best_static_d(_fr(lft(G, best_C), z), p, q, gamma)
    beta = best
    history = []
    for it in range(n_iter):
        if not np.isfinite(beta):
            beta = float(model_set.nominal.value) + gamma
        So = np.diag(np.concatenate([np.full(q, gamma * d), np.full(m, 1.0 / beta), np.ones(p)]))
        Si = np.diag(np.concatenate([np.full(p, 1.0 / d), np.ones(m + q)]))
        Gs = ss(A, B @ Si, So @ Cg, So @ D @ Si, G.dt)
        try:
            K, g, _ = hinf_controller(Gs, p, q, timeout=timeout)
        except SolverError as err:
            history.append((it, float("nan"), f"K-step failed: {err}"))
            break
        Mf = _fr(lft(G, K), z)
        d_new, b_new = _best_static_d(Mf, p, q, gamma)
        history.append((it, float(g), float(b_new)))
        if b_new < best:
            best, best_C = b_new, K
        d, beta = d_new, b_new
    perf = worst_case_performance(
        model_set, best_C, gamma, n_samples=n_samples, n_grid=n_grid, seed=seed
    )
    return RobustSynthesisResult(best_C, perf, float(d), history)
