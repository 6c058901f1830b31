"""Frequency responses of state-space systems at the user boundary."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .. import kernels
from .._checks import check_choice
from .._errors import InputError
from ._statespace import StateSpace, as_statespace

_UNITS = ("rad/sample", "rad/s", "Hz")


def _to_native(sys: StateSpace, w: ArrayLike, unit: str | None) -> jax.Array:
    """Frequencies in the system's native unit: rad/sample (discrete) or rad/s (continuous)."""
    w = jnp.asarray(w)
    if unit is None:
        return w
    check_choice("unit", unit, _UNITS)
    if sys.dt is None:
        if unit == "rad/sample":
            raise InputError("unit='rad/sample' needs a discrete-time system; this one has dt=None")
        return w * (2 * np.pi) if unit == "Hz" else w
    scale = {"rad/sample": 1.0, "rad/s": sys.dt, "Hz": 2 * np.pi * sys.dt}[unit]
    return w * scale


def freqresp(sys: StateSpace, w: ArrayLike, unit: str | None = None) -> jax.Array:
    """Frequency response ``G(e^{jw})`` (discrete) or ``G(jw)`` (continuous), ``(..., K, p, q)``.

    Parameters
    ----------
    sys : StateSpace
        The system (or anything :func:`as_statespace` accepts); batch dimensions lead.
        Complex coefficients are allowed; then ``G`` at ``-w`` is not ``conj(G)`` at ``w``,
        so evaluate both signs (negative ``w`` are taken as given).
    w : array_like, shape (..., K)
        Frequencies, in rad/sample for a discrete-time system and rad/s for a continuous-time
        one unless ``unit`` says otherwise.
    unit : {"rad/sample", "rad/s", "Hz"}, optional
        ``"rad/sample"``, ``"rad/s"`` or ``"Hz"`` (the last two use ``sys.dt``); ``None`` (the
        default): the system's native unit, as for ``w`` above.

    Returns
    -------
    G : (..., K, p, q) complex array
        The ``p x q`` response matrix at each of the ``K`` frequencies.

    See Also
    --------
    sigma_max : its largest singular value at each frequency.
    StateSpace : the systems it evaluates.
    hinf_norm : the peak over all frequencies.
    jaxhinf.kernels.freqresp : the same on bare matrices and points ``s`` (inside ``jit``).

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> complex(jh.freqresp(g, [0.0])[0, 0, 0])
    (2+0j)
    """
    sys = as_statespace(sys)
    w = _to_native(sys, w, unit)
    s = jnp.exp(1j * w) if sys.dt is not None else 1j * w
    return kernels.freqresp(sys.A, sys.B, sys.C, sys.D, s)


def sigma_max(sys: StateSpace, w: ArrayLike, unit: str | None = None) -> jax.Array:
    """Largest singular value of the frequency response at ``w``, shape ``(..., K)``.

    Parameters
    ----------
    sys : StateSpace
        As for :func:`freqresp`.
    w : array_like, shape (..., K)
        As for :func:`freqresp`.
    unit : {"rad/sample", "rad/s", "Hz"}, optional
        As for :func:`freqresp`.

    Returns
    -------
    s : (..., K) array
        ``sigma_max(G)`` at each frequency; its supremum over frequency is the H-infinity norm.

    See Also
    --------
    freqresp : the response matrices themselves.
    StateSpace : the systems it evaluates.
    hinf_norm : its peak over all frequencies, and where it lies.
    jaxhinf.kernels.sigma_max : the same on response matrices (inside ``jit``).

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> float(jh.sigma_max(g, [0.0])[0])
    2.0
    """
    return kernels.sigma_max(freqresp(sys, w, unit))
