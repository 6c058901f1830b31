"""The AVIS model (Oomen et al. 2014, Sec. II-A) and C_exp against hand computations and
independent numpy / scipy / python-control references."""

from __future__ import annotations

import json
import math
from pathlib import Path

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

import jaxhinf as jh
from jaxhinf import plants
from jaxhinf.plants import _avis

JSON = Path(__file__).resolve().parents[2] / "shared" / "data" / "avis_setup.json"
TS = 1e-3


@pytest.fixture(scope="module")
def params():
    return plants.AVISParams.default()


def _decoupled(k=(5000.0, 6000.0, 30000.0), c=(20.0, 30.0, 150.0)):
    """Equal modules and pz = 0: the six rigid-body DOF decouple (hand-computable).

    The default's two flexible modes stay (unexcited) so that every model in this file has
    the same shapes and the compiled assembly is reused.
    """
    p = plants.AVISParams.default()
    off = p.module_offsets.at[2].set(0.0)
    return p._replace(
        module_offsets=off,
        stiffness=jnp.tile(jnp.asarray(k), (4, 1)),
        damping=jnp.tile(jnp.asarray(c), (4, 1)),
        mode_shapes=jnp.zeros_like(p.mode_shapes),  # modes neither excited nor seen
    )


def _np_mechanics(p):
    """M, D, K assembled independently: point velocities by np.cross per unit DOF."""
    px, py, pz = np.asarray(p.module_offsets)
    signs = [(1, 1), (1, -1), (-1, -1), (-1, 1)]
    K = np.zeros((6, 6))
    D = np.zeros((6, 6))
    for i, (sx, sy) in enumerate(signs):
        r = np.array([sx * px, sy * py, -pz])
        Ji = np.zeros((3, 6))
        for j in range(6):
            e = np.eye(6)[j]
            Ji[:, j] = e[:3] + np.cross(e[3:], r)  # v + w x r
        K += Ji.T @ np.diag(np.asarray(p.stiffness)[i]) @ Ji
        D += Ji.T @ np.diag(np.asarray(p.damping)[i]) @ Ji
    M = np.diag([float(p.mass)] * 3 + list(np.asarray(p.inertia)))
    return M, D, K


# ------------------------------------------------------------------------- figures, geometry


def test_the_package_data_is_the_set_ups_json_file(params):
    """The installed figures are a file of the package (no copy in code); where the project's
    shared/ is present, that file is shared/data/avis_setup.json byte for byte."""
    from importlib import resources

    packaged = resources.files("jaxhinf.plants._avis").joinpath("avis_setup.json").read_bytes()
    if JSON.exists():
        assert packaged == JSON.read_bytes()
    d = json.loads(packaged)
    assert d["rigid_body"]["mass_kg"] == float(params.mass) == 289.28
    assert d["sample_time_s"] == _avis.TS == TS


@pytest.mark.skipif(not JSON.exists(), reason="shared/data/avis_setup.json not present")
def test_embedded_figures_equal_the_json_file(params):
    from_file = plants.AVISParams.from_json(JSON)
    for name, a, b in zip(plants.AVISParams._fields, params, from_file):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)
    d = json.loads(JSON.read_text())["experimental_controller"]
    c = plants.avis_controller_coefficients()
    assert list(c["translation_num"]) == d["translation_tf_z"]["num"]
    assert list(c["rotation_num"]) == d["rotation_tf_z"]["num"]
    assert list(c["den"]) == d["translation_tf_z"]["den"] == d["rotation_tf_z"]["den"]


def test_motor_and_geophone_geometry_reproduce_K_act_and_K_sens(params):
    T = np.asarray(_avis.actuator_geometry(params))
    S = np.asarray(_avis.sensor_geometry(params))
    err = np.abs(np.linalg.pinv(T) - np.asarray(params.K_act))
    # four printed digits (5e-5), except entry (4, 3) printed 0.255 where geometry says 0.25
    assert err[3, 2] == pytest.approx(0.005, abs=1e-9)
    err[3, 2] = 0.0
    assert err.max() < 5e-5
    assert np.abs(np.linalg.inv(S) - np.asarray(params.K_sens)).max() < 5e-5
    # hence the Cartesian input map T K_act is the identity up to that entry
    np.testing.assert_allclose(T @ np.asarray(params.K_act), np.eye(6), atol=6e-3)


def test_mechanics_equal_an_independent_assembly(params):
    M, D, K = (np.asarray(X) for X in plants.avis_mechanics(params))
    M0, D0, K0 = _np_mechanics(params)
    np.testing.assert_allclose(M, M0, rtol=1e-14)
    np.testing.assert_allclose(K, K0, rtol=1e-13, atol=1e-9)
    np.testing.assert_allclose(D, D0, rtol=1e-13, atol=1e-12)
    assert K[2, 2] == pytest.approx(131646.0)  # sum of the vertical stiffnesses


# ------------------------------------------------------------------------- poles, static gains


def test_decoupled_poles_equal_hand_computation():
    p = _decoupled()
    kx, ky, kz = 5000.0, 6000.0, 30000.0
    cx, cy, cz = 20.0, 30.0, 150.0
    px, py, _ = np.asarray(p.module_offsets)
    m, (Jx, Jy, Jz) = float(p.mass), np.asarray(p.inertia)
    dofs = [  # (inertia, stiffness, damping) per DOF, by hand
        (m, 4 * kx, 4 * cx),
        (m, 4 * ky, 4 * cy),
        (m, 4 * kz, 4 * cz),
        (Jx, 4 * kz * py**2, 4 * cz * py**2),
        (Jy, 4 * kz * px**2, 4 * cz * px**2),
        (Jz, 4 * (kx * py**2 + ky * px**2), 4 * (cx * py**2 + cy * px**2)),
    ]
    hand = [np.roots([a, c, k]) for a, k, c in dofs]
    for f, z in zip(np.asarray(p.mode_frequency_hz), np.asarray(p.mode_damping)):
        w = 2 * np.pi * f
        hand.append(np.roots([1.0, 2 * z * w, w**2]))
    hand.append(np.full(8, -2 * np.pi * 1000.0))  # the amplifiers
    hand = np.concatenate(hand)
    G = plants.avis(p, dt=None, output="full", sensor_dynamics=False)
    ours = np.linalg.eigvals(np.asarray(G.A))
    key = lambda z: (round(z.imag, 6), round(z.real, 6))  # noqa: E731
    np.testing.assert_allclose(sorted(ours, key=key), sorted(hand, key=key), rtol=1e-10)
    # the vertical mode of the JSON note: sqrt(sum k_z / m) / 2 pi
    fz = math.sqrt(4 * kz / m) / (2 * math.pi)
    assert np.min(np.abs(np.abs(ours) / (2 * np.pi) - fz)) < 1e-9


def test_default_suspension_modes(params):
    # JSON note: sum of vertical stiffness over mass gives 3.4 Hz
    fz = math.sqrt(131646.0 / 289.28) / (2 * math.pi)
    assert fz == pytest.approx(3.395, abs=1e-3)
    M, _, K = _np_mechanics(params)
    hand = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real)) / (2 * np.pi)
    G = plants.avis(params, dt=None, output="full", sensor_dynamics=False)
    w = np.linalg.eigvals(np.asarray(G.A))
    w = w[w.imag > 0]
    f_mech = np.sort(np.abs(w))[:6] / (2 * np.pi)
    # undamped vs damped |s|: the same up to the light damping (|s| = wn for a 1-DOF mode)
    np.testing.assert_allclose(f_mech, hand, rtol=2e-3)
    # coupled default: a z-dominated mode at 3.17 Hz, phi near 4 Hz (paper: 3.2 and 4 Hz)
    assert np.any((f_mech > 3.0) & (f_mech < 3.5))
    assert np.any((f_mech > 3.8) & (f_mech < 4.2))


def test_static_compliance_by_hand():
    p = _decoupled()
    kz = 30000.0
    G = plants.avis(p, dt=None, output="full", sensor_dynamics=False)
    A, B, C = (np.asarray(X) for X in (G.A, G.B, G.C))
    # velocity output: G(0) = 0 and dG/ds(0) = -C A^-2 B is the static compliance
    np.testing.assert_allclose(-C @ np.linalg.solve(A, B), 0.0, atol=1e-12)
    comp = -C @ np.linalg.solve(A, np.linalg.solve(A, B))
    tau, pa, ps = 2.0, np.asarray(p.actuator_polarity), np.asarray(p.sensor_polarity)
    # motor 2 (vertical, module 1) to geophone 2 (vertical, module 1): z + py rx - px ry
    # = f/(4 kz) (1 + 1 + 1) for the decoupled body
    assert comp[1, 1] == pytest.approx(tau * pa[1] * ps[1] * 3 / (4 * kz), rel=1e-10)
    # the default (coupled) body: sensor rows S K^-1 T, against the numpy assembly
    q = plants.AVISParams.default()
    G = plants.avis(q, dt=None, output="full", sensor_dynamics=False)
    A, B, C = (np.asarray(X) for X in (G.A, G.B, G.C))
    comp = -C @ np.linalg.solve(A, np.linalg.solve(A, B))
    _, _, K = _np_mechanics(q)
    S, T = np.asarray(_avis.sensor_geometry(q)), np.asarray(_avis.actuator_geometry(q))
    # rigid-body compliance K^-1 plus the flexible modes' static compliance Psi^T Om^-2 Psi
    Psi, Om = np.asarray(q.mode_shapes), 2 * np.pi * np.asarray(q.mode_frequency_hz)
    flex = Psi.T @ np.diag(Om**-2) @ Psi
    ref = np.diag(ps) @ S @ (np.linalg.inv(K) + flex) @ T @ np.diag(tau * pa)
    np.testing.assert_allclose(comp, ref, rtol=1e-9, atol=1e-16)
    # the Cartesian z channel: gain * tau * (K^-1)_zz up to T K_act ~ I (0.5 %)
    Ks, Ka = np.asarray(q.K_sens), np.asarray(q.K_act)
    comp_c = 32000 * Ks @ np.diag(ps) @ comp @ np.diag(pa) @ Ka
    zz = (np.linalg.inv(K) + flex)[2, 2]
    assert comp_c[2, 2] == pytest.approx(32000 * tau * zz, rel=6e-3)


def test_geophone_low_frequency_limit(params):
    # with the geophones, y ~ s^3: G(s) = -sum_k C A^-(k+1) B s^k, the s^3 coefficient is
    # compliance * (-F(0)) / wg^2 (the geophone is -s^2/wg^2 at low frequency, F(0) = 11.3/-2.2)
    G = plants.avis(params, dt=None, output="full")
    A, B, C = (np.asarray(X) for X in (G.A, G.B, G.C))
    X, coeffs = B, []
    for _ in range(4):
        X = np.linalg.solve(A, X)
        coeffs.append(-C @ X)
    scale = np.abs(coeffs[3]).max()
    for k in range(3):
        assert np.abs(coeffs[k]).max() < 1e-9 * scale
    wg = 2 * np.pi * float(params.geophone_frequency_hz)
    F0 = 11.3 / -2.2
    Gs = plants.avis(params, dt=None, output="full", sensor_dynamics=False)
    A, B, C = (np.asarray(X) for X in (Gs.A, Gs.B, Gs.C))
    comp = -C @ np.linalg.solve(A, np.linalg.solve(A, B))
    np.testing.assert_allclose(coeffs[3], comp * (-F0) / wg**2, rtol=1e-7, atol=1e-9 * scale)


def test_discrete_poles_are_exp_of_continuous(params):
    Gc = plants.avis(params, dt=None, output="zphi")
    Gd = plants.avis(params, output="zphi", delay=False)
    zc = np.exp(np.linalg.eigvals(np.asarray(Gc.A)) * TS)
    zd = np.linalg.eigvals(np.asarray(Gd.A))
    for z in zc:  # every exp(s Ts) is an eigenvalue of Ad
        assert np.min(np.abs(zd - z)) < 1e-9
    assert Gd.n_states == Gc.n_states
    Gdd = plants.avis(params, output="zphi")
    zdd = np.linalg.eigvals(np.asarray(Gdd.A))
    assert Gdd.n_states == Gc.n_states + 2 and np.sum(np.abs(zdd) < 1e-12) == 2


# ------------------------------------------------------------------------- references


def _reference_frf(p, f_hz):
    """Full 6x8 FRF by the frequency-domain formulas in numpy (no state space)."""
    M, D, K = _np_mechanics(p)
    S, T = np.asarray(_avis.sensor_geometry(p)), np.asarray(_avis.actuator_geometry(p))
    pa, ps, tau = (
        np.asarray(x) for x in (p.actuator_polarity, p.sensor_polarity, p.actuator_gains)
    )
    Psi = np.asarray(p.mode_shapes)
    Om = 2 * np.pi * np.asarray(p.mode_frequency_hz)
    zeta = np.asarray(p.mode_damping)
    wa = 2 * np.pi * float(p.amplifier_bandwidth_hz)
    wg, zg = 2 * np.pi * float(p.geophone_frequency_hz), float(p.geophone_damping)
    F = control.tf(list(np.asarray(p.sensor_filter_num)), list(np.asarray(p.sensor_filter_den)))
    out = []
    for f in f_hz:
        s = 2j * np.pi * f
        mob = s * np.linalg.inv(s**2 * M + s * D + K)
        mob = mob + (Psi.T * (s / (s**2 + 2 * zeta * Om * s + Om**2))) @ Psi
        geo = -(s**2) / (s**2 + 2 * zg * wg * s + wg**2) * complex(F(s))
        out.append(np.diag(ps * geo) @ S @ mob @ T @ np.diag(tau * pa * wa / (s + wa)))
    return np.array(out)


def test_continuous_frf_equals_numpy_reference(params):
    f = np.array([0.05, 0.7, 3.17, 4.0, 20.0, 135.0, 296.0, 450.0])
    G = plants.avis(params, dt=None, output="full")
    assert G.shape == (6, 8) and G.n_states == 12 + 4 + 8 + 24
    ours = np.asarray(jh.freqresp(G, f, unit="Hz"))
    ref = _reference_frf(params, f)
    np.testing.assert_allclose(ours, ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())
    # Cartesian: gain K_sens diag(pol_s) G diag(pol_a) K_act
    Gc = plants.avis(params, dt=None)
    Ks, Ka = np.asarray(params.K_sens), np.asarray(params.K_act)
    pa, ps = np.asarray(params.actuator_polarity), np.asarray(params.sensor_polarity)
    refc = 32000 * Ks @ np.diag(ps) @ ref @ np.diag(pa) @ Ka
    np.testing.assert_allclose(
        np.asarray(jh.freqresp(Gc, f, unit="Hz")), refc, rtol=1e-8, atol=1e-10 * abs(refc).max()
    )


def test_zoh_and_delay_equal_scipy(params):
    Gc = plants.avis(params, dt=None, output="zphi")
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete(
        tuple(np.asarray(X) for X in (Gc.A, Gc.B, Gc.C, Gc.D)), TS, method="zoh"
    )
    G = plants.avis(params, output="zphi", delay=False)
    np.testing.assert_allclose(np.asarray(G.A), Ad, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.asarray(G.B), Bd, rtol=1e-9, atol=1e-12 * np.abs(Bd).max())
    w = np.array([0.01, 0.3, 1.0, 2.5])
    Gdel = plants.avis(params, output="zphi")
    np.testing.assert_allclose(
        np.asarray(jh.freqresp(Gdel, w)),
        np.asarray(jh.freqresp(G, w)) * np.exp(-1j * w)[:, None, None],
        rtol=1e-10,
    )
    # the response of scipy's matrices by a dense solve (python-control's evaluation of this
    # 50-state model was seen to be only 3e-7 accurate, so it is not the reference here)
    z = np.exp(1j * w[1])
    ref = Cd @ np.linalg.solve(z * np.eye(len(Ad)) - Ad, Bd) + Dd
    np.testing.assert_allclose(np.asarray(jh.freqresp(G, w[1:2]))[0], ref, rtol=1e-10)


def test_zphi_is_the_block_of_the_cartesian_system(params):
    P6 = plants.avis(params)
    P2 = plants.avis(params, output="zphi")
    f = np.array([1.0, 3.17, 4.0, 135.0, 400.0])
    H6 = np.asarray(jh.freqresp(P6, f, unit="Hz"))
    np.testing.assert_allclose(
        np.asarray(jh.freqresp(P2, f, unit="Hz")), H6[:, 2:4, 2:4], rtol=1e-12, atol=0
    )
    assert P6.shape == (6, 6) and P6.n_states == P2.n_states + 4  # 6 vs 2 delay states


def test_responses_look_like_fig_4_and_9(params):
    """Qualitative features of Figs. 4/9: suspension peak, roll-off, flexible resonance."""
    P = plants.avis(params, output="zphi")
    f = np.logspace(-1, np.log10(480), 3000)
    H = np.abs(np.asarray(jh.freqresp(P, f, unit="Hz")))
    zz, pp = H[:, 0, 0], H[:, 1, 1]
    assert 3.0 < f[np.argmax(zz)] < 3.5 and 3.8 < f[np.argmax(pp)] < 4.2
    for g in (zz, pp):
        at = lambda x: g[np.argmin(np.abs(f - x))]  # noqa: E731, B023
        slope = 20 * np.log10(at(60.0) / at(10.0)) / np.log10(6.0)  # dB/decade
        assert -26 < slope < -16  # mass line (velocity per force)
        band = (f > 100) & (f < 200)
        fpk = f[band][np.argmax(g[band])]
        assert abs(fpk - 135.0) < 3.0
        assert g[band].max() > 5 * at(100.0)  # a pronounced, lightly damped resonance
        assert at(0.1) < 1e-2 * g.max()  # low-frequency roll-off (spring + geophone)
    s = np.linalg.eigvals(np.asarray(plants.avis(params, dt=None).A))
    flex = s[np.argmin(np.abs(np.abs(s) - 2 * np.pi * 135))]
    assert -flex.real / abs(flex) == pytest.approx(0.015, rel=1e-8)


def test_hinf_norm_of_zphi(params):
    P = plants.avis(params, output="zphi")
    res = jh.hinf_norm(P)
    f = np.logspace(-1, np.log10(499), 4000)
    grid = float(jnp.max(jh.sigma_max(P, f, unit="Hz")))
    assert grid <= res.gamma * (1 + 1e-9) and grid > 0.99 * res.gamma
    assert 3.8 < res.frequency / (2 * np.pi * TS) < 4.2  # the phi suspension peak


# ------------------------------------------------------------------------- gradients, vmap

_LEAVES = [
    ("mass", ()),
    ("inertia", (0,)),
    ("stiffness", (3, 2)),
    ("damping", (0, 2)),
    ("module_offsets", (1,)),
    ("mode_frequency_hz", (0,)),
    ("mode_shapes", (0, 2)),
    ("geophone_damping", ()),
    ("amplifier_bandwidth_hz", ()),
    ("sensor_filter_num", (1,)),
]


def _sigma_max_2x2(H):
    """Largest singular value of 2x2 matrices in closed form (jnp; cheaper than an SVD)."""
    fro = jnp.sum(jnp.abs(H) ** 2, axis=(-2, -1))
    det = jnp.abs(H[..., 0, 0] * H[..., 1, 1] - H[..., 0, 1] * H[..., 1, 0])
    return jnp.sqrt(0.5 * (fro + jnp.sqrt(fro**2 - 4 * det**2)))


def _scalars(p):
    """Three scalars of the model: |P_zz| at 20 Hz, a Markov parameter, grid H-inf norm."""
    P = plants.avis(p, output="zphi")
    H = jh.freqresp(P, jnp.concatenate([jnp.array([20.0]), jnp.linspace(3.0, 5.0, 401)]), "Hz")
    h = jh.markov(P, 10)[9, 1, 0]
    return jnp.stack([jnp.abs(H[0, 0, 0]), h, jnp.max(_sigma_max_2x2(H[1:]))])


def test_gradients_equal_finite_differences(params):
    # eager: the model's pieces are compiled functions, cached per shape (jitting the whole
    # scalar again would only add compile time); FD step 1e-4 relative: the truncation error
    # is ~1e-8, the rounding error of the 50-state model ~1e-11 / 1e-4
    f = _scalars
    jac = jax.jacrev(_scalars)(params)
    for name, idx in _LEAVES:
        x = getattr(params, name)
        h = 1e-4 * max(abs(float(x[idx])), 1e-3)
        hi = f(params._replace(**{name: x.at[idx].add(h)}))
        lo = f(params._replace(**{name: x.at[idx].add(-h)}))
        fd = np.asarray((hi - lo) / (2 * h))
        g = np.asarray(getattr(jac, name)[(slice(None),) + idx])
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7 * np.abs(g).max(), err_msg=name)


def test_vmap_over_parameter_sets_equals_a_loop(params):
    # the continuous model under vmap (c2d's kernel broadcasts over batch dimensions; its
    # batched expm is tested with the kernels and costs seconds to compile here)
    masses = jnp.array([250.0, 289.28])
    stiff = jnp.stack([params.stiffness, 1.1 * params.stiffness])

    def model(m, k):
        return plants.avis(params._replace(mass=m, stiffness=k), dt=None, output="zphi")

    sys = jax.vmap(model)(masses, stiff)
    assert sys.batch_shape == (2,) and sys.dt is None
    for i in range(2):
        one = model(masses[i], stiff[i])
        for X, Y in zip((sys.A, sys.B, sys.C, sys.D), (one.A, one.B, one.C, one.D)):
            np.testing.assert_allclose(np.asarray(X[i]), np.asarray(Y), rtol=1e-12, atol=1e-15)


# ------------------------------------------------------------------------- C_exp


def test_controller_exact_figures_and_the_note():
    C = plants.avis_controller("zphi")
    assert C.dt == TS and C.shape == (2, 2)
    z = np.exp(1j * np.array([0.01, 0.5, 2.0]))
    H = np.asarray(jh.freqresp(C, np.angle(z)))
    tr = (4.9821e-3 * z + 4.6787e-3) / (z - 0.8282)
    rot = (0.88595e-3 * z + 0.83201e-3) / (z - 0.8282)
    np.testing.assert_allclose(H[:, 0, 0], tr, rtol=1e-13)
    np.testing.assert_allclose(H[:, 1, 1], rot, rtol=1e-13)
    np.testing.assert_array_equal(H[:, 0, 1], 0)
    # the note's state-space figures to its printed digits (A = 0.8288 is the exception)
    np.testing.assert_allclose(np.diag(np.asarray(C.A)), 0.8282, rtol=0)
    assert round(float(C.B[0, 0]), 5) == 93.83e-3 and round(float(C.B[1, 1]), 5) == 39.57e-3
    assert round(float(C.D[0, 0]), 6) == 4.982e-3 and round(float(C.D[1, 1]), 6) == 0.886e-3
    np.testing.assert_array_equal(np.asarray(C.B), np.asarray(C.C))
    # with A = 0.8288 the product B C would not match b1 + a b0 to the printed digits
    assert round(math.sqrt(4.6787e-3 + 0.8288 * 4.9821e-3), 5) != 93.83e-3
    C6 = plants.avis_controller("cartesian")
    np.testing.assert_allclose(
        np.diag(np.asarray(C6.D)), [4.9821e-3] * 3 + [0.88595e-3] * 3, rtol=1e-15
    )
    ref = control.ss2tf(C.to_control())
    np.testing.assert_allclose(ref.num[0][0], [4.9821e-3, 4.6787e-3], rtol=1e-12)


def _closed_loop(P, C):
    """``P (I + C P)^-1`` (negative feedback ``u = -C y``, (3)) in numpy; ``P.D = 0``."""
    Ap, Bp, Cp = (np.asarray(X) for X in (P.A, P.B, P.C))
    Ac, Bc, Cc, Dc = (np.asarray(X) for X in (C.A, C.B, C.C, C.D))
    A = np.block([[Ap - Bp @ Dc @ Cp, -Bp @ Cc], [Bc @ Cp, Ac]])
    B = np.concatenate([Bp, np.zeros((len(Ac), Bp.shape[1]))])
    Cl = np.concatenate([Cp, np.zeros((Cp.shape[0], len(Ac)))], axis=1)
    return A, B, Cl


def test_controller_damps_the_suspension_like_fig_4(params):
    for kind in ("cartesian", "zphi"):
        A, B, C = _closed_loop(plants.avis(params, output=kind), plants.avis_controller(kind))
        assert np.abs(np.linalg.eigvals(A)).max() < 1  # C_exp stabilizes, also in 6x6
    P = plants.avis(params, output="zphi")
    f = np.linspace(2.5, 5.0, 126)
    z = np.exp(2j * np.pi * f * TS)
    Hc = np.array([C @ np.linalg.solve(zk * np.eye(len(A)) - A, B) for zk in z])
    Ho = np.abs(np.asarray(jh.freqresp(P, f, unit="Hz")))
    db = 20 * np.log10(Ho[:, 0, 0].max() / np.abs(Hc[:, 0, 0]).max())
    assert 8 < db < 20  # the paper: about 10 dB in z (Fig. 4)


# ------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("change", "error", "match"),
    [
        ({"mass": -1.0}, ValueError, "params.mass must be positive"),
        ({"mass": 0.0}, ValueError, "params.mass must be positive"),
        ({"mass": float("nan")}, jh.NonFiniteError, "params.mass must be finite"),
        ({"inertia": [26.9, 0.0, 59.9]}, ValueError, "params.inertia must be positive definite"),
        ({"inertia": [26.9, -41.0, 59.9]}, ValueError, "params.inertia must be positive"),
        ({"inertia": np.ones((3, 3))}, ValueError, r"params.inertia must be positive definite"),
        ({"inertia": [[1.0, 2.0, 0], [0, 1, 0], [0, 0, 1]]}, ValueError, "symmetric"),
        ({"inertia": [1.0, 2.0]}, jh.ShapeError, r"params.inertia must have shape \(3,\)"),
        ({"stiffness": -np.ones((4, 3))}, ValueError, "params.stiffness must be non-negative"),
        ({"damping": -np.ones((4, 3))}, ValueError, "params.damping must be non-negative"),
        ({"stiffness": np.ones((3, 3))}, jh.ShapeError, r"params.stiffness must have shape"),
        ({"K_act": np.ones((6, 8))}, jh.ShapeError, r"params.K_act must have shape \(8, 6\)"),
        ({"K_sens": np.ones((6, 6))}, ValueError, "full rank"),
        ({"module_offsets": [0.0, 0.375, 0.185]}, ValueError, "params.module_offsets"),
        ({"actuator_polarity": [0.5] * 8}, ValueError, "params.actuator_polarity"),
        ({"sensor_filter_den": [6.4, -16.6, 2.2]}, ValueError, "params.sensor_filter_den"),
        ({"sensor_filter_den": [0.0, 16.6, 2.2]}, ValueError, "params.sensor_filter_den"),
        ({"mode_shapes": np.zeros((3, 6))}, jh.ShapeError, "mode_shapes"),
        ({"mode_frequency_hz": [-135.0, 296.0]}, ValueError, "params.mode_frequency_hz"),
        ({"amplifier_bandwidth_hz": 0.0}, ValueError, "params.amplifier_bandwidth_hz"),
    ],
)
def test_bad_parameters_are_rejected(change, error, match):
    p = plants.AVISParams.default()._replace(**{k: jnp.asarray(v) for k, v in change.items()})
    with pytest.raises(error, match=match):
        plants.avis(p)


def test_bad_options_are_rejected():
    with pytest.raises(ValueError, match="output must be one of"):
        plants.avis(output="xy")
    with pytest.raises(jh.SampleTimeError, match="delay=True needs a discrete model"):
        plants.avis(dt=None, delay=True)
    with pytest.raises(ValueError, match="dt must be"):
        plants.avis(dt=-1.0, output="zphi")
    with pytest.raises(TypeError, match="params must be an AVISParams"):
        plants.avis({"mass": 1.0})
    with pytest.raises(ValueError, match="kind must be one of"):
        plants.avis_controller("xyz")


# ------------------------------------------------------------------------- the study's report


def _lifted_numpy(sys, N):
    """The ``(p N, q N)`` channel-major block-Toeplitz matrix from numpy Markov parameters."""
    A, B, C, D = (np.asarray(X) for X in (sys.A, sys.B, sys.C, sys.D))
    p, q = D.shape
    h, X = [D], B
    for _ in range(1, N):
        h.append(C @ X)
        X = A @ X
    h = np.array(h)
    lag = np.arange(N)[:, None] - np.arange(N)[None, :]
    T = np.where(lag[:, :, None, None] >= 0, h[np.clip(lag, 0, None)], 0.0)  # (N, N, p, q)
    return T.transpose(2, 0, 3, 1).reshape(p * N, q * N)


@pytest.mark.slow
def test_study_finite_time_norm_is_the_lifted_matrix_norm():
    """The finite-time norm beside the H-infinity norm in Fig. 13 and the report: the largest
    singular value of the lifted Delta_o, by a dense numpy SVD; the value the report checker
    expects at the quick N; below ||Delta_o||_inf, and closer to it for the longer record."""
    from check_avis_report import FINITE_TIME_NORM, GAMMA

    s = jh.robust.avis_setup()
    delta, gamma = s["delta"], float(s["truth"].gamma)
    assert gamma == pytest.approx(GAMMA, rel=1e-4)
    dense = np.linalg.svd(_lifted_numpy(delta, 256), compute_uv=False)[0]
    assert jh.finite_time_norm(delta, 256) == pytest.approx(dense, rel=1e-10)
    quick = jh.finite_time_norm(delta, 1024)
    assert quick == pytest.approx(FINITE_TIME_NORM[1024], rel=1e-4)
    assert dense < quick < FINITE_TIME_NORM[4096] < gamma


def test_study_convergence_is_said_in_words():
    from jaxhinf.robust._avis_study._run import power_convergence

    g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    u0 = np.random.default_rng(0).standard_normal((1, 64))
    exp = jh.Experiment.from_system(g, 64)
    fixed = power_convergence(jh.power_iteration(exp, u0, n_iter=3, method="lanczos"))
    assert fixed["status"] == "max_iter" and fixed["converged"] is False
    assert fixed["convergence"].startswith("no: max_iter (")
    done = power_convergence(jh.power_iteration(exp, u0, n_iter=60, rtol=1e-8, method="lanczos"))
    assert done["status"] == "converged" and done["converged"] is True
    assert done["convergence"].startswith("yes: converged (") and done["last_change"] < 1e-8
