"""The AVIS model: rigid payload on four isolators, motors, geophones, flexible modes.

[O14] (Oomen et al. 2014), Sec. II-A ([O14 (1)-(3)], [O14] Figs. 1-4); the modelling
choices are listed in :func:`avis`'s notes.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp

from ..._checks import check_choice
from ..._errors import SampleTimeError
from ..._system._delay import add_input_delay
from ..._system._statespace import StateSpace, c2d, check_dt
from ._figures import GEOPHONES, MODULE_SIGNS, MOTORS, TS, ZPHI
from ._params import AVISParams, check_params


def _skew(r):
    """``skew(r) w = r x w``."""
    z = jnp.zeros((), r.dtype)
    return jnp.array([[z, -r[2], r[1]], [r[2], z, -r[0]], [-r[1], r[0], z]])


def module_positions(p: AVISParams):
    """``(4, 3)`` positions of the isolator modules relative to the centre of mass, m."""
    px, py, pz = p.module_offsets[0], p.module_offsets[1], p.module_offsets[2]
    s = jnp.asarray(MODULE_SIGNS, p.module_offsets.dtype)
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


def avis_mechanics(p: AVISParams) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Mass, damping and stiffness matrices ``(6, 6)`` of the rigid payload on the isolators.

    ``K = sum_i J_i^T diag(k_i) J_i`` and ``D = sum_i J_i^T diag(c_i) J_i`` with the point
    velocity Jacobian ``J_i = [I, -skew(r_i)]`` of module ``i`` (``v_i = v + w x r_i``,
    small rotations), ``M = blockdiag(m I, J)``. Generalized coordinates ``(x, y, z,
    theta_x, theta_y, theta_z)`` of the centre of mass.

    Parameters
    ----------
    p : AVISParams
        The figures of the set-up (:func:`avis_params`).

    Returns
    -------
    M : jax.Array, shape (6, 6)
        Mass matrix, ``blockdiag(m I, J)``: kg and kg m^2.
    D : jax.Array, shape (6, 6)
        Damping matrix of the isolators, N s/m (and the rotational equivalents).
    K : jax.Array, shape (6, 6)
        Stiffness matrix of the isolators, N/m (and the rotational equivalents).

    See Also
    --------
    AVISParams : the figures it is assembled from.
    avis : the full model built on these matrices.
    avis_controller : the controller that damps the suspension modes they give.

    Examples
    --------
    >>> from jaxhinf import plants
    >>> M, D, K = plants.avis_mechanics(plants.AVISParams.default())
    >>> round(float(K[2, 2]))  # sum of the vertical stiffnesses, N/m
    131646
    """
    return _mechanics(check_params(p))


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
    return _point_map(p, MOTORS, None).T


def sensor_geometry(p: AVISParams):
    """``(6, 6)`` velocity along each geophone's axis per generalized velocity.

    Our reading of ``K_sens`` (its inverse): geophones 1, 5 measure along y and 3 along x at
    height ``-sensor_height`` on modules 1, 2, 3 (1, 3 at modules 1, 2; 5 at module 3),
    geophones 2, 4, 6 measure along z on modules 1, 2, 3; ``K_sens S ~ I``.
    """
    return _point_map(p, GEOPHONES, p.sensor_height)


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
    """Physical model of the AVIS of [O14] Sec. II-A, sampled at ``Ts = 1 ms``.

    A rigid payload (six degrees of freedom: x, y, z and the rotations about x (phi), y, z
    of the centre of mass; mass and inertias) on four isolator modules (springs and dampers
    per direction at the module positions, :func:`avis_mechanics`), pushed by eight Lorentz
    motors through first-order amplifiers, plus flexible payload modes, measured by six
    geophones (second-order inertial velocity sensors followed by the filter ``F``). Every
    matrix is assembled in ``jax.numpy`` from ``params``, so any scalar of the model is
    differentiable with respect to every physical parameter (also through the ZOH ``c2d``).
    The set-up is the one of [O14] Figs. 1-3 [1]_; its figures come from ``avis_setup.json``.

    Parameters
    ----------
    params : AVISParams or None, optional
        The set-up's figures; ``None`` (the default) takes :meth:`AVISParams.default`.
    dt : float or None, optional
        Sample time of the zero-order-hold discretization (:func:`jaxhinf.c2d`), s; ``None``
        returns the continuous-time model. Default 1e-3 (``Ts = 1 ms``).
    output : {"full", "cartesian", "zphi"}, optional
        Which system (default ``"cartesian"``):

        - ``"full"``: 6x8, motor voltages ``a`` -> geophone signals ``s`` (velocities along
          the geophone axes in m/s, signed by ``sensor_polarity``);
        - ``"cartesian"``: 6x6 decoupled plant ``P_o: u -> y`` of [O14 (1)-(2)],
          ``y = gain K_sens diag(pol_s) s`` and ``a = diag(pol_a) K_act u``; inputs and
          outputs in the order x, y, z, rx (phi), ry, rz;
        - ``"zphi"``: the paper's 2x2 block (inputs ``u_z``, ``u_phi``; outputs ``y_z``,
          ``y_phi``) of the Cartesian plant.
    delay : bool or None, optional
        Add one sample of computation delay (``z^{-1}`` at the inputs, as states after
        ``c2d``). ``None`` (default) means yes for a discrete model, no for ``dt=None`` (a
        continuous model has no finite-state sample delay; ``delay=True`` raises there).
    amplifier : bool, optional
        Include the amplifiers' first-order lag (``params.amplifier_bandwidth_hz``). Default
        True.
    sensor_dynamics : bool, optional
        Include the geophones and ``F``; ``False`` measures the velocities ideally (useful to
        check the mechanics against hand computations). Default True.

    Returns
    -------
    P : StateSpace
        Continuous (``dt=None``) or discrete; ``12 + 2 n_modes + 8 + 24`` states (rigid
        body, modes, amplifiers, geophones and filters) plus the delay states (8, 6 or 2).

    See Also
    --------
    avis_params : the figures, with fields changed.
    AVISParams : what each figure means and where it comes from.
    avis_mechanics : the mass, damping and stiffness matrices alone.
    avis_controller : ``C^exp`` of the set-up, for the loop of [O14 (3)].
    jaxhinf.robust.avis_setup : the uncertainty-modelling study on this model.

    Notes
    -----
    Modelling choices (all read, none measured; see :class:`AVISParams` for the figures):

    1. small rotations, ``v_r = v + w x r``; stiffness and damping
       ``K = sum_i J_i^T diag(k_i) J_i`` with ``J_i = [I, -skew(r_i)]``;
    2. motor geometry reconstructed from ``K_act`` (its pseudo-inverse reproduces the module
       offsets ``px, py, pz`` exactly), so the commanded generalized force is
       ``T diag(tau) K_act u ~ tau u`` (``T K_act = I`` up to the four printed digits):
       the Cartesian plant is nearly diagonal at low frequency, as the decoupling ``T_u`` of
       [O14 (1)] intends;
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
    z and phi responses peak at 3.17 and 4.0 Hz (3.2 Hz in [O14] Fig. 4, 4 Hz in
    [O14] Fig. 9), roll off at about -20 dB/decade and show the flexible resonance at 135 Hz.

    Batching: call it under ``jax.vmap`` over a batched :class:`AVISParams` (shapes are
    checked per set; value checks are skipped for traced parameters), e.g.
    ``jax.vmap(lambda m: avis(avis_params()._replace(mass=m)))(masses)`` gives a
    ``StateSpace`` with batch shape ``masses.shape``.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. Sec. II-A, (1)-(3), Figs. 1-4 and 9.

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

    The singular values of the 2x2 (z, phi) model over frequency: the suspension modes between
    1.5 and 4.8 Hz, the roll-off above them and the flexible modes at 135 and 296 Hz (the
    first run compiles the model's assembly, a few seconds):

    .. plot::

       P = jh.plants.avis(output="zphi")
       f = np.logspace(-1, np.log10(499), 600)  # Hz, up to the Nyquist frequency 500 Hz
       sv = np.linalg.svd(np.asarray(jh.freqresp(P, f, unit="Hz")), compute_uv=False)
       plt.loglog(f, sv[:, 0], label="sigma_1")
       plt.loglog(f, sv[:, 1], label="sigma_2")
       plt.xlabel("frequency [Hz]")
       plt.ylabel("singular values of P_o (z, phi)")
       plt.legend()
    """
    check_choice("output", output, OUTPUTS)
    dt = check_dt(dt)
    if delay is None:
        delay = dt is not None
    if delay and dt is None:
        raise SampleTimeError("delay=True needs a discrete model (dt > 0); got dt=None")
    p = check_params(AVISParams.default() if params is None else params)
    G = StateSpace.tree_unflatten(None, _model(p, output, bool(amplifier), bool(sensor_dynamics)))
    if dt is None:
        return G
    G = c2d(G, dt)  # its kernel is compiled once per shape and shared with other callers
    return add_input_delay(G) if delay else G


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
