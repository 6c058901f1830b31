"""Twin-rotor aerodynamic system, vertical (pitch) motion: the nonlinear model [R (34)-(35)].

Radac, Precup, Petriu, Preitl ([R]), *Iterative data-driven controller tuning with actuator
constraints and reduced sensitivity*, Sec. V, eq. (34)–(35). The paper gives the mechanics but
not the static maps ``u -> omega -> F`` nor the rotor's friction torque; they are taken from
the public literature on the Inteco TRAS (the paper's [61]) and documented in
:class:`TRMSParams`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from .._checks import check_positive_int
from .._errors import InputError, InputTypeError

_RPM = 2 * math.pi / 60  # rad/s per rpm

# Linearization of the Inteco TRAS main rotor at the operating point u = 0.3 published with the
# TRAS case study of Gu, Petkov & Konstantinov, "Robust Control Design with MATLAB", 2nd ed.,
# Springer 2013 (file mod_tras.m of the book's software): k_H_v = 4874.57 rpm per unit
# control (d omega / d u), k_F_v = 3.0772e-4 N/rpm (d F / d omega) and the rotor model
# (1/6100) d omega/dt = u - omega / k_H_v, i.e. a time constant of 4874.57 / 6100 s.
_GU_K_H = 4874.573566076675 * _RPM
_GU_K_F = 3.077225697928733e-4 / _RPM
_GU_TAU = 4874.573566076675 / 6100.0
_GU_U = 0.3


class TRMSParams(NamedTuple):
    """Figures of the twin-rotor vertical model [R (34)]: mechanics [R (35)], rotor maps, sampling.

    Attributes
    ----------
    J_v : float
        Moment of inertia of the beam, kg m^2. [R (35)]: 0.02421.
    I_v : float
        Moment of inertia of the main rotor, kg m^2. [R (35)]: 4.5e-5.
    k_v : float
        Viscous friction of the beam, N m s. [R (35)]: 0.0127 (Gu et al. 2013 give the same
        0.0127095 for the TRAS).
    B_minus_A : float
        B - A of the return torque ``M_v1``, kg m. [R (35)]: 0.05 (Gu et al.: 0.05006).
    C : float
        C of the return torque, kg m. [R (35)]: 0.0936 (Gu et al.: 0.09360).
    l_m : float
        Arm of the main-rotor thrust, m. [R (35)]: 0.2 (Gu et al.: 0.202).
    gravity : float
        Factor in front of ``(A - B) cos(alpha) - C sin(alpha)``. [R (34)] prints ``g``; we
        use 1.0, our reading: Gu et al. linearize the same TRAS with the same figures
        ``B - A``, ``C`` as a moment in N m without ``g`` (their ``R_v = 0.05006 sin(alpha)
        - 0.09360 cos(alpha)``), and with their thrust slope the rotor balances that moment
        near ``alpha = 0`` at ``u = 0.3``; with ``g`` the beam would need about 2.5 N of
        thrust, far above that rotor's range. ``gravity=9.81`` gives the literal [R (34)].
    k_u : float
        Active torque per unit control, ``M(U) = k_u U``, N m. Derived (see Notes) from Gu et
        al.'s ``k_H_v`` and time constant with [R (35)]'s ``I_v``: 0.028746, times
        ``gain_scale`` of :func:`trms_vertical` (default 0.5: 0.014373).
    c1 : float
        Viscous part of the rotor's reactive friction torque
        ``M_r(omega) = c1 omega + c2 omega |omega|``, N m s. Derived: 3.379e-5.
    c2 : float
        Propeller-drag part of ``M_r``, N m s^2. Derived: 5.883e-8. The drag share of ``M_r``
        at ``u = 0.3`` (25 %) is our reading, not a published figure.
    k_F : float
        Thrust coefficient, ``F_v(omega) = k_F omega |omega|`` (momentum theory), N s^2.
        Derived from Gu et al.'s ``k_F_v`` at the operating point: 7.675e-6.
    u_min, u_max : float
        Actuator range of the normalized PWM control (Inteco: -1 .. 1).
    Ts : float
        Sample time of the measured output, s. [R] Sec. V: 0.1.
    n_substeps : int
        Classical Runge–Kutta steps per sample (zero-order-hold input).

    See Also
    --------
    trms_vertical : the plant with these figures, the rotor maps derived.
    TRMSVertical : the plant that carries them.
    jaxhinf.tuning.idda : the data-driven tuning run on that plant.

    Examples
    --------
    >>> from jaxhinf import plants
    >>> p = plants.trms_vertical().params
    >>> p.J_v, p.l_m, p.gravity
    (0.02421, 0.2, 1.0)
    """

    J_v: float = 0.02421
    I_v: float = 4.5e-5
    k_v: float = 0.0127
    B_minus_A: float = 0.05
    C: float = 0.0936
    l_m: float = 0.2
    gravity: float = 1.0
    k_u: float = float("nan")
    c1: float = float("nan")
    c2: float = float("nan")
    k_F: float = float("nan")
    u_min: float = -1.0
    u_max: float = 1.0
    Ts: float = 0.1
    n_substeps: int = 10


def _derived_rotor(I_v: float, drag_share: float = 0.25) -> dict:
    """Rotor maps matching Gu et al.'s linearization at ``u = 0.3`` (see TRMSParams, Notes)."""
    damping = I_v / _GU_TAU  # d M_r / d omega at the operating point
    k_u = _GU_K_H * damping  # d omega / d u = k_u / (d M_r / d omega)
    omega_op = _GU_U * _GU_K_H * (1 + drag_share)
    torque = _GU_U * k_u
    return {
        "k_u": k_u,
        "c1": (1 - drag_share) * torque / omega_op,
        "c2": drag_share * torque / omega_op**2,
        "k_F": _GU_K_F / (2 * omega_op),
    }


class TRMSVertical(NamedTuple):
    """The twin-rotor vertical plant: state ``x = (alpha_v, Omega_v, omega_v)``, output ``alpha_v``.

    A hashable NamedTuple of floats (usable as a static argument of ``jax.jit``) with pure,
    differentiable methods. It satisfies the plant protocol of :mod:`jaxhinf.tuning`
    (``x0``, ``u0``, ``Ts``, ``step``, ``output``): the case study of [R] Sec. V, model
    [R (34)-(35)].

    Attributes
    ----------
    params : TRMSParams
        The model's figures.
    alpha0 : float
        Pitch angle (rad) of the trim the experiments start from.

    See Also
    --------
    trms_vertical : builds it, with the rotor maps derived.
    TRMSParams : the figures.
    jaxhinf.tuning.idda : the data-driven controller tuning of [R] on this plant.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf import plants
    >>> plant = plants.trms_vertical()
    >>> isinstance(plant, plants.TRMSVertical), plant.Ts
    (True, 0.1)
    >>> x, u = plant.trim(0.1)                          # the input that holds alpha_v = 0.1 rad
    >>> bool(jnp.allclose(plant.simulate(jnp.full(20, u), x0=x), 0.1))
    True
    """

    params: TRMSParams
    alpha0: float = 0.0

    @property
    def Ts(self) -> float:
        """Sample time of the output (s)."""
        return self.params.Ts

    def return_torque(self, alpha: ArrayLike) -> jax.Array:
        """``M_v1 = g((A - B) cos(alpha) - C sin(alpha))`` of [R (34)], N m."""
        p = self.params
        return p.gravity * (-p.B_minus_A * jnp.cos(alpha) - p.C * jnp.sin(alpha))

    def thrust(self, omega: ArrayLike) -> jax.Array:
        """Static map ``omega -> F_v(omega) = k_F omega |omega|`` (N)."""
        return self.params.k_F * omega * jnp.abs(omega)

    def friction(self, omega: ArrayLike) -> jax.Array:
        """Reactive friction torque ``M_r(omega) = c1 omega + c2 omega |omega|`` (N m)."""
        p = self.params
        return p.c1 * omega + p.c2 * omega * jnp.abs(omega)

    def dynamics(self, x: ArrayLike, u: ArrayLike) -> jax.Array:
        """Right-hand side of [R (34)]: ``d/dt (alpha_v, Omega_v, omega_v)`` for a control ``u``."""
        p = self.params
        alpha, Omega, omega = x[0], x[1], x[2]
        u = jnp.clip(u, p.u_min, p.u_max)
        dOmega = (p.l_m * self.thrust(omega) - p.k_v * Omega + self.return_torque(alpha)) / p.J_v
        domega = (p.k_u * u - self.friction(omega)) / p.I_v
        return jnp.stack([Omega, dOmega, domega])

    def step(self, x: ArrayLike, u: ArrayLike) -> jax.Array:
        """State after one sample ``Ts`` with ``u`` held (RK4 substeps in a ``lax.scan``)."""
        h = self.params.Ts / self.params.n_substeps

        def rk4(x, _):
            k1 = self.dynamics(x, u)
            k2 = self.dynamics(x + 0.5 * h * k1, u)
            k3 = self.dynamics(x + 0.5 * h * k2, u)
            k4 = self.dynamics(x + h * k3, u)
            return x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4), None

        return jax.lax.scan(rk4, x, None, length=self.params.n_substeps)[0]

    def output(self, x: jax.Array) -> jax.Array:
        """Measured output ``y = alpha_v`` (rad), before the noise."""
        return x[0]

    def trim(self, alpha: ArrayLike) -> tuple[jax.Array, jax.Array]:
        """Equilibrium ``(x, u)`` holding the beam at ``alpha`` (rad)."""
        p = self.params
        force = -self.return_torque(alpha) / p.l_m
        omega = jnp.sqrt(force / p.k_F)
        u = self.friction(omega) / p.k_u
        return jnp.stack([jnp.asarray(alpha, float), 0.0 * omega, omega]), u

    @property
    def x0(self) -> jax.Array:
        """Initial state of every experiment: the trim at ``alpha0``."""
        return self.trim(self.alpha0)[0]

    @property
    def u0(self) -> jax.Array:
        """Control that holds the initial trim (the PI integrator starts there)."""
        return self.trim(self.alpha0)[1]

    def simulate(
        self,
        u: ArrayLike,
        x0: ArrayLike | None = None,
        key: jax.Array | None = None,
        noise_std: float = 0.0,
    ) -> jax.Array:
        """Open-loop response ``y (N,)`` to ``u (N,)``; ``y[k]`` is measured before ``u[k]`` acts.

        Output noise ``v ~ N(0, noise_std^2)`` is drawn from ``key`` (none if ``key is None``).
        """
        x0 = self.x0 if x0 is None else jnp.asarray(x0, float)

        def body(x, uk):
            return self.step(x, uk), self.output(x)

        y = jax.lax.scan(body, x0, jnp.asarray(u, float))[1]
        if key is not None:
            y = y + noise_std * jax.random.normal(key, y.shape, y.dtype)
        return y


def trms_vertical(
    params: TRMSParams | None = None,
    *,
    alpha0: float = 0.0,
    drag_share: float = 0.25,
    gain_scale: float = 0.5,
    n_substeps: int = 10,
) -> TRMSVertical:
    """The twin-rotor aerodynamic system in vertical motion, model [R (34)] with figures [R (35)].

    ``J_v dOmega_v/dt = l_m F_v(omega_v) - k_v Omega_v + g((A - B) cos alpha_v - C sin alpha_v)``,
    ``d alpha_v/dt = Omega_v``, ``I_v d omega_v/dt = M(U) - M_r(omega_v)``, sampled with
    zero-order hold at ``Ts = 0.1`` s (RK4 substeps in between). Control ``u = U_v`` in
    [-1, 1] (clipped), output ``y = alpha_v`` in rad: the plant of the case study of [R]
    Sec. V [1]_, with the rotor's static maps, which [R] leaves out, from [2]_.

    Parameters
    ----------
    params : TRMSParams or None, optional
        The figures. ``None`` (the default) takes [R (35)] for the mechanics and derives the
        rotor maps from Gu et al. (2013) as described in the Notes; fields left ``nan`` are
        derived the same way.
    alpha0 : float, optional
        Pitch (rad) of the trim every experiment starts from. Default 0.
    drag_share : float, optional
        Share of propeller drag in the rotor's friction torque at ``u = 0.3`` used when
        deriving ``c1``, ``c2`` (our reading; 0 makes ``u -> omega`` linear). Default 0.25.
    gain_scale : float, optional
        Factor on the derived active torque ``k_u``, i.e. the speed map becomes
        ``omega(u) = omega_Gu(gain_scale * u)`` (Gu et al.'s linearization then holds at
        ``u = 0.3 / gain_scale``). Default 0.5: our calibration to [R] Sec. V (see the
        Notes); 1.0 is Gu et al.'s map unchanged.
    n_substeps : int, optional
        RK4 steps per sample period (replaces ``params.n_substeps``). Default 10.

    Returns
    -------
    plant : TRMSVertical
        A hashable plant with pure methods ``step``, ``output``, ``trim``, ``simulate``; the
        ``nan`` fields of ``params`` filled with the derived rotor figures.

    See Also
    --------
    TRMSVertical : the plant returned.
    TRMSParams : the figures and their sources.
    jaxhinf.tuning.idda : tunes a PI controller on this plant, as [R] does.
    jaxhinf.tuning.run_closed_loop : one closed-loop experiment on it.

    Notes
    -----
    Sources of the figures. Mechanics: [R (35)] (which cites the Inteco TRAS manual, its
    [61]); ``k_v``, ``B - A``, ``C``, ``l_m`` agree with Gu, Petkov & Konstantinov,
    *Robust Control Design with MATLAB*, 2nd ed., Springer 2013, TRAS case study. Rotor:
    that case study linearizes the measured Inteco characteristics at ``u = 0.3``:
    ``d omega/d u = 4874.57`` rpm, ``dF/d omega = 3.0772e-4`` N/rpm, time constant
    ``4874.57/6100 = 0.80`` s. We keep those three figures exactly at ``u = 0.3`` with the
    structural forms (our reading): ``M(U) = k_u U`` (torque proportional to the PWM duty),
    ``M_r = c1 omega + c2 omega |omega|`` (bearing friction and propeller drag, 25 % drag at
    the operating point), ``F_v = k_F omega |omega|`` (momentum theory). Then
    ``k_u = I_v / 0.80 * 4874.57 rpm``, ``omega(0.3) = 0.3 * 4874.57 * 1.25`` rpm, and
    ``k_F = (dF/d omega) / (2 omega(0.3))``. With ``gain_scale=1`` the beam trims at
    0.068 rad for ``u = 0.3`` (Gu et al. linearize at ``alpha = -0.1``); the pendulum mode is
    at about 1.9 rad/s with damping ratio 0.14 (0.31 Hz, without ``g``, see ``gravity``).

    Calibration (our reading, not a published figure): with Gu et al.'s map as it is
    (``gain_scale=1``) the static loop gain ``d alpha / d u`` is about 3.3 rad per unit
    control, and the paper's J1 result ``rho = [0.0254, 0.0147]`` ([R] Table 1) destabilizes the
    loop (J1 ~ 1e4). The paper's rig evidently has a lower gain from its control to the
    thrust; ``gain_scale=0.5`` halves it (trim ``u = 0.56`` at ``alpha = 0``). Then
    ``rho0 = [0.012, 0.001]`` is a stable, sluggish start (J1 = 2.1e-4), the paper's J1
    controller is stable and near the J1 minimum (J1 = 1.00e-4 vs 9.08e-5), and the
    sensitivity criterion [R (38)] of the paper's J1 / J2 controllers is 1.6e-8 / 8.3e-9
    (paper: 5.88e-8 / 3.5e-8). The paper's Delta u bound 0.02 on ``(u(k) - u(k-1)) / Ts``
    [R (32)] then bounds ``rho1`` and ``rho1 + rho2`` near 0.02 (the step of 0.1 rad), which is
    where its constrained results ``[0.0189, 0.0011]`` and ``[0.0187, 0.0017]`` lie.

    References
    ----------
    .. [1] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity." (32), (34)-(35),
       (38), Sec. V, Table 1.
    .. [2] D.-W. Gu, P. H. Petkov and M. M. Konstantinov, "Robust Control Design with
       MATLAB," 2nd ed., Springer, 2013 (the TRAS case study, file ``mod_tras.m``).

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf import plants
    >>> plant = plants.trms_vertical()
    >>> x, u = plant.trim(0.1)
    >>> round(float(u), 4)
    0.6188
    >>> y = plant.simulate(jnp.full(50, u), x0=x)
    >>> bool(jnp.allclose(y, 0.1))
    True
    """
    n_substeps = check_positive_int("n_substeps", n_substeps)
    if not (isinstance(drag_share, int | float) and 0 <= drag_share < 1):
        raise InputError(f"drag_share must be a float in [0, 1), got {drag_share!r}")
    if not (isinstance(gain_scale, int | float) and math.isfinite(gain_scale) and gain_scale > 0):
        raise InputError(f"gain_scale must be a positive finite float, got {gain_scale!r}")
    if params is None:
        params = TRMSParams()
    if not isinstance(params, TRMSParams):
        raise InputTypeError(f"params must be a TRMSParams, got {type(params).__name__}")
    derived = _derived_rotor(params.I_v, drag_share)
    derived["k_u"] *= gain_scale
    fill = {k: v for k, v in derived.items() if math.isnan(getattr(params, k))}
    params = params._replace(n_substeps=n_substeps, **fill)
    for name in ("J_v", "I_v", "l_m", "k_u", "k_F", "Ts"):
        value = getattr(params, name)
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"params.{name} must be a positive finite float, got {value!r}")
    if not params.u_min < params.u_max:
        raise InputError(
            f"params.u_min must be below params.u_max, got {params.u_min} >= {params.u_max}"
        )
    return TRMSVertical(params=params, alpha0=float(alpha0))
