"""Control-relevant identification of the nominal model ``P^`` of [O14 (25)].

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
   [Law61] of the frequencies toward the max-norm of [O14 (25)].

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

import numpy as np
import scipy.linalg
from jax.typing import ArrayLike

from .._errors import InputError, NonFiniteError, ShapeError, SolverError
from .._hinf import frequency_grid
from .._result import result
from .._status import Status
from .._system._statespace import StateSpace, SystemLike
from ._four_block import CriterionResult, criterion
from ._reduction import balanced_truncation
from ._sk_fit import pole_form_ss, sk_fit
from ._util import WeightLike, check_system, check_weight, freqresp_at, mats, ss


@result(static=("order", "status", "notes"))
class NominalFit:
    """The control-relevant nominal model of [O14 (25)] and what the fit achieved.

    Attributes
    ----------
    P_hat : StateSpace
        The stable discrete-time model of order ``order`` (or lower where the balanced
        truncation found fewer nonzero Hankel singular values).
    order : int
        The state dimension of ``P_hat``.
    frequencies : numpy.ndarray, shape (K,)
        The grid (rad/sample) the criterion was fitted and evaluated on.
    weighted_error : float
        ``max_k sigma_max(W (T(P_o, C) - T(P^, C)) V)`` on the grid, the grid value of the
        control-relevant criterion [O14 (25)] (a lower bound of the norm).
    weighted_error_initial : float
        The same for the model after steps 1-2 (before refinement).
    error_per_frequency : numpy.ndarray, shape (K,)
        ``sigma_max`` of the weighted error at every grid frequency.
    criterion : CriterionResult
        ``J(P^, C)`` of [O14 (7)] by SLICOT (:func:`jaxhinf.robust.criterion`).
    criterion_data : float
        ``max_k sigma_max(W T(P_o, C) V)``, the grid value of ``J(P_o, C)``.
    n_reflected : int
        Denominator roots reflected into the unit disc during step 1.
    n_clamped : int
        Denominator roots moved radially inside ``|z| = RADIUS_MAX`` (``1 - 1e-8``).
    sk_iterations : int
        Sanathanan-Koerner iterations run.
    sk_converged : bool
        Whether the denominator's relative change fell below ``tol`` (else the iterate with
        the smallest linearized weighted error is used, which is usual: SK has no convergence
        guarantee for a model of lower order than the data).
    status : int
        A :class:`~jaxhinf.Status` code: ``OK`` (every step taken), or ``PARTIAL`` (a step was
        rejected, the refinement was skipped or stopped, or the result is doubtful; ``notes``
        says which). ``status_name`` gives the word.
    notes : tuple of str
        The reasons, one sentence each (empty for ``OK``).

    See Also
    --------
    control_relevant_fit : which returns it.
    balanced_truncation : the reduction of step 2 (and the plain alternative to the fit).
    dual_youla : the model set around ``P_hat``.
    CriterionResult : the type of ``criterion``.

    Examples
    --------
    >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> P = jh.StateSpace([[1.2, -0.5], [1.0, 0.0]], [[1.0], [0.0]], [[0.3, 0.2]], [[0.0]])
    >>> C = jh.StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[0.5]])
    >>> fit = rb.control_relevant_fit(P, C, order=2, n_grid=100)  # [O14 (25)]
    >>> fit.order, fit.P_hat.n_states, bool(fit.weighted_error < 1e-8), fit.status_name, fit.notes
    (2, 2, True, 'ok', ())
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
    status: int
    notes: tuple = ()

    @property
    def status_name(self) -> str:
        """``status`` as its word (``"ok"`` or ``"partial"``)."""
        return str(Status.from_code(self.status))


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
    P_o_or_frf: SystemLike | ArrayLike,
    C: SystemLike,
    W: WeightLike = None,
    V: WeightLike = None,
    order: int = 8,
    *,
    frequencies: ArrayLike | None = None,
    n_grid: int = 400,
    n_iter: int = 30,
    n_lawson: int = 3,
    refine: bool = True,
    max_nfev: int = 30,
    tol: float = 1e-12,
) -> NominalFit:
    """Fit a stable model ``P^`` of order ``order`` in the control-relevant sense of [O14 (25)].

    Approximately solves ``min ||W (T(P_o, C) - T(P^, C)) V||_inf`` [O14 (25)] on a frequency
    grid, with ``T`` the four-block closed loop [O14 (8)] (:func:`jaxhinf.robust.four_block`):
    Step I of [O14] Procedure 3 [1]_. Its error is, to first order, the size ``gamma`` of the
    dual-Youla set around the model ([O14] Sec. IV-C), so a small one gives a small bound
    [O14 (28)].

    Parameters
    ----------
    P_o_or_frf : StateSpace or array_like
        The true plant (a discrete-time ``(p, q)`` system, its FRF evaluated on a dense grid)
        or measured FRF data, a complex ``(K, p, q)`` array at ``frequencies``.
    C : StateSpace, shape (q, p)
        Discrete-time controller (``C^exp``) that stabilizes the plant.
    W, V : StateSpace or array_like, optional
        ``(p + q) x (p + q)`` stable weights of [O14 (7)] (``None``, the default: identity; a
        matrix or a system).
    order : int, optional
        State dimension of ``P^`` ([O14] Sec. V-A uses 8 for the 2 x 2 AVIS). Default 8.
    frequencies : array_like or None, shape (K,), optional
        Grid in rad/sample in ``(0, pi]``; required with FRF data; for a system the default
        is a grid of ``n_grid`` points refined around the poles of the plant and the
        controller.
    n_grid : int, optional
        Size of the default grid. Default 400.
    n_iter : int, optional
        Maximal Sanathanan-Koerner iterations. Default 30.
    n_lawson : int, optional
        Lawson reweighting rounds after the first least-squares refinement (0: the refinement
        minimizes the frequency-summed squared error only). Default 3.
    refine : bool, optional
        Run step 3 (nonlinear least squares); ``False`` returns the model of steps 1-2.
        Default True.
    max_nfev : int, optional
        Function evaluations per least-squares solve, in units of ``(n_params + 1)`` (one
        finite-difference Jacobian). Default 30.
    tol : float, optional
        Relative change of the denominator that stops the Sanathanan-Koerner iteration.
        Default 1e-12.

    Returns
    -------
    fit : NominalFit
        ``P_hat`` (stable; minimal where the balanced truncation kept only nonzero Hankel
        singular values), the achieved grid criterion ``weighted_error`` and ``J(P^, C)``,
        with a ``status`` and ``notes`` on the steps taken.

    See Also
    --------
    NominalFit : the fields returned.
    balanced_truncation : the reduction of step 2, alone.
    four_block : the closed loop ``T`` of the criterion.
    dual_youla : the model set built around the fitted ``P^`` (Step II).

    Notes
    -----
    Step 1 [SK63]_: ``P^ = B(z)/a(z)``, ``a`` monic of degree ``order``, ``B`` a real
    ``p x q`` matrix polynomial of the same degree, fitted with the first-order
    control-relevant weights ``L = W [S_o; -C S_o]`` and ``R = S_i [C, I] V`` computed from the
    data (the linearization of ``T(P, C)`` around ``P_o``, [Sch92]_): the iteration minimizes
    ``sum_k ||L_k (a_k P_k - B_k) R_k||_F^2 / |a_prev,k|^2``, solved in the partial-fraction
    basis at the previous roots (vector fitting [GS99]_, [HD06]_), never dividing by ``a_prev``.
    Denominator roots outside the unit circle are reflected (``z -> 1/conj(z)``, same
    magnitude response up to a scalar all-pass) and counted in ``n_reflected``; roots on or
    within ``1e-8`` of it are moved to radius ``1 - 1e-8`` (``n_clamped``); a step with a
    non-finite solution is rejected (``status``). A common-denominator model of degree
    ``n`` has McMillan degree up to ``n min(p, q)``; step 2 realizes it and reduces it to
    ``order`` states by balanced truncation (SLICOT AB09AD, which also removes
    non-minimal states). Step 3 minimizes the exact weighted error
    ``sum_k w_k ||W_k (T_o,k - T(P^, C)_k) V_k||_F^2`` over a modal parametrization that is
    stable by construction (``scipy.optimize.least_squares``, Levenberg-Marquardt,
    finite-difference Jacobian), then ``n_lawson`` rounds of Lawson reweighting [Law61]_
    ``w_k <- w_k e_k / sum_j w_j e_j`` push the
    solution toward the max-norm; the best model by the grid max-norm is kept (never worse
    than the initial one).

    Guarantees: ``P_hat`` is stable (poles in ``|z| <= 1 - 1e-12``) and has at most
    ``order`` states. Not guaranteed: a global minimum of [O14 (25)] (the problem is
    nonconvex), a bound between grid points (``weighted_error`` is a grid value), or that
    ``C`` stabilizes ``P_hat`` (check ``criterion.stable``; it is ``inf`` when it does not).

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. (7)-(8), (25), Procedure 3, Secs. IV-B and V-A.
    .. [SK63] C. K. Sanathanan and J. Koerner, "Transfer function synthesis as a ratio of two
       complex polynomials," IEEE Trans. Autom. Control 8(1):56-58, 1963.
    .. [Sch92] R. J. P. Schrama, "Accurate identification for control: the necessity of an
       iterative scheme," IEEE Trans. Autom. Control 37(7):991-994, 1992.
    .. [GS99] B. Gustavsen and A. Semlyen, "Rational approximation of frequency domain
       responses by vector fitting," IEEE Trans. Power Delivery 14(3):1052-1061, 1999.
    .. [HD06] W. Hendrickx and T. Dhaene, "A discussion of 'Rational approximation of
       frequency domain responses by vector fitting'," IEEE Trans. Power Systems
       21(1):441-443, 2006.
    .. [Law61] C. L. Lawson, "Contributions to the theory of linear least maximum
       approximation," PhD thesis, UCLA, 1961.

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
        w = _default_grid(P_o, C, n_grid) if frequencies is None else np.asarray(frequencies, float)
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
    sk = sk_fit(P_frf, z, L, R, order, n_iter, tol)
    P0 = balanced_truncation(pole_form_ss(sk, dt), order)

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
        status=(Status.PARTIAL if notes else Status.OK).code,
        notes=tuple(notes),
    )
