"""How much does the inter-grid estimate depend on the choice of local model?

The global estimate [TO (5)] of Tacx & Oomen is the peak of the local models, so it is only as
good as the models: at a band edge, under drift or distortion, the choices a user could
reasonably make (the transient term [TO (9)] on or off, rational or polynomial models,
neighbouring orders) can give different peaks. :func:`model_sensitivity` refits those
alternatives on the same data and reports the spread of their peaks next to the noise-level
uncertainty of the peak.
"""

from __future__ import annotations

import numpy as np
from jax.typing import ArrayLike

from .._checks import check_choice, check_finite, check_positive_int
from .._errors import InputError, ShapeError
from .._result import result
from ._fit import lpm, lrm
from ._models import to_variable

#: The spread of the peaks is reported as model-dependent above this many noise-level standard
#: deviations of the peak.
SPREAD_THRESHOLD = 3.0

#: Relative noise level below which the fit test takes the data as exact (rounding): 1e4 eps.
ROUNDING_FLOOR = 1e4 * np.finfo(float).eps


@result(static=("names", "counted", "skipped", "reference", "threshold", "alpha"))
class ModelSensitivity:
    """The spread of the inter-grid peak over local-model choices (from :func:`model_sensitivity`).

    Attributes
    ----------
    spread : numpy.float64
        ``max - min`` of the peaks of the counted models.
    relative_spread : numpy.float64
        ``spread`` over the first (the given) model's peak.
    estimates : numpy.ndarray, shape (n,)
        The peak [TO (5)] of every model (one per entry of ``names``), computed alike for all
        of them (a refined grid over the validity ranges, so the given model's entry may differ
        from a level-set or LMI value in the last digits).
    frequencies : numpy.ndarray, shape (n,)
        Where each peak lies, rad/sample.
    residual_ratio : numpy.ndarray, shape (n,)
        Each model's residual variance of its own least-squares equation (Levy's
        ``D Y - N U - M``) in the window of its peak, over what the noise alone would leave
        there: the reference variance of every line times ``||D(x_l)||_F^2 / p`` (see
        ``reference``). About 1 (or below, for extra parameters) for a model that fits.
    noise_uncertainty : numpy.float64
        The largest of ``noise_uncertainties`` over the counted models.
    noise_uncertainties : numpy.ndarray, shape (n,)
        Per model: the standard deviation of ``sigma_max`` of its FRF at its peak line, to
        first order from its ``frf_cov`` (which rests on the model's residual, so it grows
        with a misfit too).
    sensitive : numpy.bool
        ``spread > threshold * noise_uncertainty``.
    fits_noise : numpy.bool
        Whether some model passes the fit test (with ``reference="best model"`` the best
        model always does).
    names : tuple of str
        ``"lrm 2,2,2"``, ``"lrm 2,2,none"`` (no transient term), ``"lpm 2,2"``, ...; the first is
        the given model.
    counted : tuple of bool
        Which models enter the spread: those that fit to the noise level, or all of them when
        none does (the data then cannot decide between them).
    skipped : tuple of str
        Alternatives that could not be fitted (no degrees of freedom left, rank deficient).
    reference : {"period-to-period noise", "best model"}
        ``"period-to-period noise"`` (the sample variance over the periods) or ``"best model"``
        (the smallest output-noise variance a model implies, with a single period).
    threshold, alpha : float
        The rule for ``sensitive`` and the level of the fit test.

    See Also
    --------
    model_sensitivity : which returns it.
    hinf_from_local_models : the estimate of one model choice, whose spread this measures.
    hinf_from_records : which reports it (``report["model_sensitivity"]``) and warns.

    Examples
    --------
    >>> import numpy as np, scipy.signal
    >>> import jaxhinf as jh
    >>> rng = np.random.default_rng(0)
    >>> N, P, lines = 64, 3, np.arange(1, 25)                    # 3 steady-state periods
    >>> spec = np.zeros(N // 2 + 1, complex)
    >>> spec[lines] = np.exp(2j * np.pi * rng.random(lines.size))
    >>> u = np.tile(np.fft.irfft(spec, N), P + 1)                # + a transient period
    >>> y = scipy.signal.lfilter([0.0, 0.5], [1.0, -0.5], u)     # first order
    >>> y = y + 1e-3 * rng.standard_normal(y.size)
    >>> cut = lambda x: np.fft.fft(x[N:].reshape(1, P, 1, N), axis=-1)[..., lines] / np.sqrt(N)
    >>> s = jh.model_sensitivity(cut(u), cut(y), 4, frequency=2 * np.pi * lines / N,
    ...                          orders=(1, 1, 1))
    >>> s.names
    ('lrm 1,1,1', 'lrm 1,1,none', 'lrm 2,2,2', 'lpm 1,1')
    >>> s.counted                          # the LPM does not fit the pole to the noise level
    (True, True, True, False)
    >>> bool(s.spread < s.threshold * s.noise_uncertainty) == (not s.sensitive)
    True
    """

    _summary = ("sensitive", "spread", "noise_uncertainty", "estimates", "names")

    spread: np.ndarray
    relative_spread: np.ndarray
    estimates: np.ndarray
    frequencies: np.ndarray
    residual_ratio: np.ndarray
    noise_uncertainty: np.ndarray
    noise_uncertainties: np.ndarray
    sensitive: np.ndarray
    fits_noise: np.ndarray
    names: tuple
    counted: tuple
    skipped: tuple
    reference: str
    threshold: float
    alpha: float

    def as_dict(self) -> dict:
        """Plain Python numbers, for a JSON report."""
        return {
            "spread": float(self.spread),
            "relative_spread": float(self.relative_spread),
            "noise_uncertainty": float(self.noise_uncertainty),
            "threshold": self.threshold,
            "sensitive": bool(self.sensitive),
            "estimates": {n: float(g) for n, g in zip(self.names, self.estimates, strict=True)},
            "frequencies_rad_per_sample": {
                n: float(w) for n, w in zip(self.names, self.frequencies, strict=True)
            },
            "residual_ratio": {
                n: float(r) for n, r in zip(self.names, self.residual_ratio, strict=True)
            },
            "counted": [n for n, c in zip(self.names, self.counted, strict=True) if c],
            "skipped": list(self.skipped),
            "reference": self.reference,
            "fits_noise": bool(self.fits_noise),
        }


def _name(method, orders, transient):
    t = str(orders[-1]) if transient else "none"
    return f"{method} {','.join(map(str, orders[:-1]))},{t}"


def _candidates(method, orders):
    """``(method, orders, transient)`` of the given model, then its reasonable alternatives."""
    if method == "lrm":
        n, d, t = orders
        out = [("lrm", (n, d, t), True), ("lrm", (n, d, t), False)]
        if n >= 1 and d >= 2 and t >= 1:
            out.append(("lrm", (n - 1, d - 1, t - 1), True))
        out.append(("lrm", (n + 1, d + 1, t + 1), True))
        out.append(("lpm", (max(n, 1), t), True))
    else:
        o, t = orders
        out = [("lpm", (o, t), True), ("lpm", (o, t), False)]
        if o >= 1 and t >= 1:
            out.append(("lpm", (o - 1, t - 1), True))
        out.append(("lpm", (o + 1, t + 1), True))
        out.append(("lrm", (max(o, 1), max(o, 1), t), True))
    seen, unique = set(), []
    for c in out:
        if c not in seen:
            seen.add(c)
            unique.append(c)
    return unique


def _fit(method, orders, transient, U, Y, n_window, w, dt):
    if method == "lrm":
        return lrm(U, Y, n_window, orders, frequency=w, dt=dt, transient=transient)
    return lpm(U, Y, n_window, orders[0], transient_order=orders[1], frequency=w, dt=dt,
               transient=transient)  # fmt: skip


def _sigma(G):
    return np.linalg.svd(G, compute_uv=False)[..., 0]


def grid_peak(models, n_grid=17, n_refine=2):
    """``(gamma, frequency, bin)``: the largest ``sigma_max`` of the models on their validity
    grids, refined ``n_refine`` times around the best point (each pass ``n_grid`` points between
    the best point's neighbours)."""
    g = np.asarray(models.validity_grid(n_grid))  # (K, n)
    s = _sigma(np.asarray(models.evaluate(g)))
    # a model with a pole on its range peaks at inf (a finding); nan (0 / 0) is no peak
    s = np.where(np.asarray(models.full_rank)[:, None] & ~np.isnan(s), s, -np.inf)
    k, j = np.unravel_index(int(np.argmax(s)), s.shape)
    best, where = float(s[k, j]), float(g[k, j])
    row = g[k]
    for _ in range(n_refine):
        lo, hi = row[max(j - 1, 0)], row[min(j + 1, row.size - 1)]
        row = np.linspace(lo, hi, n_grid)
        sk = _sigma(np.asarray(models.evaluate(np.broadcast_to(row, g.shape)))[k])
        j = int(np.argmax(sk))
        if sk[j] > best:
            best, where = float(sk[j]), float(row[j])
    return best, where, int(k)


def _window(K, n_window, k):
    W = 2 * n_window + 1
    start = min(max(k - n_window, 0), K - W)
    return np.arange(start, start + W)


def _equation_error(models, U, Y, w, k):
    """Levy's equation error ``D(x) Y - N(x) U - M(x)`` of model ``k`` over its window.

    Returns its sum of squares (all experiments, outputs and window lines), the gain
    ``||D(x_l)||_F^2 / p`` of every window line (the factor by which the equation scales the
    variance of one output's noise at that line) and the window's lines.
    """
    lines = _window(U.shape[-1], models.n_window, k)
    xi = to_variable(w[lines], float(models.frequency[k]), float(models.spacing[k]),
                     models.variable, xp=np)  # fmt: skip
    x = xi / float(models.scale[k])
    num, den = np.asarray(models.num)[k], np.asarray(models.den)[k]
    powers = x[:, None] ** np.arange(max(num.shape[0], den.shape[0]))[None]  # (W, n + 1)
    Dx = np.einsum("ws,sij->wij", powers[:, : den.shape[0]], den)  # (W, p, p)
    Nx = np.einsum("ws,sij->wij", powers[:, : num.shape[0]], num)  # (W, p, q)
    Ul, Yl = U[..., lines], Y[..., lines]  # (E, q, W), (E, p, W)
    r = np.einsum("wij,ejw->ewi", Dx, Yl) - np.einsum("wij,ejw->ewi", Nx, Ul)  # (E, W, p)
    trans = np.asarray(models.trans)[k]  # (n_trans + 1, E, p)
    if trans.shape[0]:
        r = r - np.einsum("ws,sei->ewi", powers[:, : trans.shape[0]], trans)
    gain = np.sum(np.abs(Dx) ** 2, axis=(1, 2)) / Dx.shape[-1]
    return float(np.sum(np.abs(r) ** 2)), gain, lines


def _peak_std(models, k):
    """First-order standard deviation of ``sigma_max(frf[k])`` from ``frf_cov[k]``."""
    G = np.asarray(models.frf)[k]
    u, _, vh = np.linalg.svd(G)
    a = np.outer(np.conj(u[:, 0]), np.conj(vh[0])).ravel()  # d sigma = Re(a^T vec(dG))
    C = np.asarray(models.frf_cov)[k]
    return float(np.sqrt(max(np.real(a @ C @ np.conj(a)), 0.0) / 2))


def model_sensitivity(
    U: ArrayLike,
    Y: ArrayLike,
    n_window: int,
    *,
    frequency: ArrayLike,
    method: str = "lrm",
    orders: tuple[int, ...] | None = None,
    dt: float | None = None,
    threshold: float = SPREAD_THRESHOLD,
    alpha: float = 0.01,
) -> ModelSensitivity:
    """The spread of the inter-grid peak over the local-model choices a user could make.

    The given model and its alternatives are fitted to the same (period-averaged) lines: the
    transient term off; the orders one lower and one higher; the other family (LPM for an LRM
    and vice versa, same orders). Every model's peak [TO (5)] is computed the same way (its validity
    grid, refined twice around the best point). Not every alternative fits: at a resonance the
    LPM leaves a residual far above the noise. A model counts in the spread when the residual
    of its own least-squares equation (Levy's ``D Y - N U - M``, the criterion the fit
    minimizes) in the window of its peak passes the F test at level ``alpha`` against what the
    noise alone would leave there: the sample variance over the periods (``U``, ``Y`` with two
    or more periods) of every line, scaled by ``||D(x_l)||_F^2 / p``. With one period the
    reference is the best model's implied noise variance. (The output error
    ``Y - D^{-1}(N U + M)`` is no good here: an over-parameterized Levy fit places a nearly
    cancelling pole-zero pair that weights some lines down, and its output error there is
    several times the noise although the model is right.) When no model passes (nonlinear
    distortion, drift, orders too low) the data cannot tell the models apart and all of them
    count.

    The estimate is called model-dependent (``sensitive``) when the spread exceeds
    ``threshold`` (3 by default) times the noise-level standard deviation of the peak: the
    first-order standard deviation of ``sigma_max`` at each counted model's peak line, the
    largest of them. On 80 clean periodic records of a first-order system and of a resonance
    (5 periods, noise 0.1 % of the output, 98 lines, window 8) the spread was at most 2.5 of
    these standard deviations (median 0.4 and 0.9).

    Parameters
    ----------
    U : array_like
        Input DFT lines of every period (``dft(split_periods(u, P))`` at the used lines),
        complex, shape ``(n_experiments, n_periods, q, K)``.
    Y : array_like
        Output DFT lines, complex, shape ``(n_experiments, n_periods, p, K)``.
    n_window : int
        Half-width of the local window.
    frequency : array_like, shape (K,)
        The lines' frequencies, rad/sample.
    method : {"lrm", "lpm"}, optional
        The given model's family (default ``"lrm"``).
    orders : tuple of int, optional
        ``(n_num, n_den, n_trans)`` for ``"lrm"`` (default ``(2, 2, 2)``),
        ``(order, transient_order)`` for ``"lpm"`` (default ``(2, 2)``).
    dt : float, optional
        Sample time (passed to the models).
    threshold : float, optional
        The rule for ``sensitive``, in noise standard deviations (default 3).
    alpha : float, optional
        Level of the fit test (default 0.01).

    Returns
    -------
    result : ModelSensitivity
        Every model's name, peak and fit test, the ``spread`` of the counted peaks, the
        noise-level standard deviation it is compared with, and the verdict ``sensitive``.

    See Also
    --------
    ModelSensitivity : what it returns.
    hinf_from_local_models : the estimate of one model choice.
    lrm, lpm : the model families it compares.
    hinf_from_records : which runs this check on measured records.

    Examples
    --------
    >>> import numpy as np, scipy.signal
    >>> import jaxhinf as jh
    >>> rng = np.random.default_rng(0)
    >>> N, P, lines = 64, 3, np.arange(1, 25)                    # 3 steady-state periods
    >>> spec = np.zeros(N // 2 + 1, complex)
    >>> spec[lines] = np.exp(2j * np.pi * rng.random(lines.size))
    >>> u = np.tile(np.fft.irfft(spec, N), P + 1)                # + a transient period
    >>> y = scipy.signal.lfilter([0.0, 0.5], [1.0, -0.5], u)     # first order
    >>> y = y + 1e-3 * rng.standard_normal(y.size)
    >>> cut = lambda x: np.fft.fft(x[N:].reshape(1, P, 1, N), axis=-1)[..., lines] / np.sqrt(N)
    >>> s = jh.model_sensitivity(cut(u), cut(y), 4, frequency=2 * np.pi * lines / N,
    ...                          orders=(1, 1, 1))
    >>> bool(s.sensitive), s.reference
    (False, 'period-to-period noise')
    """
    check_choice("method", method, ("lrm", "lpm"))
    n_window = check_positive_int("n_window", n_window)
    U, Y = np.asarray(U), np.asarray(Y)
    if U.ndim != 4 or Y.ndim != 4 or U.shape[:2] != Y.shape[:2] or U.shape[-1] != Y.shape[-1]:
        raise ShapeError(
            "U must be (n_experiments, n_periods, q, K) and Y (n_experiments, n_periods, p, K) "
            f"with the same experiments, periods and K, got U {U.shape} and Y {Y.shape}"
        )
    check_finite("U", U)
    check_finite("Y", Y)
    want = 3 if method == "lrm" else 2
    if orders is None:
        orders = (2,) * want
    if not isinstance(orders, (tuple, list)) or len(orders) != want:
        raise InputError(
            f"orders for {method} must have {want} entries "
            f"({'n_num, n_den, n_trans' if want == 3 else 'order, transient_order'}), got "
            f"{orders!r}"
        )
    orders = tuple(check_positive_int(f"orders[{i}]", v, 0) for i, v in enumerate(orders))
    if not threshold > 0:
        raise InputError(f"threshold must be positive, got {threshold!r}")
    if not 0 < alpha < 1:
        raise InputError(f"alpha must lie strictly between 0 and 1, got {alpha!r}")
    from scipy.special import fdtri  # the F quantile; scipy.stats costs 0.5 s to import

    E, P = U.shape[:2]
    p = Y.shape[-2]
    w = np.asarray(frequency, float)
    Um, Ym = U.mean(axis=1), Y.mean(axis=1)  # (E, channels, K)
    fits, skipped = [], []
    for i, (m, o, tr) in enumerate(_candidates(method, orders)):
        try:
            models = _fit(m, o, tr, Um, Ym, n_window, w, dt)
        except InputError:
            if i == 0:  # the given model must fit
                raise
            skipped.append(_name(m, o, tr))
            continue
        gamma, where, k = grid_peak(models)
        sse, gain, lines = _equation_error(models, Um, Ym, w, k)
        dof = max(models.dof * (1 if models.denominator == "scalar" else p), 1)
        fits.append((_name(m, o, tr), models, gamma, where, k, sse / dof, dof, gain, lines))

    # rounding: exact (noise-free, steady-state) data leave residuals of ~10 eps^2 |Y|^2; a
    # noise below ROUNDING_FLOOR |Y| is taken as that floor, so exact data do not fail the test
    floor = ROUNDING_FLOOR**2 * np.mean(np.abs(Ym) ** 2, axis=(0, 1))  # (K,)
    ratios, ok = [], []
    if P >= 2:
        reference = "period-to-period noise"
        dev = Y - Ym[:, None]
        # (K,): noise variance of one averaged line of one output and experiment
        var_line = np.sum(np.abs(dev) ** 2, axis=(0, 1, 2)) / (E * (P - 1) * P * p)
        var_line = np.maximum(var_line, floor)
        for *_, var, dof, gain, lines in fits:
            # the equation error's expected variance if the model were right: the noise
            # variance of every line, scaled by the model's denominator there
            v_ref = float(np.mean(var_line[lines] * gain))
            ratio = var / v_ref if v_ref > 0 else (np.inf if var > 0 else 1.0)
            ratios.append(ratio)
            ok.append(bool(ratio <= fdtri(2 * dof, 2 * E * (P - 1) * p * lines.size, 1 - alpha)))
    else:
        reference = "best model"
        # each model's estimate of the output-noise variance, its denominator divided out
        noise = [
            max(var / float(np.mean(gain)), float(np.mean(floor[lines])))
            for *_, var, _, gain, lines in fits
        ]
        j = int(np.argmin(noise))
        for v, (*_, dof, _, _) in zip(noise, fits, strict=True):
            ratio = v / noise[j] if noise[j] > 0 else (np.inf if v > 0 else 1.0)
            ratios.append(ratio)
            ok.append(bool(ratio <= fdtri(2 * dof, 2 * fits[j][6], 1 - alpha)))
    fits_noise = any(ok)
    counted = tuple(ok) if fits_noise else (True,) * len(fits)
    est = np.array([f[2] for f in fits])
    chosen = est[np.array(counted)]
    spread = float(chosen.max() - chosen.min())
    base = fits[0]
    sds = np.array([_peak_std(f[1], f[4]) for f in fits])
    sd = float(np.max(sds[np.array(counted)]))
    return ModelSensitivity(
        spread=np.float64(spread), relative_spread=np.float64(spread / base[2] if base[2] else 0),
        estimates=est, frequencies=np.array([f[3] for f in fits]),
        residual_ratio=np.array(ratios, float), noise_uncertainty=np.float64(sd),
        noise_uncertainties=sds,
        sensitive=np.bool_(spread > threshold * sd), fits_noise=np.bool_(fits_noise),
        names=tuple(f[0] for f in fits), counted=counted, skipped=tuple(skipped),
        reference=reference, threshold=float(threshold), alpha=float(alpha),
    )  # fmt: skip
