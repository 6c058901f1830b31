"""Local polynomial (LPM) and local rational (LRM) models of a frequency response.

Tacx & Oomen, [TO] Sec. IV, [TO (6)-(13)]; Pintelon & Schoukens (LPM), McKelvey & Guerin 2012 (LRM),
Voorhoeve, van der Maas & Oomen 2018 (MIMO LRM with a matrix denominator). Around every bin
``k`` a model ``D_k(x)^{-1} N_k(x)`` with transient ``D_k(x)^{-1} M_k(x)`` is fitted to the
``2 N_W + 1`` lines of a window (shifted inwards at the band edges); all bins are solved at once
by :func:`jaxhinf.kernels.local_fit`.

Local frequency variable ``xi`` of model ``k`` (zero at its bin, about one per line):

* ``"linear"``: ``xi = (w - w_k) / delta_k``, the paper's ``r``. Exact for rational functions of
  ``i w`` (continuous-time, band-limited data), an approximation for sampled systems.
* ``"bilinear"``: ``xi = tan((w - w_k) / 2) / tan(delta_k / 2)``. Because
  ``e^{i t} = (1 + i tan(t/2)) / (1 - i tan(t/2))``, a rational function of ``z`` of degree
  ``n`` is a rational function of ``xi`` of degree ``n``: an LRM of orders ``>= n`` is exact for
  a discrete-time system of order ``n`` and its transient (same poles). The validity range is
  still a real segment, as [TO] Theorem 1 needs.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .. import kernels
from .._checks import check_choice, check_finite, check_positive_int, is_concrete
from .._errors import InputError, ShapeError
from ._models import LocalModels, to_variable


def _promote(name, X):
    X = jnp.asarray(X)
    if X.ndim == 2:
        X = X[None]
    if X.ndim < 3:
        raise ShapeError(
            f"{name} must have shape (..., n_experiments, channels, K) (or (channels, K) for one "
            f"experiment), got {X.shape}"
        )
    return X


def _check_data(U, Y):
    U, Y = _promote("U", U), _promote("Y", Y)
    if U.shape[-3] != Y.shape[-3] or U.shape[-1] != Y.shape[-1]:
        raise ShapeError(
            f"U (..., n_experiments, q, K) and Y (..., n_experiments, p, K) must agree in "
            f"n_experiments and K, got U {U.shape} and Y {Y.shape}"
        )
    try:
        batch = jnp.broadcast_shapes(U.shape[:-3], Y.shape[:-3])
    except ValueError as err:
        raise ShapeError(
            f"batch dimensions of U {U.shape} and Y {Y.shape} do not broadcast"
        ) from err
    check_finite("U", U)
    check_finite("Y", Y)
    U = jnp.broadcast_to(U, (*batch, *U.shape[-3:]))
    Y = jnp.broadcast_to(Y, (*batch, *Y.shape[-3:]))
    return U, Y


def _check_frequency(frequency, K, variable):
    if frequency is None:
        if variable == "bilinear":
            raise InputError("variable='bilinear' needs frequency= (rad/sample of every line)")
        return np.arange(K, dtype=float), "linear"
    w = np.asarray(frequency, float)
    if w.shape != (K,):
        raise ShapeError(f"frequency must have shape ({K},) (one value per line), got {w.shape}")
    check_finite("frequency", w)
    if np.any(np.diff(w) <= 0):
        raise InputError("frequency must be strictly increasing")
    if w[0] < 0 or w[-1] > np.pi:
        raise InputError(f"frequency must lie in [0, pi] rad/sample, got [{w[0]:.6g}, {w[-1]:.6g}]")
    return w, ("bilinear" if variable == "auto" else variable)


def _check_at(at, K):
    if at is None:
        return np.arange(K)
    a = np.asarray(at)
    if a.ndim != 1 or a.size == 0 or not np.issubdtype(a.dtype, np.integer):
        raise ShapeError(f"at must be a non-empty 1-d array of line indices, got {at!r}")
    if a.min() < 0 or a.max() >= K:
        raise InputError(
            f"at must index the K = {K} lines of the data (0 .. {K - 1}), got range "
            f"[{a.min()}, {a.max()}]: those bins are outside the measured band"
        )
    return a


@partial(jax.jit, static_argnames="variable")
def _scaled_variable(w, index, center, spacing, variable):
    """``x = xi / max |xi|`` of every window ``(K, W)`` and the scale ``(K,)``, on the device."""
    xi = to_variable(w[index], center[:, None], spacing[:, None], variable, xp=jnp)
    scale = jnp.max(jnp.abs(xi), axis=1)
    return xi / scale[:, None], scale


def _fit(U, Y, n_window, n_num, n_den, n_trans, *, method, frequency, dt, denominator,
         sk_iterations, variable, validity, at, solver):  # fmt: skip
    check_choice("variable", variable, ("auto", "linear", "bilinear"))
    check_choice("denominator", denominator, ("matrix", "scalar"))
    check_choice("solver", solver, ("qr", "svd"))
    n_window = check_positive_int("n_window", n_window)
    sk_iterations = check_positive_int("sk_iterations", sk_iterations, 0)
    U, Y = _check_data(U, Y)
    n_exp, q, K = U.shape[-3:]
    p = Y.shape[-2]
    width = 2 * n_window + 1
    if width > K:
        raise InputError(
            f"the window of 2 n_window + 1 = {width} lines does not fit in the K = {K} lines "
            "of the data; lower n_window"
        )
    w, variable = _check_frequency(frequency, K, variable)
    if variable == "auto":
        variable = "linear"
    at = _check_at(at, K)
    r_min, r_max = (float(v) for v in validity)
    if not r_min < r_max:
        raise InputError(f"validity must be (r_min, r_max) with r_min < r_max, got {validity!r}")
    if max(abs(r_min), abs(r_max)) > n_window:
        raise InputError(
            f"validity {validity!r} reaches beyond the window of +-{n_window} lines: the model "
            "would extrapolate"
        )

    matrix_den = denominator == "matrix" or n_den == 0
    m = n_exp * width
    n_row = q * (n_num + 1) + n_exp * (n_trans + 1)
    if matrix_den:
        n_row += p * n_den
        dof = m - n_row
        need = f"{n_row} parameters per output"
    else:
        dof = m * p - (p * n_row + n_den)
        need = f"{p * n_row + n_den} parameters"
    if dof < 1:
        raise InputError(
            f"no degrees of freedom left: a window of {width} lines x {n_exp} experiment(s) gives "
            f"{m} equations per output, the orders (numerator {n_num}, denominator {n_den}, "
            f"transient {n_trans}) for {q} input(s) need {need}; increase n_window, add "
            "experiments or lower the orders"
        )

    starts = kernels.window_starts(K, n_window, at)
    index = starts[:, None] + np.arange(width)
    # local spacing: one-sided at the band edges, the mean of both sides inside
    gaps = np.diff(w)
    left = np.concatenate([gaps[:1], gaps])[at]
    right = np.concatenate([gaps, gaps[-1:]])[at]
    spacing = 0.5 * (left + right)
    center = w[at]
    # the window's ends are its farthest lines (w increases)
    reach = np.maximum(center - w[index[:, 0]], w[index[:, -1]] - center)
    if variable == "bilinear" and np.any(reach >= np.pi):
        raise InputError("a window spans pi rad/sample or more; the bilinear variable needs less")
    x, scale = _scaled_variable(w, index, center, spacing, variable)
    lower = center + r_min * np.where(r_min < 0, left, right)
    upper = center + r_max * np.where(r_max > 0, right, left)

    # Windows of equal gaps (to the rounding of the frequencies) share one x: the interior of a
    # uniform grid. Only the shared-regressor QR fit makes use of it.
    run = kernels.shared_window_run(w, index, at, 16 * np.finfo(float).eps * np.max(np.abs(w)))
    Uw = kernels.gather_windows(U, index)
    fit = kernels.local_fit(
        Uw, kernels.gather_windows(Y, index), x,
        n_num=n_num, n_den=n_den, n_trans=n_trans, denominator=denominator,
        sk_iterations=sk_iterations, solver=solver, shared_run=run,
    )  # fmt: skip
    # the column-scaled rank test cannot see a window whose input is at rounding level (an
    # unexcited band): its columns are scaled up to unit norm. Measure the excitation against
    # the best-excited window instead, at the rank test's tolerance.
    excited = kernels.window_excitation(Uw) > 1e3 * np.finfo(float).eps * max(m, q)
    fit = fit._replace(full_rank=fit.full_rank & excited)
    if solver == "qr" and is_concrete(fit.full_rank) and not bool(jnp.all(fit.full_rank)):
        bad = np.asarray(at)[~np.asarray(fit.full_rank).reshape(-1, len(at)).all(axis=0)]
        raise InputError(
            f"the local regression is rank deficient at {bad.size} bin(s) (first: line "
            f"{bad[0]}): the {q} input(s) are not excited independently inside the window. "
            f"With {n_exp} experiment(s) a {p}x{q} estimate needs inputs that differ between "
            "experiments or lines (an orthogonal or zippered multisine), a larger window, or "
            "solver='svd' (minimum-norm solution, reported in full_rank)"
        )
    return LocalModels(
        frf=fit.num[..., 0, :, :], num=fit.num, den=fit.den, trans=fit.trans,
        noise_cov=fit.noise_cov, frf_cov=fit.frf_cov, full_rank=fit.full_rank,
        frequency=jnp.asarray(center), spacing=jnp.asarray(spacing), scale=jnp.asarray(scale),
        lower=jnp.asarray(lower), upper=jnp.asarray(upper), method=method, variable=variable,
        orders=(n_num, n_den, n_trans), denominator=denominator if n_den else "none",
        n_window=n_window, dof=int(dof), dt=None if dt is None else float(dt),
        sk_iterations=sk_iterations,
    )  # fmt: skip


def lrm(
    U: ArrayLike,
    Y: ArrayLike,
    n_window: int,
    orders: tuple[int, int, int] = (2, 2, 2),
    *,
    frequency: ArrayLike | None = None,
    dt: float | None = None,
    denominator: str = "matrix",
    sk_iterations: int = 0,
    variable: str = "auto",
    validity: tuple[float, float] = (-0.5, 0.5),
    at: Sequence[int] | ArrayLike | None = None,
    solver: str = "qr",
    transient: bool = True,
) -> LocalModels:
    """Local rational models ``D_k(xi)^{-1} N_k(xi)`` at every bin ([TO (8)-(13)]).

    At bin ``k`` the lines ``k - N_W .. k + N_W`` (shifted inwards at the band edges) of every
    experiment give ``D_k Y = N_k U + M_k`` (+ noise), linear in the coefficients of
    [TO (10)-(12)] (Levy's linearization) [1]_; ``sk_iterations`` Sanathanan-Koerner steps
    then re-weight the equation error by ``D_prev^{-1}`` so it approaches the output error.
    All bins are solved as one batched, column-scaled QR problem.

    Parameters
    ----------
    U : array_like
        Input DFT lines (see :func:`dft`), complex, shape ``(..., n_experiments, q, K)``;
        ``(q, K)`` for one experiment.
    Y : array_like
        Output DFT lines at the same frequencies, complex, shape
        ``(..., n_experiments, p, K)``. Leading batch dimensions of ``U`` and ``Y`` broadcast
        (one input design, many noisy outputs).
    n_window : int
        Half-width ``N_W`` of the local window.
    orders : tuple of int, optional
        ``(N_N, N_D, N_M)``: orders of the numerator, denominator and transient numerator
        (default ``(2, 2, 2)``). ``N_D = 0`` is the local polynomial method.
    frequency : array_like, shape (K,), optional
        Frequency of each line in rad/sample (``2 pi bins / N``), increasing. Without it the
        lines are taken as equally spaced and only ``variable="linear"`` is possible.
    dt : float, optional
        Sample time, for frequencies in Hz (``frequency_hz``).
    denominator : {"matrix", "scalar"}, optional
        ``p x p`` matrix ``D_k`` as in [TO (10)] (default), or a common scalar ``d_k I``.
    sk_iterations : int, optional
        Sanathanan-Koerner iterations after the linearized solution (default 0: Levy only).
    variable : {"auto", "bilinear", "linear"}, optional
        Local frequency variable ``xi`` of model ``k`` (zero at its bin, about one per line; see
        :doc:`/concepts/local_models`). ``"linear"``: ``xi = (w - w_k) / delta_k``, the paper's
        ``r``: exact for rational functions of ``i w`` (continuous-time, band-limited data),
        an approximation for sampled systems. ``"bilinear"``:
        ``xi = tan((w - w_k) / 2) / tan(delta_k / 2)``, exact for sampled systems: a rational
        function of ``z`` of degree ``n`` is a rational function of ``xi`` of degree ``n``, so
        an LRM of orders ``>= n`` is exact for a discrete-time system of order ``n`` and its
        transient (same poles), and the validity range is still a real segment, as [TO]
        Theorem 1 needs. ``"auto"`` (default): ``"bilinear"`` when ``frequency`` is given, else
        ``"linear"``.
    validity : tuple of float, optional
        Validity range [TO (13)] ``[r_min, r_max]`` in lines around each bin (``(-1, 1)`` in
        the paper's example, [TO] Sec. VI; the default ``(-0.5, 0.5)`` tiles the band once).
    at : sequence of int, optional
        Indices (into the ``K`` lines) of the bins to model; all lines by default.
    solver : {"qr", "svd"}, optional
        ``"qr"`` (default) raises when a local regression is rank deficient; ``"svd"`` returns
        the minimum-norm solution and reports ``full_rank``.
    transient : bool, optional
        Estimate the transient term [TO (9)] (default). ``False`` drops it (``M_k = 0``), which
        is right only for steady-state periodic data.

    Returns
    -------
    models : LocalModels
        One model per bin of ``at`` (batched like ``U`` and ``Y``): ``frf`` ``(..., K, p, q)``
        at the bins, the coefficients, the noise and FRF covariances, the validity ranges in
        rad/sample; ``models.evaluate`` and ``models.sigma_max`` give it between the lines.

    See Also
    --------
    lpm : the polynomial special case (``N_D = 0``): no bias under noise, not exact.
    etfe, h1, FrfEstimate : the plain FRF at the lines, for comparison (no transient removed).
    LocalModels : what it returns; its descriptor feeds the KYP LMI.
    local_peak, hinf_from_local_models : the peak [TO (5)] of the models between the lines.
    finite_frequency_linf : one model's peak [TO (4)] over its validity range.

    Notes
    -----
    The noise-covariance estimate is the residual covariance divided by the degrees of
    freedom, and ``frf_cov`` the first-order covariance of the linear least-squares solution
    with that noise covariance (treating the regressor as exact). For the LPM both are right
    and the FRF is unbiased where the polynomial is adequate. The linearized LRM has the noisy
    ``Y`` in its regressor (errors in variables), so under noise its FRF is biased and the
    covariances are approximate. Measured in ``tests/test_local_models.py`` (first-order system,
    400 realizations): with the true orders ``(1, 1, 1)`` the noise variance is estimated to
    within 5 % but the bias is several standard deviations of the Monte Carlo mean; with the
    over-parameterized ``(2, 2, 2)`` the noise variance is under-estimated (0.88 of the truth),
    because the extra denominator freedom fits part of the noise. Noise-free (or high-SNR)
    data are where the LRM is exact and the LPM is not.

    On a noisy SISO resonance, the local models (each drawn over its validity range) against
    the true FRF and the ETFE ``Y / U`` at the lines; the window of ``2 N_W + 1 = 17`` lines
    averages the noise that the ETFE keeps:

    .. plot::

       sys = jh.StateSpace([[1.6, -0.9], [1.0, 0.0]], [[1.0], [0.0]], [[0.0, 0.1]], [[0.0]])
       wf = np.linspace(0, np.pi, 64 * 8 + 1)          # a fine grid; every 8th point is a line
       Gf = jh.freqresp(sys, wf)[:, 0, 0]               # the true FRF
       w, G = wf[8:-8:8], Gf[8:-8:8]                    # the lines 1 .. 63 of a period of 128
       rng = np.random.default_rng(0)
       U = np.exp(2j * np.pi * rng.random((1, 1, 63)))  # a random-phase multisine, steady state
       V = 0.01 * (rng.standard_normal(U.shape) + 1j * rng.standard_normal(U.shape))
       Y = G * U + V                                     # its response, with output noise
       m = jh.lrm(U, Y, 8, (2, 2, 2), frequency=w)
       wk = m.validity_grid(9)                           # each model over its validity range
       plt.semilogy(wf, abs(Gf), "k", lw=1, label="true FRF")
       plt.semilogy(w, abs(jh.etfe(U, Y).frf[:, 0, 0]), ".", color="C1", label="ETFE (noisy)")
       plt.semilogy(wk.T, m.sigma_max(wk).T, "C0", lw=1.5)
       plt.plot([], [], "C0", label="LRM (2, 2, 2), N_W = 8")
       plt.xlabel("frequency (rad/sample)")
       plt.ylabel("|G|")
       plt.legend()

    References
    ----------
    .. [1] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of
       local parametric models." (6)-(13).

    Examples
    --------
    >>> import jax, numpy as np
    >>> import jaxhinf as jh
    >>> sys = jh.StateSpace([[1.6, -0.9], [1.0, 0.0]], [[1.0], [0.0]], [[0.0, 0.1]], [[0.0]])
    >>> ms = jh.multisine(256, np.arange(1, 128), key=jax.random.key(0))
    >>> y = jh.simulate(sys, ms.u)
    >>> w = 2 * np.pi * ms.bins / 256
    >>> m = jh.lrm(jh.dft(ms.u, ms.bins), jh.dft(y, ms.bins), 4, (2, 2, 2), frequency=w)
    >>> m.frf.shape, m.dof
    ((127, 1, 1), 1)
    """
    if len(orders) != 3:
        raise InputError(f"orders must be (numerator, denominator, transient), got {orders!r}")
    n_num, n_den, n_trans = (check_positive_int(f"orders[{i}]", v, 0) for i, v in enumerate(orders))
    if not transient:
        n_trans = -1  # no transient columns
    return _fit(
        U, Y, n_window, n_num, n_den, n_trans, method="lrm", frequency=frequency, dt=dt,
        denominator=denominator, sk_iterations=sk_iterations, variable=variable,
        validity=validity, at=at, solver=solver,
    )  # fmt: skip


def lpm(
    U: ArrayLike,
    Y: ArrayLike,
    n_window: int,
    order: int = 2,
    *,
    transient_order: int | None = None,
    frequency: ArrayLike | None = None,
    dt: float | None = None,
    variable: str = "auto",
    validity: tuple[float, float] = (-0.5, 0.5),
    at: Sequence[int] | ArrayLike | None = None,
    solver: str = "qr",
    transient: bool = True,
) -> LocalModels:
    """Local polynomial models ``G_k(xi) = sum_s G_s xi^s`` with a polynomial transient.

    The local polynomial method of Pintelon & Schoukens: [TO (8)-(12)] [1]_ with ``N_D = 0``,
    so the regression is exact (no noisy regressor) and the noise-covariance estimate is
    unbiased.

    Parameters
    ----------
    U : array_like
        Input DFT lines, complex, shape ``(..., n_experiments, q, K)``; ``(q, K)`` for one
        experiment.
    Y : array_like
        Output DFT lines, complex, shape ``(..., n_experiments, p, K)``.
    n_window : int
        Half-width ``N_W`` of the local window.
    order : int, optional
        Polynomial order of the frequency response (default 2).
    transient_order : int, optional
        Polynomial order of the transient (default ``order``).
    frequency : array_like, shape (K,), optional
        Frequencies in rad/sample (see :func:`lrm`).
    dt : float, optional
        Sample time, for frequencies in Hz.
    variable : {"auto", "bilinear", "linear"}, optional
        Local frequency variable (see :func:`lrm`).
    validity : tuple of float, optional
        Validity range in lines around each bin (default ``(-0.5, 0.5)``).
    at : sequence of int, optional
        Indices of the bins to model.
    solver : {"qr", "svd"}, optional
        See :func:`lrm`.
    transient : bool, optional
        Estimate the transient term (default); ``False`` for steady-state periodic data.

    Returns
    -------
    models : LocalModels
        One polynomial model per bin (``orders = (order, 0, transient_order)``): the FRF
        ``(..., K, p, q)`` at the bins, the coefficients, the (unbiased) noise and FRF
        covariances and the validity ranges.

    See Also
    --------
    lrm : rational models, exact for a resonance between the lines.
    LocalModels : what it returns.
    local_peak, hinf_from_local_models : the peak [TO (5)] of the models between the lines.
    finite_frequency_linf : one model's peak [TO (4)] over its validity range.
    model_sensitivity : whether the peak changes from an LPM to an LRM.

    References
    ----------
    .. [1] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of
       local parametric models." (8)-(13), with ``N_D = 0``.

    Examples
    --------
    >>> import jax, numpy as np
    >>> import jaxhinf as jh
    >>> sys = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> ms = jh.multisine(256, np.arange(1, 128), key=jax.random.key(0))
    >>> y = jh.simulate(sys, ms.u)
    >>> w = 2 * np.pi * ms.bins / 256
    >>> m = jh.lpm(jh.dft(ms.u, ms.bins), jh.dft(y, ms.bins), 3, 2, frequency=w)
    >>> G = 1 / (np.exp(1j * w) - 0.5)
    >>> bool(np.median(abs(m.frf[:, 0, 0] - G) / abs(G)) < 1e-5)
    True
    """
    order = check_positive_int("order", order, 0)
    t = (
        order
        if transient_order is None
        else check_positive_int("transient_order", transient_order, 0)
    )
    if not transient:
        t = -1  # no transient columns
    return _fit(
        U, Y, n_window, order, 0, t, method="lpm", frequency=frequency, dt=dt,
        denominator="matrix", sk_iterations=0, variable=variable, validity=validity, at=at,
        solver=solver,
    )  # fmt: skip
