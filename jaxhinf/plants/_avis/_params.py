"""The physical parameters of the AVIS model (:class:`AVISParams`) and their validation."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ..._checks import is_concrete
from ..._errors import InputError, InputTypeError, NonFiniteError, ShapeError
from ._figures import FIGURES, figures_from_json


class AVISParams(NamedTuple):
    """Physical parameters of the AVIS model (a pytree of arrays; every leaf is differentiable).

    Units are SI. Fields marked *JSON* are figures of ``avis_setup.json``; *assumed* marks our
    reading (no figure for it in the source); *inferred* figures follow from the JSON's
    matrices.

    Attributes
    ----------
    mass : jax.Array
        Payload mass, kg. JSON ``rigid_body.mass_kg`` (289.28).
    inertia : jax.Array, shape (3,) or (3, 3)
        Principal inertias ``(Jx, Jy, Jz)`` about the centre of mass, kg m^2, JSON
        ``rigid_body.inertia_kgm2``; a symmetric positive definite ``(3, 3)`` matrix is also
        accepted.
    module_offsets : jax.Array, shape (3,)
        ``(px, py, pz)``, m. JSON ``rigid_body.module_offsets_m``; module ``i`` sits at
        ``(sx px, sy py, -pz)`` with signs ``(+,+), (+,-), (-,-), (-,+)`` for modules 1-4
        (assumed order; it is the order in which ``K_act`` places the motor pairs).
    stiffness : jax.Array, shape (4, 3)
        Isolator stiffness per module and direction x, y, z, N/m. JSON
        ``isolator_modules.stiffness_N_per_m``.
    damping : jax.Array, shape (4, 3)
        Isolator viscous damping, N s/m. JSON ``isolator_modules.damping_Ns_per_m``.
    actuator_gains : jax.Array, shape (8,)
        Force per amplifier input of each Lorentz motor, N/V. JSON ``actuator_gains_tau`` (2
        each; the JSON reads them as N per V, and so do we).
    actuator_polarity : jax.Array, shape (8,)
        Signs +-1, JSON ``K_act.polarity``; our reading: the wiring sign of each motor (its
        force is ``polarity * gain * voltage``), compensated by the real-time software, which
        applies ``diag(polarity) K_act u``; the Cartesian plant does not depend on it, the
        6x8 plant does.
    K_act : jax.Array, shape (8, 6)
        Cartesian commands -> motor voltages, JSON ``K_act.matrix`` (``T_u`` of [O14 (1)] up
        to the pseudo-inverse).
    amplifier_bandwidth_hz : jax.Array
        First-order bandwidth of the motor amplifiers, Hz (assumed 1000).
    sensor_height : jax.Array
        Height of the horizontal geophones below the centre of mass, m. Inferred: 0.11 m
        reproduces ``K_sens``'s entries 0.1158 and 0.1467 (the vertical ones do not depend on
        it).
    geophone_frequency_hz : jax.Array
        Natural frequency of the geophones' seismic mass, Hz. Inferred from ``F`` (default
        ``sqrt(11.3 / 6.51) / 2 pi = 0.2097`` Hz): our reading is that ``F``'s numerator is
        the geophone's own denominator, so that ``F`` replaces it by its denominator (the
        usual inverse filter that extends a geophone's band).
    geophone_damping : jax.Array
        Damping ratio of the geophones. Inferred the same way,
        ``122 / (2 sqrt(11.3 * 6.51)) = 7.11``: an overdamped (shunted) geophone with real
        poles at -0.093 and -18.65 rad/s, i.e. essentially a 2.97 Hz first-order corner.
        Then geophone times ``F`` is ``1.017 s^2 / (s^2 + 2.594 s + 0.344)``, a velocity
        sensor flat above 0.4 Hz. (A typical under-damped geophone, 3 Hz and 0.7, leaves so
        much phase lead near the 1.5 Hz horizontal modes that ``C_exp`` destabilizes the 6x6
        loop; 1-2 Hz with 0.7 behaves much like the default.)
    sensor_filter_num, sensor_filter_den : jax.Array, shape (3,)
        Coefficients (highest power first) of the filter ``F(s)`` that turns coil voltage
        into velocity, JSON ``sensor_filter_F``, the denominator's signs as stored. ``F`` is
        stable (its denominator ``-(6.4 s^2 + 16.6 s + 2.2)`` has roots -0.140 and -2.454),
        its high-frequency gain is ``6.51 / -6.4 = -1.017``: the minus sign undoes the
        geophone's own sign (its coil sees the velocity of the seismic mass relative to the
        case, ``-v`` above the corner), so the measured velocity is ``+1.017 v`` at high
        frequency; its DC gain is ``11.3 / -2.2 = -5.14`` (a lag-lead that lifts the response
        between 0.39 and 2.97 Hz).
    sensor_polarity : jax.Array, shape (6,)
        Signs +-1, JSON ``K_sens.polarity``; read like ``actuator_polarity`` (each geophone
        signal is ``polarity * velocity``, and the Cartesian output is
        ``gain K_sens diag(polarity) s``).
    K_sens : jax.Array, shape (6, 6)
        Geophone velocities -> Cartesian (angular) velocities, JSON ``K_sens.matrix``
        (``T_y`` of [O14 (2)]).
    sensor_gain : jax.Array
        Scalar gain of the Cartesian outputs, JSON ``K_sens.gain`` (32000).
    mode_frequency_hz : jax.Array, shape (n_modes,)
        Undamped frequencies of the flexible payload modes, Hz (assumed: 135, the first
        resonance of [O14] Fig. 9 / Sec. V-A, and 296, where the paper's model error peaks,
        [O14] Sec. V-B; any number of modes, also none).
    mode_damping : jax.Array, shape (n_modes,)
        Modal damping ratios (assumed 0.015 and 0.02).
    mode_shapes : jax.Array, shape (n_modes, 6)
        Cartesian shape of each mass-normalized mode (1/sqrt(kg), 1/sqrt(kg m^2)): a point
        ``r`` of the payload moves along ``e`` with ``[e; r x e]^T psi`` per unit modal
        coordinate, so the modal force of the motors is ``psi^T f`` (``f`` the generalized
        force) and the geophones see ``S psi eta'``. The defaults enter the z and phi
        channels only (assumed), mode 1 with ``psi = (0.032, 0.105)`` (a peak about 10x above
        the rigid-body line in each channel, ``psi^2 m / (2 zeta) ~ 10``) and mode 2 with
        ``(0.02, -0.08)``.

    See Also
    --------
    avis_params : the defaults with some fields replaced.
    avis : the model built from them.
    avis_mechanics : the mass, damping and stiffness matrices they give.

    Examples
    --------
    >>> from jaxhinf import plants
    >>> p = plants.avis_params()                    # the figures of avis_setup.json
    >>> round(float(p.mass), 2), p.stiffness.shape, p.actuator_gains.shape
    (289.28, (4, 3), (8,))
    >>> float(p._replace(mass=300.0).mass)           # a NamedTuple: change a field
    300.0
    """

    mass: jnp.ndarray
    inertia: jnp.ndarray
    module_offsets: jnp.ndarray
    stiffness: jnp.ndarray
    damping: jnp.ndarray
    actuator_gains: jnp.ndarray
    actuator_polarity: jnp.ndarray
    K_act: jnp.ndarray
    amplifier_bandwidth_hz: jnp.ndarray
    sensor_height: jnp.ndarray
    geophone_frequency_hz: jnp.ndarray
    geophone_damping: jnp.ndarray
    sensor_filter_num: jnp.ndarray
    sensor_filter_den: jnp.ndarray
    sensor_polarity: jnp.ndarray
    K_sens: jnp.ndarray
    sensor_gain: jnp.ndarray
    mode_frequency_hz: jnp.ndarray
    mode_damping: jnp.ndarray
    mode_shapes: jnp.ndarray

    @classmethod
    def default(cls) -> AVISParams:
        """The set-up's figures (``avis_setup.json``) with the documented assumptions.

        Examples
        --------
        >>> from jaxhinf import plants
        >>> p = plants.AVISParams.default()
        >>> float(p.mass), p.stiffness.shape, p.mode_frequency_hz.tolist()
        (289.28, (4, 3), [135.0, 296.0])
        """
        return _from_figures(FIGURES)

    @classmethod
    def from_json(cls, path: str | os.PathLike) -> AVISParams:
        """Read the figures from an ``avis_setup.json`` file (the assumed fields as default).

        Examples
        --------
        >>> from jaxhinf import plants
        >>> path = "avis_setup.json"  # the set-up's figures, as the package data holds them
        >>> p = plants.AVISParams.from_json(path)  # doctest: +SKIP
        """
        return _from_figures(figures_from_json(json.loads(Path(path).read_text())))


def _geophone_from_filter(num) -> tuple[float, float]:
    """``(f_n in Hz, zeta)`` of the geophone whose denominator is ``F``'s numerator."""
    n2, n1, n0 = (float(c) for c in num)
    wn = math.sqrt(n0 / n2)
    return wn / (2 * math.pi), n1 / (2 * math.sqrt(n0 * n2))


def _from_figures(f: dict) -> AVISParams:
    a = lambda x: jnp.asarray(np.asarray(x, dtype=float))  # noqa: E731
    return AVISParams(
        mass=a(f["mass_kg"]),
        inertia=a(f["inertia_kgm2"]),
        module_offsets=a(f["module_offsets_m"]),
        stiffness=a(f["stiffness_N_per_m"]),
        damping=a(f["damping_Ns_per_m"]),
        actuator_gains=a(f["actuator_gains_tau"]),
        actuator_polarity=a(f["K_act_polarity"]),
        K_act=a(f["K_act"]),
        amplifier_bandwidth_hz=a(1000.0),
        sensor_height=a(0.11),
        geophone_frequency_hz=a(_geophone_from_filter(f["sensor_filter_num"])[0]),
        geophone_damping=a(_geophone_from_filter(f["sensor_filter_num"])[1]),
        sensor_filter_num=a(f["sensor_filter_num"]),
        sensor_filter_den=a(f["sensor_filter_den"]),
        sensor_polarity=a(f["K_sens_polarity"]),
        K_sens=a(f["K_sens"]),
        sensor_gain=a(f["K_sens_gain"]),
        mode_frequency_hz=a([135.0, 296.0]),
        mode_damping=a([0.015, 0.02]),
        mode_shapes=a([[0, 0, 0.032, 0.105, 0, 0], [0, 0, 0.02, -0.08, 0, 0]]),
    )


def avis_params(**changes) -> AVISParams:
    """:meth:`AVISParams.default` with some fields replaced (``changes`` are field=value).

    Parameters
    ----------
    **changes : float or array_like
        New values of :class:`AVISParams` fields by name (converted to float arrays), e.g.
        ``mass=300.0`` or ``mode_frequency_hz=[140.0, 296.0]``.

    Returns
    -------
    params : AVISParams
        The set-up's figures (``avis_setup.json`` and the documented assumptions) with the
        given fields replaced; shapes and values are checked when the model is built.

    See Also
    --------
    AVISParams : the fields, their units and sources.
    avis : the model of a parameter set.

    Examples
    --------
    >>> from jaxhinf import plants
    >>> float(plants.avis_params(mass=300.0).mass)
    300.0
    """
    return AVISParams.default()._replace(**{k: jnp.asarray(v, float) for k, v in changes.items()})


# ----------------------------------------------------------------------------- validation

_SHAPES = {
    "mass": (),
    "module_offsets": (3,),
    "stiffness": (4, 3),
    "damping": (4, 3),
    "actuator_gains": (8,),
    "actuator_polarity": (8,),
    "K_act": (8, 6),
    "amplifier_bandwidth_hz": (),
    "sensor_height": (),
    "geophone_frequency_hz": (),
    "geophone_damping": (),
    "sensor_filter_num": (3,),
    "sensor_filter_den": (3,),
    "sensor_polarity": (6,),
    "K_sens": (6, 6),
    "sensor_gain": (),
}


def check_params(p) -> AVISParams:
    """Shapes always (also under tracing); values only when the leaves are concrete."""
    if not isinstance(p, AVISParams):
        raise InputTypeError(f"params must be an AVISParams (or None), got {type(p).__name__}")
    for name in AVISParams._fields:
        try:
            jnp.asarray(getattr(p, name))
        except TypeError as err:
            raise InputTypeError(f"params.{name} must be an array of floats: {err}") from None
    p = AVISParams(*(jnp.asarray(getattr(p, n), float) for n in AVISParams._fields))
    for name, want in _SHAPES.items():
        if getattr(p, name).shape != want:
            raise ShapeError(f"params.{name} must have shape {want}, got {getattr(p, name).shape}")
    if p.inertia.shape not in ((3,), (3, 3)):
        raise ShapeError(
            f"params.inertia must have shape (3,) (principal inertias) or (3, 3), "
            f"got {p.inertia.shape}"
        )
    n = p.mode_frequency_hz.shape
    if len(n) != 1 or p.mode_damping.shape != n or p.mode_shapes.shape != n + (6,):
        raise ShapeError(
            "params.mode_frequency_hz, mode_damping and mode_shapes must have shapes "
            f"(n_modes,), (n_modes,), (n_modes, 6); got {p.mode_frequency_hz.shape}, "
            f"{p.mode_damping.shape}, {p.mode_shapes.shape}"
        )
    if all(is_concrete(getattr(p, name)) for name in AVISParams._fields):
        _check_values(AVISParams(*(np.asarray(x) for x in p)))
    return p


def _check_values(p: AVISParams) -> None:
    for name in AVISParams._fields:
        if not np.all(np.isfinite(getattr(p, name))):
            raise NonFiniteError(f"params.{name} must be finite; it contains NaN or Inf")

    def positive(name, strict=True):
        x = getattr(p, name)
        bad = x <= 0 if strict else x < 0
        if np.any(bad):
            what = "positive" if strict else "non-negative"
            raise InputError(f"params.{name} must be {what}, got {x.tolist()}")

    positive("mass")
    J = p.inertia if p.inertia.ndim == 2 else np.diag(p.inertia)
    if not np.allclose(J, J.T, rtol=1e-12, atol=0.0):
        raise InputError(f"params.inertia must be symmetric, got {J.tolist()}")
    eig = np.linalg.eigvalsh(J)
    if eig[0] <= 1e-12 * max(eig[-1], 0.0) or eig[0] <= 0:
        raise InputError(
            f"params.inertia must be positive definite (non-singular), eigenvalues {eig.tolist()}"
        )
    if p.module_offsets[0] <= 0 or p.module_offsets[1] <= 0:
        raise InputError(
            f"params.module_offsets px, py must be positive (the four modules distinct), got "
            f"{p.module_offsets.tolist()}"
        )
    positive("stiffness", strict=False)
    positive("damping", strict=False)
    positive("actuator_gains")
    for name in ("actuator_polarity", "sensor_polarity"):
        if not np.all(np.abs(getattr(p, name)) == 1):
            raise InputError(f"params.{name} must hold signs +1/-1, got {getattr(p, name)}")
    positive("amplifier_bandwidth_hz")
    positive("geophone_frequency_hz")
    positive("geophone_damping")
    positive("sensor_gain")
    positive("mode_frequency_hz")
    positive("mode_damping", strict=False)
    den = p.sensor_filter_den
    if den[0] == 0:
        raise InputError("params.sensor_filter_den must have a nonzero leading coefficient")
    if np.any(np.roots(den).real >= 0):
        raise InputError(
            f"params.sensor_filter_den must give a stable filter F(s), roots {np.roots(den)}"
        )
    if np.linalg.matrix_rank(p.K_act) < 6 or np.linalg.matrix_rank(p.K_sens) < 6:
        raise InputError("params.K_act and params.K_sens must have full rank 6")
