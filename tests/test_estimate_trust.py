"""What ``jaxhinf estimate`` rests on: the periodicity test, the model-sensitivity figure and
the warnings of the command line (issue 27, item 4).

References are independent: the drift statistic is recomputed with numpy (an explicit DFT
matrix, a polynomial fit by ``numpy.polynomial`` and scipy's F distribution), the local-model
peaks are checked against scipy's ``freqz`` on exact steady-state data, and the records are
simulated with ``scipy.signal.lfilter``.
"""

import json
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.signal
import scipy.stats

import jaxhinf as jh
from jaxhinf import read_io_data as load_io_data
from jaxhinf._cli import main

DATA = Path(__file__).parent / "data" / "exdata_ol.mat"
REAL = ["--data", str(DATA), "--input", "iq_ref", "--output", "theta_s", "--periods", "20"]
# the synthetic records share one design, so that the local-model kernels compile once
N, P, LINES = 256, 8, np.arange(2, 100)


def resonance(f0_lines, zeta):
    """``(b, a)`` of a discrete second-order resonance at ``f0_lines`` lines of a period."""
    w0 = 2 * np.pi * f0_lines / N
    r = np.exp(-zeta * w0)
    return [0.0, 1 - 2 * r * np.cos(w0) + r * r], [1.0, -2 * r * np.cos(w0), r * r]


def record(seed, b, a, lines=LINES, noise=1e-3, drift=0.0):
    """A random-phase multisine on ``lines`` over ``P`` periods through ``lfilter`` (zero
    initial state: the first period carries the transient), output noise ``noise`` times the
    output's rms, and a linear drift of ``drift`` over the record added to the output."""
    rng = np.random.default_rng(seed)
    spec = np.zeros(N // 2 + 1, complex)
    spec[lines] = np.exp(2j * np.pi * rng.random(lines.size))
    period = np.fft.irfft(spec, N)
    u = np.tile(period / period.std(), P)
    y = scipy.signal.lfilter(b, a, u)
    y = y + noise * y.std() * rng.standard_normal(y.size)
    return u, y + drift * np.arange(y.size) / y.size


def run(capsys, *argv):
    rc = main([str(v) for v in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def estimate(capsys, tmp_path, u, y, *args):
    path = tmp_path / "rec.npz"
    np.savez(path, u=u, y=y, fs=1.0)
    rc, out, err = run(capsys, "estimate", "--data", path, "--window", 8, *args,
                       "--json", tmp_path / "r.json")  # fmt: skip
    assert rc == 0, err
    return json.loads((tmp_path / "r.json").read_text()), out, err


# ----------------------------------------------------------------------------- periodicity


def _numpy_drift_test(x, n_periods, lines, degree):
    """Per channel and line: F statistic, p-value, trend rms and noise, from first principles."""
    n = x.shape[-1] // n_periods
    t = np.arange(n)
    dft = np.exp(-2j * np.pi * np.outer(lines, t) / n) / np.sqrt(n)  # (L, n)
    periods = x.reshape(*x.shape[:-1], n_periods, n)
    X = periods @ dft.T  # (..., c, P, L)
    k = np.arange(n_periods, dtype=float)
    poly = np.polynomial.polynomial
    F, pv, drift, noise = (np.zeros(X.shape[:-2] + (len(lines),)) for _ in range(4))
    for idx in np.ndindex(X.shape[:-2]):
        for j, line in enumerate(lines):
            v = X[idx][:, j]
            fit = poly.polyval(k, poly.polyfit(k, v.real, degree)) + 1j * poly.polyval(
                k, poly.polyfit(k, v.imag, degree)
            )
            trend = np.sum(np.abs(fit - v.mean()) ** 2)
            resid = np.sum(np.abs(v - fit) ** 2)
            c = 1 if line == 0 or 2 * line == n else 2
            F[idx][j] = (trend / (c * degree)) / (resid / (c * (n_periods - degree - 1)))
            pv[idx][j] = scipy.stats.f.sf(F[idx][j], c * degree, c * (n_periods - degree - 1))
            drift[idx][j] = np.sqrt(trend / n_periods / n)
            noise[idx][j] = np.sqrt(resid / (n_periods - degree - 1) / n)
    return F, pv, drift, noise, periods.mean(axis=-1)


def test_periodicity_statistic_matches_a_numpy_polynomial_fit():
    # 2 experiments x 3 channels, 7 periods of 32 samples, a drift in one channel; lines 0
    # (real), 3 and 16 (N / 2, real)
    rng = np.random.default_rng(1)
    n, Pn = 32, 7
    x = np.tile(rng.standard_normal((2, 3, n)), Pn) + 0.1 * rng.standard_normal((2, 3, n * Pn))
    x[1, 2] += np.linspace(0, 1, n * Pn) ** 2
    lines = (0, 3, 16)
    r = jh.periodicity_test(x, Pn, lines=lines, degree=2)
    F, pv, drift, noise, means = _numpy_drift_test(x, Pn, lines, 2)
    np.testing.assert_allclose(r.statistic, F, rtol=1e-9)
    np.testing.assert_allclose(r.p_values, pv, rtol=1e-7, atol=1e-300)
    np.testing.assert_allclose(r.drift, drift, rtol=1e-9)
    np.testing.assert_allclose(r.noise, noise, rtol=1e-9)
    np.testing.assert_allclose(r.period_means, np.swapaxes(means, -1, -2), rtol=1e-12)
    assert r.n_tests == 2 * 3 * 3 and r.lines == lines and r.degree == 2
    assert float(r.p_value) == pytest.approx(min(1.0, pv.min() * r.n_tests), rel=1e-7)
    assert not bool(r.periodic) and np.unravel_index(np.argmin(pv), pv.shape)[:2] == (1, 2)


def test_periodicity_false_alarm_rate_and_power():
    # the test is designed for a 1 % false-alarm rate; 400 periodic noisy records (exact
    # periods + white noise) raise it 1 % of the time or less: at most 10 of 400 is
    # P(Binomial(400, 0.01) > 10) = 0.3 % from a failure at the design rate
    rng = np.random.default_rng(2)
    alarms = 0
    for _ in range(400):
        x = np.tile(rng.standard_normal(64), 6) + 0.05 * rng.standard_normal(384)
        alarms += not bool(jh.periodicity_test(x[None], 6, lines=(0, 1, 5)).periodic)
    assert alarms <= 10, alarms
    # power: over 10 periods, a creep of the period mean by 10 standard deviations of a period
    # mean's noise (F about 40 against the 1 % point 9.5 of F(2, 7)) is found nearly always
    sd_mean = 0.05 / np.sqrt(64)
    found = 0
    for _ in range(50):
        x = np.tile(rng.standard_normal(64), 10) + 0.05 * rng.standard_normal(640)
        x = x + 10 * sd_mean * np.arange(640) / 640
        found += not bool(jh.periodicity_test(x[None], 10).periodic)
    assert found >= 45, found


def test_periodicity_ignores_rounding_and_degree_is_capped():
    x = np.tile(np.sin(np.arange(50.0)), 4)[None]  # exact periods
    r = jh.periodicity_test(x + 1e-15 * np.arange(200) / 200, 4, lines=(0, 2))
    assert bool(r.periodic) and float(r.p_value) == 1.0
    x3 = np.tile(np.sin(np.arange(60.0)), 3)[None]
    assert jh.periodicity_test(x3, 3, degree=5).degree == 1  # P - 2


@pytest.mark.parametrize(
    "args, kwargs, error, pattern",
    [
        ((np.zeros(30), 3), {}, jh.ShapeError, r"x must have shape \(\.\.\., channels"),
        ((np.zeros((1, 30)) + 1j, 3), {}, jh.InputError, r"x must be a real array, got dtype complex"),
        ((np.full((1, 30), np.nan), 3), {}, jh.InputError, r"x"),
        ((np.zeros((1, 30)), 2), {}, jh.InputError, r"n_periods must be >= 3"),
        ((np.zeros((1, 30)), 0), {}, jh.InputError, r"n_periods"),
        ((np.zeros((1, 31)), 3), {}, jh.ShapeError, r"record length 31 of x is not a multiple of n_periods = 3"),
        ((np.zeros((1, 30)), 3), {"lines": (0, 6)}, jh.InputError, r"lines must lie in 0 \.\. 5"),
        ((np.zeros((1, 30)), 3), {"lines": ()}, jh.ShapeError, r"lines must be a non-empty sequence of integers"),
        ((np.zeros((1, 30)), 3), {"lines": (0.5,)}, jh.ShapeError, r"lines must be a non-empty"),
        ((np.zeros((1, 30)), 3), {"alpha": 1.0}, jh.InputError, r"alpha must lie strictly between 0 and 1"),
        ((np.zeros((1, 30)), 3), {"degree": 0}, jh.InputError, r"degree"),
    ],
)  # fmt: skip
def test_periodicity_bad_arguments_name_the_argument(args, kwargs, error, pattern):
    with pytest.raises(error, match=pattern):
        jh.periodicity_test(*args, **kwargs)


# ----------------------------------------------------------------------------- sensitivity


def _periods(x, used):
    """DFT lines of the last ``used`` periods: ``(1, used, 1, K)``."""
    return np.fft.fft(x[-used * N :].reshape(1, used, 1, N), axis=-1)[..., LINES] / np.sqrt(N)


def test_model_sensitivity_on_exact_data_matches_freqz():
    # exact steady state (periods built in the frequency domain, identical to rounding): the
    # LRMs are exact for a second-order discrete system, so their peaks equal the peak of
    # |G| on a fine grid (scipy.signal.freqz, 4e5 points: grid error ~1e-8 relative); the LPM
    # and the LRM of order 1 cannot fit the resonance and are left out of the spread
    b, a = resonance(40.5, 0.05)
    rng = np.random.default_rng(0)
    spec = np.zeros(N // 2 + 1, complex)
    spec[LINES] = np.exp(2j * np.pi * rng.random(LINES.size))
    _, G = scipy.signal.freqz(b, a, 2 * np.pi * np.arange(N // 2 + 1) / N)
    u, y = np.tile(np.fft.irfft(spec, N), 4), np.tile(np.fft.irfft(spec * G, N), 4)
    _, h = scipy.signal.freqz(b, a, np.linspace(0, np.pi, 400_001))
    truth = np.abs(h).max()
    s = jh.model_sensitivity(_periods(u, 4), _periods(y, 4), 8, frequency=2 * np.pi * LINES / N)
    names = dict(zip(s.names, s.counted, strict=True))
    assert names == {"lrm 2,2,2": True, "lrm 2,2,none": True, "lrm 1,1,1": False, "lpm 2,2": False}
    assert s.skipped == ("lrm 3,3,3",)  # rank deficient on exact data: a free pole-zero pair
    for name, g, c in zip(s.names, s.estimates, s.counted, strict=True):
        if c:
            assert g == pytest.approx(truth, rel=1e-6), name
    assert s.estimates[s.names.index("lpm 2,2")] < 0.7 * truth  # why it must not count
    assert not bool(s.sensitive) and bool(s.fits_noise)
    assert float(s.spread) < 1e-6 * truth
    # one period: the reference is the best model; the same models count
    one = jh.model_sensitivity(_periods(u, 1), _periods(y, 1), 8, frequency=2 * np.pi * LINES / N)
    assert one.reference == "best model" and one.counted == s.counted


def test_model_sensitivity_residual_ratio_of_the_lpm_matches_numpy():
    # the LPM is a linear least-squares fit, so its residual ratio is recomputed here: the
    # polynomial in the bilinear variable on the window of its peak, period-noise reference
    u, y = record(3, [0.0, 0.7], [1.0, -0.3], noise=1e-2)  # smooth on the window: LPM fits
    U, Y = _periods(u, P - 1), _periods(y, P - 1)
    w = 2 * np.pi * LINES / N
    s = jh.model_sensitivity(U, Y, 8, frequency=w, method="lpm", orders=(2, 2))
    assert s.names[0] == "lpm 2,2"
    k = int(np.argmin(np.abs(w - s.frequencies[0])))
    start = min(max(k - 8, 0), LINES.size - 17)  # the window, shifted inwards at the band edge
    lines = np.arange(start, start + 17)
    spacing = w[1] - w[0]
    xi = np.tan((w[lines] - w[k]) / 2) / np.tan(spacing / 2)
    Um, Ym = U.mean(axis=1)[0, 0, lines], Y.mean(axis=1)[0, 0, lines]
    A = np.concatenate([Um[:, None] * xi[:, None] ** np.arange(3), xi[:, None] ** np.arange(3)], 1)
    theta, *_ = np.linalg.lstsq(A, Ym, rcond=None)
    sse = np.sum(np.abs(Ym - A @ theta) ** 2)
    var_line = np.sum(np.abs(Y - Y.mean(axis=1, keepdims=True)) ** 2, axis=(0, 1, 2)) / (
        (P - 2) * (P - 1)
    )
    expected = sse / (17 - 6) / np.mean(var_line[lines])
    assert s.residual_ratio[0] == pytest.approx(expected, rel=1e-6)
    assert 0.3 < expected < 3  # it fits to the noise


@pytest.mark.parametrize(
    "kwargs, error, pattern",
    [
        ({"method": "arx"}, jh.InputError, r"method"),
        ({"orders": (2, 2)}, jh.InputError, r"orders for lrm must have 3 entries \(n_num, n_den, n_trans\)"),
        ({"method": "lpm", "orders": (2, 2, 2)}, jh.InputError, r"orders for lpm must have 2 entries"),
        ({"orders": (2, -1, 2)}, jh.InputError, r"orders\[1\]"),
        ({"threshold": 0.0}, jh.InputError, r"threshold must be positive, got 0.0"),
        ({"alpha": 0.0}, jh.InputError, r"alpha must lie strictly between 0 and 1"),
        ({"n_window": 0}, jh.InputError, r"n_window"),
        ({"U": np.zeros((1, 1, 98))}, jh.ShapeError, r"U must be \(n_experiments, n_periods, q, K\)"),
        ({"Y": np.zeros((1, 2, 1, 98))}, jh.ShapeError, r"same experiments, periods and K"),
    ],
)  # fmt: skip
def test_model_sensitivity_bad_arguments_name_the_argument(kwargs, error, pattern):
    U = np.ones((1, 3, 1, LINES.size), complex)
    args = {"U": U, "Y": U, "n_window": 8, "frequency": 2 * np.pi * LINES / N, **kwargs}
    with pytest.raises(error, match=pattern):
        jh.model_sensitivity(args.pop("U"), args.pop("Y"), args.pop("n_window"), **args)


# ----------------------------------------------------------------------------- command line


@pytest.mark.slow  # an end-to-end command-line run (compilation-bound): .ci/slow
def test_a_clean_periodic_record_gets_no_warning(capsys, tmp_path):
    # a resonance inside the band, 7 steady-state periods, noise 0.1 %: the models fit
    b, a = resonance(40.5, 0.05)
    r, out, err = estimate(capsys, tmp_path, *record(0, b, a))
    assert r["warnings"] == [] and "warning" not in err and "warning" not in out
    pe, se = r["periodicity"], r["model_sensitivity"]
    assert pe["tested"] and pe["periodic"] and pe["periods"] == P - 1 and pe["p_value"] > 0.01
    assert se["tested"] and not se["sensitive"] and se["fits_noise"]
    assert se["spread"] <= se["threshold"] * se["noise_uncertainty"]
    assert "lpm 2,2" not in se["counted"] and "lrm 2,2,2" in se["counted"]
    _, h = scipy.signal.freqz(b, a, np.linspace(0, np.pi, 100_001))
    assert r["inter_grid"]["gamma"] == pytest.approx(np.abs(h).max(), rel=0.01)
    assert re.search(r"periodic   yes: no drift beyond the noise over 7 periods", out)
    assert "within the noise" in out


def test_a_drifting_record_warns(capsys, tmp_path):
    # the same record with a creep of the output over the record by 1 % of its rms: nothing
    # one sees in a plot, but 140 standard deviations of a period mean's noise over the periods
    b, a = resonance(40.5, 0.05)
    u, y = record(0, b, a)
    r, out, err = estimate(capsys, tmp_path, u, y + 0.01 * y.std() * np.arange(y.size) / y.size)
    assert not r["periodicity"]["periodic"] and r["periodicity"]["drift_p_value"] < 1e-4
    assert r["periodicity"]["channels"]["y"]["drift_p_value"] < 1e-4
    assert r["periodicity"]["channels"]["u"]["drift_p_value"] == 1.0  # the input is exact
    (drift,) = [w for w in r["warnings"] if "period mean" in w]
    assert drift.startswith("the record is not periodic: the period mean of the output y drifts")
    assert f"jaxhinf estimate: warning: {drift}" in err and f"  warning    {drift}" in out
    assert "periodic   no: drift beyond the noise" in out


def test_a_model_dependent_peak_warns_and_the_check_can_be_skipped(capsys, tmp_path):
    # a resonance just below the first excited line: the models extrapolate, and their peaks
    # disagree by tens of noise standard deviations
    b, a = resonance(3.3, 0.02)
    u, y = record(0, b, a, lines=np.arange(4, 100))
    r, out, _ = estimate(capsys, tmp_path, u, y)
    se = r["model_sensitivity"]
    assert se["sensitive"] and se["spread"] > 10 * se["noise_uncertainty"]
    (w,) = [w for w in r["warnings"] if "choice of local model" in w]
    assert w.startswith("the estimate depends on the choice of local model: the peaks lrm 2,2,2")
    assert "model-dependent" in out
    r, out, _ = estimate(capsys, tmp_path, u, y, "--no-sensitivity")
    assert r["model_sensitivity"] == {"tested": False, "reason": "--no-sensitivity"}
    assert "models     not checked (--no-sensitivity)" in out
    assert not [w for w in r["warnings"] if "choice of local model" in w]


def test_report_says_what_is_certified_and_what_at_grid_is(capsys, tmp_path):
    b, a = resonance(40.5, 0.05)
    u, y = record(0, b, a)
    u, y = u[: 2 * N], y[: 2 * N]  # 2 periods: one is averaged, too few for the drift test
    r, out, _ = estimate(capsys, tmp_path, u, y, "--periods", 2, "--peak", "lmi")
    assert r["periodicity"] == {"tested": False, "reason": "1 steady-state period(s); the test "
                                "needs at least 3"}  # fmt: skip
    assert r["model_sensitivity"]["reference"] == "best model"
    assert "local models' peak" in r["certifies"] and "not on the system" in r["certifies"]
    assert "models' value, not the measured FRF" in r["at_grid"]["what"]
    assert "certified  yes, the local models' peak" in out
    assert "the local models at the lines" in out and "the ETFE at the lines" in out
    # the measured ETFE at the lines, recomputed: averaged Y / U of the steady-state period
    U = np.fft.fft(u[N:])[LINES] / np.sqrt(N)
    Y = np.fft.fft(y[N:])[LINES] / np.sqrt(N)
    assert r["measured_at_grid"]["gamma"] == pytest.approx(np.abs(Y / U).max(), rel=1e-9)


@pytest.mark.slow
def test_the_measured_record_gets_both_warnings(capsys, tmp_path):
    rc, out, err = run(capsys, "estimate", *REAL, "--json", tmp_path / "r.json")
    assert rc == 0, err
    assert "periodic   no: drift beyond the noise" in out and "model-dependent" in out
    r = json.loads((tmp_path / "r.json").read_text())
    pe, se = r["periodicity"], r["model_sensitivity"]
    assert not pe["periodic"] and pe["channels"]["theta_s"]["drift_p_value"] < 1e-4
    ch = pe["channels"]["theta_s"]
    assert (
        -2.158 < ch["period_mean_min"] < ch["period_mean_max"] < -2.150
    )  # the 19 averaged periods (issue 27: -2.167 .. -2.153
    #                                   with the first period)
    assert se["sensitive"] and not se["fits_noise"]
    est = se["estimates"]
    assert est["lrm 2,2,none"] == pytest.approx(0.00697, abs=5e-5)  # the figures
    assert est["lpm 2,2"] == pytest.approx(0.00468, abs=5e-5)
    assert r["measured_at_grid"]["gamma"] == pytest.approx(0.0088, abs=5e-5)
    warned = " ".join(r["warnings"])
    assert "the period mean of the output theta_s drifts" in warned
    assert "the estimate depends on the choice of local model" in warned


def test_the_measured_records_output_drifts():
    # the fast half of the test above: the drift test alone, on the 19 steady-state periods
    d = load_io_data(DATA, "iq_ref", "theta_s")
    r = jh.periodicity_test(d.y[..., 1000:], 19)
    assert not bool(r.periodic) and float(r.p_value) < 1e-6
    means = d.y[0, 0, 1000:].reshape(19, 1000).mean(axis=1)  # numpy, by hand
    np.testing.assert_allclose(np.asarray(r.period_means)[0, :, 0], means, rtol=1e-12)
    assert bool(jh.periodicity_test(d.u[..., 1000:], 19).periodic)  # the input is exact
