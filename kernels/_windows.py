"""Windows of frequency lines around every bin: starts, the shared uniform run, gathering, excitation.

The layout is the one of :mod:`._local_fit`: ``(..., K, E, W, c)`` for ``K`` bins, ``E``
experiments, ``W = 2 N_W + 1`` window points and ``c`` channels.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def window_starts(n_lines: int, n_window: int, at: np.ndarray) -> np.ndarray:
    """First line of the window of every bin in ``at``, shifted inwards at the band edges.

    Returns
    -------
    starts : numpy.ndarray of int, shape (len(at),)
        The first of the ``2 n_window + 1`` lines of each window, in ``0 .. n_lines - width``.

    See Also
    --------
    gather_windows : collects the data of these windows.
    shared_window_run : the stretch of windows that share one local variable.
    jaxhinf.lrm : the local models fitted on these windows.

    Examples
    --------
    >>> import numpy as np
    >>> from jaxhinf.kernels import window_starts
    >>> window_starts(10, 2, np.array([0, 1, 5, 9])).tolist()  # windows of 5 lines in 0..9
    [0, 0, 3, 5]
    """
    width = 2 * n_window + 1
    return np.clip(np.asarray(at) - n_window, 0, n_lines - width)


def shared_window_run(
    frequency: np.ndarray, index: np.ndarray, at: np.ndarray, tol: float, min_length: int = 64
) -> tuple | None:
    """The longest run of consecutive windows that share one local variable, or ``None``.

    ``index (K, W)``: the lines of the window of each bin ``at (K,)`` on the grid ``frequency``.
    A window shares the middle window's variable when its line gaps all equal the middle
    window's first gap to ``tol`` and its bin sits at the same place in it: the interior of a
    uniform stretch of the grid (a multisine's DFT lines). Given as ``local_fit``'s
    ``shared_run``, the run is fitted with one variable. O(K) on the host: the gaps are
    compared through a running count, not window by window. Returns ``(start, stop)`` when
    the run has at least ``min_length`` windows.

    Returns
    -------
    run : tuple of int or None
        ``(start, stop)``: the windows ``start .. stop - 1`` share the variable; ``None`` if
        no run is long enough.

    See Also
    --------
    local_fit : its ``shared_run`` argument.
    window_starts : the windows it compares.
    jaxhinf.lrm : passes the run to the fit.

    Examples
    --------
    >>> import numpy as np
    >>> from jaxhinf.kernels import shared_window_run, window_starts
    >>> frequency = np.linspace(0.1, 3.0, 200)                 # a uniform grid of 200 lines
    >>> at = np.arange(200)
    >>> index = window_starts(200, 3, at)[:, None] + np.arange(7)
    >>> shared_window_run(frequency, index, at, tol=1e-12)     # all but the 3 + 3 edge windows
    (3, 197)
    """
    w, index, at = np.asarray(frequency, float), np.asarray(index), np.asarray(at)
    K, width = index.shape
    if K < min_length or width < 2:
        return None
    gaps = np.diff(w)
    mid = K // 2
    ok = np.abs(gaps - gaps[index[mid, 0]]) <= tol
    n_bad = np.concatenate([[0], np.cumsum(~ok)])  # gaps not like the reference, up to a line
    first = index[:, 0]
    same = (n_bad[first + width - 1] == n_bad[first]) & (at - first == at[mid] - first[mid])
    # run boundaries: +1 where a run of `same` starts, -1 after it ends
    edges = np.flatnonzero(np.diff(np.concatenate([[0], same.astype(np.int8), [0]])))
    if edges.size == 0:
        return None
    starts, stops = edges[::2], edges[1::2]
    longest = int(np.argmax(stops - starts))
    if stops[longest] - starts[longest] < min_length:
        return None
    return int(starts[longest]), int(stops[longest])


def gather_windows(X: jax.Array, index: np.ndarray) -> jax.Array:
    """``X (..., E, c, L)`` -> ``(..., K, E, W, c)`` with ``index (K, W)`` lines per window.

    Returns
    -------
    Xw : jax.Array, shape (..., K, E, W, c)
        The data of every window, in the layout :func:`local_fit` takes.

    See Also
    --------
    window_starts : the first line of each window.
    local_fit : the fit of the gathered windows.
    window_excitation : how well the gathered inputs excite.
    jaxhinf.lrm : gathers the DFT data with it.

    Examples
    --------
    >>> import numpy as np, jax.numpy as jnp
    >>> from jaxhinf.kernels import gather_windows, window_starts
    >>> X = jnp.arange(8.0).reshape(1, 1, 8)           # 1 experiment, 1 channel, 8 lines
    >>> at = np.array([0, 4, 7])
    >>> index = window_starts(8, 1, at)[:, None] + np.arange(3)  # windows of 3 lines
    >>> gather_windows(X, index)[..., 0].tolist()
    [[[0.0, 1.0, 2.0]], [[3.0, 4.0, 5.0]], [[5.0, 6.0, 7.0]]]
    """
    return _gather_windows(jnp.asarray(X), jnp.asarray(index))


@jax.jit
def _gather_windows(X, index):
    # one jitted gather of whole lines (E x c values each), not of single values
    Xw = jnp.take(jnp.moveaxis(X, -1, -3), index, axis=-3)  # (..., K, W, E, c)
    return jnp.swapaxes(Xw, -3, -2)


@jax.jit
def window_excitation(Uw: jax.Array) -> jax.Array:
    """How well each window excites the inputs, relative to the best-excited window.

    ``Uw (..., K, E, W, q)`` (from :func:`gather_windows`) -> ``(..., K)``: the smallest
    singular value of the window's ``(E W, q)`` input matrix over the largest singular value of
    any window's. A window with input at rounding level only (an unexcited band) gives about
    1e-16 even where the column-scaled regression has full rank (scaling blows its columns up).

    Returns
    -------
    excitation : jax.Array, shape (..., K)
        In ``[0, 1]``, 1 for the best-excited window.

    See Also
    --------
    gather_windows : the windowed inputs it takes.
    local_fit : the fit whose unexcited windows it detects.
    jaxhinf.lrm : treats windows below ``1e3 eps max(m, q)`` as not excited.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf.kernels import window_excitation
    >>> Uw = jnp.ones((3, 1, 5, 1))          # 3 windows, 1 experiment, 5 lines, 1 input
    >>> Uw = Uw.at[2].multiply(1e-20)        # the third window is not excited
    >>> [float(f"{v:.2g}") for v in window_excitation(Uw)]
    [1.0, 1.0, 1e-20]
    """
    M = Uw.reshape(*Uw.shape[:-3], -1, Uw.shape[-1])
    if M.shape[-1] == 1:
        s = jnp.sqrt(jnp.sum(jnp.abs(M[..., 0]) ** 2, axis=-1))[..., None]
    else:
        s = jnp.linalg.svd(M, compute_uv=False)
    top = jnp.max(s[..., 0], axis=-1, keepdims=True)
    return s[..., -1] / jnp.where(top > 0, top, 1.0)
