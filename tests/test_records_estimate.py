"""The estimate from raw records as a library function (issue 30, item 2).

``jaxhinf.hinf_from_records`` is what ``jaxhinf estimate`` computes; the command only reads the
file, calls it and prints. References: SLICOT ``ab13dd`` for the norm, ``numpy.fft`` on
signals built with numpy for the excited lines and periods, and the command's JSON.
"""

import json

import jax
import numpy as np
import pytest
from _reference import slicot_hinf

import jaxhinf as jh
from jaxhinf._cli import main

DT = 0.001
A = np.array([[1.6, -0.9], [1.0, 0.0]])  # poles 0.8 +- 0.51j: a resonance near 90 Hz
B, C, D = np.array([[1.0], [0.0]]), np.array([[0.1, 0.05]]), np.zeros((1, 1))


def _records(noise=1e-4, n_periods=6, N=256, seed=0):
    """Six periods of a multisine on every line below Nyquist, and the output with noise."""
    rng = np.random.default_rng(seed)
    lines = np.arange(1, (N - 1) // 2 + 1)
    t = np.arange(N)
    phases = rng.uniform(0, 2 * np.pi, lines.size)
    one = np.cos(2 * np.pi * np.outer(lines, t) / N + phases[:, None]).sum(axis=0)
    u = np.tile(one / np.sqrt(lines.size), n_periods)[None, :]
    sys = jh.StateSpace(A, B, C, D, dt=DT)
    y = np.asarray(jh.simulate(sys, u)) + noise * rng.standard_normal(u.shape)
    return u, y


@pytest.fixture(scope="module")
def records():
    return _records()


@pytest.fixture(scope="module")
def estimate(records):
    u, y = records
    return jh.hinf_from_records(u, y, dt=DT, sensitivity=False)


def test_the_norm_of_a_resonance_agrees_with_slicot(estimate):
    gamma, w = slicot_hinf(A, B, C, D)
    np.testing.assert_allclose(estimate.gamma, gamma, rtol=1e-3)
    np.testing.assert_allclose(estimate.frequency, w, rtol=1e-3)
    np.testing.assert_allclose(estimate.frequency_hz, w / (2 * np.pi * DT), rtol=1e-3)
    # the peak lies between the lines: the at-grid value is below it
    assert estimate.gamma_at_grid < estimate.gamma
    r = estimate.report
    assert r["n_periods"] == 6 and r["periods_source"] == "detected from the input"
    assert r["periods_used"] == 5 and r["transient_discarded"]
    assert r["bins"] == list(range(1, 128)) and r["bins_source"].startswith("detected")
    assert estimate.periodic is True and estimate.model_dependent is None
    assert estimate.warnings == () and not estimate.certified
    assert r["model_sensitivity"] == {"tested": False,
                                      "reason": "not asked for (sensitivity=False)"}  # fmt: skip
    json.dumps(r, allow_nan=False)  # JSON-ready, no NaN


def test_the_command_prints_the_library_report(records, estimate, tmp_path):
    u, y = records
    path = tmp_path / "rec.npz"
    np.savez(path, u=u, y=y, dt=DT)
    out = tmp_path / "r.json"
    assert main(["estimate", "--data", str(path), "--no-sensitivity", "--json", str(out),
                 "--quiet"]) == 0  # fmt: skip
    cli = json.loads(out.read_text())
    lib = estimate.as_dict()
    assert cli.pop("file") == str(path)
    assert cli.pop("time_s").keys() == {"read", "prepare", "fit", "peak", "checks", "total"}
    lib.pop("time_s")
    assert cli["model_sensitivity"]["reason"] == "--no-sensitivity"
    cli["model_sensitivity"]["reason"] = lib["model_sensitivity"]["reason"]
    assert cli == lib


def test_a_record_perturbed_at_1e_12_gives_the_same_estimate(records, estimate):
    u, y = records
    rng = np.random.default_rng(5)
    again = jh.hinf_from_records(u * (1 + 1e-12 * rng.standard_normal(u.shape)),
                                 y * (1 + 1e-12 * rng.standard_normal(y.shape)), dt=DT,
                                 sensitivity=False)  # fmt: skip
    np.testing.assert_allclose(again.gamma, estimate.gamma, rtol=1e-8)
    np.testing.assert_allclose(again.frequency, estimate.frequency, rtol=1e-8)
    assert again.report["bins"] == estimate.report["bins"]


def test_a_band_edge_peak_and_a_drift_are_warned_about():
    u, y = _records()
    # lines 2..15 (7.8 .. 58.6 Hz) stop below the resonance at 90 Hz: the peak is at the last
    est = jh.hinf_from_records(u, y, dt=DT, bins=np.arange(2, 16), window=4,
                               sensitivity=False)  # fmt: skip
    assert any("the maximum may lie outside the measured band" in w for w in est.warnings)
    assert est.report["bins_source"] == "given"
    drift = y + np.linspace(0, 0.5, y.shape[-1])  # the output drifts over the record
    est = jh.hinf_from_records(u, drift, dt=DT, sensitivity=False)
    assert est.periodic is False
    assert any("the period mean of the output y drifts" in w for w in est.warnings)


def test_given_periods_and_keep_transient_are_used():
    u, y = _records(n_periods=4)
    est = jh.hinf_from_records(u, y, periods=2, keep_transient=True, sensitivity=False)
    r = est.report
    assert (r["n_periods"], r["N"], r["periods_used"], r["dt"]) == (2, 512, 2, None)
    assert r["frequency_unit"] == "rad/sample" and est.frequency_hz is None


def test_detect_lines_finds_the_lines_of_a_numpy_multisine():
    N, t = 200, np.arange(200)
    lines = [3, 7, 20, 99]
    u = sum(np.cos(2 * np.pi * k * t / N + k) for k in lines)
    U = np.fft.fft(np.tile(u, 3).reshape(3, 1, N))[None]  # (experiments, periods, q, N)
    assert jh.detect_lines(U).tolist() == lines
    # a weaker line: counted within the threshold, left out below it
    u2 = u + 1e-2 * np.cos(2 * np.pi * 50 * t / N)  # 40 dB below the others
    U2 = np.fft.fft(u2)[None, :]
    assert 50 in jh.detect_lines(U2, threshold_db=60).tolist()
    assert 50 not in jh.detect_lines(U2, threshold_db=30).tolist()
    # two inputs of a zippered design: each excites its own lines
    U3 = np.fft.fft(np.stack([np.cos(2 * np.pi * 4 * t / N), np.cos(2 * np.pi * 5 * t / N)]))
    assert jh.detect_lines(U3).tolist() == [4, 5]
    assert jh.detect_lines(np.zeros((1, N))).size == 0


def test_detect_periods_of_numpy_records():
    rng = np.random.default_rng(1)
    one = rng.standard_normal((2, 250))
    assert jh.detect_periods(np.tile(one, 8)) == 8
    assert jh.detect_periods(np.tile(one, 8), min_period=1000) == 2  # 2 x 1000 samples
    assert jh.detect_periods(one) == 1 and jh.detect_periods(np.zeros(64)) == 1


@pytest.mark.parametrize(("call", "error", "pattern"), [
    (lambda u, y: jh.hinf_from_records(u, y[..., :-1]), jh.ShapeError,
     r"u has 1 experiment\(s\) of 1536 samples but y has 1 of 1535"),
    (lambda u, y: jh.hinf_from_records(u + 0j, y), jh.InputError, r"u must be real"),
    (lambda u, y: jh.hinf_from_records(u[None, None], y), jh.ShapeError, r"u must be \(n,\)"),
    (lambda u, y: jh.hinf_from_records(u, y * np.nan), jh.NonFiniteError, r"y has non-finite"),
    (lambda u, y: jh.hinf_from_records(u, y, periods=7), jh.InputError,
     r"periods=7 does not divide the record length 1536"),
    (lambda u, y: jh.hinf_from_records(u, y, periods=256), jh.InputError,
     r"a period of 6 samples is too short"),
    (lambda u, y: jh.hinf_from_records(u, y, periods=0), jh.InputError, r"periods"),
    (lambda u, y: jh.hinf_from_records(u, y, bins=[5, 200]), jh.InputError,
     r"bins= 5:200 goes past the last line below Nyquist, 127"),
    (lambda u, y: jh.hinf_from_records(u, y, bins=[9, 5, 7]), jh.InputError,
     r"bins= must be increasing"),
    (lambda u, y: jh.hinf_from_records(u, y, bins=[1.5, 2.5]), jh.InputError,
     r"bins= must be a non-empty sequence of integer"),
    (lambda u, y: jh.hinf_from_records(u, y, window=100), jh.InputError,
     r"window=100 needs 2 N_W \+ 1 = 201 lines .* 127 line"),
    (lambda u, y: jh.hinf_from_records(u, y, orders=(2, 2)), jh.InputError,
     r"orders= for lrm takes \(numerator, denominator, transient\)"),
    (lambda u, y: jh.hinf_from_records(u, y, method="lpm", orders=(1, 2, 3)), jh.InputError,
     r"orders= for lpm takes order or \(order, transient\)"),
    (lambda u, y: jh.hinf_from_records(u, y, method="arx"), jh.InputError, r"method"),
    (lambda u, y: jh.hinf_from_records(u, y, peak="best"), jh.InputError, r"peak"),
    (lambda u, y: jh.hinf_from_records(u, y, dt=-1.0), jh.InputError, r"dt= must be a positive number"),
    (lambda u, y: jh.hinf_from_records(0 * u, y), jh.InputError, r"the input u is zero"),
    (lambda u, y: jh.hinf_from_records(u, y, window=3, orders=(9, 9, 9)), jh.InputError,
     r"the local lrm models cannot be fitted"),
    (lambda u, y: jh.detect_periods(u + 0j), jh.ShapeError, r"u must be a real"),
    (lambda u, y: jh.detect_periods(u * np.inf), jh.NonFiniteError, r"u"),
    (lambda u, y: jh.detect_periods(u, min_period=0), jh.InputError, r"min_period"),
    (lambda u, y: jh.detect_lines(u[0]), jh.ShapeError, r"U must be \(\.\.\., q, N\)"),
    (lambda u, y: jh.detect_lines(u, threshold_db=0), jh.InputError, r"threshold_db"),
    (lambda u, y: jh.band_edge_warning([], 64, 0, 0.1), jh.ShapeError, r"bins must be"),
    (lambda u, y: jh.band_edge_warning([3, 4], 64, 2, 0.1), jh.InputError, r"k must index"),
    (lambda u, y: jh.band_edge_warning([3, 4], 0, 0, 0.1), jh.InputError, r"N"),
])  # fmt: skip
def test_mistakes_name_the_argument(records, call, error, pattern):
    u, y = records
    with pytest.raises(error, match=pattern):
        call(u, y)


def test_jax_arrays_are_accepted(records, estimate):
    u, y = records
    est = jh.hinf_from_records(jax.numpy.asarray(u), jax.numpy.asarray(y), dt=DT,
                               sensitivity=False)  # fmt: skip
    assert est.gamma == estimate.gamma


def test_the_printed_result_says_whether_it_can_be_trusted():
    """``print(est)`` and ``repr(est)`` name the checks' verdicts and how many warnings there
    are, with the start of the first: a number is never printed without them."""
    u, y = _records()
    est = jh.hinf_from_records(u, y + np.linspace(0, 0.5, y.shape[-1]), dt=DT,
                               sensitivity=False)  # fmt: skip
    line = repr(est)
    assert "periodic=False" in line and "model_dependent=None" in line, line
    assert f"warnings=({len(est.warnings)}) 'the record is not periodic" in line, line
    assert len(line) < 240 and "\n" not in line
    table = str(est)
    assert any(ln.split()[:2] == ["warnings", f"({len(est.warnings)})"]
               for ln in table.splitlines()), table
