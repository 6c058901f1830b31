"""Plots of Monte Carlo results: a histogram and the convergence of the running mean.

matplotlib is imported inside the functions, so importing jaxhinf never pulls it in. Nothing
here calls ``plt.show()``; with ``ax=None`` a new figure comes from ``pyplot.subplots`` (shown
by notebooks, harmless under the Agg backend).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from jax.typing import ArrayLike

from .._deprecation import keyword_only_after
from .._errors import InputError, InputTypeError, ShapeError

if TYPE_CHECKING:  # matplotlib is imported inside the functions
    from matplotlib.axes import Axes

_MAX_POINTS = 2000  # points drawn of a running-mean curve (log-spaced), whatever n is


def _finite_sample(x, name: str = "x") -> tuple[np.ndarray, int]:
    """The finite values of a 1-d real ``x`` in their order, and how many were dropped."""
    arr = np.asarray(x)
    if arr.dtype.kind not in "biuf":
        raise InputTypeError(f"{name} must hold real numbers, got an array of dtype {arr.dtype}")
    if arr.ndim != 1:
        raise ShapeError(f"{name} must be a 1-d sample, got shape {arr.shape}")
    arr = arr.astype(np.float64, copy=False)
    finite = arr[np.isfinite(arr)]
    if finite.size == 0:
        raise InputError(f"{name} must hold at least one finite value, got {arr.size} value(s)")
    return finite, arr.size - finite.size


def _check_truth(truth) -> float | None:
    if truth is None:
        return None
    if isinstance(truth, bool) or not np.isscalar(truth) or not np.isfinite(truth):
        raise InputError(f"truth must be a finite real number or None, got {truth!r}")
    return float(truth)


def _new_axes(ax):
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    return plt.subplots()[1]


@keyword_only_after(2, ("bins", "ax", "label", "density"))
def plot_histogram(
    x: ArrayLike,
    truth: float | None = None,
    *,
    bins: int | Sequence[float] | str = "auto",
    ax: Axes | None = None,
    label: str | None = None,
    density: bool = True,
) -> Axes:
    """Histogram of a Monte Carlo sample with vertical lines at its mean and at the truth.

    Parameters
    ----------
    x : array_like, shape (n,)
        The realizations; NaN/Inf are left out (their count goes into the legend).
    truth : float, optional
        Drawn as a solid black vertical line.
    bins : int, sequence or str, optional
        As for :func:`numpy.histogram`. Default ``"auto"``.
    ax : matplotlib Axes, optional
        Where to draw; a new figure if None.
    label : str, optional
        Legend label of the histogram and x-axis label.
    density : bool, optional
        Normalize to a probability density (else counts). Default True.

    Returns
    -------
    ax : matplotlib.axes.Axes
        The axes drawn on (``ax`` itself when given), with the histogram, the two lines and
        the legend.

    See Also
    --------
    plot_convergence : the running mean of the same sample.
    summarize : the numbers behind the figure: mean, std, bias, quantiles.
    ConfidenceInterval : the interval of the mean the figure's spread suggests.
    run : the Monte Carlo run whose field it draws.

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import numpy as np
    >>> x = np.random.default_rng(0).normal(1.0, 0.1, size=500)
    >>> ax = plot_histogram(x, truth=1.0, label="gamma")
    >>> [line.get_label() for line in ax.lines]
    ['mean 0.9973', 'truth 1']

    The grid peak of a noisy frequency response, 2000 realizations: noise biases the peak up,
    above the true H-infinity norm.

    .. plot::

       import jax
       import jax.numpy as jnp

       g = jh.StateSpace([[1.6, -0.8], [1.0, 0.0]], [[1.0], [0.0]], [[0.1, 0.05]], [[0.0]],
                         dt=1)
       w = np.linspace(0.0, np.pi, 512)
       G = jnp.asarray(jh.freqresp(g, w)[:, 0, 0])  # the true FRF on a grid

       def study(key):  # the grid peak of the FRF measured with complex noise
           v = 0.05 * jax.random.normal(key, (2, w.size))
           return {"gamma": jnp.max(jnp.abs(G + v[0] + 1j * v[1]))}

       res = jh.montecarlo.run(study, 2000, key=jax.random.key(0), progress=False)
       truth = float(jh.hinf_norm(g).gamma)
       jh.montecarlo.plot_histogram(res.results["gamma"], truth, label="grid peak of |G|")
    """
    values, dropped = _finite_sample(x)
    truth = _check_truth(truth)
    ax = _new_axes(ax)
    text = label or "value"
    if dropped:
        text = f"{text} ({dropped} non-finite left out)"
    ax.hist(values, bins=bins, density=density, histtype="stepfilled", alpha=0.5, label=text)
    mean = float(values.mean())
    ax.axvline(mean, color="C1", linestyle="--", label=f"mean {mean:.4g}")
    if truth is not None:
        ax.axvline(truth, color="k", linestyle="-", label=f"truth {truth:.4g}")
    ax.set_xlabel(label or "value")
    ax.set_ylabel("density" if density else "count")
    ax.legend()
    return ax


@keyword_only_after(2, ("ax",))
def plot_convergence(x: ArrayLike, truth: float | None = None, *, ax: Axes | None = None) -> Axes:
    """Running mean of a Monte Carlo sample against the number of realizations.

    The band is the running mean ± 1.96 standard errors (running sample std over ``sqrt(k)``);
    the x axis is logarithmic. NaN/Inf realizations are left out, the rest keep their order.
    At most 2000 log-spaced points of the curve are drawn, so a million realizations plot fast.

    Parameters
    ----------
    x : array_like, shape (n,)
        The realizations, in the order they were drawn.
    truth : float, optional
        Drawn as a horizontal black line.
    ax : matplotlib Axes, optional
        Where to draw; a new figure if None.

    Returns
    -------
    ax : matplotlib.axes.Axes
        The axes drawn on (``ax`` itself when given), logarithmic in x, with the curve, the
        band and the legend.

    See Also
    --------
    plot_histogram : the distribution of the same sample.
    summarize : the final mean and its interval, in numbers.
    run : the Monte Carlo run whose field it draws.

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import numpy as np
    >>> x = np.random.default_rng(0).normal(1.0, 0.1, size=10_000)
    >>> ax = plot_convergence(x, truth=1.0)
    >>> ax.get_xscale(), [line.get_label() for line in ax.lines]
    ('log', ['running mean', 'truth'])
    >>> print(f"{ax.lines[0].get_ydata()[-1]:.4f}")  # the mean of all 10 000
    1.0006

    The running mean of the grid peak of a noisy frequency response: it settles, with its
    band, on a value above the true norm (the noise bias), not on the truth.

    .. plot::

       import jax
       import jax.numpy as jnp

       g = jh.StateSpace([[1.6, -0.8], [1.0, 0.0]], [[1.0], [0.0]], [[0.1, 0.05]], [[0.0]],
                         dt=1)
       w = np.linspace(0.0, np.pi, 512)
       G = jnp.asarray(jh.freqresp(g, w)[:, 0, 0])  # the true FRF on a grid

       def study(key):  # the grid peak of the FRF measured with complex noise
           v = 0.05 * jax.random.normal(key, (2, w.size))
           return {"gamma": jnp.max(jnp.abs(G + v[0] + 1j * v[1]))}

       res = jh.montecarlo.run(study, 2000, key=jax.random.key(0), progress=False)
       truth = float(jh.hinf_norm(g).gamma)
       jh.montecarlo.plot_convergence(res.results["gamma"], truth)
    """
    values, dropped = _finite_sample(x)
    truth = _check_truth(truth)
    ax = _new_axes(ax)
    n = values.size
    # cumulative sums of centered values: the running variance then has no cancellation
    center = values.mean()
    y = values - center
    k = np.arange(1, n + 1, dtype=np.float64)
    s1 = np.cumsum(y)
    s2 = np.cumsum(y * y)
    running = s1 / k
    var = np.maximum(s2 - k * running**2, 0.0) / np.maximum(k - 1, 1)
    se = np.sqrt(var / k)
    running += center
    if n > _MAX_POINTS:
        idx = np.unique(np.geomspace(1, n, _MAX_POINTS).astype(np.int64)) - 1
    else:
        idx = np.arange(n)
    ax.plot(k[idx], running[idx], color="C0", label="running mean")
    band = idx[idx >= 1]  # one realization has no standard error
    ax.fill_between(
        k[band],
        running[band] - 1.96 * se[band],
        running[band] + 1.96 * se[band],
        color="C0",
        alpha=0.25,
        label="±1.96 SE",
    )
    if truth is not None:
        ax.axhline(truth, color="k", linestyle="-", label="truth")
    ax.set_xscale("log")
    ax.set_xlabel("realizations" + (f" ({dropped} non-finite left out)" if dropped else ""))
    ax.set_ylabel("running mean")
    ax.legend()
    return ax
