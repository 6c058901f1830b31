"""The container of local models (:class:`LocalModels`), their descriptor realization and the local variable.

[TO (7)-(13)] (Tacx & Oomen): the model of bin ``k`` is ``N_k(x) / D_k(x)`` in the local
variable ``x`` of :func:`to_variable` (``"linear"`` or ``"bilinear"``, see :func:`jaxhinf.lrm`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .. import kernels
from .._checks import check_positive_int
from .._result import result


def to_variable(omega, center, spacing, variable, xp=jnp):
    """Local variable ``xi`` of the model centred at ``center`` (see the module docstring).

    ``xp`` is the array module: ``numpy`` for host data (no device round trip), else ``jnp``.
    """
    if variable == "linear":
        return (omega - center) / spacing
    if xp is jnp:
        return _to_bilinear(omega, center, spacing)
    return xp.tan((omega - center) / 2) / xp.tan(spacing / 2)


def from_variable(xi, center, spacing, variable):
    """Inverse of :func:`to_variable`."""
    if variable == "linear":
        return center + xi * spacing
    return _from_bilinear(xi, center, spacing)


# jitted: eagerly, each of the four operations is a program of its own to compile (or to load
# from the persistent cache) for every shape, and a command calls these at a dozen shapes
@jax.jit
def _to_bilinear(omega, center, spacing):
    return jnp.tan((omega - center) / 2) / jnp.tan(spacing / 2)


@jax.jit
def _from_bilinear(xi, center, spacing):
    return center + 2 * jnp.arctan(xi * jnp.tan(spacing / 2))


@result(static=("variable",))
class Descriptor:
    """Descriptor realizations ``C (xi E - A)^{-1} B + D`` of local models ([TO (20)]).

    The form [TO] Theorem 1 [1]_ takes: one realization per bin, returned by
    :meth:`LocalModels.descriptor`, in the model's own variable ``xi``.

    Attributes
    ----------
    E, A : jax.Array, shape (..., K, n, n)
        Complex: the pencil ``xi E - A`` of every bin's realization (``E`` is singular).
    B : jax.Array, shape (..., K, n, q)
        Complex: the input matrix of every realization.
    C : jax.Array, shape (..., K, p, n)
        Complex: the output matrix of every realization.
    D : jax.Array, shape (..., K, p, q)
        Complex: the feedthrough of every realization.
    lower, upper : jax.Array, shape (K,)
        Validity range [TO (13)] of each model in its variable ``xi``.
    variable : {"linear", "bilinear"}
        The models' local variable ``xi`` (see :func:`lrm`).

    See Also
    --------
    LocalModels : whose ``descriptor()`` returns it.
    finite_frequency_linf : the peak [TO (4)] of each realization on ``[lower, upper]``.
    hinf_from_local_models : the same for all models at once, and their maximum [TO (5)].

    References
    ----------
    .. [1] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of
       local parametric models." Theorem 1, (20).

    Examples
    --------
    >>> import jax, numpy as np
    >>> import jaxhinf as jh
    >>> sys = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> ms = jh.multisine(128, np.arange(1, 64), key=jax.random.key(0))
    >>> U, Y = jh.dft(ms.u, ms.bins), jh.dft(jh.simulate(sys, ms.u), ms.bins)
    >>> models = jh.lrm(U, Y, 3, (1, 1, 1), frequency=2 * np.pi * ms.bins / 128)
    >>> d = models.descriptor()  # one realization per bin, for [TO] Theorem 1
    >>> d.E.shape, d.B.shape, d.variable
    ((63, 2, 2), (63, 2, 1), 'bilinear')
    """

    _summary = ("A", "lower", "upper", "variable")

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


@result(static=_META)
class LocalModels:
    """Local models of a frequency response, one per bin (returned by :func:`lpm`, :func:`lrm`).

    A pytree: arrays are leaves (batched over leading dimensions like the data), the orders
    and options are static.

    Attributes
    ----------
    frf : jax.Array, shape (..., K, p, q)
        Complex: the estimate at the bins, ``D_k(0)^{-1} N_k(0) = N_k(0)``.
    num, den, trans : jax.Array
        Complex coefficients of ``N_k``, ``D_k`` (``den[..., 0] = I``) and ``M_k`` in the scaled
        variable ``x = xi / scale``: ``(..., K, n_num + 1, p, q)``, ``(..., K, n_den + 1, p, p)``,
        ``(..., K, n_trans + 1, n_experiments, p)`` (``n_trans = -1``: no transient term).
    noise_cov : jax.Array, shape (..., K, p, p)
        Complex estimate of the output-noise covariance of one DFT line, ``E[V V^H]``, from the
        residual and its degrees of freedom (exact in expectation for the LPM; see :func:`lrm`).
    frf_cov : jax.Array, shape (..., K, p q, p q)
        Complex covariance of ``vec(frf)`` (row-major: entry ``(i, j)`` at ``i q + j``).
    full_rank : jax.Array of bool, shape (..., K)
        Whether the local regression had full column rank.
    frequency : jax.Array, shape (K,)
        The bins' frequencies (rad/sample; line numbers when no frequency was given).
    spacing, scale : jax.Array, shape (K,)
        Line spacing ``delta_k`` used by the local variable, and the window's ``max |xi|``.
    lower, upper : jax.Array, shape (K,)
        Validity range [TO (13)] in rad/sample.
    method : {"lrm", "lpm"}
        How the models were fitted: the function that fitted them.
    variable : {"linear", "bilinear"}
        The local variable ``xi`` (``"auto"`` resolved; see :func:`lrm`).
    orders : tuple of int
        ``(n_num, n_den, n_trans)``.
    denominator : {"matrix", "scalar", "none"}
        The denominator ``D_k`` (``"none"`` when ``n_den = 0``: the LPM).
    n_window : int
        Half-width ``N_W`` of the local window.
    dof : int
        The residual degrees of freedom of one output equation (of all of them for a scalar
        denominator).
    dt : float or None
        Sample time, for frequencies in Hz (``None`` when not given).
    sk_iterations : int
        Sanathanan-Koerner iterations after the linearized solution.

    See Also
    --------
    lrm, lpm : which return it.
    local_peak, hinf_from_local_models : the models' peak [TO (5)] between the lines.
    Descriptor : the realizations of :meth:`descriptor`, for the KYP LMI.
    FrfEstimate : the plain FRF at the lines (:func:`etfe`, :func:`h1`).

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
    >>> s = m.sigma_max(w[:, None] + 0.37 * (w[1] - w[0]))[:, 0]      # the gain: |G| for SISO
    >>> bool(np.max(abs(s - abs(Gt)) / abs(Gt)) < 1e-9)
    True
    """

    _summary = ("frf", "full_rank", "method", "orders", "n_window", "dt")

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
    def frequency_hz(self) -> jax.Array | None:
        """Bin frequencies in Hz (``None`` without a sample time)."""
        return None if self.dt is None else self.frequency / (2 * np.pi * self.dt)

    def evaluate(self, omega: ArrayLike) -> jax.Array:
        """Evaluate every local model at its own frequencies.

        Parameters
        ----------
        omega : array_like, shape (..., K, M)
            Frequencies (rad/sample) at which model ``k`` is evaluated: ``omega[..., k, :]``;
            any array broadcastable to ``(..., K, M)``. A ``(M,)`` array evaluates every model
            at the same ``M`` frequencies.

        Returns
        -------
        frf : jax.Array, shape (..., K, M, p, q)
            Complex: model ``k``'s frequency response at ``omega[..., k, m]``.

        Examples
        --------
        See :class:`LocalModels`.
        """
        omega = jnp.asarray(omega, self.spacing.dtype)
        omega = jnp.broadcast_to(omega, (*omega.shape[:-2], self.spacing.shape[0], omega.shape[-1]))
        xi = to_variable(omega, self.frequency[:, None], self.spacing[:, None], self.variable)
        return kernels.local_frf(self.num, self.den, xi / self.scale[:, None])

    def sigma_max(self, omega: ArrayLike) -> jax.Array:
        """The largest singular value of every local model at its own frequencies.

        Parameters
        ----------
        omega : array_like, shape (..., K, M)
            As for :meth:`evaluate` (broadcastable to ``(..., K, M)``).

        Returns
        -------
        gain : jax.Array, shape (..., K, M)
            ``sigma_max`` of :meth:`evaluate` (the gain a figure of the models draws).

        Examples
        --------
        See :class:`LocalModels`.
        """
        return jnp.linalg.svd(self.evaluate(omega), compute_uv=False)[..., 0]

    def validity_grid(self, n: int) -> jax.Array:
        """``(K, n)`` frequencies equally spaced over each model's validity range [TO (13)].

        Parameters
        ----------
        n : int
            Points per model, both ends included.

        Returns
        -------
        omega : jax.Array, shape (K, n)
            Row ``k`` runs from ``lower[k]`` to ``upper[k]`` (rad/sample): the argument
            :meth:`evaluate` and :meth:`sigma_max` take.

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
        generalized KYP lemma ([TO] Theorem 1).

        Returns
        -------
        realizations : Descriptor
            ``E, A, B, C, D`` of every bin's model (``(K, n, n)`` to ``(K, p, q)``) and its
            validity range ``lower``, ``upper`` in ``xi``: the arguments of
            :func:`finite_frequency_linf`.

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
