"""Local polynomial (LPM) and local rational (LRM) models of a frequency response.

Tacx & Oomen, Sec. IV, (6)-(13); Pintelon & Schoukens (LPM), McKelvey & Guerin 2012 (LRM),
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
  still a real segment, as Theorem 1 needs.
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import kernels
from ._checks import check_choice, check_finite, check_positive_int, is_concrete
from ._errors import InputError, InputTypeError, ShapeError


def to_variable(omega, center, spacing, variable, xp=jnp):
    """Local variable ``xi`` of the model centred at ``center`` (see the module docstring).

    ``xp`` is the array module: ``numpy`` for host data (no device round trip), else ``jnp``.
    """
    if variable == "linear":
        return (omega - center) / spacing
    return xp.tan((omega - center) / 2) / xp.tan(spacing / 2)


def from_variable(xi, center, spacing, variable):
    """Inverse of :func:`to_variable`."""
    if variable == "linear":
        return center + xi * spacing
    return center + 2 * jnp.arctan(xi * jnp.tan(spacing / 2))


class Descriptor(NamedTuple):
    """Descriptor realizations ``C (xi E - A)^{-1} B + D`` of local models (Theorem 1's (20)).

    Attributes
    ----------
    E, A : (..., K, n, n) complex arrays
    B : (..., K, n, q) complex array
    C : (..., K, p, n) complex array
    D : (..., K, p, q) complex array
    lower, upper : (K,) arrays
        Validity range (13) of each model in its variable ``xi``.
    variable : str
        ``"linear"`` or ``"bilinear"`` (see :func:`lrm`).
    """

    E: jax.Array
    A: jax.Array
    B: jax.Array
    C: jax.Array
    D: jax.Array
    lower: jax.Array
    upper: jax.Array
    variable: str


_DATA = (
    "frf", "num", "den", "trans", "noise_cov", "frf_cov", "full_rank",
    "frequency", "spacing", "scale", "lower", "upper",
)  # fmt: skip
_META = ("method", "variable", "orders", "denominator", "n_window", "dof", "dt", "sk_iterations")


@partial(jax.tree_util.register_dataclass, data_fields=list(_DATA), meta_fields=list(_META))
@dataclasses.dataclass(frozen=True)
class LocalModels:
    """Local models of a frequency response, one per bin (returned by :func:`lpm`, :func:`lrm`).

    A pytree: arrays are leaves (batched over leading dimensions like the data), the orders
    and options are static.

    Attributes
    ----------
    frf : (..., K, p, q) complex array
        The estimate at the bins, ``D_k(0)^{-1} N_k(0) = N_k(0)``.
    num, den, trans : complex arrays
        Coefficients of ``N_k``, ``D_k`` (``den[..., 0] = I``) and ``M_k`` in the scaled variable
        ``x = xi / scale``: ``(..., K, n_num + 1, p, q)``, ``(..., K, n_den + 1, p, p)``,
        ``(..., K, n_trans + 1, n_experiments, p)`` (``n_trans = -1``: no transient term).
    noise_cov : (..., K, p, p) complex array
        Estimate of the output-noise covariance of one DFT line, ``E[V V^H]``, from the residual
        and its degrees of freedom (exact in expectation for the LPM; see :func:`lrm`).
    frf_cov : (..., K, p q, p q) complex array
        Covariance of ``vec(frf)`` (row-major: entry ``(i, j)`` at ``i q + j``).
    full_rank : (..., K) bool array
        Whether the local regression had full column rank.
    frequency : (K,) array
        The bins' frequencies (rad/sample; line numbers when no frequency was given).
    spacing, scale : (K,) arrays
        Line spacing ``delta_k`` used by the local variable, and the window's ``max |xi|``.
    lower, upper : (K,) arrays
        Validity range (13) in rad/sample.
    method, variable, orders, denominator, n_window, dof, dt, sk_iterations
        How the models were fitted; ``orders = (n_num, n_den, n_trans)``; ``dof`` is the residual
        degrees of freedom of one output equation (of all of them for a scalar denominator).

    Examples
    --------
    >>> import jax, jax.numpy as jnp, numpy as np
    >>> import jaxhinf as jh
    >>> sys = jh.StateSpace([[0.9]], [[1.0]], [[0.1]], [[0.0]])
    >>> ms = jh.multisine(128, np.arange(1, 64), key=jax.random.key(0))
    >>> y = jh.simulate(sys, ms.u)                   # one period from rest: with a transient
    >>> w = 2 * np.pi * ms.bins / 128
    >>> m = jh.lrm(jh.dft(ms.u, ms.bins), jh.dft(y, ms.bins), 3, (1, 1, 1), frequency=w)
    >>> G = 0.1 / (np.exp(1j * w) - 0.9)
    >>> bool(np.max(abs(m.frf[:, 0, 0] - G) / abs(G)) < 1e-9)
    True
    >>> Gi = m.evaluate(w[:, None] + 0.37 * (w[1] - w[0]))[:, 0, 0, 0]   # between the lines
    >>> Gt = 0.1 / (np.exp(1j * (w + 0.37 * (w[1] - w[0]))) - 0.9)
    >>> bool(np.max(abs(Gi - Gt) / abs(Gt)) < 1e-9)
    True
    """

    frf: jax.Array
    num: jax.Array
    den: jax.Array
    trans: jax.Array
    noise_cov: jax.Array
    frf_cov: jax.Array
    full_rank: jax.Array
    frequency: jax.Array
    spacing: jax.Array
    scale: jax.Array
    lower: jax.Array
    upper: jax.Array
    method: str
    variable: str
    orders: tuple
    denominator: str
    n_window: int
    dof: int
    dt: float | None
    sk_iterations: int

    @property
    def frequency_hz(self):
        """Bin frequencies in Hz (``None`` without a sample time)."""
        return None if self.dt is None else self.frequency / (2 * np.pi * self.dt)

    def evaluate(self, omega) -> jax.Array:
        """Evaluate every local model at its own frequencies.

        Parameters
        ----------
        omega : array broadcastable to ``(..., K, M)``
            Frequencies (rad/sample) at which model ``k`` is evaluated: ``omega[..., k, :]``.
            A ``(M,)`` array evaluates every model at the same ``M`` frequencies.

        Returns
        -------
        (..., K, M, p, q) complex array

        Examples
        --------
        See :class:`LocalModels`.
        """
        omega = jnp.asarray(omega, self.spacing.dtype)
        omega = jnp.broadcast_to(omega, (*omega.shape[:-2], self.spacing.shape[0], omega.shape[-1]))
        xi = to_variable(omega, self.frequency[:, None], self.spacing[:, None], self.variable)
        return kernels.local_frf(self.num, self.den, xi / self.scale[:, None])

    def validity_grid(self, n: int) -> jax.Array:
        """``(K, n)`` frequencies equally spaced over each model's validity range (13).

        Parameters
        ----------
        n : int
            Points per model, both ends included.

        Examples
        --------
        See :func:`local_peak`.
        """
        n = check_positive_int("n", n, 2)
        t = jnp.linspace(0.0, 1.0, n)
        return self.lower[:, None] + t * (self.upper - self.lower)[:, None]

    def descriptor(self) -> Descriptor:
        """Descriptor realizations ``C (xi E - A)^{-1} B + D`` of every local model.

        The size is ``p (d + 1)`` for ``d = max(n_num, n_den)`` (see
        :func:`jaxhinf.kernels.local_descriptor`); ``E`` is singular. The realization is in the
        model's variable ``xi`` and comes with the validity range in ``xi``, ready for the
        generalized KYP lemma (Theorem 1).

        Examples
        --------
        >>> import jax, numpy as np
        >>> import jaxhinf as jh
        >>> ms = jh.multisine(64, np.arange(1, 32), key=jax.random.key(1))
        >>> sys = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
        >>> y = jh.simulate(sys, ms.u)
        >>> m = jh.lrm(jh.dft(ms.u, ms.bins), jh.dft(y, ms.bins), 3, (1, 1, 1),
        ...            frequency=2 * np.pi * ms.bins / 64)
        >>> r = m.descriptor()
        >>> xi = 0.3
        >>> G = r.C[5] @ np.linalg.solve(xi * r.E[5] - r.A[5], r.B[5]) + r.D[5]
        >>> w = m.frequency[5] + 2 * np.arctan(xi * np.tan(m.spacing[5] / 2))
        >>> bool(abs(G[0, 0] - 1 / (np.exp(1j * w) - 0.5)) < 1e-9)
        True
        """
        E, A, B, C, D = kernels.local_descriptor(self.num, self.den)
        E = E / self.scale[:, None, None]  # x = xi / scale
        lo = to_variable(self.lower, self.frequency, self.spacing, self.variable)
        hi = to_variable(self.upper, self.frequency, self.spacing, self.variable)
        return Descriptor(E, A, B, C, D, lo, hi, self.variable)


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
    fit = dict(fit, full_rank=fit["full_rank"] & excited)
    if solver == "qr" and is_concrete(fit["full_rank"]) and not bool(jnp.all(fit["full_rank"])):
        bad = np.asarray(at)[~np.asarray(fit["full_rank"]).reshape(-1, len(at)).all(axis=0)]
        raise InputError(
            f"the local regression is rank deficient at {bad.size} bin(s) (first: line "
            f"{bad[0]}): the {q} input(s) are not excited independently inside the window. "
            f"With {n_exp} experiment(s) a {p}x{q} estimate needs inputs that differ between "
            "experiments or lines (an orthogonal or zippered multisine), a larger window, or "
            "solver='svd' (minimum-norm solution, reported in full_rank)"
        )
    return LocalModels(
        frf=fit["num"][..., 0, :, :], num=fit["num"], den=fit["den"], trans=fit["trans"],
        noise_cov=fit["noise_cov"], frf_cov=fit["frf_cov"], full_rank=fit["full_rank"],
        frequency=jnp.asarray(center), spacing=jnp.asarray(spacing), scale=jnp.asarray(scale),
        lower=jnp.asarray(lower), upper=jnp.asarray(upper), method=method, variable=variable,
        orders=(n_num, n_den, n_trans), denominator=denominator if n_den else "none",
        n_window=n_window, dof=int(dof), dt=None if dt is None else float(dt),
        sk_iterations=sk_iterations,
    )  # fmt: skip


def lrm(
    U,
    Y,
    n_window,
    orders=(2, 2, 2),
    *,
    frequency=None,
    dt=None,
    denominator="matrix",
    sk_iterations=0,
    variable="auto",
    validity=(-0.5, 0.5),
    at=None,
    solver="qr",
    transient=True,
) -> LocalModels:
    """Local rational models ``D_k(xi)^{-1} N_k(xi)`` at every bin (Tacx & Oomen (8)-(13)).

    At bin ``k`` the lines ``k - N_W .. k + N_W`` (shifted inwards at the band edges) of every
    experiment give ``D_k Y = N_k U + M_k`` (+ noise), linear in the coefficients of (10)-(12)
    (Levy's linearization); ``sk_iterations`` Sanathanan-Koerner steps then re-weight the
    equation error by ``D_prev^{-1}`` so it approaches the output error. All bins are solved as
    one batched, column-scaled QR problem.

    Parameters
    ----------
    U : (..., n_experiments, q, K) complex array
        Input DFT lines (see :func:`dft`); ``(q, K)`` for one experiment.
    Y : (..., n_experiments, p, K) complex array
        Output DFT lines at the same frequencies. Leading batch dimensions of ``U`` and ``Y``
        broadcast (one input design, many noisy outputs).
    n_window : int
        Half-width ``N_W`` of the local window.
    orders : (int, int, int)
        ``(N_N, N_D, N_M)``: orders of the numerator, denominator and transient numerator.
        ``N_D = 0`` is the local polynomial method.
    frequency : (K,) array, optional
        Frequency of each line in rad/sample (``2 pi bins / N``), increasing. Without it the
        lines are taken as equally spaced and only ``variable="linear"`` is possible.
    dt : float, optional
        Sample time, for frequencies in Hz (``frequency_hz``).
    denominator : {"matrix", "scalar"}
        ``p x p`` matrix ``D_k`` as in (10), or a common scalar ``d_k I``.
    sk_iterations : int
        Sanathanan-Koerner iterations after the linearized solution (0: Levy only).
    variable : {"auto", "bilinear", "linear"}
        Local frequency variable (module docstring): ``"bilinear"`` is exact for sampled
        systems and is the default when ``frequency`` is given; ``"linear"`` is the paper's
        ``r``.
    validity : (float, float)
        Validity range (13) ``[r_min, r_max]`` in lines around each bin (``(-1, 1)`` in the
        paper's example; the default ``(-0.5, 0.5)`` tiles the band once).
    at : sequence of int, optional
        Indices (into the ``K`` lines) of the bins to model; all lines by default.
    solver : {"qr", "svd"}
        ``"qr"`` raises when a local regression is rank deficient; ``"svd"`` returns the
        minimum-norm solution and reports ``full_rank``.
    transient : bool
        Estimate the transient term (9) (default). ``False`` drops it (``M_k = 0``), which is
        right only for steady-state periodic data.

    Returns
    -------
    LocalModels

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
    U,
    Y,
    n_window,
    order=2,
    *,
    transient_order=None,
    frequency=None,
    dt=None,
    variable="auto",
    validity=(-0.5, 0.5),
    at=None,
    solver="qr",
    transient=True,
) -> LocalModels:
    """Local polynomial models ``G_k(xi) = sum_s G_s xi^s`` with a polynomial transient.

    The local polynomial method of Pintelon & Schoukens: (8)-(12) with ``N_D = 0``, so the
    regression is exact (no noisy regressor) and the noise-covariance estimate is unbiased.

    Parameters
    ----------
    U : (..., n_experiments, q, K) complex array
        Input DFT lines; ``(q, K)`` for one experiment.
    Y : (..., n_experiments, p, K) complex array
        Output DFT lines.
    n_window : int
        Half-width ``N_W`` of the local window.
    order : int
        Polynomial order of the frequency response.
    transient_order : int, optional
        Polynomial order of the transient (default ``order``).
    frequency : (K,) array, optional
        Frequencies in rad/sample (see :func:`lrm`).
    dt : float, optional
        Sample time, for frequencies in Hz.
    variable : {"auto", "bilinear", "linear"}
        Local frequency variable (see :func:`lrm`).
    validity : (float, float)
        Validity range in lines around each bin.
    at : sequence of int, optional
        Indices of the bins to model.
    solver : {"qr", "svd"}
        See :func:`lrm`.
    transient : bool
        Estimate the transient term (default); ``False`` for steady-state periodic data.

    Returns
    -------
    LocalModels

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


class LocalPeakResult(NamedTuple):
    """Peak of the local models over their validity ranges (returned by :func:`local_peak`).

    Attributes
    ----------
    gamma : (...) array
        Inter-grid estimate ``max_k gamma_k`` (5) of the H-infinity norm.
    frequency : (...) array
        Where it is attained, rad/sample.
    frequency_hz : (...) array or None
        The same in Hz when the models know their sample time.
    bin : (...) int array
        Index of the model (into ``models.frequency``) that attains it.
    gamma_k : (..., K) array
        Finite-frequency peak (4) of every local model over its validity range.
    frequency_k : (..., K) array
        Where each ``gamma_k`` is attained.
    gamma_at_grid : (...) array
        ``max_k sigma_max(frf_k)``: the traditional at-grid estimate.
    frequency_at_grid : (...) array
        The bin frequency of the at-grid maximum.
    """

    gamma: jax.Array
    frequency: jax.Array
    frequency_hz: jax.Array | None
    bin: jax.Array
    gamma_k: jax.Array
    frequency_k: jax.Array
    gamma_at_grid: jax.Array
    frequency_at_grid: jax.Array


def _gain(models, omega):
    """``sigma_max`` of model ``k`` at ``omega[..., k, :]`` (batch dimensions may differ)."""
    xi = to_variable(omega, models.frequency[:, None], models.spacing[:, None], models.variable)
    return kernels.sigma_max(kernels.local_frf(models.num, models.den, xi / models.scale[:, None]))


@partial(jax.jit, static_argnames=("n_grid", "n_refine"))
def _peaks(models, n_grid, n_refine):
    grid = models.validity_grid(n_grid)
    f = _gain(models, grid)  # (..., K, n_grid)
    best = jnp.argmax(f, axis=-1)
    step = (models.upper - models.lower) / (n_grid - 1)
    wbest = jnp.take_along_axis(jnp.broadcast_to(grid, f.shape), best[..., None], -1)[..., 0]
    a = jnp.maximum(wbest - step, models.lower)
    b = jnp.minimum(wbest + step, models.upper)

    def g1(omega):  # (..., K) -> (..., K)
        return _gain(models, omega[..., None])[..., 0]

    wref, fref = kernels.golden_section_max(g1, a, b, n_refine)
    fgrid = jnp.max(f, axis=-1)
    gamma_k = jnp.maximum(fgrid, fref)
    freq_k = jnp.where(fref > fgrid, wref, wbest)
    k = jnp.argmax(gamma_k, axis=-1)
    at_grid = kernels.sigma_max(models.frf)
    kg = jnp.argmax(at_grid, axis=-1)
    return (
        jnp.take_along_axis(gamma_k, k[..., None], -1)[..., 0],
        jnp.take_along_axis(freq_k, k[..., None], -1)[..., 0],
        k,
        gamma_k,
        freq_k,
        jnp.max(at_grid, axis=-1),
        models.frequency[kg],
    )


def local_peak(models: LocalModels, n_grid: int = 32, n_refine: int = 40) -> LocalPeakResult:
    """Inter-grid and at-grid peaks of local models (Tacx & Oomen (4)-(5), by gridding).

    Every model is sampled at ``n_grid`` points of its validity range (13); the best sample is
    refined by golden-section search on its neighbouring interval. This finds the global
    maximum over the range whenever the sub-grid separates the local maxima (the models are
    smooth over one line; a certified bound is the KYP issue's job). The at-grid estimate is
    the maximum of ``sigma_max`` at the bins only.

    Parameters
    ----------
    models : LocalModels
        From :func:`lpm` or :func:`lrm` (may be batched).
    n_grid : int
        Sub-grid points per validity range.
    n_refine : int
        Golden-section steps (each shrinks the bracket by 0.618).

    Returns
    -------
    LocalPeakResult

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
    >>> w = 2 * np.pi * ms.bins / 256
    >>> m = jh.lrm(jh.dft(ms.u, ms.bins), jh.dft(y, ms.bins), 4, (2, 2, 2), frequency=w)
    >>> pk = jh.local_peak(m)
    >>> true = jh.hinf_norm(sys).gamma
    >>> bool(abs(pk.gamma / true - 1) < 1e-6), bool(pk.gamma_at_grid < 0.8 * true)
    (True, True)
    """
    if not isinstance(models, LocalModels):
        raise InputTypeError(
            f"models must be LocalModels (from lpm or lrm), got {type(models).__name__}"
        )
    n_grid = check_positive_int("n_grid", n_grid, 2)
    n_refine = check_positive_int("n_refine", n_refine, 0)
    g, f, k, gk, fk, gg, fg = _peaks(models, n_grid, n_refine)
    hz = None if models.dt is None else f / (2 * np.pi * models.dt)
    return LocalPeakResult(g, f, hz, k, gk, fk, gg, fg)
