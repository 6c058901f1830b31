"""Time-reversal power iterations (Procedures 1, 2) and Lanczos against the dense lifted matrix."""

import itertools
import json
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _reference import lifted_dense_numpy, markov_numpy, random_stable_system

import jaxhinf as jh


def _case(seed, n, p, q, N, **kw):
    rng = np.random.default_rng(seed)
    A, B, C, D = random_stable_system(rng, n, p, q, **kw)
    T = lifted_dense_numpy(markov_numpy(A, B, C, D, N), N)  # independent numpy reference
    _, s, Vt = np.linalg.svd(T)
    sys = jh.StateSpace(A, B, C, D, dt=1e-3)
    u0 = rng.standard_normal((q, N))
    return sys, s, Vt, u0


def _first_within(history, truth, tol):
    err = np.abs(np.asarray(history) - truth) / truth
    hit = np.nonzero(err < tol)[0]
    return int(hit[0]) + 1 if hit.size else None


# Power iteration converges like (sigma_2 / sigma_1)^(2n): these random systems have a gap that
# lets it reach 1e-6 within 1500 iterations at N = 48 (some random 3x3 systems have
# sigma_2 / sigma_1 > 0.999 there and need 10^4 or more; Lanczos does not care as much).
@pytest.mark.parametrize(("p", "q", "seed"), [(2, 2, 22), (3, 2, 32), (1, 3, 5), (3, 3, 5)])
def test_mimo_both_methods_converge_to_dense_sigma_max(p, q, seed):
    sys, s, _, u0 = _case(seed, 12, p, q, 48)
    exp = jh.Experiment.from_system(sys, 48)
    for method, n_iter in (("paper", 1500), ("lanczos", 200)):
        res = jh.power_iteration(exp, u0, n_iter=n_iter, method=method, rtol=1e-13)
        assert abs(float(res.gamma) - s[0]) / s[0] < 1e-6, method
        assert float(res.gamma) <= s[0] * (1 + 1e-10)  # both estimate sigma_max from below
        assert int(res.n_experiments) == int(res.n_iterations) * (1 + p * q)
        assert int(res.n_samples) == int(res.n_experiments) * 48


def test_siso_paper_converges_when_the_top_eigenvalue_is_isolated():
    # A positive low-pass: T_N Delta has one dominant positive eigenvalue (smooth eigenvector).
    sys = jh.StateSpace([[0.8]], [[1.0]], [[1.0]], [[0.5]])
    N = 128
    T = lifted_dense_numpy(
        markov_numpy(*(np.asarray(M) for M in (sys.A, sys.B, sys.C, sys.D)), N), N
    )
    smax = np.linalg.svd(T, compute_uv=False)[0]
    res = jh.power_iteration(jh.Experiment.from_system(sys, N), np.ones((1, N)), n_iter=400)
    assert abs(float(res.gamma) - smax) / smax < 1e-6
    assert float(res.history[-1]) > 0 and not bool(res.oscillating)
    assert int(res.n_experiments) == 400  # Procedure 1: one experiment per iteration


def test_siso_paper_estimator_17_fails_on_a_delay_and_the_reported_ratio_does_not():
    # A pure delay of 3 samples: T_N Delta is a permutation with eigenvalues +1 and -1, so the
    # published Rayleigh quotient (17) stays away from the norm 1; the norm ratio of the same
    # experiments (what gamma reports) is the norm once the iterate avoids the last 3 samples.
    A = np.diag(np.ones(2), -1)
    sys = jh.StateSpace(A, [[1.0], [0.0], [0.0]], [[0.0, 0.0, 1.0]], [[0.0]])
    N = 64
    u0 = np.random.default_rng(0).standard_normal((1, N))
    exp = jh.Experiment.from_system(sys, N)
    res = jh.power_iteration(exp, u0, n_iter=50)
    assert bool(res.oscillating)
    assert np.max(np.abs(np.asarray(res.paper_history))) < 0.9  # (17) never nears the norm 1
    assert abs(float(res.gamma) - 1.0) < 1e-10 and bool(res.converged)
    lan = jh.power_iteration(exp, u0, n_iter=50, method="lanczos")
    assert abs(float(lan.gamma) - 1.0) < 1e-10 and not bool(lan.oscillating)
    assert np.all(np.isnan(np.asarray(lan.paper_history)))  # no published estimator there


def test_lanczos_needs_at_most_a_fifth_of_the_experiments():
    # Median over 20 random stable 2x2 systems of order 10 (the acceptance test).
    ratios = []
    for seed in range(20):
        sys, s, _, u0 = _case(seed, 10, 2, 2, 128)
        exp = jh.Experiment.from_system(sys, 128)
        paper = jh.power_iteration(exp, u0, n_iter=3000, method="paper")
        lan = jh.power_iteration(exp, u0, n_iter=300, method="lanczos")
        n_paper = _first_within(paper.history, s[0], 1e-6) or 3000  # capped: favours paper
        n_lan = _first_within(lan.history, s[0], 1e-6)
        assert n_lan is not None, seed
        ratios.append(n_lan / n_paper)  # same experiments per iteration for both methods
    assert np.median(ratios) <= 0.2, ratios


@pytest.mark.parametrize("method", ["paper", "lanczos"])
def test_worst_case_input_direction_and_frequency(method):
    # a well-separated peak (one lightly damped resonance dominates)
    sys, _s, Vt, u0 = _case(4, 8, 2, 2, 512, lightly_damped=1, zeta=0.02)
    exp = jh.Experiment.from_system(sys, 512)
    res = jh.power_iteration(exp, u0, n_iter=400 if method == "paper" else 80, method=method)
    v = Vt[0].reshape(2, 512)
    energy = (v**2).sum(axis=-1)
    cos = np.dot(np.asarray(res.input_direction), energy) / (
        np.linalg.norm(res.input_direction) * np.linalg.norm(energy)
    )
    assert cos >= 0.999
    u = np.asarray(res.u).ravel()
    if method == "lanczos":  # the Ritz vector is the top right singular vector; power iteration
        # still mixes the cluster of singular values next to sigma_1 at N = 512
        assert abs(np.dot(u, Vt[0])) / np.linalg.norm(u) > 0.999
    np.testing.assert_allclose(res.y, np.asarray(jh.simulate(sys, res.u)), rtol=1e-8, atol=1e-10)
    peak = jh.hinf_norm(sys)
    assert abs(float(res.frequency) - float(peak.frequency)) <= 2 * 2 * np.pi / 512  # within 2 bins
    assert float(res.frequency_hz) == pytest.approx(float(res.frequency) / (2 * np.pi * 1e-3))


@pytest.mark.parametrize("constraint", ["energy", "rms", "amplitude"])
def test_input_constraints_do_not_change_the_estimate(constraint):
    sys, _s, _, u0 = _case(7, 6, 2, 2, 128)
    exp = jh.Experiment.from_system(sys, 128)
    ref = jh.power_iteration(exp, u0, n_iter=60, method="lanczos")
    res = jh.power_iteration(
        exp, u0, n_iter=60, method="lanczos", constraint=constraint, level=0.37
    )
    np.testing.assert_allclose(res.history, ref.history, rtol=1e-10)
    u = np.asarray(res.u)
    measured = {
        "energy": np.sqrt((u**2).sum()),
        "rms": np.sqrt((u**2).sum() / 128),
        "amplitude": np.abs(u).max(),
    }[constraint]
    assert measured == pytest.approx(0.37, rel=1e-12)
    # every experiment the ask/tell driver asks for meets the constraint too
    est = jh.PowerIteration(
        2, 2, 128, method="paper", n_iter=2, u0=u0, constraint=constraint, level=0.37
    )
    while not est.done:
        x = np.asarray(est.ask())
        m = {
            "energy": np.sqrt((x**2).sum()),
            "rms": np.sqrt((x**2).sum() / 128),
            "amplitude": np.abs(x).max(),
        }
        assert m[constraint] == pytest.approx(0.37, rel=1e-12)
        est.tell(jh.simulate(sys, x))


def test_batched_u0_equals_a_loop_and_no_recompilation():
    sys, _s, _, _ = _case(3, 6, 2, 2, 64)
    exp = jh.Experiment.from_system(sys, 64)
    u0 = np.random.default_rng(1).standard_normal((2, 3, 2, 64))
    res = jh.power_iteration(exp, u0, n_iter=20, method="lanczos")
    assert (
        res.gamma.shape == (2, 3)
        and res.history.shape == (2, 3, 20)
        and res.u.shape == (2, 3, 2, 64)
    )
    for i, j in np.ndindex(2, 3):
        one = jh.power_iteration(exp, u0[i, j], n_iter=20, method="lanczos")
        np.testing.assert_allclose(res.history[i, j], one.history, rtol=1e-12)
    from jaxhinf._power._functional import _run_pure

    size = _run_pure._cache_size()
    other = jh.StateSpace(
        *random_stable_system(np.random.default_rng(9), 6, 2, 2), dt=1e-3
    )  # same dt: static
    exp2 = jh.Experiment.from_system(other, 64)
    jh.power_iteration(exp2, u0 * 2.0, n_iter=20, method="lanczos")
    assert _run_pure._cache_size() == size  # new values, same shapes: no new compilation


def test_callable_experiment_matches_pure_experiment():
    sys, _s, _, u0 = _case(5, 6, 2, 3, 64)
    exp = jh.Experiment.from_system(sys, 64)
    calls = []

    def hardware(u):
        calls.append(u.shape)
        return np.asarray(jh.simulate(sys, u))

    a = jh.power_iteration(exp, u0, n_iter=15, method="lanczos")
    b = jh.power_iteration(hardware, u0, n_iter=15, method="lanczos", n_outputs=2)
    np.testing.assert_allclose(b.history, a.history, rtol=1e-12)
    assert calls[0] == (1, 3, 64) and calls[1] == (6, 3, 64)  # forward, then the p q transposed


def test_stopping_rules_and_status():
    sys, _s, _, u0 = _case(6, 6, 2, 2, 64)
    exp = jh.Experiment.from_system(sys, 64)
    r = jh.power_iteration(exp, u0, n_iter=500, method="lanczos", rtol=1e-9)
    assert int(r.status) == 1 and int(r.n_iterations) < 500  # converged
    assert jh.STATUS_MESSAGES[int(r.status)].startswith("converged")
    r = jh.power_iteration(exp, u0, n_iter=500, max_experiments=52)
    assert int(r.status) == 3 and int(r.n_experiments) == 50  # stops before exceeding the budget
    r = jh.power_iteration(exp, u0, n_iter=500, max_samples=64 * 27)
    assert int(r.status) == 4 and int(r.n_samples) <= 64 * 27
    r = jh.power_iteration(exp, u0, n_iter=7)
    assert int(r.status) == 2 and int(r.n_iterations) == 7
    assert np.isnan(np.asarray(r.history)).sum() == 0


def test_noise_unbiased_variance_proportional_to_lambda_e():
    # Sec. III-C3: with a good SNR the estimator is essentially unbiased and its standard
    # deviation scales with the noise standard deviation.
    sys, s, _, u0 = _case(8, 6, 2, 2, 256, lightly_damped=1, zeta=0.05)
    stds = []
    for sigma in (1e-3, 2e-3):
        exp = jh.Experiment.from_system(sys, 256, noise_std=sigma, key=jax.random.PRNGKey(0))
        u = np.broadcast_to(u0, (300, 2, 256))
        res = jh.power_iteration(exp, u, n_iter=60, key=jax.random.PRNGKey(1))
        g = np.asarray(res.gamma)
        assert abs(g.mean() - s[0]) / s[0] < 1e-3
        stds.append(g.std())
    ratio = stds[1] / stds[0]  # doubling the noise std doubles the estimator std
    assert abs(ratio - 2.0) < 0.4, ratio  # std of 300 samples: ~4 % relative error each


def test_nonfinite_outputs():
    sys = jh.StateSpace([[10.0]], [[1.0]], [[1.0]], [[0.0]])  # overflows to inf within N samples
    with pytest.raises(jh.UnstableSystemError, match=r"largest pole radius 10\b.*allow_unstable"):
        jh.Experiment.from_system(sys, 400)
    exp = jh.Experiment.from_system(sys, 400, allow_unstable=True)
    u0 = np.ones((1, 400))
    with pytest.raises(jh.NonFiniteError, match="NaN or Inf"):
        jh.power_iteration(exp, u0, n_iter=5)
    res = jh.power_iteration(exp, u0, n_iter=5, throw=False)
    assert int(res.status) == 5
    with pytest.raises(jh.NonFiniteError, match="NaN or Inf"):
        jh.power_iteration(lambda u: np.full(u.shape[:-2] + (1, 400), np.nan), u0, n_outputs=1)


def test_power_iteration_errors():
    sys, _, _, u0 = _case(2, 4, 2, 3, 32)
    exp = jh.Experiment.from_system(sys, 32)
    with pytest.raises(jh.ShapeError, match="u0 must have shape"):
        jh.power_iteration(exp, np.ones(32))
    with pytest.raises(jh.ShapeError, match="takes 3 inputs of N = 32"):
        jh.power_iteration(exp, np.ones((2, 32)))
    with pytest.raises(jh.ShapeError, match="takes 3 inputs of N = 32"):
        jh.power_iteration(exp, np.ones((3, 31)))
    with pytest.raises(jh.ShapeError, match="n_outputs=3 but the experiment has 2"):
        jh.power_iteration(exp, u0, n_outputs=3)
    with pytest.raises(ValueError, match="u0 must be nonzero"):
        jh.power_iteration(exp, np.zeros((3, 32)))
    with pytest.raises(jh.NonFiniteError, match="u0 must be finite"):
        jh.power_iteration(exp, np.full((3, 32), np.nan))
    with pytest.raises(ValueError, match="method must be one of"):
        jh.power_iteration(exp, u0, method="arnoldi")
    with pytest.raises(ValueError, match="constraint must be one of"):
        jh.power_iteration(exp, u0, constraint="peak")
    with pytest.raises(ValueError, match="n_outputs is required"):
        jh.power_iteration(lambda u: u, u0)
    with pytest.raises(jh.ShapeError, match="the experiment returned shape"):
        jh.power_iteration(lambda u: u, u0, n_outputs=2)  # returns 3 channels
    with pytest.raises(ValueError, match=r"frequency resolution of 31\.25 Hz"):
        jh.power_iteration(exp, u0, resolution=1.0)  # N = 32 at 1 kHz: 31.25 Hz bins
    with pytest.raises(ValueError, match="rtol must be"):
        jh.power_iteration(exp, u0, rtol=-1.0)
    with pytest.raises(TypeError, match="experiment must be"):
        jh.power_iteration(3.0, u0)


# ------------------------------------------------------------------ ask / tell


def _drive(est, sys, save_every=None, tmp_path=None):
    k = 0
    while not est.done:
        u = est.ask()
        if save_every and k % save_every == 0:
            path = tmp_path / f"state{k}.npz"
            est.save(path)
            est = jh.PowerIteration.load(path)
            np.testing.assert_array_equal(est.ask(), u)  # the same experiment is asked again
        est.tell(np.asarray(jh.simulate(sys, u)))
        k += 1
        if save_every and k % save_every == 1:  # also interrupt right after a tell
            path = tmp_path / f"told{k}.npz"
            est.save(path)
            est = jh.PowerIteration.load(path)
    return est, k


@pytest.mark.parametrize("method", ["paper", "lanczos"])
def test_ask_tell_resumes_bitwise_after_any_experiment(method, tmp_path):
    sys, _s, _, u0 = _case(11, 5, 2, 2, 48)
    plain, n = _drive(jh.PowerIteration(2, 2, 48, method=method, n_iter=12, u0=u0), sys)
    resumed, m = _drive(
        jh.PowerIteration(2, 2, 48, method=method, n_iter=12, u0=u0), sys, 1, tmp_path
    )
    assert n == m == 12 * 5 == plain.n_experiments == resumed.n_experiments
    a, b = plain.result(), resumed.result()
    assert a.method == b.method
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    # and the same estimate as the functional driver
    ref = jh.power_iteration(jh.Experiment.from_system(sys, 48), u0, n_iter=12, method=method)
    np.testing.assert_allclose(a.history, ref.history, rtol=1e-12)


def test_ask_tell_errors(tmp_path):
    est = jh.PowerIteration(2, 1, 16, key=jax.random.PRNGKey(0), n_iter=1)
    with pytest.raises(jh.OrderError, match="tell\\(\\) before ask\\(\\)"):
        est.tell(np.zeros((1, 16)))
    est.ask()
    with pytest.raises(jh.ShapeError, match=r"y must have shape \(1, 16\)"):
        est.tell(np.zeros((2, 16)))
    with pytest.raises(jh.NonFiniteError, match="y must be finite"):
        est.tell(np.full((1, 16), np.inf))
    with pytest.raises(ValueError, match="u0 or a key"):
        jh.PowerIteration(2, 1, 16)
    with pytest.raises(jh.ShapeError, match=r"u0 must have shape \(2, 16\)"):
        jh.PowerIteration(2, 1, 16, u0=np.ones((1, 16)))
    with pytest.raises(ValueError, match="u0 must be nonzero"):
        jh.PowerIteration(2, 1, 16, u0=np.zeros((2, 16)))
    with pytest.raises(ValueError, match="n_inputs must be an integer"):
        jh.PowerIteration(0, 1, 16, key=jax.random.PRNGKey(0))
    while not est.done:
        est.tell(np.ones((1, 16)) * float(jnp.sum(est.ask())))
    with pytest.raises(jh.OrderError, match="has finished"):
        est.ask()
    bad = tmp_path / "bad.npz"
    np.savez(bad, header=np.array('{"format": "something else"}'))
    with pytest.raises(ValueError, match="not a saved PowerIteration"):
        jh.PowerIteration.load(bad)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a finished estimation's result does not warn
        est.result()


def test_finite_time_norm_approaches_the_hinf_norm_as_N_grows():
    # (12) -> H-infinity norm for N -> oo [17, Th. 3]; a lightly damped resonance (zeta = 0.01)
    # needs records several times its decay time 1/(zeta w) before the gap closes.
    rng = np.random.default_rng(12)
    A, B, C, D = random_stable_system(rng, 6, 2, 2, lightly_damped=1, zeta=0.01)
    sys = jh.StateSpace(A, B, C, D)
    truth = float(jh.hinf_norm(sys).gamma)
    gaps = []
    for N in (32, 128, 512, 2048):
        if N <= 512:  # dense SVD of the lifted matrix (numpy reference)
            T = (
                lifted_dense_numpy(markov_numpy(A, B, C, D, N), N)
                if N <= 128
                else np.asarray(jh.lifted_matrix(sys, N))
            )
            finite = np.linalg.svd(T, compute_uv=False)[0]
        else:  # too large for a dense SVD: noise-free Lanczos to convergence
            u0 = rng.standard_normal((2, N))
            finite = float(
                jh.power_iteration(
                    jh.Experiment.from_system(sys, N), u0, n_iter=300, method="lanczos", rtol=1e-12
                ).gamma
            )
        assert finite <= truth * (1 + 1e-9)
        gaps.append((truth - finite) / truth)
    assert all(a > b for a, b in itertools.pairwise(gaps)), gaps  # the gap closes monotonically
    assert gaps[0] > 0.5 and gaps[-1] < 0.03, gaps  # 88 %, 61 %, 20 %, 2.2 % for this system


def test_lanczos_survives_an_indefinite_projected_matrix():
    # With low SNR the noisy projected matrix of Delta^T Delta can be indefinite. Emulate the
    # extreme: transposed experiments that return -Delta x make every Ritz value negative.
    sys, _, _, u0 = _case(13, 4, 2, 2, 32)

    def flipped(u):
        y = np.asarray(jh.simulate(sys, u))
        return y if u.shape[-3] == 1 else -y

    res = jh.power_iteration(flipped, u0, n_iter=12, method="lanczos", n_outputs=2, krylov_dim=5)
    assert np.all(np.isfinite(np.asarray(res.history)))
    assert float(np.linalg.norm(res.u)) > 0  # the iteration did not collapse onto a zero input


@pytest.mark.parametrize("method", ["paper", "lanczos"])
def test_float32_initial_input_on_a_float64_plant_is_promoted(method):
    g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    exp = jh.Experiment.from_system(g, 64)
    u0 = np.random.default_rng(0).standard_normal((1, 64)).astype(np.float32)
    r32 = jh.power_iteration(exp, u0, n_iter=3, method=method)
    r64 = jh.power_iteration(exp, u0.astype(np.float64), n_iter=3, method=method)
    assert r32.u.dtype == np.float64 and float(r32.gamma) == float(r64.gamma)


# ----------------------------------------------------- saved campaigns are untrusted input


@pytest.fixture
def campaign(tmp_path):
    """A 2x2 Lanczos campaign saved in the middle of a transposed phase."""
    sys = jh.StateSpace(*random_stable_system(np.random.default_rng(4), 4, 2, 2))
    est = jh.PowerIteration(2, 2, 64, method="lanczos", n_iter=10, key=jax.random.key(0))
    for _ in range(3):  # the forward experiment, then two of the four transposed ones
        est.tell(np.asarray(jh.simulate(sys, est.ask())))
    path = tmp_path / "campaign.npz"
    est.save(path)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    return est, path, arrays, sys


def _rewrite(path, arrays, header=None, **changes):
    arrays = {**arrays, **changes}
    if header is not None:
        arrays["header"] = np.array(json.dumps(header))
    arrays = {k: v for k, v in arrays.items() if v is not None}
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda h: h["config"].update(N=128), r"state_v has shape \(2, 64\)"),
        (lambda h: h.update(phase=7), r"phase 7"),
        (lambda h: h.update(extra=1), r"the header must have the fields"),
        (lambda h: h["config"].update(method="magic"), r"config: method must be one of"),
        (lambda h: h["config"].update(n_iter="ten"), r"config: n_iter"),
        (lambda h: h.update(n_received=5), r"received must be 5 finite record"),
        (lambda h: h.update(dt=-1), r"dt must be a positive number"),
    ],
)
def test_load_refuses_a_tampered_header(campaign, tmp_path, edit, match):
    _, _, arrays, _ = campaign
    header = json.loads(str(arrays["header"]))
    edit(header)
    bad = _rewrite(tmp_path / "bad.npz", arrays, header)
    with pytest.raises(jh.InputError, match=match):
        jh.PowerIteration.load(bad)


def test_load_refuses_bad_arrays_and_bad_files(campaign, tmp_path):
    _, path, arrays, _ = campaign
    cases = {
        "missing": dict(state_v=None),
        "shape": dict(state_v=np.zeros((2, 32))),
        "dtype": dict(state_H=arrays["state_H"].astype(np.float32)),
        "nan": dict(state_v=np.full_like(arrays["state_v"], np.nan)),
        "received": dict(received=np.zeros((2, 2, 32))),
        "status": dict(state_status=np.array(99, arrays["state_status"].dtype)),
    }
    for what, change in cases.items():
        with pytest.raises(jh.InputError, match="not a valid saved PowerIteration"):
            jh.PowerIteration.load(_rewrite(tmp_path / f"{what}.npz", arrays, **change))
    (tmp_path / "text.npz").write_text("not a zip file")
    (tmp_path / "trunc.npz").write_bytes(path.read_bytes()[:500])
    for name in ("text.npz", "trunc.npz"):
        with pytest.raises(jh.InputError, match=f"{name}: not a saved PowerIteration"):
            jh.PowerIteration.load(tmp_path / name)
    np.savez(tmp_path / "noheader.npz", x=np.zeros(3))
    with pytest.raises(jh.InputError, match="no JSON header"):
        jh.PowerIteration.load(tmp_path / "noheader.npz")
    arrays2 = {**arrays, "header": np.array("{not json")}
    np.savez(tmp_path / "json.npz", **arrays2)
    with pytest.raises(jh.InputError, match="the header is not JSON"):
        jh.PowerIteration.load(tmp_path / "json.npz")


def test_a_loaded_campaign_refuses_bad_records_and_stays_unchanged(campaign):
    est, path, _, sys = campaign
    loaded = jh.PowerIteration.load(path)
    u = loaded.ask()
    np.testing.assert_array_equal(u, est.ask())
    n = loaded.n_experiments
    for y, error in ((np.zeros((2, 32)), jh.ShapeError), (np.zeros((2, 64), complex), jh.InputTypeError),
                     (np.full((2, 64), np.nan), jh.NonFiniteError)):  # fmt: skip
        with pytest.raises(error):
            loaded.tell(y)
        assert loaded.n_experiments == n
    while not loaded.done:  # and it finishes like the original
        loaded.tell(np.asarray(jh.simulate(sys, loaded.ask())))
        est.tell(np.asarray(jh.simulate(sys, est.ask())))
    assert float(loaded.result().gamma) == float(est.result().gamma)


def test_save_never_writes_through_a_planted_symlink(campaign, tmp_path):
    est, _, _, _ = campaign
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    target = tmp_path / "state.npz"
    (tmp_path / "state.npz.tmp.npz").symlink_to(victim)  # the old predictable temporary name
    est.save(target)
    assert victim.read_text() == "precious" and jh.PowerIteration.load(target).n_experiments == 3
    link = tmp_path / "link.npz"
    link.symlink_to(victim)  # the target itself a symlink: replaced, not followed
    est.save(link)
    assert victim.read_text() == "precious" and not link.is_symlink()
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary file left behind


def test_options_are_keyword_only_in_one_order_and_positional_calls_still_work():
    """One signature style (issue 30, item 6): the essentials by position, the options by
    keyword in the same order in the functional and the ask/tell form; the old positional
    calls give the same answer with a FutureWarning naming the keywords."""
    import inspect

    f = inspect.signature(jh.power_iteration).parameters
    c = inspect.signature(jh.PowerIteration).parameters
    kw = inspect.Parameter.KEYWORD_ONLY
    assert [n for n, p in f.items() if p.kind != kw] == ["experiment", "u0"]
    assert [n for n, p in c.items() if p.kind != kw] == ["n_inputs", "n_outputs", "N"]
    both = {n for n in f if n in c and f[n].kind == c[n].kind == kw}
    shared = [n for n in f if n in both]
    assert shared == [n for n in c if n in both]  # the same order
    assert shared[:2] == ["n_iter", "method"]

    g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    exp = jh.Experiment.from_system(g, 32)
    u0 = np.ones((1, 32))
    new = jh.power_iteration(exp, u0, n_iter=3, method="lanczos")
    with pytest.warns(FutureWarning, match=r"pass n_iter, method by keyword \(n_iter=\.\.\., "):
        old = jh.power_iteration(exp, u0, 3, "lanczos")
    assert float(old.gamma) == float(new.gamma)
    with pytest.warns(FutureWarning, match=r"PowerIteration.__init__: pass method, n_iter, u0 by"):
        est_old = jh.PowerIteration(1, 1, 32, "lanczos", 3, u0)
    est_new = jh.PowerIteration(1, 1, 32, n_iter=3, method="lanczos", u0=u0)
    (est_old, k_old), (est_new, k_new) = _drive(est_old, g), _drive(est_new, g)
    assert k_old == k_new and float(est_old.result().gamma) == float(est_new.result().gamma)
    np.testing.assert_allclose(float(est_new.result().gamma), float(new.gamma), rtol=1e-12)
    with pytest.raises(TypeError, match=r"got multiple values for \['n_iter'\]"):
        jh.power_iteration(exp, u0, 3, n_iter=4)
    with pytest.raises(TypeError, match=r"takes at most 15 positional arguments, got 16"):
        jh.power_iteration(exp, u0, *range(14))
