"""The active vibration isolation system (AVIS): a physical, differentiable model and ``C_exp``.

Oomen, van der Maas, Rojas, Hjalmarsson, *Iterative data-driven H-infinity norm estimation of
multivariable systems with application to robust active vibration isolation*, IEEE TCST 2014,
Sec. II-A ((1)-(3), Figs. 1-4) and Sec. V-VI (Fig. 9, Table I). The figures of the real set-up
(mass, inertias, module offsets, isolator stiffness and damping, ``K_act``, ``K_sens``, the
geophone filter ``F`` and the experimental controller ``C_exp``) come from
``shared/data/avis_setup.json`` (read from E. Geerardyn's PhD thesis, VUB 2017); they are
copied below so that the installed package does not depend on that file, and
:meth:`AVISParams.from_json` reads the file itself (a test checks both agree).

What the JSON does not give, and is therefore our reading (see :class:`AVISParams`): where
each motor and geophone sits and acts (reconstructed from ``K_act`` and ``K_sens``, which it
reproduces to their four printed digits), the geophone's own dynamics, the flexible payload
modes, the amplifier bandwidth and the meaning of the polarity vectors.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import check_choice, is_concrete
from .._errors import InputError, InputTypeError, NonFiniteError, SampleTimeError, ShapeError
from .._system._statespace import StateSpace, c2d

# ------------------------------------------------------------------ figures of avis_setup.json
# Copied verbatim from shared/data/avis_setup.json (tests/test_avis.py checks the copy).
_JSON_FIGURES = {
    "sample_time_s": 0.001,
    "mass_kg": 289.28,
    "inertia_kgm2": (26.948, 41.04, 59.932),
    "module_offsets_m": (0.475, 0.375, 0.185),
    "damping_Ns_per_m": (
        (33.313, 48.161, 247.16),
        (11.96, 48.161, 112.65),
        (11.96, 13.977, 100.14),
        (33.313, 13.977, 156.68),
    ),
    "stiffness_N_per_m": (
        (8454.8, 7824.0, 43971.0),
        (6475.7, 7824.0, 33751.0),
        (6475.7, 6757.3, 36812.0),
        (8454.8, 6757.3, 17112.0),
    ),
    "actuator_gains_tau": (2.0,) * 8,
    "K_act": (
        (-0.0, 0.5, 0.0, -0.0, 0.0, 0.6485),
        (-0.0974, -0.1233, 0.25, 0.6667, -0.5263, 0.0),
        (0.5, -0.0, 0.0, -0.0, 0.0, 0.5119),
        (-0.0974, 0.1233, 0.255, -0.6667, -0.5263, 0.0),
        (0.0, 0.5, -0.0, 0.0, -0.0, -0.6485),
        (0.0974, 0.1233, 0.25, -0.6667, 0.5263, 0.0),
        (0.5, 0.0, -0.0, 0.0, -0.0, -0.5119),
        (0.0974, -0.1233, 0.25, 0.6667, 0.5263, -0.0),
    ),
    "K_act_polarity": (-1.0, -1.0, -1.0, -1.0, 1.0, -1.0, 1.0, -1.0),
    "K_sens": (
        (-0.3947, 0.0, 1.0, -0.1158, 0.3947, 0.1158),
        (0.5, -0.1467, 0.0, 0.1467, 0.5, 0.0),
        (0.0, 0.5, 0.0, 0.0, 0.0, 0.5),
        (0.0, 1.3333, 0.0, -1.3333, 0.0, 0.0),
        (0.0, 0.0, 0.0, -1.0526, 0.0, 1.0526),
        (1.0526, 0.0, 0.0, 0.0, -1.0526, 0.0),
    ),
    "K_sens_polarity": (-1.0, 1.0, -1.0, 1.0, 1.0, 1.0),
    "K_sens_gain": 32000.0,
    "sensor_filter_num": (6.51, 122.0, 11.3),
    "sensor_filter_den": (-6.4, -16.6, -2.2),
    "translation_tf_num": (4.9821e-3, 4.6787e-3),
    "rotation_tf_num": (0.88595e-3, 0.83201e-3),
    "controller_tf_den": (1.0, -0.8282),
}

TS = 1e-3
"""Sample time of the set-up, s (``sample_time_s``)."""

# Cartesian channel order of K_act's columns and K_sens's rows: x, y, z, rotations about x
# (phi), y, z. The paper's 2x2 subsystem is (z, phi).
CARTESIAN = ("x", "y", "z", "rx", "ry", "rz")
ZPHI = (2, 3)

# Module i sits at (sx px, sy py, -pz). The order is our reading of K_act: motors (1, 2) act at
# (+px, +py), (3, 4) at (+px, -py), (5, 6) at (-px, -py), (7, 8) at (-px, +py), and we take
# the isolator modules (rows of the stiffness table) in the same order.
_MODULE_SIGNS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]])
# Motor j: (module, direction) with direction 0, 1, 2 = x, y, z. Odd motors are vertical.
_MOTORS = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 1), (2, 2), (3, 0), (3, 2))
# Geophone j: (module, direction); two per module on modules 1-3, as the paper says ("three
# out of four modules are equipped with two geophones each"). Read from inv(K_sens).
_GEOPHONES = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 1), (2, 2))


class AVISParams(NamedTuple):
    """Physical parameters of the AVIS model (a pytree of arrays; every leaf is differentiable).

    Units are SI. Fields marked *JSON* are figures of ``avis_setup.json``; *assumed* marks our
    reading (no figure for it in the source); *inferred* figures follow from the JSON's
    matrices.

    Attributes
    ----------
    mass : payload mass, kg. JSON ``rigid_body.mass_kg`` (289.28).
    inertia : ``(3,)`` principal inertias ``(Jx, Jy, Jz)`` about the centre of mass, kg m^2,
        JSON ``rigid_body.inertia_kgm2``; a symmetric positive definite ``(3, 3)`` matrix is
        also accepted.
    module_offsets : ``(px, py, pz)``, m. JSON ``rigid_body.module_offsets_m``; module ``i``
        sits at ``(sx px, sy py, -pz)`` with signs ``(+,+), (+,-), (-,-), (-,+)`` for modules
        1-4 (assumed order; it is the order in which ``K_act`` places the motor pairs).
    stiffness : ``(4, 3)`` isolator stiffness per module and direction x, y, z, N/m. JSON
        ``isolator_modules.stiffness_N_per_m``.
    damping : ``(4, 3)`` isolator viscous damping, N s/m. JSON
        ``isolator_modules.damping_Ns_per_m``.
    actuator_gains : ``(8,)`` force per amplifier input of each Lorentz motor, N/V. JSON
        ``actuator_gains_tau`` (2 each; the JSON reads them as N per V, and so do we).
    actuator_polarity : ``(8,)`` signs +-1, JSON ``K_act.polarity``; our reading: the wiring
        sign of each motor (its force is ``polarity * gain * voltage``), compensated by the
        real-time software, which applies ``diag(polarity) K_act u``; the Cartesian plant does
        not depend on it, the 6x8 plant does.
    K_act : ``(8, 6)`` Cartesian commands -> motor voltages, JSON ``K_act.matrix`` (``T_u`` of
        (1) up to the pseudo-inverse).
    amplifier_bandwidth_hz : first-order bandwidth of the motor amplifiers, Hz (assumed 1000).
    sensor_height : height of the horizontal geophones below the centre of mass, m. Inferred:
        0.11 m reproduces ``K_sens``'s entries 0.1158 and 0.1467 (the vertical ones do not
        depend on it).
    geophone_frequency_hz : natural frequency of the geophones' seismic mass, Hz. Inferred
        from ``F`` (default ``sqrt(11.3 / 6.51) / 2 pi = 0.2097`` Hz): our reading is that
        ``F``'s numerator is the geophone's own denominator, so that ``F`` replaces it by
        its denominator (the usual inverse filter that extends a geophone's band).
    geophone_damping : damping ratio of the geophones. Inferred the same way,
        ``122 / (2 sqrt(11.3 * 6.51)) = 7.11``: an overdamped (shunted) geophone with real
        poles at -0.093 and -18.65 rad/s, i.e. essentially a 2.97 Hz first-order corner.
        Then geophone times ``F`` is ``1.017 s^2 / (s^2 + 2.594 s + 0.344)``, a velocity
        sensor flat above 0.4 Hz. (A typical under-damped geophone, 3 Hz and 0.7, leaves so
        much phase lead near the 1.5 Hz horizontal modes that ``C_exp`` destabilizes the 6x6
        loop; 1-2 Hz with 0.7 behaves much like the default.)
    sensor_filter_num, sensor_filter_den : ``(3,)`` coefficients (highest power first) of the
        filter ``F(s)`` that turns coil voltage into velocity, JSON ``sensor_filter_F``, the
        denominator's signs as stored. ``F`` is stable (its denominator ``-(6.4 s^2 + 16.6 s
        + 2.2)`` has roots -0.140 and -2.454), its high-frequency gain is ``6.51 / -6.4 =
        -1.017``: the minus sign undoes the geophone's own sign (its coil sees the velocity
        of the seismic mass relative to the case, ``-v`` above the corner), so the measured
        velocity is ``+1.017 v`` at high frequency; its DC gain is ``11.3 / -2.2 = -5.14``
        (a lag-lead that lifts the response between 0.39 and 2.97 Hz).
    sensor_polarity : ``(6,)`` signs +-1, JSON ``K_sens.polarity``; read like
        ``actuator_polarity`` (each geophone signal is ``polarity * velocity``, and the
        Cartesian output is ``gain K_sens diag(polarity) s``).
    K_sens : ``(6, 6)`` geophone velocities -> Cartesian (angular) velocities, JSON
        ``K_sens.matrix`` (``T_y`` of (2)).
    sensor_gain : scalar gain of the Cartesian outputs, JSON ``K_sens.gain`` (32000).
    mode_frequency_hz : ``(n_modes,)`` undamped frequencies of the flexible payload modes, Hz
        (assumed: 135, the first resonance of Fig. 9 / Sec. V-A, and 296, where the paper's
        model error peaks, Sec. V-B; any number of modes, also none).
    mode_damping : ``(n_modes,)`` modal damping ratios (assumed 0.015 and 0.02).
    mode_shapes : ``(n_modes, 6)`` Cartesian shape of each mass-normalized mode (1/sqrt(kg),
        1/sqrt(kg m^2)): a point ``r`` of the payload moves along ``e`` with
        ``[e; r x e]^T psi`` per unit modal coordinate, so the modal force of the motors is
        ``psi^T f`` (``f`` the generalized force) and the geophones see ``S psi eta'``. The
        defaults enter the z and phi channels only (assumed), mode 1 with ``psi = (0.032,
        0.105)`` (a peak about 10x above the rigid-body line in each channel,
        ``psi^2 m / (2 zeta) ~ 10``) and mode 2 with ``(0.02, -0.08)``.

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
        return _from_figures(_JSON_FIGURES)

    @classmethod
    def from_json(cls, path) -> AVISParams:
        """Read the figures from an ``avis_setup.json`` file (the assumed fields as default).

        Examples
        --------
        >>> from jaxhinf import plants
        >>> path = "avis_setup.json"  # the set-up's figures, as the package data holds them
        >>> p = plants.AVISParams.from_json(path)  # doctest: +SKIP
        """
        d = json.loads(Path(path).read_text())
        rb, iso, ctl = d["rigid_body"], d["isolator_modules"], d["experimental_controller"]
        J = rb["inertia_kgm2"]
        off = rb["module_offsets_m"]
        figures = {
            "sample_time_s": d["sample_time_s"],
            "mass_kg": rb["mass_kg"],
            "inertia_kgm2": (J["Jx"], J["Jy"], J["Jz"]),
            "module_offsets_m": (off["px"], off["py"], off["pz"]),
            "damping_Ns_per_m": iso["damping_Ns_per_m"],
            "stiffness_N_per_m": iso["stiffness_N_per_m"],
            "actuator_gains_tau": iso["actuator_gains_tau"],
            "K_act": d["K_act"]["matrix"],
            "K_act_polarity": d["K_act"]["polarity"],
            "K_sens": d["K_sens"]["matrix"],
            "K_sens_polarity": d["K_sens"]["polarity"],
            "K_sens_gain": d["K_sens"]["gain"],
            "sensor_filter_num": d["sensor_filter_F"]["num"],
            "sensor_filter_den": d["sensor_filter_F"]["den"],
            "translation_tf_num": ctl["translation_tf_z"]["num"],
            "rotation_tf_num": ctl["rotation_tf_z"]["num"],
            "controller_tf_den": ctl["translation_tf_z"]["den"],
        }
        return _from_figures(figures)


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


def _check_params(p) -> AVISParams:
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


# ----------------------------------------------------------------------------- the model


def _skew(r):
    """``skew(r) w = r x w``."""
    z = jnp.zeros((), r.dtype)
    return jnp.array([[z, -r[2], r[1]], [r[2], z, -r[0]], [-r[1], r[0], z]])


def module_positions(p: AVISParams):
    """``(4, 3)`` positions of the isolator modules relative to the centre of mass, m."""
    px, py, pz = p.module_offsets[0], p.module_offsets[1], p.module_offsets[2]
    s = jnp.asarray(_MODULE_SIGNS, p.module_offsets.dtype)
    return jnp.stack([s[:, 0] * px, s[:, 1] * py, -pz * jnp.ones(4)], axis=1)


def _point_map(p: AVISParams, points, height):
    """Rows ``[e; r x e]^T``: velocity of point ``r`` along ``e`` per generalized velocity.

    The same row, transposed, maps a force along ``e`` at ``r`` to the generalized force
    (force, moment ``r x f``); small rotations: ``v_r = v + w x r``.
    """
    r_mod = module_positions(p)
    rows = []
    for module, axis in points:
        r = r_mod[module]
        if axis != 2 and height is not None:  # horizontal geophones sit at their own height
            r = r.at[2].set(-height)
        e = jnp.zeros(3).at[axis].set(1.0)
        rows.append(jnp.concatenate([e, jnp.cross(r, e)]))
    return jnp.stack(rows)


def avis_mechanics(p: AVISParams):
    """Mass, damping and stiffness matrices ``(6, 6)`` of the rigid payload on the isolators.

    ``K = sum_i J_i^T diag(k_i) J_i`` and ``D = sum_i J_i^T diag(c_i) J_i`` with the point
    velocity Jacobian ``J_i = [I, -skew(r_i)]`` of module ``i`` (``v_i = v + w x r_i``,
    small rotations), ``M = blockdiag(m I, J)``. Generalized coordinates ``(x, y, z,
    theta_x, theta_y, theta_z)`` of the centre of mass.

    Examples
    --------
    >>> from jaxhinf import plants
    >>> M, D, K = plants.avis_mechanics(plants.AVISParams.default())
    >>> round(float(K[2, 2]))  # sum of the vertical stiffnesses, N/m
    131646
    """
    return _mechanics(_check_params(p))


@jax.jit
def _mechanics(p: AVISParams):
    J = p.inertia if p.inertia.ndim == 2 else jnp.diag(p.inertia)
    M = jnp.zeros((6, 6)).at[:3, :3].set(p.mass * jnp.eye(3)).at[3:, 3:].set(J)
    K = jnp.zeros((6, 6))
    D = jnp.zeros((6, 6))
    for i, r in enumerate(module_positions(p)):
        Ji = jnp.concatenate([jnp.eye(3), -_skew(r)], axis=1)
        K = K + Ji.T @ (p.stiffness[i][:, None] * Ji)
        D = D + Ji.T @ (p.damping[i][:, None] * Ji)
    return M, D, K


def actuator_geometry(p: AVISParams):
    """``(6, 8)`` generalized force (force; moment) per newton of each motor.

    Our reading of ``K_act``: motors 1, 5 push along y and 3, 7 along x at the module
    positions (height ``-pz``), motors 2, 4, 6, 8 push along z at modules 1-4;
    ``pinv`` of this matrix is ``K_act`` to its four printed digits (entry (4, 3) reads
    0.255, not 0.25), so ``T K_act ~ I``: the Cartesian plant is decoupled (the paper's T_u).
    """
    return _point_map(p, _MOTORS, None).T


def sensor_geometry(p: AVISParams):
    """``(6, 6)`` velocity along each geophone's axis per generalized velocity.

    Our reading of ``K_sens`` (its inverse): geophones 1, 5 measure along y and 3 along x at
    height ``-sensor_height`` on modules 1, 2, 3 (1, 3 at modules 1, 2; 5 at module 3),
    geophones 2, 4, 6 measure along z on modules 1, 2, 3; ``K_sens S ~ I``.
    """
    return _point_map(p, _GEOPHONES, p.sensor_height)


def _companion2(den):
    """Controllable canonical ``(A, B)`` of a monic second-order ``den = (1, a1, a0)``."""
    return jnp.array([[0.0, 1.0], [-den[2], -den[1]]]), jnp.array([0.0, 1.0])


def _continuous(p: AVISParams, amplifier: bool, sensor_dynamics: bool):
    """``(A, B, C)`` of the continuous 6x8 model (traced inside :func:`_model`)."""
    M, Dm, Km = _mechanics(p)
    T = actuator_geometry(p)
    S = sensor_geometry(p)
    nm = p.mode_frequency_hz.shape[0]
    na = 8 if amplifier else 0
    ns = 12 if sensor_dynamics else 0
    iq, iv = slice(0, 6), slice(6, 12)
    ie, ied = slice(12, 12 + nm), slice(12 + nm, 12 + 2 * nm)
    o = 12 + 2 * nm
    ia, ig, iF = slice(o, o + na), slice(o + na, o + na + ns), slice(o + na + ns, o + na + 2 * ns)
    N = o + na + 2 * ns

    Bf = T * (p.actuator_gains * p.actuator_polarity)[None, :]  # generalized force per volt
    Minv = jnp.linalg.inv(M)
    Psi = p.mode_shapes.reshape(nm, 6)
    Om = 2 * math.pi * p.mode_frequency_hz

    A = jnp.zeros((N, N)).at[iq, iv].set(jnp.eye(6))
    A = A.at[iv, iq].set(-Minv @ Km).at[iv, iv].set(-Minv @ Dm)
    A = A.at[ie, ied].set(jnp.eye(nm)).at[ied, ie].set(-jnp.diag(Om**2))
    A = A.at[ied, ied].set(-jnp.diag(2 * p.mode_damping * Om))
    B = jnp.zeros((N, 8))
    if amplifier:
        wa = 2 * math.pi * p.amplifier_bandwidth_hz
        A = A.at[iv, ia].set(Minv @ Bf).at[ied, ia].set(Psi @ Bf).at[ia, ia].set(-wa * jnp.eye(8))
        B = B.at[ia].set(wa * jnp.eye(8))
    else:
        B = B.at[iv].set(Minv @ Bf).at[ied].set(Psi @ Bf)

    # velocity of each geophone's point along its axis: rigid body plus flexible modes
    Cv = jnp.zeros((6, N)).at[:, iv].set(S).at[:, ied].set(S @ Psi.T)
    if sensor_dynamics:
        # geophone: coil = -s^2/(s^2 + 2 z w s + w^2) v = -v + (2 z w s + w^2)/(...) v, the
        # strictly proper part driven by v (no acceleration needed); unit sensitivity, F
        # carries the calibration (its high-frequency gain 1.017)
        wg = 2 * math.pi * p.geophone_frequency_hz
        zg = p.geophone_damping
        Ag, bg = _companion2(jnp.stack([1.0, 2 * zg * wg, wg**2]))
        cg = jnp.stack([wg**2, 2 * zg * wg])
        I6 = jnp.eye(6)
        Ccoil = (-Cv).at[:, ig].add(jnp.kron(I6, cg[None, :]))
        A = A.at[ig].add(jnp.kron(I6, bg[:, None]) @ Cv).at[ig, ig].add(jnp.kron(I6, Ag))
        # F(s) = num/den, normalized by den[0] (negative as stored: the sign stays in num)
        b = p.sensor_filter_num / p.sensor_filter_den[0]
        a = p.sensor_filter_den / p.sensor_filter_den[0]
        AF, bF = _companion2(a)
        cF = jnp.stack([b[2] - b[0] * a[2], b[1] - b[0] * a[1]])
        A = A.at[iF].add(jnp.kron(I6, bF[:, None]) @ Ccoil).at[iF, iF].add(jnp.kron(I6, AF))
        Cout = b[0] * Ccoil
        Cout = Cout.at[:, iF].add(jnp.kron(I6, cF[None, :]))
    else:
        Cout = Cv
    C = p.sensor_polarity[:, None] * Cout
    return A, B, C


def _add_input_delay(sys: StateSpace) -> StateSpace:
    """``sys z^{-1}``: one sample of computation delay as ``q`` extra states at the input."""
    return StateSpace.tree_unflatten(sys.dt, _delay_matrices(sys.A, sys.B, sys.C, sys.D))


@jax.jit
def _delay_matrices(A, B, C, D):
    n, q = A.shape[-1], B.shape[-1]
    A = jnp.block([[A, B], [jnp.zeros((q, n)), jnp.zeros((q, q))]])
    B = jnp.concatenate([jnp.zeros((n, q)), jnp.eye(q)])
    return A, B, jnp.concatenate([C, D], axis=1), jnp.zeros_like(D)


OUTPUTS = ("full", "cartesian", "zphi")


def avis(
    params: AVISParams | None = None,
    *,
    dt: float | None = TS,
    output: str = "cartesian",
    delay: bool | None = None,
    amplifier: bool = True,
    sensor_dynamics: bool = True,
) -> StateSpace:
    """Physical model of the AVIS of Oomen et al. (2014), Sec. II-A, sampled at ``Ts = 1 ms``.

    A rigid payload (six degrees of freedom: x, y, z and the rotations about x (phi), y, z
    of the centre of mass; mass and inertias) on four isolator modules (springs and dampers
    per direction at the module positions, :func:`avis_mechanics`), pushed by eight Lorentz
    motors through first-order amplifiers, plus flexible payload modes, measured by six
    geophones (second-order inertial velocity sensors followed by the filter ``F``). Every
    matrix is assembled in ``jax.numpy`` from ``params``, so any scalar of the model is
    differentiable with respect to every physical parameter (also through the ZOH ``c2d``).

    Parameters
    ----------
    params : :class:`AVISParams`; ``None`` takes :meth:`AVISParams.default`.
    dt : sample time of the zero-order-hold discretization (:func:`jaxhinf.c2d`), s;
        ``None`` returns the continuous-time model.
    output : which system:

        - ``"full"``: 6x8, motor voltages ``a`` -> geophone signals ``s`` (velocities along
          the geophone axes in m/s, signed by ``sensor_polarity``);
        - ``"cartesian"``: 6x6 decoupled plant ``P_o: u -> y`` of (1)-(2), ``y = gain K_sens
          diag(pol_s) s`` and ``a = diag(pol_a) K_act u``; inputs and outputs in the order
          x, y, z, rx (phi), ry, rz;
        - ``"zphi"``: the paper's 2x2 block (inputs ``u_z``, ``u_phi``; outputs ``y_z``,
          ``y_phi``) of the Cartesian plant.
    delay : add one sample of computation delay (``z^{-1}`` at the inputs, as states after
        ``c2d``). ``None`` (default) means yes for a discrete model, no for ``dt=None``
        (a continuous model has no finite-state sample delay; ``delay=True`` raises there).
    amplifier : include the amplifiers' first-order lag (``params.amplifier_bandwidth_hz``).
    sensor_dynamics : include the geophones and ``F``; ``False`` measures the velocities
        ideally (useful to check the mechanics against hand computations).

    Returns
    -------
    StateSpace
        Continuous (``dt=None``) or discrete; ``12 + 2 n_modes + 8 + 24`` states (rigid
        body, modes, amplifiers, geophones and filters) plus the delay states (8, 6 or 2).

    Notes
    -----
    Modelling choices (all read, none measured; see :class:`AVISParams` for the figures):

    1. small rotations, ``v_r = v + w x r``; stiffness and damping
       ``K = sum_i J_i^T diag(k_i) J_i`` with ``J_i = [I, -skew(r_i)]``;
    2. motor geometry reconstructed from ``K_act`` (its pseudo-inverse reproduces the module
       offsets ``px, py, pz`` exactly), so the commanded generalized force is
       ``T diag(tau) K_act u ~ tau u`` (``T K_act = I`` up to the four printed digits):
       the Cartesian plant is nearly diagonal at low frequency, as the paper's decoupling
       ``T_u`` intends;
    3. geophone positions read from ``K_sens^{-1}`` (modules 1-3, horizontal ones 0.11 m below
       the centre of mass), so ``K_sens S ~ I``;
    4. geophone ``-s^2/(s^2 + 2 zeta w s + w^2)`` (unit sensitivity; ``w``, ``zeta`` inferred
       from ``F``'s numerator: 0.21 Hz, 7.1) followed by the stored ``F`` with its signs as
       stored (stable, high-frequency gain -1.017), so the whole sensor is
       ``+1.017 s^2 / (s^2 + 2.594 s + 0.344) v``;
    5. flexible modes as mass-normalized modal coordinates whose shapes are given in
       Cartesian coordinates (defaults: 135 Hz and 296 Hz in z and phi);
    6. polarities are wiring signs compensated in the Cartesian transformation.

    The model is stable. The suspension: ``sqrt(sum k_z / m) / 2 pi = 3.395`` Hz for the
    vertical mode of a decoupled body (the JSON's 3.4 Hz); with the figures as given, module
    4 is much softer vertically, so z couples with the tilts and the six suspension modes
    are at 1.53, 1.58, 2.14 (horizontal), 3.17 (z with tilt), 4.01 (phi) and 4.79 Hz: the
    z and phi responses peak at 3.17 and 4.0 Hz (the paper: 3.2 Hz in Fig. 4, 4 Hz in
    Fig. 9), roll off at about -20 dB/decade and show the flexible resonance at 135 Hz.

    Batching: call it under ``jax.vmap`` over a batched :class:`AVISParams` (shapes are
    checked per set; value checks are skipped for traced parameters), e.g.
    ``jax.vmap(lambda m: avis(avis_params()._replace(mass=m)))(masses)`` gives a
    ``StateSpace`` with batch shape ``masses.shape``.

    Examples
    --------
    >>> import jax, jax.numpy as jnp
    >>> import jaxhinf as jh
    >>> from jaxhinf import plants
    >>> P = plants.avis(output="zphi")
    >>> P.shape, P.dt, P.n_states
    ((2, 2), 0.001, 50)
    >>> f = lambda m: jnp.abs(jh.freqresp(plants.avis(plants.avis_params(mass=m)), [20.0],
    ...                                   unit="Hz")[0, 2, 2])
    >>> bool(jax.grad(f)(289.28) < 0)  # heavier payload: smaller velocity above resonance
    True
    """
    check_choice("output", output, OUTPUTS)
    if delay is None:
        delay = dt is not None
    if delay and dt is None:
        raise SampleTimeError("delay=True needs a discrete model (dt > 0); got dt=None")
    if dt is not None:
        dt = c2d(StateSpace([[-1.0]], [[0.0]], [[0.0]], [[0.0]], dt=None), dt).dt  # checks dt
    p = _check_params(AVISParams.default() if params is None else params)
    G = StateSpace.tree_unflatten(None, _model(p, output, bool(amplifier), bool(sensor_dynamics)))
    if dt is None:
        return G
    G = c2d(G, dt)  # its kernel is compiled once per shape and shared with other callers
    return _add_input_delay(G) if delay else G


@functools.partial(jax.jit, static_argnums=(1, 2, 3))
def _model(p, output, amplifier, sensor_dynamics):
    """The assembly in one compiled function: eager op-by-op dispatch of its ~200 small
    operations (and of their derivatives) spent seconds compiling each of them."""
    A, B, C = _continuous(p, amplifier, sensor_dynamics)
    if output != "full":
        B = B @ (p.actuator_polarity[:, None] * p.K_act)
        C = (p.sensor_gain * p.K_sens) @ (p.sensor_polarity[:, None] * C)
        if output == "zphi":
            B, C = B[:, ZPHI], C[ZPHI, :]
    return A, B, C, jnp.zeros((C.shape[0], B.shape[1]))


# ----------------------------------------------------------------------------- C_exp


def avis_controller_coefficients() -> dict:
    """The transfer functions of ``C_exp`` as stored (``experimental_controller``).

    Examples
    --------
    >>> from jaxhinf import plants
    >>> plants.avis_controller_coefficients()["den"]
    (1.0, -0.8282)
    """
    f = _JSON_FIGURES
    return {
        "translation_num": f["translation_tf_num"],
        "rotation_num": f["rotation_tf_num"],
        "den": f["controller_tf_den"],
    }


def avis_controller(kind: str = "zphi") -> StateSpace:
    """The experimental controller ``C_exp`` of Oomen et al. (2014), Sec. II-A and Fig. 14.

    Discrete (``Ts = 1 ms``), diagonal: each translation has
    ``(4.9821e-3 z + 4.6787e-3) / (z - 0.8282)`` and each rotation
    ``(0.88595e-3 z + 0.83201e-3) / (z - 0.8282)`` (JSON ``experimental_controller``, the
    transfer functions taken as the exact figures). It is meant for negative feedback,
    ``u = -C_exp y`` (the paper's (3), ``P_o (I + C P_o)^{-1}``): with the default
    :func:`avis` both the 2x2 and the 6x6 loops are stable and the suspension peaks drop by
    about 14 dB (z) and 16 dB (phi); the paper reports about 10 dB in z (Fig. 4).

    Realization: one state per channel, ``A = 0.8282``, ``B = C = sqrt(b1 + a b0)``,
    ``D = b0``: that is ``B = C = 93.834e-3`` and ``39.570e-3``, ``D = 4.9821e-3`` and
    ``0.88595e-3``, the state-space figures of the JSON note to their printed digits
    (93.83e-3, 39.57e-3, 4.982e-3, 0.886e-3) except its ``A = 0.8288``, which disagrees with
    the transfer functions' pole 0.8282 (with 0.8288, ``B C`` would give 93.86e-3; we take the
    note's 0.8288 for a misprint).

    Parameters
    ----------
    kind : ``"zphi"`` (2x2: z translation, phi rotation) or ``"cartesian"`` (6x6 in the order
        x, y, z, rx, ry, rz).

    Examples
    --------
    >>> from jaxhinf import plants
    >>> C = plants.avis_controller("zphi")
    >>> C.shape, C.dt, round(float(C.B[0, 0]), 5)
    ((2, 2), 0.001, 0.09383)
    """
    check_choice("kind", kind, ("zphi", "cartesian"))
    c = avis_controller_coefficients()
    a = -c["den"][1]
    gains = []
    for num in (c["translation_num"], c["rotation_num"]):
        b0, b1 = num
        gains.append((math.sqrt(b1 + a * b0), b0))
    channels = [gains[0]] * 3 + [gains[1]] * 3 if kind == "cartesian" else gains
    bc = np.array([g[0] for g in channels])
    d = np.array([g[1] for g in channels])
    n = len(channels)
    return StateSpace(a * np.eye(n), np.diag(bc), np.diag(bc), np.diag(d), dt=TS)
