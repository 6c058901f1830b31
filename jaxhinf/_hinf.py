"""Model-based H-infinity norm: SLICOT AB13DD (the reference) and a batched JAX path."""

from __future__ import annotations

import warnings

import jax.numpy as jnp
import numpy as np

from . import kernels
from ._checks import check_choice, check_positive_int, is_concrete
from ._deprecation import keyword_only_after
from ._errors import InputError, InputTypeError, SolverError
from ._hinf_check import METHOD_WORDS as METHOD_WORDS
from ._hinf_check import numpy_grid_peak, slicot_contradiction
from ._result import result
from ._serial import serialized
from ._simulate import markov, toeplitz_matvec, toeplitz_rmatvec
from ._system._statespace import StateSpace, as_statespace


@result(static=("method",))
class HinfResult:
    """H-infinity norm of a system (or a batch of systems).

    The batch dimensions of the system lead every field (a single system gives scalars).

    Attributes
    ----------
    gamma : float or numpy.ndarray, shape (...)
        Peak of the largest singular value over frequency (``inf`` if unstable).
    frequency : float or numpy.ndarray, shape (...)
        Frequency of the peak, rad/sample (discrete) or rad/s (continuous); ``nan`` if
        unstable.
    frequency_hz : float or numpy.ndarray, shape (...)
        The same in Hz when the sample time is known (``dt`` of the system; for continuous
        time ``frequency / 2 pi``).
    stable : bool or numpy.ndarray, shape (...)
        Whether each system is asymptotically stable.
    method : {"slicot", "grid", "slicot+grid"}
        ``"slicot"``, ``"grid"`` or ``"slicot+grid"`` (an AB13DD answer contradicted by the
        frequency response, replaced by the grid search's; see :func:`hinf_norm`).

    See Also
    --------
    hinf_norm : the computation that returns it.
    PowerIterationResult : the estimate from experiments, to compare with ``gamma``.
    jaxhinf.LocalHinfResult : the estimate from local models of measured FRFs.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> res = jh.hinf_norm(jh.plants.two_mass())  # SLICOT AB13DD
    >>> round(float(res.gamma), 4), round(float(res.frequency_hz), 2), bool(res.stable), res.method
    (1.4465, 8.01, True, 'slicot')
    """

    _summary = ("gamma", "frequency", "frequency_hz", "stable", "method")

    gamma: np.ndarray
    frequency: np.ndarray
    frequency_hz: np.ndarray
    stable: np.ndarray
    method: str


#: Above this many states AB13DD (O(n^3) per iteration) takes minutes: hinf_norm warns
#: unless a timeout bounds it.
LARGE_SLICOT = 500

_AB13DD_WORKER = r"""
import io, sys
import numpy as np
from slycot import ab13dd
d = np.load(io.BytesIO(sys.stdin.buffer.read()))
A, B, C, D = d["A"], d["B"], d["C"], d["D"]
n, m, p = A.shape[0], B.shape[1], C.shape[0]
try:
    g, f = ab13dd(str(d["dico"]), "I", "S", "D", n, m, p, A, np.eye(n), B, C, D, float(d["tol"]))
except Exception as err:
    sys.stderr.write(f"{type(err).__name__}: {err}")
    sys.exit(3)
sys.stdout.write(f"{float(g)!r} {float(f)!r}")
"""


def _slicot_subprocess(A, B, C, D, discrete, tol, timeout):
    """AB13DD in a child process killed after ``timeout`` seconds (``-P``: nothing imported
    from the current directory)."""
    import io
    import subprocess
    import sys

    buf = io.BytesIO()
    np.savez(buf, A=A, B=B, C=C, D=D, dico="D" if discrete else "C", tol=tol)
    try:
        proc = subprocess.run([sys.executable, "-P", "-c", _AB13DD_WORKER], input=buf.getvalue(),
                              capture_output=True, timeout=timeout, check=False)  # fmt: skip
    except subprocess.TimeoutExpired:
        raise SolverError(
            f"SLICOT AB13DD did not finish within timeout={timeout} s on {A.shape[0]} states "
            "(killed); raise the timeout, or use method='grid'"
        ) from None
    if proc.returncode != 0:
        raise SolverError(f"SLICOT AB13DD failed: {proc.stderr.decode(errors='replace')[-500:]}")
    g, f = proc.stdout.decode().split()
    return float(g), float(f)


def _slicot_one(A, B, C, D, discrete: bool, tol: float, timeout=None):
    import slycot

    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if m == 0 or p == 0:  # no inputs or no outputs: the zero operator
        return 0.0, 0.0
    if n == 0:
        return float(np.linalg.norm(D, 2)), 0.0
    if timeout is not None:
        return _slicot_subprocess(A, B, C, D, discrete, tol, timeout)
    try:
        gpeak, fpeak = slycot.ab13dd(
            "D" if discrete else "C", "I", "S", "D", n, m, p, A, np.eye(n), B, C, D, tol
        )
    except Exception as err:  # slycot raises its own arithmetic/value errors
        raise SolverError(f"SLICOT AB13DD failed: {err}") from err
    return float(gpeak), float(fpeak)


#: Bytes the grid path may hold at once for the frequency responses (the resolvents, their
#: factors and solutions: about 48 n^2 bytes per system and frequency in complex128).
GRID_MEMORY = 2**29


@serialized
def _grid_peaks(sys: StateSpace, w: np.ndarray, discrete: bool):
    """:func:`kernels.peak_gain` within :data:`GRID_MEMORY`: the grid in chunks of frequencies
    and, when even one chunk per system is too much for the batch, the batch in groups."""
    batch, n = sys.batch_shape, sys.n_states
    K = w.shape[-1]
    per_point = 48 * max(n, 1) ** 2 + 16 * sys.n_outputs * sys.n_inputs
    size = int(np.prod(batch)) if batch else 1
    chunk = int(np.clip(GRID_MEMORY // (per_point * size), 16, K))
    group = max(1, GRID_MEMORY // (per_point * chunk))
    chunk = None if chunk >= K else chunk
    if size <= group:
        g, f = kernels.peak_gain(sys.A, sys.B, sys.C, sys.D, jnp.asarray(w), discrete=discrete,
                                 chunk=chunk)  # fmt: skip
        return np.asarray(g, np.float64), np.asarray(f, np.float64)
    mats = [jnp.broadcast_to(X, batch + X.shape[-2:]).reshape(-1, *X.shape[-2:])
            for X in (sys.A, sys.B, sys.C, sys.D)]  # fmt: skip
    wf = np.broadcast_to(w, batch + (K,)).reshape(-1, K)
    out = [kernels.peak_gain(*(M[i : i + group] for M in mats), jnp.asarray(wf[i : i + group]),
                             discrete=discrete, chunk=chunk)
           for i in range(0, size, group)]  # fmt: skip
    g = np.concatenate([np.asarray(o[0], np.float64) for o in out]).reshape(batch)
    f = np.concatenate([np.asarray(o[1], np.float64) for o in out]).reshape(batch)
    return g, f


def _stable_beyond_rounding(sys: StateSpace) -> np.ndarray:
    """Stability with the boundary widened by the eigenvalues' rounding, ``64 eps max(1, |A|)``.

    A pole computed at ``|z| = 1 - 1e-16`` is on the unit circle as far as float64 can tell
    (a rotation matrix gives one): its peak is unbounded, and a grid only meets a large finite
    number near it.
    """
    if sys.n_states == 0:
        return np.ones(sys.batch_shape, bool)
    A = np.asarray(sys.A)
    p = np.linalg.eigvals(A)
    margin = 64 * np.finfo(np.float64).eps * np.maximum(1.0, np.linalg.norm(A, 2, axis=(-2, -1)))
    if sys.dt is None:
        ok = np.all(p.real < -margin[..., None], axis=-1)
    else:
        ok = np.all(np.abs(p) < 1.0 - margin[..., None], axis=-1)
    return np.broadcast_to(ok, sys.batch_shape)


def frequency_grid(poles: np.ndarray, discrete: bool, n_grid: int) -> np.ndarray:
    """A grid that resolves every resonance: uniform + logarithmic + points around each pole."""
    offsets = np.array([-3.0, -1.5, -0.75, -0.25, 0.0, 0.25, 0.75, 1.5, 3.0])
    if discrete:
        base = np.concatenate(
            [np.linspace(0, np.pi, n_grid // 2), np.geomspace(1e-6 * np.pi, np.pi, n_grid // 2)]
        )
        theta = np.abs(np.angle(poles))
        width = np.maximum(np.abs(1 - np.abs(poles)), 1e-12)
        near = theta[..., :, None] + offsets * width[..., :, None]
        near = np.clip(near, 0.0, np.pi)
    else:
        mag = np.abs(poles) if poles.size else np.ones(poles.shape[:-1] + (1,))
        lo = np.maximum(np.min(mag, axis=-1, initial=np.inf), 1e-8) * 1e-3
        hi = np.maximum(np.max(mag, axis=-1, initial=0.0), 1e-8) * 1e3
        u = np.linspace(0.0, 1.0, n_grid - 1)
        base = np.concatenate(
            [np.zeros(np.shape(lo) + (1,)), lo[..., None] * (hi / lo)[..., None] ** u], axis=-1
        )
        near = (
            np.abs(poles.imag)[..., :, None]
            + offsets * np.maximum(np.abs(poles.real), 1e-12)[..., :, None]
        )
        near = np.clip(near, 0.0, None)
    near = near.reshape(near.shape[:-2] + (-1,))
    batch = np.broadcast_shapes(np.shape(base)[:-1], near.shape[:-1])
    return np.concatenate(
        [
            np.broadcast_to(base, batch + base.shape[-1:]),
            np.broadcast_to(near, batch + near.shape[-1:]),
        ],
        axis=-1,
    )


#: Up to this many states the fallback of a contradicted AB13DD answer searches in numpy
#: (no compilation: about a second at 66 states); above, the batched JAX grid path.
NUMPY_FALLBACK_STATES = 200


def _grid_instead(mats, discrete, n_grid, gamma, w, bad):
    """The grid search's peak of one system whose AB13DD answer was contradicted, with a
    warning (in numpy up to :data:`NUMPY_FALLBACK_STATES` states, else the JAX grid path)."""
    A, B, C, D = mats
    if A.shape[0] <= NUMPY_FALLBACK_STATES:
        w_grid = np.unique(frequency_grid(np.linalg.eigvals(A), discrete, n_grid))
        g, f = numpy_grid_peak(A, B, C, D, discrete, w_grid)
    else:
        one = StateSpace(A, B, C, D, dt=1.0 if discrete else None)
        grid = frequency_grid(np.linalg.eigvals(A), discrete, n_grid)
        g, f = (float(x) for x in _grid_peaks(one, grid, discrete))
    value, at, why = bad
    if value > g:  # a contradicting value is attained: it is a lower bound too
        g, f = value, at
    what = (f"sigma_max {value:.10g} at {at:.6g} rad exceeds it" if why == "exceeds"
            else f"sigma_max there is {value:.10g}")  # fmt: skip
    warnings.warn(
        f"SLICOT AB13DD returned {gamma:.10g} at {w:.6g} rad, but {what}: the realization is "
        f"badly conditioned ({A.shape[0]} states; a minimal, balanced one avoids this); the "
        f"grid search's {g:.10g} at {f:.6g} rad is returned (method='slicot+grid')",
        RuntimeWarning,
        stacklevel=4,  # the caller of hinf_norm (through its keyword-only wrapper)
    )
    return g, f


@keyword_only_after(1, ("method", "tol", "n_grid", "timeout"))
def hinf_norm(
    sys: StateSpace,
    *,
    method: str = "auto",
    tol: float = 1e-12,
    n_grid: int = 2048,
    timeout: float | None = None,
) -> HinfResult:
    """H-infinity norm ``max_w sigma_max(G(e^{jw}))`` of a stable system and its peak frequency.

    Parameters
    ----------
    sys : StateSpace
        A system or a batch of systems (discrete or continuous time; or anything
        :func:`as_statespace` accepts).
    method : {"auto", "slicot", "grid"}, optional
        ``"slicot"`` (SLICOT AB13DD through slycot: the model-based ground truth; every answer
        is checked against the frequency response at its own frequency and at the resonances,
        and a contradicted one is replaced by the grid search's, with a warning and
        ``method="slicot+grid"``), ``"grid"`` (batched JAX path: a grid with points around
        every pole, then golden-section refinement of the largest local maxima) or ``"auto"``
        (the default: SLICOT for a single system, the grid for a batch).
    tol : float, optional
        Relative tolerance passed to AB13DD. Default 1e-12.
    n_grid : int, optional
        Base grid size of the JAX path (pole-adapted points are added). Default 2048.
    timeout : float or None, optional
        Seconds each AB13DD call may take (it then runs in a child process that is killed
        after that, raising :class:`jaxhinf.SolverError`); ``None`` (the default): no limit,
        with a warning above 500 states, where AB13DD takes minutes.

    Returns
    -------
    result : HinfResult
        The norm ``gamma``, its frequency (rad/sample or rad/s, and in Hz), whether each system is
        stable, and the method that computed it; batch dimensions of ``sys`` lead every field.
        ``gamma`` is ``inf`` (``frequency`` ``nan``, ``stable`` False) for unstable systems, whose
        H-infinity norm is unbounded even when the L-infinity norm is finite, and for poles on the
        stability boundary to rounding (where the peak is unbounded). For a continuous-time system
        whose supremum is approached as ``w -> inf`` (biproper, ``sigma_max(D)`` above every finite
        peak) ``frequency`` is ``inf``. Complex-coefficient systems are supported by the grid path
        only, over both signs of the frequency (``frequency`` keeps its sign); ``method="slicot"``
        refuses them.

    See Also
    --------
    HinfResult : the fields of the result.
    sigma_max : the largest singular value over frequency, whose peak this is.
    finite_time_norm : the finite-time norm at ``N``, which approaches it from below.
    power_iteration, PowerIteration : its estimate from experiments, without a model.
    hinf_from_local_models : its estimate from local models of measured FRFs.

    Notes
    -----
    ``control.system_norm`` was seen to return ``inf`` for stable systems with poles close to
    the unit circle; this calls AB13DD directly with equilibration and checks stability itself.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> round(float(jh.hinf_norm(g).gamma), 12)
    2.0

    The peak of ``sigma_max`` over frequency of a two-input, two-output mechanism sampled at
    1 kHz, and the norm and frequency that ``hinf_norm`` returns:

    .. plot::

       g = jh.plants.two_mass()
       res = jh.hinf_norm(g)
       f = np.geomspace(0.5, 200.0, 800)  # Hz
       plt.loglog(f, jh.sigma_max(g, f, unit="Hz"), label="sigma_max(G) over frequency")
       plt.plot(res.frequency_hz, res.gamma, "o", color="C3",
                label=f"hinf_norm: {res.gamma:.4f} at {res.frequency_hz:.2f} Hz")
       plt.xlabel("frequency (Hz)")
       plt.ylabel("largest singular value")
       plt.legend(loc="lower left")
    """
    sys = as_statespace(sys)
    check_choice("method", method, ("auto", "slicot", "grid"))
    n_grid = check_positive_int("n_grid", n_grid, minimum=8)
    if not is_concrete(sys.A):
        raise InputTypeError(
            "hinf_norm needs concrete matrices; call jaxhinf.kernels.peak_gain inside jit"
        )
    batch = sys.batch_shape
    complex_ = any(jnp.iscomplexobj(X) for X in (sys.A, sys.B, sys.C, sys.D))
    if method == "slicot" and complex_:
        raise InputError(
            "sys has complex coefficients: SLICOT AB13DD (method='slicot') takes real systems "
            "only; method='grid' (or 'auto') searches both signs of the frequency"
        )
    if method == "auto":
        method = "grid" if batch or complex_ else "slicot"
    discrete = sys.dt is not None
    stable = _stable_beyond_rounding(sys)
    if method == "slicot":
        mats = [
            np.broadcast_to(np.asarray(X, np.float64), batch + X.shape[-2:])
            for X in (sys.A, sys.B, sys.C, sys.D)
        ]
        if timeout is not None and not (isinstance(timeout, int | float) and timeout > 0):
            raise InputError(f"timeout must be a number of seconds > 0 or None, got {timeout!r}")
        if timeout is None and sys.n_states > LARGE_SLICOT:
            warnings.warn(
                f"SLICOT AB13DD on {sys.n_states} states takes minutes (O(n^3) per iteration) "
                "and cannot be interrupted; pass timeout= to bound it, or method='grid'",
                RuntimeWarning,
                stacklevel=2,
            )
        gamma = np.empty(batch)
        freq = np.empty(batch)
        for idx in np.ndindex(batch):
            one = [M[idx] for M in mats]
            gamma[idx], freq[idx] = _slicot_one(*one, discrete, tol, timeout)
            # (an unstable system's norm is reported as inf below: nothing to check)
            bad = slicot_contradiction(*one, discrete, gamma[idx], freq[idx]) if stable[idx] else None
            if bad is not None:
                gamma[idx], freq[idx] = _grid_instead(one, discrete, n_grid, gamma[idx],
                                                      freq[idx], bad)  # fmt: skip
                method = "slicot+grid"
    else:
        poles = np.asarray(sys.poles()) if sys.n_states else np.zeros(batch + (0,))
        w = frequency_grid(np.broadcast_to(poles, batch + poles.shape[-1:]), discrete, n_grid)
        if complex_:  # G(e^{-jw}) != conj(G(e^{jw})): both signs (the grid uses |angle|)
            w = np.concatenate([-w[..., ::-1], w], axis=-1)
        gamma, freq = _grid_peaks(sys, w, discrete)
        if not discrete:  # a biproper system can have its supremum at w = infinity
            d = np.linalg.svd(np.asarray(sys.D), compute_uv=False)
            d = np.max(d, axis=-1, initial=0.0) if d.size else np.zeros(batch)
            at_inf = np.broadcast_to(d, gamma.shape) > gamma
            gamma, freq = np.where(at_inf, d, gamma), np.where(at_inf, np.inf, freq)
    # a pole on the stability boundary (to rounding) shows as an unbounded or non-finite peak
    stable = stable & np.isfinite(gamma)
    gamma = np.where(stable, gamma, np.inf)
    freq = np.where(stable, freq if complex_ else np.abs(freq), np.nan)
    if discrete:
        freq_hz = freq / (2 * np.pi * sys.dt)
    else:
        freq_hz = freq / (2 * np.pi)
    if not batch:
        gamma, freq, freq_hz, stable = (np.asarray(x)[()] for x in (gamma, freq, freq_hz, stable))
    return HinfResult(gamma, freq, freq_hz, stable, method)


def finite_time_norm(sys: StateSpace, N: int) -> float:
    """``||Delta_N||_i2`` of [O14 (12)] by ARPACK (scipy ``svds``) on the lifted operator.

    An independent check of the power iterations: Lanczos with products by the Toeplitz matrix
    of the Markov parameters and by its transpose. The power iterations estimate this norm
    from below, and it approaches the H-infinity norm from below as ``N`` grows ([1]_,
    [O14 (12)-(14)]).

    Parameters
    ----------
    sys : StateSpace
        Discrete-time system (unbatched).
    N : int
        Record length of the finite-time operator.

    Returns
    -------
    norm : float
        The largest singular value of the ``(p N, q N)`` lifted matrix [O14 (18)].

    See Also
    --------
    power_iteration, PowerIteration : estimate this norm from experiments, without a model.
    hinf_norm : its limit as ``N`` grows.
    lifted_matrix : the matrix itself, for small ``N``.
    markov : the Markov parameters the operator is built from.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven H∞
       norm estimation of multivariable systems with application to robust active vibration
       isolation," IEEE Trans. Control Syst. Technol., 2014, doi:10.1109/TCST.2014.2303047.
       (12)-(14), (18).

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> round(jh.finite_time_norm(g, 200), 6), float(jh.hinf_norm(g).gamma)
    (1.999512, 2.0)
    """
    from scipy.sparse.linalg import LinearOperator, svds

    h = markov(sys, N)
    p, q = sys.shape
    op = LinearOperator(
        (p * N, q * N),
        matvec=lambda v: np.asarray(toeplitz_matvec(h, np.reshape(v, (q, N)))).ravel(),
        rmatvec=lambda v: np.asarray(toeplitz_rmatvec(h, np.reshape(v, (p, N)))).ravel(),
        dtype=np.float64,
    )
    return float(svds(op, k=1, tol=1e-12, return_singular_vectors=False, random_state=0)[0])
