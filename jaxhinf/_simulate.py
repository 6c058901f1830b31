"""Lifted (Toeplitz) finite-time representation and exact simulation at the user boundary.

[O14 (13)] and [O14 (18)]: on ``N`` samples a system with ``q`` inputs and ``p`` outputs is the
block lower-triangular Toeplitz matrix of its Markov parameters acting on the stacked signal;
its transpose is applied by time reversal, [O14 (15)] and [O14 (19)-(21)].
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from . import kernels
from ._checks import check_choice, check_finite, check_ndim, check_positive_int
from ._deprecation import keyword_only_after
from ._errors import SampleTimeError, ShapeError
from ._host import host_signal
from ._system._statespace import StateSpace, SystemLike, as_statespace

SIMULATION_METHODS = ("auto", "scan", "lifted", "fft", "dense")


def _discrete(sys, name: str = "sys") -> StateSpace:
    sys = as_statespace(sys)
    if sys.dt is None:
        raise SampleTimeError(
            f"{name} must be a discrete-time system; discretize it first with jaxhinf.c2d"
        )
    # systems built by c2d or interconnections skip the constructor's checks (pytree unflatten)
    for label, X in zip("ABCD", (sys.A, sys.B, sys.C, sys.D)):
        check_finite(f"{name}.{label}", X)
    return sys


def markov(sys: StateSpace, N: int) -> jax.Array:
    """Markov parameters ``h_0 = D``, ``h_k = C A^{k-1} B`` for ``k < N``: shape ``(..., N, p, q)``.

    Parameters
    ----------
    sys : StateSpace
        A discrete-time system (batch dimensions lead).
    N : int
        Number of Markov parameters.

    Returns
    -------
    h : (..., N, p, q) array
        ``h[k, i, j]`` is the response of output ``i`` at sample ``k`` to a unit impulse at
        sample 0 on input ``j`` (the ``delta_k`` of the lifted matrix [O14 (13)]).

    See Also
    --------
    lifted_matrix : the Toeplitz matrix of these parameters.
    toeplitz_matvec, toeplitz_rmatvec : its products with signals, and the transposed ones.
    simulate : the response to any input, from the state-space matrices.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> jh.markov(g, 4)[:, 0, 0].tolist()
    [0.0, 1.0, 0.5, 0.25]
    """
    sys = _discrete(sys)
    N = check_positive_int("N", N)
    return kernels.markov(sys.A, sys.B, sys.C, sys.D, N)


def _markov_arg(name: str, h) -> jax.Array:
    h = jnp.asarray(h)
    check_ndim(name, h, 3, "(..., N, p, q) (Markov parameters)")
    check_finite(name, h)
    return h


def lifted_matrix(sys_or_markov: SystemLike | ArrayLike, N: int) -> jax.Array:
    """The ``(p N) x (q N)`` block lower-triangular Toeplitz matrix of [O14 (13)]/[O14 (18)].

    Channel-major layout: block ``(i, j)`` is the ``N x N`` Toeplitz matrix of ``h[:, i, j]``,
    so it multiplies ``u.reshape(..., q * N)`` for ``u`` of shape ``(..., q, N)``.

    Parameters
    ----------
    sys_or_markov : StateSpace or array_like
        A discrete-time system, or Markov parameters ``(..., Nh, p, q)``.
    N : int
        Number of samples.

    Returns
    -------
    T : (..., p N, q N) array
        The lifted matrix ``Delta`` of [1]_: ``T @ u.reshape(..., q * N)`` is the response from
        rest, channel-major.

    See Also
    --------
    simulate : the same response without forming the matrix.
    toeplitz_matvec, toeplitz_rmatvec : products with it and its transpose, by FFT.
    markov : the Markov parameters of its blocks.
    finite_time_norm : its largest singular value, by ARPACK.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven H∞
       norm estimation of multivariable systems with application to robust active vibration
       isolation," IEEE Trans. Control Syst. Technol., 2014, doi:10.1109/TCST.2014.2303047.
       (13), (18).

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[1.0]])
    >>> jh.lifted_matrix(g, 3).tolist()
    [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.5, 1.0, 1.0]]
    """
    N = check_positive_int("N", N)
    if isinstance(sys_or_markov, jax.Array | np.ndarray):
        h = _markov_arg("sys_or_markov", sys_or_markov)
    else:
        h = markov(sys_or_markov, N)
    return kernels.lifted_matrix(h, N)


def _check_batches(h, x, name: str) -> None:
    try:
        jnp.broadcast_shapes(h.shape[:-3], x.shape[:-2])
    except ValueError as err:
        raise ShapeError(
            f"batch dimensions do not broadcast: h {h.shape[:-3]} (shape {h.shape}), "
            f"{name} {x.shape[:-2]} (shape {x.shape})"
        ) from err


def _signal_arg(name: str, x, channels: int, what: str) -> tuple[jax.Array, bool]:
    """The checked device array, and whether it aliases the caller's buffer (``_host``)."""
    x, aliased = host_signal(x)
    check_ndim(name, x, 2, f"(..., {what}, N)")
    if x.shape[-2] != channels:
        raise ShapeError(
            f"{name} must have {channels} {what} channels (shape (..., {channels}, N)), got {x.shape}"
        )
    if x.shape[-1] == 0:
        raise ShapeError(f"{name} must have at least one sample (N >= 1), got shape {x.shape}")
    check_finite(name, x)
    return x, aliased


def _released(y: jax.Array, aliased: bool) -> jax.Array:
    # the caller may refill an aliased input as soon as we return
    return y.block_until_ready() if aliased else y


def toeplitz_matvec(h: ArrayLike, u: ArrayLike, method: str = "fft") -> jax.Array:
    """Apply the lifted operator of Markov parameters ``h`` (..., Nh, p, q) to ``u`` (..., q, N).

    Exact linear convolution (zero initial state); batch dimensions broadcast. ``h`` may be
    computed (:func:`markov`) or measured (an estimated impulse response). ``method`` is
    ``"fft"`` (zero-padded FFT, O(N log N)) or ``"dense"`` (lifted matrix product, a reference).

    Returns
    -------
    y : (..., p, N) array
        ``Delta u``, the lifted operator [O14 (18)] applied to ``u``.

    See Also
    --------
    toeplitz_rmatvec : the transposed product.
    lifted_matrix : the operator as a matrix.
    markov : the Markov parameters of a model.
    simulate : the same response from the state-space matrices.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> h = jh.markov(jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]]), 8)
    >>> jh.toeplitz_matvec(h, [[1.0, 0.0, 0.0]]).tolist()
    [[0.0, 1.0, 0.5]]
    """
    h = _markov_arg("h", h)
    u, aliased = _signal_arg("u", u, h.shape[-1], "input")
    _check_batches(h, u, "u")
    check_choice("method", method, ("fft", "dense"))
    return _released(kernels.toeplitz_matvec(h, u, method), aliased)


def toeplitz_rmatvec(h: ArrayLike, y: ArrayLike, method: str = "fft") -> jax.Array:
    """Apply the transposed lifted operator to ``y`` (..., p, N) by time reversal.

    ``x = T_qN T(h~) T_pN y``: reverse ``y`` in time, filter it with the transposed system
    (``h~[k] = h[k]^T``), reverse the result: [O14 (15)] and [O14 (19)-(21)] [1]_. ``method`` as
    for :func:`toeplitz_matvec`.

    Returns
    -------
    x : (..., q, N) array
        ``Delta^T y``, the transposed lifted operator applied to ``y``.

    See Also
    --------
    toeplitz_matvec : the forward product.
    lifted_matrix : the operator as a matrix (its transpose is ``T.mT``).
    markov : the Markov parameters of a model.
    simulate : the forward response from the state-space matrices.
    power_iteration : the same time reversal done with experiments on the system.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven H∞
       norm estimation of multivariable systems with application to robust active vibration
       isolation," IEEE Trans. Control Syst. Technol., 2014, doi:10.1109/TCST.2014.2303047.
       (15), (19)-(21).

    Examples
    --------
    >>> import jaxhinf as jh
    >>> h = jh.markov(jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]]), 8)
    >>> jh.toeplitz_rmatvec(h, [[0.0, 0.0, 1.0]]).tolist()
    [[0.5, 1.0, 0.0]]
    """
    h = _markov_arg("h", h)
    y, aliased = _signal_arg("y", y, h.shape[-2], "output")
    _check_batches(h, y, "y")
    check_choice("method", method, ("fft", "dense"))
    return _released(kernels.toeplitz_rmatvec(h, y, method), aliased)


def auto_method(N: int, n_states: int) -> str:
    # Measured on CPU (bench/simulation.py, batches of 1000 records): the dense product wins only
    # for very short records; the block-lifted recursion otherwise, and its cost does not grow
    # with log N. For a single record the state recursion ("scan") runs and compiles faster;
    # "auto" does not see the batch (an Experiment is vmapped), so it takes the batched choice.
    if N <= 64:
        return "dense"
    return "lifted"


@keyword_only_after(3, ("method", "block_length"))
def simulate(
    sys: StateSpace,
    u: ArrayLike,
    x0: ArrayLike | None = None,
    *,
    method: str = "auto",
    block_length: int | None = None,
) -> jax.Array:
    """Exact response of a discrete-time system to ``u`` (..., q, N), from rest or from ``x0``.

    Parameters
    ----------
    sys : StateSpace
        Discrete-time system; its batch dimensions broadcast against those of ``u``/``x0``.
    u : array_like, shape (..., q, N)
        Input signals.
    x0 : array_like, shape (..., n), optional
        Initial state; ``None`` (the default) is the system at rest (the finite-time operator
        [O14 (13)]).
    method : str, optional
        ``"scan"`` (state recursion), ``"lifted"`` (block-lifted recursion: batched matrix
        products over chunks of ``block_length`` samples), ``"fft"`` (Toeplitz product by FFT
        from the Markov parameters), ``"dense"`` (lifted matrix times stacked signal, small
        ``N``) or ``"auto"`` (the default). All are exact to rounding.
    block_length : int or None, optional
        Chunk length of ``"lifted"`` (default chosen from ``N``, the order and the numbers of
        inputs and outputs: ``kernels.default_block_length``).

    Returns
    -------
    y : (..., p, N) array
        The output record, one sample per input sample; batch dimensions are those of ``sys``,
        ``u`` and ``x0`` broadcast.

    See Also
    --------
    lifted_matrix : the same map from rest as a matrix, for small ``N``.
    toeplitz_matvec, toeplitz_rmatvec : the response from Markov parameters, and the transposed one.
    markov : the impulse response.
    Experiment : fixed-length records with output noise, for the power iterations.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> jh.simulate(g, [[1.0, 1.0, 1.0]]).tolist()
    [[0.0, 1.0, 1.5]]
    """
    sys = _discrete(sys)
    u, aliased = _signal_arg("u", u, sys.n_inputs, "input")
    check_choice("method", method, SIMULATION_METHODS)
    if x0 is not None:
        x0 = jnp.asarray(x0)
        check_ndim("x0", x0, 1, f"(..., {sys.n_states})")
        if x0.shape[-1] != sys.n_states:
            raise ShapeError(
                f"x0 must have shape (..., {sys.n_states}) (one entry per state), got {x0.shape}"
            )
        check_finite("x0", x0)
    try:
        jnp.broadcast_shapes(sys.batch_shape, u.shape[:-2], () if x0 is None else x0.shape[:-1])
    except ValueError as err:
        raise ShapeError(
            f"batch dimensions do not broadcast: system {sys.batch_shape}, u {u.shape[:-2]}"
            + ("" if x0 is None else f", x0 {x0.shape[:-1]}")
        ) from err
    if block_length is not None:
        block_length = check_positive_int("block_length", block_length)
    if method == "auto":
        method = auto_method(u.shape[-1], sys.n_states)
    y = kernels.simulate(
        sys.A, sys.B, sys.C, sys.D, u, x0, method=method, block_length=block_length
    )
    return _released(y, aliased)
