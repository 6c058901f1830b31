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

import numpy as np

from .._errors import (
    IllPosedError,
    InputError,
    InputTypeError,
    ShapeError,
    SolverError,
)
from .._hinf import hinf_norm
from .._result import result
from .._system._interconnect import lft
from .._system._statespace import StateSpace
from ._dual_youla import DualYoula
from ._four_block import CriterionResult, criterion
from ._util import check_system, check_weight, connect, mats, spectral_radius, ss, swap

#: the default ``margin`` of :func:`hinf_controller`: controllers at ``1.001 gamma_opt``
DEFAULT_MARGIN = 1e-3

# The worker imports only numpy and slycot (python-control costs 2 s to import, and the
# parent's JAX threads must not be forked): matrices in on stdin, the controller out on stdout.
_WORKER = r"""
import io, sys
import numpy as np
from slycot import sb10ad
d = np.load(io.BytesIO(sys.stdin.buffer.read()))
A, B, C, D = d["A"], d["B"], d["C"], d["D"]
dims = (A.shape[0], B.shape[1], C.shape[0], int(d["ncon"]), int(d["nmeas"]))
try:
    out = sb10ad(*dims, 1e100, A, B, C, D)  # job 3: bisection, then scanning, to gamma_opt
    gamma_opt = out[0]
    if float(d["margin"]) > 0:  # job 4: the central controller at the level asked, no search
        out = sb10ad(*dims, gamma_opt * (1 + float(d["margin"])), A, B, C, D, job=4)
except Exception as err:
    sys.stderr.write(f"{type(err).__name__}: {err}")
    sys.exit(3)
buf = io.BytesIO()
np.savez(buf, gamma=out[0], gamma_opt=gamma_opt, Ak=out[1], Bk=out[2], Ck=out[3], Dk=out[4],
         rcond=out[9])
sys.stdout.buffer.write(buf.getvalue())
"""


@result
class SynthesisResult:
    """An H-infinity-optimal controller of the weighted four-block problem.

    Attributes
    ----------
    controller : ``C^NP`` (q, p), discrete, in the loop of (8) (``u = C (r2 - y) + r1``).
    gamma : the H-infinity level the controller was built for, ``(1 + margin) gamma_optimal``,
        a bound on ``||W T(P^, C) V||_inf``.
    criterion : ``J(P^, C^NP)`` by SLICOT AB13DD, the independent check of ``gamma``.
    generalized_plant : the plant of :func:`four_block_generalized_plant`.
    rcond : SB10AD's reciprocal condition estimates (control and measurement transformations,
        X- and Y-Riccati equations).
    gamma_optimal : SB10AD's estimate of the optimal level (its gamma iteration).

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> res = rb.hinf_synthesis(P)  # SB10AD on the four-block problem, guarded
    >>> res.controller.n_inputs, res.criterion.stable, bool(res.gamma >= res.criterion.value - 1e-6)
    (1, True, True)
    """

    _summary = ("gamma", "gamma_optimal", "controller")

    controller: StateSpace
    gamma: float
    criterion: CriterionResult
    generalized_plant: StateSpace
    rcond: np.ndarray
    gamma_optimal: float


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


def _run_sb10ad(A, B, C, D, n_con, n_meas, timeout, margin=0.0):
    buf = io.BytesIO()
    np.savez(buf, A=A, B=B, C=C, D=D, ncon=n_con, nmeas=n_meas, margin=margin)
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
    gammas = (float(out["gamma"]), float(out["gamma_opt"]))
    return (*gammas, out["Ak"], out["Bk"], out["Ck"], out["Dk"], out["rcond"])


def hinf_controller(
    G, n_meas: int, n_con: int, *, margin: float = DEFAULT_MARGIN, timeout: float = 60.0
):
    """Guarded discrete H-infinity synthesis: ``K`` with ``||F_l(G, K)||_inf`` within a factor
    ``1 + margin`` of the optimum.

    Checks :func:`check_hinf_assumptions`, maps ``G`` to continuous time by the bilinear map
    ``s = (z - 1)/(z + 1)`` (which maps the unit circle onto the imaginary axis, so norms,
    stability and the LFT are preserved), removes ``D22`` by loop shifting ([ZDG96] Sec. 17.2),
    runs SLICOT SB10AD (gamma iteration, as ``control.hinfsyn``; python-control 0.10.2 calls
    SB10AD for every system, ignoring its sample time) in a subprocess killed after
    ``timeout`` seconds, undoes the loop shift and maps the controller back.

    Why a margin: SB10AD's gamma iteration stops within its tolerance (about ``1e-8``
    relative) of the optimal level ``gamma_opt``, where the central controller is
    ill-conditioned (its formulas invert ``I - gamma^-2 Y X``, which becomes singular as
    ``gamma`` decreases to ``gamma_opt``: [ZDG96] Ch. 16). On the AVIS four-block problem a
    ``1e-12`` change of the plant's figures moved SB10AD's own controller from
    ``||F_l(G, K)|| = 2.012`` to ``22.78`` (stable, far from optimal) and changed which sampled
    plants it destabilizes. With
    ``margin > 0`` SB10AD is called a second time (JOB = 4, no search) for the central
    controller at ``gamma = (1 + margin) gamma_opt``, a smooth function of the plant; the
    same perturbations then moved the controller's frequency response by at most ``3e-6``
    relative.

    Every controller is checked: ``F_l(G, K)`` must be stable and its H-infinity norm (SLICOT
    AB13DD) at most ``gamma`` (to ``1e-6``), else :class:`~jaxhinf.SolverError`.

    Parameters
    ----------
    G : discrete generalized plant ``[w; u] -> [z; y]``; ``u`` its last ``n_con`` inputs and
        ``y`` its last ``n_meas`` outputs; ``K`` maps ``y`` to ``u`` (``u = K y``, the
        convention of :func:`jaxhinf.lft`).
    margin : relative distance above ``gamma_opt`` of the level the controller is built for,
        ``0 <= margin < 1``; ``0`` returns SB10AD's near-optimal controller as it is
        (checked, so an ill-conditioned one raises instead of being returned).
    timeout : seconds before the solver process is killed and :class:`~jaxhinf.SolverError` raised.

    Returns
    -------
    (K, gamma, rcond)
        ``gamma = (1 + margin) gamma_opt`` bounds ``||F_l(G, K)||_inf``; ``gamma_opt`` is
        SB10AD's estimate of the optimal level (``gamma_optimal`` of
        :class:`SynthesisResult`).

    Raises
    ------
    IllPosedError
        If an assumption fails (before any solver call).
    SolverError
        If SB10AD fails, times out, or returns a controller that does not stabilize ``G`` or
        does not reach ``gamma``.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> K, gam, _ = rb.hinf_controller(rb.four_block_generalized_plant(P), 1, 1)
    >>> bool(abs(gam - float(jh.hinf_norm(jh.lft(rb.four_block_generalized_plant(P), K)).gamma)) < 1e-3 * gam)
    True
    """
    K, gamma, _, rcond = _hinf_controller(G, n_meas, n_con, margin=margin, timeout=timeout)
    return K, gamma, rcond


def _hinf_controller(G, n_meas, n_con, *, margin, timeout):
    """:func:`hinf_controller`, also returning SB10AD's ``gamma_opt``."""
    G = check_system("G", G)
    if isinstance(margin, bool) or not isinstance(margin, int | float) or not 0 <= margin < 1:
        raise InputError(f"margin must be a number in [0, 1), got {margin!r}")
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
    gam, gam_opt, Ak, Bk, Ck, Dk, rcond = _run_sb10ad(
        Ac, Bc, Cc, Dc0, n_con, n_meas, timeout, float(margin)
    )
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
    achieved = float(hinf_norm(cl, method="slicot").gamma)
    if not achieved <= gam * (1 + 1e-6):
        raise SolverError(
            f"SB10AD's controller gives ||F_l(G, K)||_inf = {achieved:.6g} (SLICOT AB13DD), above "
            f"its level gamma = {gam:.6g}: numerically unreliable so close to the optimum "
            f"(margin={margin!r}); use a larger margin"
        )
    return Kd, gam, gam_opt, np.asarray(rcond)


def hinf_synthesis(
    P_hat, W=None, V=None, *, margin: float = DEFAULT_MARGIN, timeout: float = 60.0
) -> SynthesisResult:
    """``C^NP = argmin_C ||W T(P^, C) V||_inf``, the nominal controller of Table I.

    Parameters
    ----------
    P_hat : (p, q) discrete-time model; W, V : ``(p + q) x (p + q)`` weights of (7) (``None``,
        a matrix or a stable system); a weight whose feedthrough leaves a control input
        unpenalized makes the problem singular and is rejected.
    margin : the controller is SB10AD's central one at ``(1 + margin)`` times the optimal
        level (see :func:`hinf_controller` for why not at the optimum itself).
    timeout : seconds allowed to SB10AD (see :func:`hinf_controller`).

    Returns
    -------
    SynthesisResult
        ``gamma_optimal <= criterion.value <= gamma = (1 + margin) gamma_optimal`` (to SB10AD's
        and AB13DD's tolerances; ``criterion`` is AB13DD on the closed loop of (8)).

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
    K, gam, gam_opt, rcond = _hinf_controller(G, p, q, margin=margin, timeout=timeout)
    J = criterion(P_hat, K, W, V)
    return SynthesisResult(K, gam, J, G, rcond, gam_opt)
