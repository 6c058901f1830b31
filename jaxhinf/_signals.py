"""Excitation signals and the DFT convention of the papers.

[TO] Sec. IV: ``U(k) = N^{-1/2} sum_n u(n) exp(-i 2 pi k n / N)``. With that scaling a
white sequence of variance ``s^2`` has DFT lines of variance ``s^2``, and Parseval reads
``sum |u(n)|^2 = sum |U(k)|^2``.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from ._checks import check_choice, check_finite, check_positive_int
from ._errors import InputError, ShapeError
from ._result import result


@result(static=("N",))
class Multisine:
    """A multisine experiment design (returned by :func:`multisine`).

    Attributes
    ----------
    u : jax.Array, shape (n_experiments, q, P N)
        The input records, ``P = n_periods`` periods of ``N`` samples for each of the
        ``q = n_inputs`` inputs; experiment ``e`` applies ``u[e]``.
    bins : numpy.ndarray of int, shape (K,)
        The DFT lines that any input excites (sorted).
    spectrum : jax.Array, shape (n_experiments, q, K)
        ``dft`` (complex) of one period of ``u`` at ``bins``.
    N : int
        Samples per period.

    See Also
    --------
    multisine : the design function that returns it.
    excited_bins : the lines of a frequency band.
    dft : the spectrum convention of ``spectrum``.
    split_periods : cut the measured records into periods.

    Examples
    --------
    >>> import jax
    >>> import jaxhinf as jh
    >>> ms = jh.multisine(64, [1, 2, 3], n_inputs=2, key=jax.random.key(0))
    >>> ms.u.shape, ms.bins.tolist(), ms.spectrum.shape, ms.N  # orthogonal: 2 experiments
    ((2, 2, 64), [1, 2, 3], (2, 2, 3), 64)
    """

    _summary = ("N", "bins", "u")

    u: jax.Array
    bins: np.ndarray
    spectrum: jax.Array
    N: int


def dft(x: ArrayLike, bins: Sequence[int] | ArrayLike | None = None) -> jax.Array:
    """DFT along the last axis with the papers' ``1/sqrt(N)`` scaling.

    ``U(k) = N^{-1/2} sum_n u(n) exp(-i 2 pi k n / N)``, the convention of [TO] Sec. IV [1]_:
    a white sequence of variance ``s^2`` has lines of variance ``s^2``, and Parseval reads
    ``sum |u(n)|^2 = sum |U(k)|^2``.

    Parameters
    ----------
    x : array_like, shape (..., N)
        Signals with time last (``(..., channels, N)`` as everywhere in jaxhinf).
    bins : sequence of int or None, optional
        Keep only these lines (``0 <= bin < N``); all ``N`` lines by default.

    Returns
    -------
    X : (..., N) or (..., len(bins)) complex array
        The DFT lines ``U(k)``, all ``N`` of them or those of ``bins`` in their order.

    See Also
    --------
    excited_bins : the lines of a frequency band.
    multisine : excitations whose spectrum is given in this convention.
    Multisine : the design, with its one-period ``spectrum``.
    split_periods : cut periodic records into periods before the transform.

    References
    ----------
    .. [1] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of local
       parametric models." Sec. IV.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> import jaxhinf as jh
    >>> n = jnp.arange(8)
    >>> X = jh.dft(jnp.cos(2 * jnp.pi * n / 8))
    >>> [round(float(v), 6) for v in abs(X[:3])]   # sqrt(8) / 2 at line 1
    [0.0, 1.414214, 0.0]
    """
    x = jnp.asarray(x)
    if x.ndim < 1 or x.shape[-1] < 1:
        raise ShapeError(f"x must have shape (..., N) with N >= 1, got {x.shape}")
    if bins is None:
        return _dft(x)
    return _dft_lines(x, jnp.asarray(_check_bins("bins", bins, x.shape[-1], allow_dc=True)))


@jax.jit  # one program each (eagerly, the transform, the scaling and the selection are three)
def _dft(x):
    return jnp.fft.fft(x, axis=-1) / np.sqrt(x.shape[-1])


@jax.jit
def _dft_lines(x, bins):
    return _dft(x)[..., bins]


def _check_bins(name, bins, N, allow_dc=False):
    b = np.asarray(bins)
    if b.ndim != 1 or b.size == 0 or not np.issubdtype(b.dtype, np.integer):
        raise ShapeError(f"{name} must be a non-empty 1-d sequence of integers, got {bins!r}")
    lo = 0 if allow_dc else 1
    hi = N if allow_dc else (N - 1) // 2 + 1
    if b.min() < lo or b.max() >= hi:
        raise InputError(
            f"{name} must lie in [{lo}, {hi - 1}] for N = {N}"
            + ("" if allow_dc else " (no DC, below Nyquist)")
            + f", got range [{b.min()}, {b.max()}]"
        )
    if np.unique(b).size != b.size:
        raise InputError(f"{name} contains repeated lines")
    return b


def excited_bins(
    N: int,
    f_min: float,
    f_max: float,
    *,
    dt: float | None = None,
    grid: str = "linear",
    n_lines: int | None = None,
) -> np.ndarray:
    """DFT lines of a period of ``N`` samples between ``f_min`` and ``f_max``.

    Parameters
    ----------
    N : int
        Samples per period.
    f_min, f_max : float
        Band edges, in Hz when ``dt`` is given, in rad/sample otherwise.
    dt : float or None, optional
        Sample time in seconds.
    grid : {"linear", "log"}, optional
        ``"linear"``: every line of the band, or ``n_lines`` equally spaced ones; ``"log"``:
        ``n_lines`` lines spaced logarithmically (rounded to lines, duplicates removed, so a
        dense low end may give fewer). Default ``"linear"``.
    n_lines : int or None, optional
        Number of lines (required for ``"log"``).

    Returns
    -------
    bins : (K,) int array
        The line numbers ``k`` (frequency ``k / (N dt)`` Hz, or ``2 pi k / N`` rad/sample),
        sorted, DC and Nyquist excluded.

    See Also
    --------
    multisine : a multisine on these lines.
    Multisine : the design, which keeps its ``bins``.
    dft : the spectrum at these lines.
    split_periods : cut the measured records into periods.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> jh.excited_bins(1000, 10.0, 30.0, dt=1e-3).tolist()   # 1 Hz resolution
    [10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30]
    >>> jh.excited_bins(1000, 1.0, 400.0, dt=1e-3, grid="log", n_lines=5).tolist()
    [1, 4, 20, 89, 400]
    """
    N = check_positive_int("N", N, 4)
    check_choice("grid", grid, ("linear", "log"))
    scale = N * dt if dt is not None else N / (2 * np.pi)  # frequency -> line number
    if not 0 <= f_min < f_max:
        raise InputError(f"need 0 <= f_min < f_max, got f_min={f_min!r}, f_max={f_max!r}")
    lo = max(1, int(np.ceil(f_min * scale - 1e-9)))
    hi = min((N - 1) // 2, int(np.floor(f_max * scale + 1e-9)))
    if hi < lo:
        raise InputError(
            f"no DFT line of N={N} lies in [{f_min}, {f_max}]"
            + (f" Hz (resolution {1 / (N * dt):g} Hz)" if dt is not None else " rad/sample")
        )
    if grid == "linear":
        if n_lines is None:
            return np.arange(lo, hi + 1)
        n_lines = check_positive_int("n_lines", n_lines)
        return np.unique(np.round(np.linspace(lo, hi, n_lines)).astype(int))
    if n_lines is None:
        raise InputError("grid='log' needs n_lines")
    n_lines = check_positive_int("n_lines", n_lines)
    return np.unique(np.round(np.geomspace(lo, hi, n_lines)).astype(int))


def multisine(
    N: int,
    bins: Sequence[int] | ArrayLike,
    *,
    n_inputs: int = 1,
    amplitude: ArrayLike = 1.0,
    phases: str = "random",
    design: str = "orthogonal",
    n_experiments: int | None = None,
    n_periods: int = 1,
    rms: float | None = None,
    key: jax.Array | None = None,
) -> Multisine:
    """Periodic multisine ``u(n) = sum_k a_k cos(2 pi k n / N + phi_k)`` on the lines ``bins``.

    Parameters
    ----------
    N : int
        Samples per period.
    bins : sequence of int
        Excited lines, ``1 <= bin < N / 2`` (see :func:`excited_bins`).
    n_inputs : int, optional
        Number of input channels ``q``. Default 1.
    amplitude : array_like, shape (K,), optional
        Cosine amplitude ``a_k`` of each line, a float or one per line (the same for every
        input). Default 1.
    phases : {"random", "schroeder"}, optional
        Independent uniform phases (the default; needs ``key``), or Schroeder's
        low-crest-factor phases ``phi_k = -pi k (k - 1) / K`` (then inputs of a MIMO design
        differ by a random-free shift of one line per input).
    design : str, optional
        MIMO design, one of ``"orthogonal"`` (the default), ``"zippered"`` and
        ``"independent"``: ``"orthogonal"`` gives ``q`` experiments with spectra
        ``A_k e^{i phi_ik} T_ie`` for the unitary DFT matrix ``T`` (Hadamard
        ``[[1, 1], [1, -1]]`` for ``q = 2``), which makes the ``q x q`` input matrix of every
        line well conditioned; ``"zippered"`` gives one experiment in which input ``i`` excites
        ``bins[i::q]`` only (local models recover every entry from neighbouring lines);
        ``"independent"`` gives ``n_experiments`` experiments with independent random phases
        per input.
    n_experiments : int or None, optional
        Only for ``"independent"`` (default ``q``).
    n_periods : int, optional
        Periods in each record (discard the first ones as transient, or keep them all and let a
        local model with a transient term absorb it). Default 1.
    rms : float or None, optional
        Scale every input of every experiment to this root-mean-square value (overrides the
        overall level of ``amplitude``, keeps its shape).
    key : jax.Array or None, optional
        ``jax.random`` key; required for random phases.

    Returns
    -------
    design : Multisine
        ``u`` of shape ``(n_experiments, q, n_periods * N)``, the excited ``bins`` and the
        one-period ``spectrum`` at them.

    See Also
    --------
    Multisine : the fields of the design.
    excited_bins : the lines of a frequency band, to pass as ``bins``.
    dft : the transform of its spectrum's convention.
    split_periods : cut the measured records into periods.
    jaxhinf.lrm : local rational models of the measured FRF.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> import jaxhinf as jh
    >>> ms = jh.multisine(256, jh.excited_bins(256, 0.1, 2.0), n_inputs=2, rms=1.0,
    ...                   key=jax.random.key(0))
    >>> ms.u.shape, round(float(jnp.std(ms.u[0, 1])), 6)
    ((2, 2, 256), 1.0)
    """
    N = check_positive_int("N", N, 4)
    q = check_positive_int("n_inputs", n_inputs)
    n_periods = check_positive_int("n_periods", n_periods)
    check_choice("phases", phases, ("random", "schroeder"))
    check_choice("design", design, ("orthogonal", "zippered", "independent"))
    bins = np.sort(_check_bins("bins", bins, N))
    K = bins.size
    amp = (
        np.broadcast_to(np.asarray(amplitude, float), (K,))
        if np.ndim(amplitude) == 0
        else (np.asarray(amplitude, float))
    )
    if amp.shape != (K,):
        raise ShapeError(f"amplitude must be a scalar or have shape ({K},), got {amp.shape}")
    check_finite("amplitude", amp)
    if design != "independent" and n_experiments is not None:
        raise InputError("n_experiments is only used with design='independent'")
    n_exp = {"orthogonal": q, "zippered": 1}.get(design) or (
        check_positive_int("n_experiments", n_experiments) if n_experiments is not None else q
    )
    if design == "independent" and phases != "random":
        raise InputError("design='independent' needs phases='random' (Schroeder phases repeat)")
    if phases == "random" and key is None:
        raise InputError("phases='random' needs key=jax.random.key(...)")

    n_sets = n_exp if design == "independent" else 1
    if phases == "random":
        phi = jax.random.uniform(key, (n_sets, q, K), maxval=2 * np.pi)
    else:
        k = np.arange(1, K + 1)
        base = -np.pi * k * (k - 1) / K
        phi = jnp.asarray(np.stack([np.roll(base, i) for i in range(q)])[None])
    if rms is not None and not rms > 0:
        raise InputError(f"rms must be positive, got {rms!r}")
    u, spec = _multisine_arrays(phi, jnp.asarray(amp), jnp.asarray(bins), None if rms is None
                                else float(rms), N, q, n_exp, design, n_periods)  # fmt: skip
    return Multisine(u, bins, spec, N)


# one compiled program for the arrays (run eagerly, each of their operations compiled one
# small program: 27 of them, about 3 s on a 2-core machine the first time)
@partial(jax.jit, static_argnames=("rms", "N", "q", "n_exp", "design", "n_periods"))
def _multisine_arrays(phi, amp, bins, rms, N, q, n_exp, design, n_periods):
    line = amp * np.sqrt(N) / 2  # |U(k)| of a cosine of amplitude a in the 1/sqrt(N) convention
    spec = line * jnp.exp(1j * phi)  # (n_sets, q, K)
    K = phi.shape[-1]
    if design == "orthogonal":
        T = np.exp(-2j * np.pi * np.outer(np.arange(q), np.arange(q)) / q)  # T[i, e]
        spec = spec[0][None, :, :] * jnp.asarray(T.T)[:, :, None]  # (E, q, K)
    elif design == "zippered":
        mask = (np.arange(K)[None, :] % q) == np.arange(q)[:, None]
        spec = spec * mask
    full = jnp.zeros((n_exp, q, N), complex).at[..., bins].set(spec)
    u = jnp.fft.ifft(full, axis=-1).real * 2 * np.sqrt(N)  # conjugate lines double the sum
    if rms is not None:
        level = jnp.sqrt(jnp.mean(u**2, axis=-1, keepdims=True))
        gain = rms / jnp.where(level > 0, level, 1.0)
        u = u * gain
        spec = spec * gain
    return jnp.tile(u, n_periods), spec


def split_periods(x: ArrayLike, n_periods: int) -> jax.Array:
    """Cut records into periods: ``(..., c, P N) -> (..., P, c, N)``.

    Parameters
    ----------
    x : array_like, shape (..., channels, P N)
        Records of ``P`` periods of ``N`` samples, time last.
    n_periods : int
        ``P``; the record length must be a multiple of it.

    Returns
    -------
    periods : (..., P, channels, N) array
        ``periods[..., k, :, :]`` is period ``k`` of every channel.

    See Also
    --------
    multisine : periodic excitations of ``n_periods`` periods.
    Multisine : the design, whose ``N`` is the period.
    excited_bins : the lines of a period.
    dft : the transform of each period.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> import jaxhinf as jh
    >>> jh.split_periods(jnp.arange(6.0)[None], 3)[:, 0].tolist()
    [[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]]
    """
    x = jnp.asarray(x)
    P = check_positive_int("n_periods", n_periods)
    if x.ndim < 2 or x.shape[-1] % P:
        raise ShapeError(
            f"x must have shape (..., channels, n_periods * N): its length must be a multiple "
            f"of n_periods = {P}, got shape {x.shape}"
        )
    y = x.reshape(*x.shape[:-1], P, x.shape[-1] // P)
    return jnp.moveaxis(y, -2, -3)
