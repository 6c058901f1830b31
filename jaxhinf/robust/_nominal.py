"""Control-relevant identification of the nominal model ``P^`` (25) of Oomen et al. 2014.

``P^ = argmin ||W (T(P_o, C) - T(P^, C)) V||_inf`` over models of a given order, approximated on
a frequency grid from the frequency response of the true plant (or of measured FRF data).

Method (three steps, each documented in :func:`control_relevant_fit`):

1. a common-denominator Sanathanan-Koerner fit [SK63] of ``P^ = B(z) / a(z)`` to the plant FRF
   (iterated in the partial-fraction basis of vector fitting [GS99, HD06]),
   with the control-relevant weighting of the linearized criterion: to first order
   ``T(P_o, C) - T(P^, C) = [S_o; -C S_o] (P_o - P^) S_i [C, I]`` (``S_o = (I + P C)^{-1}``,
   ``S_i = (I + C P)^{-1}``), the frequency-weighted error of Schrama's control-relevant
   identification [Sch92] and of the coprime-factor fit of [OB12, Secs. 3.4-3.5];
2. a state-space realization reduced to the requested order by balanced truncation (SLICOT
   AB09AD), unstable denominator roots having been reflected into the unit disc;
3. refinement of the exact (nonlinear) weighted error ``W (T_o - T(P^, C)) V`` on the grid by
   nonlinear least squares (``scipy.optimize.least_squares``) on a modal state-space
   parametrization that is stable by construction, followed by Lawson-type reweighting
   [Law61] of the frequencies toward the max-norm of (25).

References
----------
[SK63] C. K. Sanathanan, J. Koerner, "Transfer function synthesis as a ratio of two complex
    polynomials", IEEE Trans. Autom. Control 8(1):56-58, 1963.
[Sch92] R. J. P. Schrama, "Accurate identification for control: the necessity of an iterative
    scheme", IEEE Trans. Autom. Control 37(7):991-994, 1992.
[OB12] T. Oomen, O. Bosgra, "System identification for achieving robust performance",
    Automatica 48(9):1975-1987, 2012.
[GS99] B. Gustavsen, A. Semlyen, "Rational approximation of frequency domain responses by
    vector fitting", IEEE Trans. Power Delivery 14(3):1052-1061, 1999.
[Gus06] B. Gustavsen, "Improving the pole relocating properties of vector fitting", IEEE
    Trans. Power Delivery 21(3):1587-1592, 2006 (the relaxed normalization).
[HD06] W. Hendrickx, T. Dhaene, "A discussion of 'Rational approximation of frequency domain
    responses by vector fitting'", IEEE Trans. Power Systems 21(1):441-443, 2006 (vector
    fitting is the Sanathanan-Koerner iteration in a partial-fraction basis).
[Law61] C. L. Lawson, "Contributions to the theory of linear least maximum approximation",
    PhD thesis, UCLA, 1961 (iteratively reweighted least squares toward the max-norm).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg

from .._errors import InputError, NonFiniteError, ShapeError, SolverError, UnstableSystemError
from .._hinf import frequency_grid
from .._result import result
from .._system._statespace import StateSpace
from ._four_block import CriterionResult, criterion
from ._util import check_system, check_weight, freqresp_at, mats, ss


@result(static=("order", "status"))
class NominalFit:
    """The control-relevant nominal model of (25) and what the fit achieved.

    Attributes
    ----------
    P_hat : the stable discrete-time model of order ``order`` (or lower where the balanced
        truncation found fewer nonzero Hankel singular values).
    order : the state dimension of ``P_hat``.
    frequencies : the grid (rad/sample) the criterion was fitted and evaluated on.
    weighted_error : ``max_k sigma_max(W (T(P_o, C) - T(P^, C)) V)`` on the grid, the
        grid value of the control-relevant criterion (25) (a lower bound of the norm).
    weighted_error_initial : the same for the model after steps 1-2 (before refinement).
    error_per_frequency : ``sigma_max`` of the weighted error at every grid frequency.
    criterion : ``J(P^, C)`` of (7) by SLICOT (:func:`jaxhinf.robust.criterion`).
    criterion_data : ``max_k sigma_max(W T(P_o, C) V)``, the grid value of ``J(P_o, C)``.
    n_reflected : denominator roots reflected into the unit disc during step 1.
    n_clamped : denominator roots moved radially inside ``|z| = RADIUS_MAX`` (``1 - 1e-8``).
    sk_iterations : Sanathanan-Koerner iterations run.
    sk_converged : whether the denominator's relative change fell below ``tol`` (else the
        iterate with the smallest linearized weighted error is used, which is usual: SK has
        no convergence guarantee for a model of lower order than the data).
    status : ``"ok"``, or ``"; "``-separated reasons why a step was rejected, the refinement
        was skipped or stopped, or the result is doubtful.

    Examples
    --------
    >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[1.2, -0.5], [1.0, 0.0]], [[1.0], [0.0]], [[0.3, 0.2]], [[0.0]])
    >>> C = jh.StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[0.5]])
    >>> fit = rb.control_relevant_fit(P, C, order=2, n_grid=100)  # (25)
    >>> fit.order, fit.P_hat.n_states, bool(fit.weighted_error < 1e-8), fit.status
    (2, 2, True, 'ok')
    """

    _summary = ("order", "weighted_error", "criterion_data", "status")

    P_hat: StateSpace
    order: int
    frequencies: np.ndarray
    weighted_error: float
    weighted_error_initial: float
    error_per_frequency: np.ndarray
    criterion: CriterionResult
    criterion_data: float
    n_reflected: int
    n_clamped: int
    sk_iterations: int
    sk_converged: bool
    status: str


def _four_block_frf(P: np.ndarray, Cf: np.ndarray) -> np.ndarray:
    """``T = [P; I] (I + C P)^{-1} [C, I]`` at every frequency, ``(K, p + q, p + q)``."""
    K, _, q = P.shape
    Si = np.linalg.inv(np.eye(q) + Cf @ P)
    left = np.concatenate([P, np.broadcast_to(np.eye(q), (K, q, q))], axis=1) @ Si
    right = np.concatenate([Cf, np.broadcast_to(np.eye(q), (K, q, q))], axis=2)
    return left @ right


def _default_grid(P_o: StateSpace, C: StateSpace, n_grid: int) -> np.ndarray:
    poles = np.concatenate([np.linalg.eigvals(mats(s)[0]) for s in (P_o, C) if s.n_states] or [[]])
    w = np.sort(np.clip(frequency_grid(np.asarray(poles, complex), True, n_grid), 1e-6, np.pi))
    # merge points closer than 1e-9 rad/sample: nearly repeated poles (identical isolator
    # modules) would otherwise give a grid point twice or once, and so a different
    # least-squares weighting, depending on the last bit of their computed eigenvalues
    return w[np.concatenate([[True], np.diff(w) > 1e-9])]


#: Poles of the Sanathanan-Koerner iterates are kept in ``|z| <= RADIUS_MAX``: a pole on (or,
#: to rounding, on) the unit circle would make a basis function ``1 / (z - p)`` unbounded on the
#: grid. ``1 - 1e-8`` is below the damping of any plant these fits are for (the AVIS model's
#: lightest pole has radius ``1 - 9.3e-5``) and keeps ``|z - p| >= 1e-8`` on the unit circle.
RADIUS_MAX = 1.0 - 1e-8


class _SKFit(NamedTuple):
    """``N(z) = D + sum_i phi_i(z) R_i`` with the real pole basis ``phi = (zI - A)^-1 b``."""

    A: np.ndarray  # (n, n) real block diagonal: the poles
    b: np.ndarray  # (n,)
    R: np.ndarray  # (n, p, q) coefficients
    D: np.ndarray  # (p, q)
    error: float  # sum_k ||L_k (P_k - N_k) R_k||_F^2, the linearized weighted error
    n_reflected: int
    n_clamped: int
    iterations: int
    converged: bool
    status: str


def _pole_basis(poles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Real ``(A, b)``: ``(zI - A)^{-1} b`` spans ``1 / (z - p)`` for the (conjugate-closed) poles.

    A real pole ``p`` is the block ``[p]`` with ``b = 1``; a pair ``p, conj(p)`` the block
    ``[[Re p, Im p], [-Im p, Re p]]`` with ``b = [2, 0]`` (the real and imaginary parts of
    ``2 / (z - p)``), so every coefficient of the fit is real.
    """
    blocks, bs = [], []
    for p in poles[poles.imag == 0].real:
        blocks.append(np.array([[p]]))
        bs.append([1.0])
    for p in poles[poles.imag > 0]:
        blocks.append(np.array([[p.real, p.imag], [-p.imag, p.real]]))
        bs.append([2.0, 0.0])
    if not blocks:
        return np.zeros((0, 0)), np.zeros(0)
    return scipy.linalg.block_diag(*blocks), np.concatenate(bs)


def _basis(A: np.ndarray, b: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``phi(z_k) = (z_k I - A)^{-1} b`` at every grid point, ``(K, n)``."""
    n = A.shape[0]
    if n == 0:
        return np.zeros((z.size, 0), complex)
    rhs = np.broadcast_to(b.astype(complex), (z.size, n))[..., None]
    return np.linalg.solve(z[:, None, None] * np.eye(n) - A, rhs)[..., 0]


def _inside(poles: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Reflect poles outside the unit disc to ``1 / conj(p)``, clamp radii to ``RADIUS_MAX``.

    Reflection keeps ``|a(e^{jw})|`` up to a constant, so it leaves the next iteration's weights
    unchanged; the clamp moves a pole at most ``1e-8`` radially. Conjugate pairs stay exact.
    """
    r = np.abs(poles)
    out = r > 1.0
    poles = np.where(out, 1.0 / np.conj(np.where(out, poles, 1.0)), poles)
    r = np.abs(poles)
    clamp = r > RADIUS_MAX
    poles = np.where(clamp, poles * (RADIUS_MAX / np.where(clamp, r, 1.0)), poles)
    return poles, int(np.sum(out)), int(np.sum(clamp))


def _start_poles(w: np.ndarray, n: int) -> np.ndarray:
    """Lightly damped pairs at log-spaced angles across the grid (one real pole if n is odd)."""
    beta = np.geomspace(max(np.min(w), 1e-6), np.max(w), max(n // 2, 1))[: n // 2]
    pairs = np.exp(-beta / 100) * np.exp(1j * beta)
    real = [np.exp(-np.sqrt(max(np.min(w), 1e-6) * np.max(w)))] * (n % 2)
    return np.concatenate([np.asarray(real, complex), pairs, np.conj(pairs)])


def _real_lstsq(M: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, float]:
    """Column-scaled real least squares of the complex system ``M x = rhs`` (``x`` real)."""
    Mr = np.concatenate([M.real, M.imag])
    br = np.concatenate([rhs.real, rhs.imag])
    scale = np.linalg.norm(Mr, axis=0)
    scale[~(scale > 0)] = 1.0
    x = scipy.linalg.lstsq(Mr / scale, br, lapack_driver="gelsy", check_finite=False)[0] / scale
    return x, float(np.sum((Mr @ x - br) ** 2))


def _denominator_step(Phi, GP, num_cols, rhs):
    """``c`` of the next denominator ``a / a_prev = 1 + c^T phi``, relaxed as in [Gus06].

    The relaxed iteration fits ``sigma = d0 + c^T phi`` with ``d0`` free and the normalization
    ``Re sum_k sigma_k = K`` (one more row) instead of ``d0 = 1``, which converges faster and
    to a better fit; ``c / d0`` is the monic step. Where the solution has ``|d0| < 1e-8`` the
    normalization is degenerate and the plain step (``d0 = 1``) is used.
    """
    K, n = Phi.shape
    Phi1 = np.concatenate([np.ones((K, 1)), Phi], axis=1)
    cols = (Phi1[:, :, None] * GP[:, None, :]).transpose(0, 2, 1).reshape(rhs.size, n + 1)
    row = np.zeros((1, cols.shape[1] + num_cols.shape[1]))
    row[0, : n + 1] = np.sum(Phi1, axis=0).real
    wgt = np.linalg.norm(GP) / K  # the row weighs like one frequency's data
    M = np.concatenate([np.concatenate([cols, num_cols], axis=1), wgt * row])
    theta, _ = _real_lstsq(M, np.concatenate([np.zeros(rhs.size), [wgt * K]]))
    if abs(theta[0]) >= 1e-8:
        return theta[1 : n + 1] / theta[0]
    theta, _ = _real_lstsq(np.concatenate([cols[:, 1:], num_cols], axis=1), rhs)
    return theta[:n]


def _sk_fit(P, z, L, R, n, n_iter, tol) -> _SKFit:
    """Common-denominator Sanathanan-Koerner fit [SK63] of ``P ~ N(z) / a(z)`` in pole form.

    Iteration ``j`` minimizes ``sum_k ||L_k (a_k P_k - N_k) R_k||_F^2 / |a_prev,k|^2`` over the
    denominator ``a`` (monic, degree ``n``) and the numerator. In the basis ``1 / (z - p_i)``
    at the poles ``p_i`` of ``a_prev`` (the barycentric form of SK, which is vector fitting
    [GS99], [HD06]), ``a / a_prev = 1 + sum_i c_i phi_i(z)`` and ``N / a_prev`` are linear in
    the real unknowns, and the weight ``1 / |a_prev|`` is never evaluated. (The monomial form
    ``1 + sum_j alpha_j z^-j`` with roots clustered near ``z = 1``, as a wide log grid gives,
    lost every digit to cancellation: ``|a_prev|`` came out as rounding noise or exactly 0, and
    the outcome depended on the CPU.) The denominator step is relaxed [Gus06]
    (:func:`_denominator_step`). The zeros of ``1 + c^T (zI - A)^{-1} b`` are the eigenvalues
    of ``A - b c^T``, the next poles, reflected into the unit disc and clamped to
    ``RADIUS_MAX`` (:func:`_inside`). The poles of every iterate get their least-squares
    numerator and the iterate with the smallest weighted error is returned (SK is not a
    descent method); a step whose solve or eigenvalues are not finite is rejected, the
    iteration stops and ``status`` says so.
    """
    K, p, q = P.shape
    # vec(L X R) = (R^T kron L) vec(X), vec column-major
    G = np.einsum("kji,kab->kiajb", R, L).reshape(K, -1, p * q)  # (K, m*m, p*q)
    vecP = np.swapaxes(P, 1, 2).reshape(K, p * q)
    GP = np.einsum("krl,kl->kr", G, vecP)  # (K, m*m)
    rhs = -GP.reshape(-1)

    def numerator_columns(Phi):  # -Psi_kj G_k for Psi = [1, Phi]: (K m*m, (n + 1) p q)
        Psi = np.concatenate([np.ones((K, 1)), Phi], axis=1)
        cols = -(Psi[:, :, None, None] * G[:, None, :, :])  # (K, n + 1, mm, pq)
        return np.swapaxes(cols, 1, 2).reshape(rhs.size, -1)

    poles, n_reflected, n_clamped = _inside(_start_poles(np.angle(z), n))
    best, status, converged, it = None, "ok", n == 0, 0
    while True:
        A, b = _pole_basis(poles)
        Phi = _basis(A, b, z)
        theta, err = _real_lstsq(numerator_columns(Phi), rhs)
        if not np.all(np.isfinite(theta)):
            status = f"Sanathanan-Koerner iteration {it}: non-finite numerator, step rejected"
            break
        if best is None or err < best.error:
            coef = np.swapaxes(theta.reshape(n + 1, q, p), 1, 2)  # vec was column-major
            best = _SKFit(A, b, coef[1:], coef[0], err, 0, 0, it, False, "ok")
        if converged or it == n_iter:
            break
        it += 1
        c = _denominator_step(Phi, GP, numerator_columns(Phi), rhs)
        try:
            new = np.linalg.eigvals(A - np.outer(b, c)) if np.all(np.isfinite(c)) else None
        except np.linalg.LinAlgError:
            new = None
        if new is None or not np.all(np.isfinite(new)):
            status = f"Sanathanan-Koerner iteration {it}: non-finite denominator, step rejected"
            break
        # the relative change of the denominator on the grid: |a / a_prev - 1| = |c^T phi|
        converged = float(np.max(np.abs(Phi @ c))) < tol
        poles, nr, nc = _inside(new)  # LAPACK returns exact conjugate pairs of a real matrix
        n_reflected, n_clamped = n_reflected + nr, n_clamped + nc
    if best is None:
        raise SolverError(f"the Sanathanan-Koerner fit failed: {status}")
    return best._replace(n_reflected=n_reflected, n_clamped=n_clamped, iterations=it,
                         converged=converged, status=status)  # fmt: skip


def _pole_form_ss(fit: _SKFit, dt) -> StateSpace:
    """``D + sum_i phi_i(z) R_i`` as ``(A kron I_q, b kron I_q, [R_1 ... R_n], D)``.

    ``(zI - A kron I_q)^{-1} (b kron I_q) = phi(z) kron I_q``; for ``p < q`` the transpose is
    realized (``n p`` states instead of ``n q``) and transposed back.
    """
    n = fit.A.shape[0]
    p, q = fit.D.shape
    if n == 0:
        return ss(np.zeros((0, 0)), np.zeros((0, q)), np.zeros((p, 0)), fit.D, dt)
    if p < q:
        A, B, C, D = mats(_pole_form_ss(fit._replace(R=np.swapaxes(fit.R, 1, 2), D=fit.D.T), dt))
        return ss(A.T, C.T, B.T, D.T, dt)
    A = np.kron(fit.A, np.eye(q))
    B = np.kron(fit.b[:, None], np.eye(q))
    return ss(A, B, np.hstack(list(fit.R)), fit.D, dt)


def balanced_truncation(sys, order: int) -> StateSpace:
    """Balanced truncation of a stable discrete-time system (SLICOT AB09AD, square-root method).

    Parameters
    ----------
    sys : a stable discrete-time system (anything :func:`jaxhinf.as_statespace` takes).
    order : the largest state dimension of the result; fewer states are kept where the
        Hankel singular values beyond them are zero to machine precision.

    Returns
    -------
    StateSpace
        The truncated system (``sys`` itself when it has at most ``order`` states); its
        H-infinity error is at most twice the sum of the discarded Hankel singular values.

    Raises
    ------
    UnstableSystemError
        If ``sys`` has a pole on or outside the unit circle.
    SolverError
        If AB09AD fails.

    Examples
    --------
    >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> A = np.diag([0.9, 0.5, -0.2])
    >>> G = jh.StateSpace(A, np.ones((3, 1)), np.array([[1.0, 1e-9, 1e-9]]), np.zeros((1, 1)))
    >>> rb.balanced_truncation(G, 1).n_states
    1
    """
    from slycot import ab09ad

    sys = check_system("sys", sys)
    if not isinstance(order, int | np.integer) or isinstance(order, bool) or order < 0:
        raise InputError(f"order must be an integer >= 0, got {order!r}")
    A, B, C, D = mats(sys)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if n <= order:
        return sys
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        raise UnstableSystemError("sys must be stable for balanced truncation")
    try:
        nr, Ar, Br, Cr, _ = ab09ad("D", "B", "N", n, m, p, A, B, C, nr=order, tol=0.0)[:5]
    except Exception as err:  # slycot raises its own SlycotArithmeticError/ValueError types
        raise SolverError(f"balanced truncation (SLICOT AB09AD) failed: {err}") from err
    return ss(Ar[:nr, :nr], Br[:nr], Cr[:, :nr], D, sys.dt)


class _Modal:
    """Stable modal parametrization ``theta -> (A, B, C, D)``.

    ``A`` is block diagonal: a real pole ``rho tanh(t)`` or a complex pair
    ``r (cos phi +- j sin phi)`` with ``r = rho * sigmoid(t)``, as the 2 x 2 block
    ``[[r cos phi, r sin phi], [-r sin phi, r cos phi]]``; ``rho = 1 - 1e-12``. Every parameter
    vector is a stable model, so the refinement can never return an unstable ``P^``.
    """

    RHO = 1.0 - 1e-12

    def __init__(self, sys: StateSpace):
        A, B, C, D = mats(sys)
        n = A.shape[0]
        lam, X = np.linalg.eig(A)
        if n and np.linalg.cond(X) > 1e10:
            raise SolverError("the model is (nearly) defective: no modal parametrization")
        lam_r, X_r = scipy.linalg.cdf2rdf(lam, X) if n else (A, np.eye(0))
        Xi = np.linalg.inv(X_r) if n else X_r
        self.Bm, self.Cm, self.D = Xi @ B, C @ X_r, D
        self.kinds, theta = [], []
        i = 0
        while i < n:
            if i + 1 < n and abs(lam_r[i, i + 1]) > 0:
                a, b = lam_r[i, i], lam_r[i, i + 1]
                r, phi = np.hypot(a, b), np.arctan2(b, a)
                u = np.clip(r / self.RHO, 1e-12, 1 - 1e-12)
                theta += [np.log(u / (1 - u)), phi]
                self.kinds.append(2)
                i += 2
            else:
                theta.append(np.arctanh(np.clip(lam_r[i, i] / self.RHO, -1 + 1e-12, 1 - 1e-12)))
                self.kinds.append(1)
                i += 1
        self.n, self.shape, self.dt = n, D.shape, sys.dt
        self.theta0 = np.concatenate([theta, self.Bm.ravel(), self.Cm.ravel(), self.D.ravel()])

    def unpack(self, theta):
        n, (p, q) = self.n, self.shape
        A = np.zeros((n, n))
        k = i = 0
        for kind in self.kinds:
            if kind == 2:
                r = self.RHO / (1 + np.exp(-theta[k]))
                c, s = r * np.cos(theta[k + 1]), r * np.sin(theta[k + 1])
                A[i : i + 2, i : i + 2] = [[c, s], [-s, c]]
                k, i = k + 2, i + 2
            else:
                A[i, i] = self.RHO * np.tanh(theta[k])
                k, i = k + 1, i + 1
        B = theta[k : k + n * q].reshape(n, q)
        k += n * q
        C = theta[k : k + p * n].reshape(p, n)
        D = theta[k + p * n :].reshape(p, q)
        return A, B, C, D


def _weighted_error(P_hat_frf, Cf, Wf, Vf, T_o):
    return Wf @ (T_o - _four_block_frf(P_hat_frf, Cf)) @ Vf


def _sigma(E):
    return np.linalg.svd(E, compute_uv=False)[:, 0]


def control_relevant_fit(
    P_o_or_frf,
    C,
    W=None,
    V=None,
    order: int = 8,
    *,
    frequencies=None,
    n_grid: int = 400,
    n_iter: int = 30,
    n_lawson: int = 3,
    refine: bool = True,
    max_nfev: int = 30,
    tol: float = 1e-12,
) -> NominalFit:
    """Fit a stable model ``P^`` of order ``order`` in the control-relevant sense of (25).

    Approximately solves ``min ||W (T(P_o, C) - T(P^, C)) V||_inf`` (25) on a frequency grid,
    with ``T`` the four-block closed loop (8) (:func:`jaxhinf.robust.four_block`).

    Parameters
    ----------
    P_o_or_frf : the true plant (a discrete-time ``(p, q)`` system, its FRF evaluated on a
        dense grid) or measured FRF data, a complex ``(K, p, q)`` array at ``frequencies``.
    C : (q, p) discrete-time controller (``C^exp``) that stabilizes the plant.
    W, V : ``(p + q) x (p + q)`` stable weights of (7) (``None``, a matrix or a system).
    order : state dimension of ``P^`` (the paper uses 8 for the 2 x 2 AVIS).
    frequencies : (K,) grid in rad/sample in ``(0, pi]``; required with FRF data; for a
        system the default is a grid of ``n_grid`` points refined around the poles of the
        plant and the controller.
    n_grid : size of the default grid.
    n_iter : maximal Sanathanan-Koerner iterations.
    n_lawson : Lawson reweighting rounds after the first least-squares refinement (0: the
        refinement minimizes the frequency-summed squared error only).
    refine : run step 3 (nonlinear least squares); ``False`` returns the model of steps 1-2.
    max_nfev : function evaluations per least-squares solve, in units of ``(n_params + 1)``
        (one finite-difference Jacobian).
    tol : relative change of the denominator that stops the Sanathanan-Koerner iteration.

    Returns
    -------
    NominalFit
        ``P_hat`` (stable; minimal where the balanced truncation kept only nonzero Hankel
        singular values), the achieved grid criterion ``weighted_error`` and ``J(P^, C)``.

    Notes
    -----
    Step 1 [SK63]: ``P^ = B(z)/a(z)``, ``a`` monic of degree ``order``, ``B`` a real
    ``p x q`` matrix polynomial of the same degree, fitted with the first-order
    control-relevant weights ``L = W [S_o; -C S_o]`` and ``R = S_i [C, I] V`` computed from the
    data (the linearization of ``T(P, C)`` around ``P_o``, [Sch92]): the iteration minimizes
    ``sum_k ||L_k (a_k P_k - B_k) R_k||_F^2 / |a_prev,k|^2``, solved in the partial-fraction
    basis at the previous roots (vector fitting [GS99, HD06]), never dividing by ``a_prev``.
    Denominator roots outside the unit circle are reflected (``z -> 1/conj(z)``, same
    magnitude response up to a scalar all-pass) and counted in ``n_reflected``; roots on or
    within ``1e-8`` of it are moved to radius ``1 - 1e-8`` (``n_clamped``); a step with a
    non-finite solution is rejected (``status``). A common-denominator model of degree
    ``n`` has McMillan degree up to ``n min(p, q)``; step 2 realizes it and reduces it to
    ``order`` states by balanced truncation (SLICOT AB09AD, which also removes
    non-minimal states). Step 3 minimizes the exact weighted error
    ``sum_k w_k ||W_k (T_o,k - T(P^, C)_k) V_k||_F^2`` over a modal parametrization that is
    stable by construction (``scipy.optimize.least_squares``, Levenberg-Marquardt, finite-difference Jacobian), then
    ``n_lawson`` rounds of Lawson reweighting ``w_k <- w_k e_k / sum_j w_j e_j`` push the
    solution toward the max-norm; the best model by the grid max-norm is kept (never worse
    than the initial one).

    Guarantees: ``P_hat`` is stable (poles in ``|z| <= 1 - 1e-12``) and has at most
    ``order`` states. Not guaranteed: a global minimum of (25) (the problem is nonconvex),
    a bound between grid points (``weighted_error`` is a grid value), or that ``C``
    stabilizes ``P_hat`` (check ``criterion.stable``; it is ``inf`` when it does not).

    Examples
    --------
    >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[1.2, -0.5], [1.0, 0.0]], [[1.0], [0.0]], [[0.3, 0.2]], [[0.0]])
    >>> C = jh.StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[0.5]])
    >>> fit = rb.control_relevant_fit(P, C, order=2, n_grid=100)
    >>> fit.order, bool(fit.weighted_error < 1e-8)
    (2, True)
    """
    if not isinstance(order, int | np.integer) or isinstance(order, bool) or order < 0:
        raise InputError(f"order must be an integer >= 0, got {order!r}")
    if isinstance(P_o_or_frf, np.ndarray | list) or (
        hasattr(P_o_or_frf, "__array__") and not hasattr(P_o_or_frf, "A")
    ):
        frf = np.asarray(P_o_or_frf)
        if frf.ndim != 3:
            raise ShapeError(f"FRF data must be a complex (K, p, q) array, got shape {frf.shape}")
        if frequencies is None:
            raise InputError("frequencies (rad/sample) are required with FRF data")
        w = np.asarray(frequencies, np.float64)
        if w.shape != frf.shape[:1]:
            raise ShapeError(
                f"frequencies must have shape ({frf.shape[0]},) like the FRF, got {w.shape}"
            )
        C = check_system("C", C)
        if C.shape != frf.shape[:0:-1]:
            raise ShapeError(f"C must have shape {frf.shape[:0:-1]} for a {frf.shape[1:]} FRF")
        P_frf = frf.astype(complex)
    else:
        P_o = check_system("P_o", P_o_or_frf)
        C = check_system("C", C, P_o.dt)
        if C.shape != P_o.shape[::-1]:
            raise ShapeError(f"C must have shape {P_o.shape[::-1]}, got {C.shape}")
        w = (
            _default_grid(P_o, C, n_grid)
            if frequencies is None
            else np.asarray(frequencies, np.float64)
        )
        if w.ndim != 1:
            raise ShapeError(f"frequencies must be a 1-D array, got shape {w.shape}")
        P_frf = freqresp_at(P_o, np.exp(1j * w))
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(P_frf))):
        raise NonFiniteError("the frequencies and the FRF must be finite")
    if np.any(w <= 0) or np.any(w > np.pi):
        raise InputError("frequencies must lie in (0, pi] rad/sample")
    K, p, q = P_frf.shape
    dt = C.dt
    z = np.exp(1j * w)
    Wf = freqresp_at(check_weight("W", W, p + q, dt), z)
    Vf = freqresp_at(check_weight("V", V, p + q, dt), z)
    Cf = freqresp_at(C, z)
    T_o = _four_block_frf(P_frf, Cf)
    So = np.linalg.inv(np.eye(p) + P_frf @ Cf)
    Si = np.linalg.inv(np.eye(q) + Cf @ P_frf)
    L = Wf @ np.concatenate([So, -Cf @ So], axis=1)
    R = Si @ np.concatenate([Cf, np.broadcast_to(np.eye(q), (K, q, q))], axis=2) @ Vf

    # steps 1-2: Sanathanan-Koerner, realization, balanced truncation to `order`
    sk = _sk_fit(P_frf, z, L, R, order, n_iter, tol)
    P0 = balanced_truncation(_pole_form_ss(sk, dt), order)

    def max_err(P_hat):
        return _sigma(_weighted_error(freqresp_at(P_hat, z), Cf, Wf, Vf, T_o))

    e0 = max_err(P0)
    best, best_e = P0, e0
    notes = [] if sk.status == "ok" else [sk.status]
    if (
        refine
        and P0.n_states + p * q > 0
        and np.max(e0) > 1e-13 * max(1.0, np.max(_sigma(Wf @ T_o @ Vf)))
    ):
        try:
            par = _Modal(P0)
        except SolverError as err:
            par = None
            notes.append(f"refinement skipped: {err}")
        if par is not None:
            zI = z[:, None, None]

            def residual(theta, weights):
                A, B, Cm, D = par.unpack(theta)
                X = np.linalg.solve(zI * np.eye(par.n) - A, np.broadcast_to(B, (K, *B.shape)))
                E = _weighted_error(Cm @ X + D, Cf, Wf, Vf, T_o) * np.sqrt(weights)[:, None, None]
                return np.concatenate([E.real.ravel(), E.imag.ravel()])

            import scipy.optimize  # here, not at the top: campaign commands import this module

            weights = np.ones(K) / K
            theta = par.theta0
            for rnd in range(n_lawson + 1):
                try:
                    sol = scipy.optimize.least_squares(
                        residual, theta, args=(weights,), method="lm", x_scale="jac",
                        max_nfev=max_nfev * (theta.size + 1), xtol=1e-12, ftol=1e-12, gtol=1e-12,
                    )  # fmt: skip
                except (ValueError, np.linalg.LinAlgError) as err:  # non-finite residuals
                    notes.append(f"refinement stopped in round {rnd + 1}: {err}")
                    break
                theta = sol.x
                cand = ss(*par.unpack(theta), dt)
                e = max_err(cand)
                if np.max(e) < np.max(best_e):
                    best, best_e = cand, e
                ek = np.linalg.norm(
                    _weighted_error(freqresp_at(cand, z), Cf, Wf, Vf, T_o), axis=(1, 2)
                )
                weights = weights * ek
                if not np.sum(weights) > 0:
                    break
                weights = np.maximum(weights / np.sum(weights), 1e-8 / K)
    J = criterion(best, C, W, V)
    if not J.stable:
        notes.append("C does not stabilize the fitted model (J(P_hat, C) = inf)")
    return NominalFit(
        P_hat=best,
        order=best.n_states,
        frequencies=w,
        weighted_error=float(np.max(best_e)),
        weighted_error_initial=float(np.max(e0)),
        error_per_frequency=best_e,
        criterion=J,
        criterion_data=float(np.max(_sigma(Wf @ T_o @ Vf))),
        n_reflected=sk.n_reflected,
        n_clamped=sk.n_clamped,
        sk_iterations=sk.iterations,
        sk_converged=sk.converged,
        status="; ".join(notes) or "ok",
    )
