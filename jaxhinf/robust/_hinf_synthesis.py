"""H-infinity and robust controller synthesis for [O14] Table I ([O14] Sec. VI-A).

* :func:`hinf_synthesis`: ``C^NP = argmin_C ||W T(P^, C) V||_inf``, the weighted four-block
  problem [O14 (7)-(8)] for the nominal model, by SLICOT SB10AD (the routine ``control.hinfsyn``
  wraps), after a bilinear map of the discrete problem to continuous time and back.
* :func:`robust_synthesis`: a controller ``C^RP`` that reduces the worst-case criterion
  ``J_WC`` [O14 (26)] over the dual-Youla set [O14 (27)] with ``||Delta_u||_inf <= gamma``, by a D-K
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
    SolverError,
)
from .._hinf import hinf_norm
from .._result import result
from .._system._interconnect import lft
from .._system._statespace import StateSpace, SystemLike
from ._four_block import CriterionResult, criterion
from ._generalized_plants import four_block_generalized_plant
from ._hinf_assumptions import check_hinf_assumptions, matrix_rank
from ._util import WeightLike, check_system, mats, spectral_radius, ss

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
    controller : StateSpace, shape (q, p)
        ``C^NP``, discrete, in the loop of [O14 (8)] (``u = C (r2 - y) + r1``).
    gamma : float
        The H-infinity level the controller was built for, ``(1 + margin) gamma_optimal``, a
        bound on ``||W T(P^, C) V||_inf``.
    criterion : CriterionResult
        ``J(P^, C^NP)`` by SLICOT AB13DD, the independent check of ``gamma``.
    generalized_plant : StateSpace
        The plant of :func:`four_block_generalized_plant`.
    rcond : numpy.ndarray, shape (4,)
        SB10AD's reciprocal condition estimates (control and measurement transformations,
        X- and Y-Riccati equations).
    gamma_optimal : float
        SB10AD's estimate of the optimal level (its gamma iteration).

    See Also
    --------
    hinf_synthesis : which returns it.
    hinf_controller : the guarded synthesis for any generalized plant.
    check_hinf_assumptions : what is checked before SB10AD runs.
    RobustSynthesisResult : the robust counterpart, ``C^RP``.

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
    G: SystemLike,
    n_meas: int,
    n_con: int,
    *,
    margin: float = DEFAULT_MARGIN,
    timeout: float = 60.0,
) -> tuple[StateSpace, float, np.ndarray]:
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
    G : StateSpace
        Discrete generalized plant ``[w; u] -> [z; y]``; ``u`` its last ``n_con`` inputs and
        ``y`` its last ``n_meas`` outputs; ``K`` maps ``y`` to ``u`` (``u = K y``, the
        convention of :func:`jaxhinf.lft`).
    n_meas : int
        Number of measurements ``y`` (the last outputs of ``G``).
    n_con : int
        Number of control inputs ``u`` (the last inputs of ``G``).
    margin : float, optional
        Relative distance above ``gamma_opt`` of the level the controller is built for,
        ``0 <= margin < 1``; ``0`` returns SB10AD's near-optimal controller as it is
        (checked, so an ill-conditioned one raises instead of being returned). Default 1e-3
        (controllers at ``1.001 gamma_opt``).
    timeout : float, optional
        Seconds before the solver process is killed and :class:`~jaxhinf.SolverError` raised.
        Default 60.

    Returns
    -------
    K : StateSpace
        The discrete controller ``(n_con, n_meas)``, ``u = K y``, with ``G``'s sample time;
        ``F_l(G, K)`` is stable.
    gamma : float
        ``(1 + margin) gamma_opt``, a bound on ``||F_l(G, K)||_inf`` (checked by SLICOT
        AB13DD); ``gamma_opt`` is SB10AD's estimate of the optimal level (``gamma_optimal``
        of :class:`SynthesisResult`).
    rcond : numpy.ndarray, shape (4,)
        SB10AD's reciprocal condition estimates: control and measurement transformations, X-
        and Y-Riccati equations.

    Raises
    ------
    IllPosedError
        If an assumption fails (before any solver call).
    SolverError
        If SB10AD fails, times out, or returns a controller that does not stabilize ``G`` or
        does not reach ``gamma``.

    See Also
    --------
    hinf_synthesis : the four-block problem of a model, with this synthesis.
    check_hinf_assumptions : the checks run first.
    four_block_generalized_plant : a ``G`` for the criterion [O14 (7)].
    jaxhinf.lft : ``F_l(G, K)``, the closed loop.

    Examples
    --------
    >>> import jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> G = rb.four_block_generalized_plant(P)
    >>> K, gam, _ = rb.hinf_controller(G, 1, 1)
    >>> bool(abs(gam - float(jh.hinf_norm(jh.lft(G, K)).gamma)) < 1e-3 * gam)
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
        if matrix_rank(M) < k:  # G12(-1) / G21(-1) singular: the continuous problem is singular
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
    P_hat: SystemLike,
    W: WeightLike = None,
    V: WeightLike = None,
    *,
    margin: float = DEFAULT_MARGIN,
    timeout: float = 60.0,
) -> SynthesisResult:
    """``C^NP = argmin_C ||W T(P^, C) V||_inf``, the nominal controller of [O14] Table I.

    The H-infinity-optimal controller for the model alone, ``C^NP`` of [O14] Sec. VI-A [1]_:
    the best ``J(P^, C)`` [O14 (7)], with no regard for the model error (in [O14] Table I its
    worst case over the model set is unbounded).

    Parameters
    ----------
    P_hat : StateSpace, shape (p, q)
        Discrete-time model.
    W, V : StateSpace or array_like, optional
        ``(p + q) x (p + q)`` weights of [O14 (7)] (``None``, the default: identity; a matrix
        or a stable system); a weight whose feedthrough leaves a control input unpenalized
        makes the problem singular and is rejected.
    margin : float, optional
        The controller is SB10AD's central one at ``(1 + margin)`` times the optimal level
        (see :func:`hinf_controller` for why not at the optimum itself). Default 1e-3.
    timeout : float, optional
        Seconds allowed to SB10AD (see :func:`hinf_controller`). Default 60.

    Returns
    -------
    result : SynthesisResult
        The controller ``C^NP`` with ``gamma_optimal <= criterion.value <= gamma =
        (1 + margin) gamma_optimal`` (to SB10AD's and AB13DD's tolerances; ``criterion`` is
        AB13DD on the closed loop of [O14 (8)]).

    See Also
    --------
    SynthesisResult : the fields returned.
    hinf_controller : the guarded synthesis it runs.
    four_block_generalized_plant : the generalized plant it solves.
    robust_synthesis : ``C^RP``, for the model set instead of the model.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (7)-(8), Sec. VI-A, Table I.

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
