"""Finite-frequency peak of descriptor models on a real interval, by level sets (batched).

For ``G(xi) = C (xi E - A)^{-1} B + D`` with complex coefficients and real ``xi`` in
``[lo, hi]`` (the validity range [TO (13)] of a local model, Tacx & Oomen), ``gamma`` is a singular
value of ``G(xi)`` at a real ``xi`` exactly when ``xi`` is a finite eigenvalue of the pencil

    [[A, 0, B, 0], [0, A^H, 0, C^H], [C, 0, D, -gamma I], [0, B^H, -gamma I, D^H]]
        - xi blockdiag(E, E^H, 0, 0)

(``G u = gamma v`` and ``G(xi)^H v = gamma u``, with ``G(xi)^H = B^H (xi E^H - A^H)^{-1} C^H +
D^H`` for real ``xi``). This is the level-set idea of Boyd, Balakrishnan & Kabamba (1989) and
Bruinsma & Steinbuch (1990), restricted to a segment and written as a pencil so that singular
``E`` (our Horner realizations) and ``gamma^2 I - D^H D`` singular need no inverse. Each step
takes the real crossings of the level ``gamma (1 + rtol)`` inside the segment, evaluates the
largest singular value at the midpoints between consecutive crossings (and the ends), and
raises ``gamma`` to the best value found; none inside means ``gamma`` is within ``rtol`` of the
global maximum over the segment. The answer is always an attained value (a lower bound); the
final level test is the upper bound. Convergence is quadratic near the peak.

The pencil's eigenvalues come from a shift-and-invert of the (regular) pencil with a complex
shift off the real axis: ``mu = eig((M - s N)^{-1} N)``, ``xi = s + 1 / mu``; infinite
eigenvalues map to ``mu = 0``. Everything runs in the centred, scaled variable ``(xi - c) / h``
with ``[lo, hi] -> [-1, 1]`` and the gain divided by a first estimate, so the tolerances are
relative.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from ._golden import golden_section_max
from ._status import status_code

#: five arrays: a model ``(E, A, B, C, D)``, or what segment_levels and segment_peak return
_Arrays5 = tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]

# A shift away from the real axis and from the imaginary axis (the pencil's spectrum is
# symmetric about the real axis); any point not an eigenvalue works.
_SHIFT = 0.0123 + 0.6180j

STATUS_CONVERGED = status_code("converged")
"""Status code of :func:`segment_peak`: the final level test proved the peak to ``rtol``.

See Also
--------
:func:`segment_peak`
    the kernel that returns it (``status``).
:data:`STATUS_WORDS`
    the word of every code.
:class:`jaxhinf.Status`
    the status table of every jaxhinf result.

Examples
--------
>>> from jaxhinf import kernels
>>> kernels.STATUS_CONVERGED, kernels.STATUS_WORDS[kernels.STATUS_CONVERGED]
(1, 'converged')
"""
STATUS_MAX_ITER = status_code("max_iter")
"""Status code of :func:`segment_peak`: ``max_iter`` level-set steps did not close the bracket.

See Also
--------
:func:`segment_peak`
    the kernel that returns it (``status``).
:data:`STATUS_WORDS`
    the word of every code.
:class:`jaxhinf.Status`
    the status table of every jaxhinf result.

Examples
--------
>>> from jaxhinf import kernels
>>> kernels.STATUS_MAX_ITER, kernels.STATUS_WORDS[kernels.STATUS_MAX_ITER]
(2, 'max_iter')
"""
STATUS_POLE = status_code("pole")
"""Status code of :func:`segment_peak`: a pole lies on the segment (the peak is ``inf``).

See Also
--------
:func:`segment_peak`
    the kernel that returns it (``status``).
:data:`STATUS_WORDS`
    the word of every code.
:class:`jaxhinf.Status`
    the status table of every jaxhinf result.

Examples
--------
>>> import jax.numpy as jnp
>>> from jaxhinf import kernels
>>> E, A = jnp.eye(1, dtype=complex), jnp.array([[0.2 + 0j]])  # a pole at xi = 0.2
>>> one, zero = jnp.ones((1, 1), complex), jnp.zeros((1, 1), complex)
>>> out = kernels.segment_peak(E, A, one, one, zero, jnp.array(-1.0), jnp.array(1.0))
>>> float(out[0]), int(out[-1]) == kernels.STATUS_POLE
(inf, True)
"""
STATUS_NONFINITE = status_code("nonfinite")
"""Status code of :func:`segment_peak`: the model gave NaN or Inf.

See Also
--------
:func:`segment_peak`
    the kernel that returns it (``status``).
:data:`STATUS_WORDS`
    the word of every code.
:class:`jaxhinf.Status`
    the status table of every jaxhinf result.

Examples
--------
>>> from jaxhinf import kernels
>>> kernels.STATUS_NONFINITE, kernels.STATUS_WORDS[kernels.STATUS_NONFINITE]
(5, 'nonfinite')
"""


def _sigma_max(E, A, B, C, D, xi):
    """Largest singular value of ``G(xi)``, ``xi (..., m)`` real, models batched in front."""
    Z = xi[..., :, None, None] * E[..., None, :, :] - A[..., None, :, :]
    X = jnp.linalg.solve(Z, jnp.broadcast_to(B[..., None, :, :], (*Z.shape[:-1], B.shape[-1])))
    G = C[..., None, :, :] @ X + D[..., None, :, :]
    return jnp.linalg.svd(G, compute_uv=False)[..., 0]


def _eig_shift_invert(M, N):
    """Finite eigenvalues ``xi`` of ``M - xi N`` (``inf`` for infinite ones)."""
    mu = jnp.linalg.eigvals(jnp.linalg.solve(M - _SHIFT * N, N))
    small = jnp.abs(mu) <= 1e-13 * jnp.max(jnp.abs(mu), axis=-1, keepdims=True)
    return jnp.where(small, jnp.inf + 0j, _SHIFT + 1 / jnp.where(small, 1.0, mu))


def _crossing_pencil(E, A, B, C, D, level):
    n, q, p = A.shape[-1], B.shape[-1], C.shape[-2]
    dt = A.dtype
    H = lambda X: jnp.conj(jnp.swapaxes(X, -1, -2))  # noqa: E731
    lead = A.shape[:-2]
    z = lambda r, c: jnp.zeros((*lead, r, c), dt)  # noqa: E731
    Ip = jnp.broadcast_to(jnp.eye(p, dtype=dt), (*lead, p, p))
    Iq = jnp.broadcast_to(jnp.eye(q, dtype=dt), (*lead, q, q))
    g = level[..., None, None].astype(dt)
    M = jnp.concatenate(
        [
            jnp.concatenate([A, z(n, n), B, z(n, p)], -1),
            jnp.concatenate([z(n, n), H(A), z(n, q), H(C)], -1),
            jnp.concatenate([C, z(p, n), D, -g * Ip], -1),
            jnp.concatenate([z(q, n), H(B), -g * Iq, H(D)], -1),
        ],
        -2,
    )
    m = 2 * n + p + q
    N = jnp.zeros((*lead, m, m), dt)
    N = N.at[..., :n, :n].set(E).at[..., n : 2 * n, n : 2 * n].set(H(E))
    return M, N


@partial(jax.jit, static_argnames=("n_grid", "n_refine"))
def segment_setup(
    E: ArrayLike,
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    D: ArrayLike,
    lo: ArrayLike,
    hi: ArrayLike,
    n_grid: int = 16,
    n_refine: int = 40,
) -> tuple[_Arrays5, jax.Array, jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
    """First estimate for :func:`segment_peak`: the scaled model, ``gamma0``, ``x0``, flags.

    Returns ``(model, g, x, scale, c, h, flag)`` where ``model = (Es, As, B, Cs, Ds)`` is the
    model in ``x = (xi - c) / h`` divided by ``scale``, ``g`` the best gain found (scaled,
    about 1), ``x`` where, and ``flag`` 0, ``STATUS_POLE`` or ``STATUS_NONFINITE``.

    See Also
    --------
    segment_levels : the level-set steps that start from it.
    segment_peak : the three stages in one call.
    jaxhinf.finite_frequency_linf : the host driver of the three stages.

    Examples
    --------
    >>> import numpy as np, jax.numpy as jnp
    >>> from jaxhinf import kernels
    >>> E, A = jnp.eye(1, dtype=complex), jnp.array([[0.2 + 0.01j]])  # peak 100 at xi = 0.2
    >>> B, C, D = jnp.ones((1, 1), complex), jnp.ones((1, 1), complex), jnp.zeros((1, 1), complex)
    >>> lo, hi = jnp.array(-1.0), jnp.array(1.0)
    >>> model, g, x, scale, c, h, flag = kernels.segment_setup(E, A, B, C, D, lo, hi)
    >>> round(float(g * scale), 6), round(float(c + h * x), 6), int(flag)  # unscaled: peak, xi
    (100.0, 0.2, 0)
    """
    dt = jnp.result_type(E.dtype, A.dtype, B.dtype, C.dtype, D.dtype, jnp.complex64)
    E, A, B, C, D = (jnp.asarray(X, dt) for X in (E, A, B, C, D))
    rdt = jnp.finfo(dt).dtype
    lo = jnp.asarray(lo, rdt)
    hi = jnp.asarray(hi, rdt)
    batch = jnp.broadcast_shapes(
        E.shape[:-2], A.shape[:-2], B.shape[:-2], C.shape[:-2], D.shape[:-2], lo.shape, hi.shape
    )
    E, A = (jnp.broadcast_to(X, (*batch, *X.shape[-2:])) for X in (E, A))
    B, C, D = (jnp.broadcast_to(X, (*batch, *X.shape[-2:])) for X in (B, C, D))
    lo, hi = jnp.broadcast_to(lo, batch), jnp.broadcast_to(hi, batch)
    c = (lo + hi) / 2
    h = (hi - lo) / 2
    # centre and scale the variable: xi = c + h x, x in [-1, 1]
    Es = E * h[..., None, None]
    As = A - c[..., None, None] * E
    # poles (finite eigenvalues of (As, Es)): a pole on the segment makes the norm infinite;
    # their real parts seed the first estimate (Bruinsma & Steinbuch's initial frequencies)
    poles = _eig_shift_invert(As, Es)
    finite = jnp.isfinite(poles)
    on_segment = finite & (jnp.abs(poles.imag) <= 1e-10) & (jnp.abs(poles.real) <= 1.0)
    pole_pts = jnp.where(finite, jnp.clip(poles.real, -1.0, 1.0), 0.0)
    grid = jnp.broadcast_to(jnp.linspace(-1.0, 1.0, n_grid, dtype=rdt), (*batch, n_grid))
    pts0 = jnp.sort(jnp.concatenate([grid, pole_pts.astype(rdt)], -1), -1)
    f0 = _sigma_max(Es, As, B, C, D, pts0)
    i0 = jnp.argmax(jnp.where(jnp.isfinite(f0), f0, -jnp.inf), -1)[..., None]
    last = pts0.shape[-1] - 1
    # golden sections between the best sample's neighbours: the level test then usually
    # certifies at once (each test costs an eigenvalue problem of size 2n + p + q)
    a = jnp.take_along_axis(pts0, jnp.maximum(i0 - 1, 0), -1)[..., 0]
    b = jnp.take_along_axis(pts0, jnp.minimum(i0 + 1, last), -1)[..., 0]
    gain = lambda x: _sigma_max(Es, As, B, C, D, x[..., None])[..., 0]  # noqa: E731
    xr, fr = golden_section_max(gain, a, b, n_refine)
    fg = jnp.take_along_axis(f0, i0, -1)[..., 0]
    xg = jnp.take_along_axis(pts0, i0, -1)[..., 0]
    gamma0 = jnp.where(fr > fg, fr, fg)
    x0 = jnp.where(fr > fg, xr, xg)
    bad = ~jnp.isfinite(gamma0) | jnp.any(jnp.isnan(poles), -1)
    scale = jnp.where(bad | (gamma0 <= 0), 1.0, gamma0)
    model = (Es, As, B, C / scale[..., None, None], D / scale[..., None, None])
    flag = jnp.where(bad, STATUS_NONFINITE, jnp.where(jnp.any(on_segment, -1), STATUS_POLE, 0))
    return model, gamma0 / scale, x0, scale, c, h, flag


@partial(jax.jit, static_argnames=("max_iter",))
def segment_levels(
    model: _Arrays5,
    g: jax.Array,
    x: jax.Array,
    done: jax.Array,
    rtol: float = 1e-10,
    max_iter: int = 30,
) -> _Arrays5:
    """Level-set steps of :func:`segment_peak` from ``(g, x)`` until every model is done.

    Returns ``(g, x, done, n_iter, singular)``: models not ``done`` after ``max_iter`` steps
    have not converged; ``singular`` marks pencils whose eigenvalues were not finite.

    See Also
    --------
    segment_setup : the first estimate it starts from.
    segment_finish : the unscaled result and status.
    segment_peak : the three stages in one call.
    jaxhinf.finite_frequency_linf : continues only the models not yet done.

    Examples
    --------
    >>> import numpy as np, jax.numpy as jnp
    >>> from jaxhinf import kernels
    >>> E, A = jnp.eye(1, dtype=complex), jnp.array([[0.2 + 0.01j]])  # peak 100 at xi = 0.2
    >>> B, C, D = jnp.ones((1, 1), complex), jnp.ones((1, 1), complex), jnp.zeros((1, 1), complex)
    >>> lo, hi = jnp.array(-1.0), jnp.array(1.0)
    >>> model, g, x, scale, c, h, flag = kernels.segment_setup(E, A, B, C, D, lo, hi)
    >>> g, x, done, n_iter, singular = kernels.segment_levels(model, g, x, flag != 0)
    >>> bool(done), round(float(g * scale), 6), bool(singular)
    (True, 100.0, False)
    """
    Es, As, B, Cs, Ds = model
    rdt = g.dtype
    ends = jnp.broadcast_to(jnp.array([-1.0, 1.0], rdt), (*g.shape, 2))

    def cond(state):
        it, _, _, done, _, _ = state
        return (it < max_iter) & ~jnp.all(done)

    def body(state):
        it, g, x, done, count, singular = state
        level = g * (1 + rtol)
        M, N = _crossing_pencil(Es, As, B, Cs, Ds, level)
        xis = _eig_shift_invert(M, N)
        # Nearly real eigenvalues split the segment too: extra split points never hurt (the
        # answer is the best attained value), and as long as every true crossing is among them
        # each interval between true crossings holds a midpoint, so "no midpoint above the
        # level" proves the level is an upper bound.
        inside = jnp.isfinite(xis) & (jnp.abs(xis.real) <= 1.0)
        split = inside & (jnp.abs(xis.imag) <= 1e-1)
        cand = jnp.where(split, xis.real, 1.0).astype(rdt)
        pts = jnp.sort(jnp.concatenate([ends, cand, x[..., None]], -1), -1)
        mids = jnp.concatenate([(pts[..., 1:] + pts[..., :-1]) / 2, ends], -1)
        f = _sigma_max(Es, As, B, Cs, Ds, mids)
        f = jnp.where(jnp.isfinite(f), f, -jnp.inf)
        i = jnp.argmax(f, -1)
        fbest = jnp.take_along_axis(f, i[..., None], -1)[..., 0]
        xbest = jnp.take_along_axis(mids, i[..., None], -1)[..., 0]
        improved = fbest > level
        step = ~done & improved
        nan = ~done & jnp.any(jnp.isnan(xis), -1)
        return (
            it + 1,
            jnp.where(step, fbest, g),
            jnp.where(step, xbest, x),
            done | ~improved | nan,
            count + ~done,
            singular | nan,
        )

    zeros = jnp.zeros(g.shape, jnp.int32)
    init = (jnp.zeros((), jnp.int32), g, x, done, zeros, jnp.zeros(g.shape, bool))
    _, g, x, done, count, singular = jax.lax.while_loop(cond, body, init)
    return g, x, done, count, singular


@jax.jit
def segment_finish(
    g: jax.Array,
    x: jax.Array,
    done: jax.Array,
    singular: jax.Array,
    scale: jax.Array,
    c: jax.Array,
    h: jax.Array,
    flag: jax.Array,
    rtol: float,
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Unscaled ``(gamma, xi, upper, status)`` of :func:`segment_peak`.

    See Also
    --------
    segment_levels : the steps whose result it unscales.
    segment_peak : the three stages in one call.
    jaxhinf.finite_frequency_linf : the host driver of the three stages.

    Examples
    --------
    >>> import numpy as np, jax.numpy as jnp
    >>> from jaxhinf import kernels
    >>> E, A = jnp.eye(1, dtype=complex), jnp.array([[0.2 + 0.01j]])  # peak 100 at xi = 0.2
    >>> B, C, D = jnp.ones((1, 1), complex), jnp.ones((1, 1), complex), jnp.zeros((1, 1), complex)
    >>> lo, hi = jnp.array(-1.0), jnp.array(1.0)
    >>> model, g, x, scale, c, h, flag = kernels.segment_setup(E, A, B, C, D, lo, hi)
    >>> g, x, done, n_iter, singular = kernels.segment_levels(model, g, x, flag != 0)
    >>> gamma, xi, upper, status = kernels.segment_finish(g, x, done, singular, scale, c, h, flag,
    ...                                                   1e-10)
    >>> round(float(gamma), 6), round(float(xi), 6), kernels.STATUS_WORDS[int(status)]
    (100.0, 0.2, 'converged')
    """
    # flag 0: no pole and nothing non-finite found by segment_setup
    status = jnp.where(flag != 0, flag, jnp.where(singular, STATUS_NONFINITE, STATUS_CONVERGED))
    status = jnp.where((status == STATUS_CONVERGED) & ~done, STATUS_MAX_ITER, status)
    gamma = jnp.where(status == STATUS_POLE, jnp.inf, g * scale)
    gamma = jnp.where(status == STATUS_NONFINITE, jnp.nan, gamma)
    upper = jnp.where(status == STATUS_CONVERGED, gamma * (1 + rtol), jnp.nan)
    return gamma, c + h * x, upper, status


@partial(jax.jit, static_argnames=("n_grid", "n_refine", "max_iter"))
def segment_peak(
    E: ArrayLike,
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    D: ArrayLike,
    lo: ArrayLike,
    hi: ArrayLike,
    rtol: float = 1e-10,
    n_grid: int = 16,
    n_refine: int = 40,
    max_iter: int = 30,
) -> _Arrays5:
    """Global maximum of ``sigma_max(C (xi E - A)^{-1} B + D)`` over real ``xi`` in ``[lo, hi]``.

    The finite-frequency L-infinity norm [TO (4)] of a local model [TO (20)] on its validity
    range [TO (13)] [1]_, by level sets [2]_, [3]_ instead of the LMI bisection of [TO]
    Algorithm 1. Pure and jittable (one ``while_loop`` shared by the batch); the host driver
    ``jaxhinf.finite_frequency_linf(..., method="fast")`` runs the same steps but continues only
    the models not yet done (most finish after one level test).

    Parameters
    ----------
    E, A : array_like, complex, shape (..., n, n)
        The descriptor pencil ``xi E - A``.
    B : array_like, shape (..., n, q)
        The input matrix.
    C : array_like, shape (..., p, n)
        The output matrix.
    D : array_like, shape (..., p, q)
        The feedthrough.
    lo, hi : array_like, real, shape (...)
        The ends of the segment, ``lo < hi``.
    rtol : float, optional
        Relative tolerance of the final level test. Default 1e-10.
    n_grid : int, optional
        Uniform points for the first estimate (besides the ends and the poles' real parts).
        Default 16.
    n_refine : int, optional
        Golden-section steps around the best of them. Default 40.
    max_iter : int, optional
        Cap on level-set steps. Default 30.

    Returns
    -------
    gamma : jax.Array, shape (...)
        The peak (an attained value, a lower bound; ``inf`` if a pole lies on the segment).
    xi : jax.Array, shape (...)
        Where it is attained, in ``[lo, hi]``.
    upper : jax.Array, shape (...)
        ``gamma (1 + rtol)``, proved an upper bound by the final level test (``nan`` unless
        converged).
    n_iter : jax.Array of int, shape (...)
        Level-set steps taken.
    status : jax.Array of int, shape (...)
        A code of :data:`STATUS_WORDS`: :data:`STATUS_CONVERGED`, :data:`STATUS_MAX_ITER`
        (``max_iter`` reached), :data:`STATUS_POLE` (a pole on the segment),
        :data:`STATUS_NONFINITE` (non-finite coefficients or a singular pencil).

    See Also
    --------
    segment_setup, segment_levels, segment_finish : its three stages.
    local_descriptor : the descriptor form of a local model it takes.
    jaxhinf.finite_frequency_linf : the user-facing norm of local models (``method="fast"``).
    jaxhinf.hinf_from_local_models : the global norm from the segments' peaks [TO (5)].

    References
    ----------
    .. [1] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of
       local parametric models." (4), (13), (20)–(21).
    .. [2] S. Boyd, V. Balakrishnan and P. Kabamba, "A bisection method for computing the
       H∞ norm of a transfer matrix and related problems," Math. Control Signals Systems,
       1989.
    .. [3] N. A. Bruinsma and M. Steinbuch, "A fast algorithm to compute the H∞-norm of a
       transfer function matrix," Systems & Control Letters, 1990.

    Examples
    --------
    >>> import numpy as np, jax.numpy as jnp
    >>> from jaxhinf import kernels
    >>> E, A = jnp.eye(1, dtype=complex), jnp.array([[0.2 + 0.01j]])  # peak 100 at xi = 0.2
    >>> B, C, D = jnp.ones((1, 1), complex), jnp.ones((1, 1), complex), jnp.zeros((1, 1), complex)
    >>> lo, hi = jnp.array(-1.0), jnp.array(1.0)
    >>> gamma, xi, upper, n_iter, status = kernels.segment_peak(E, A, B, C, D, lo, hi)
    >>> round(float(gamma), 6), round(float(xi), 6), int(status) == kernels.STATUS_CONVERGED
    (100.0, 0.2, True)
    """
    model, g, x, scale, c, h, flag = segment_setup(E, A, B, C, D, lo, hi, n_grid, n_refine)
    g, x, done, count, singular = segment_levels(model, g, x, flag != 0, rtol, max_iter)
    gamma, xi, upper, status = segment_finish(g, x, done, singular, scale, c, h, flag, rtol)
    return gamma, xi, upper, count, status
