"""The ``jaxhinf`` command line: subcommands, reports, and one-line errors for user mistakes."""

import io
import json
import re
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.signal
from _reference import SUBPROCESS_TIMEOUT

import jaxhinf as jh
from jaxhinf._cli import COMMANDS, main
from jaxhinf._cli import _bench as cli_bench
from jaxhinf._cli import _estimate as cli_estimate

DATA = Path(__file__).parent / "data" / "exdata_ol.mat"
REAL = ["--data", str(DATA), "--input", "iq_ref", "--output", "theta_s", "--periods", "20"]
# the simulated records use the real data's design (N = 1000, lines 5..450, fs = 2 kHz), so
# every fit below has the same shapes and JAX compiles the local-model kernels once
FS, N, P, LINES = 2000.0, 1000, 3, np.arange(5, 451)


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def user_error(capsys, command, pattern, *argv):
    """Run ``argv``; assert exit status 2 and one line ``jaxhinf <command>: error: ...``."""
    rc, out, err = run(capsys, *argv)
    lines = err.strip().splitlines()
    assert rc == 2, (rc, out, err)
    assert len(lines) == 1 and lines[0].startswith(f"jaxhinf {command}: error: "), err
    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in err and out == ""
    return lines[0]


@pytest.fixture(scope="module")
def resonance(tmp_path_factory):
    """A lightly damped resonance between two lines, measured over P periods, as npz and csv.

    Built with scipy and numpy (no JAX compilation): ZOH discretization, a random-phase
    multisine on ``LINES``, and ``lfilter``; the truth is SLICOT's norm of the same system.
    """
    f0, zeta = 100.9, 0.02  # 2 Hz lines: the peak lies between lines 50 and 51
    w0 = 2 * np.pi * f0
    A, B = np.array([[0, 1], [-(w0**2), -2 * zeta * w0]]), np.array([[0], [w0**2]])
    C, D = np.array([[1.0, 0.0]]), np.zeros((1, 1))
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, C, D), 1 / FS, method="zoh")
    rng = np.random.default_rng(0)
    spectrum = np.zeros(N // 2 + 1, complex)
    spectrum[LINES] = np.exp(2j * np.pi * rng.random(LINES.size))
    period = np.fft.irfft(spectrum, N)
    u = np.tile(period / np.std(period), P)
    num, den = scipy.signal.ss2tf(Ad, Bd, C, D)
    y = scipy.signal.lfilter(num[0], den, u)
    y = y + 1e-3 * np.std(y) * rng.standard_normal(y.shape)
    folder = tmp_path_factory.mktemp("resonance")
    np.savez(folder / "rec.npz", u=u, y=y, fs=FS)
    np.savetxt(
        folder / "rec.csv", np.stack([u, y], 1), delimiter=",", header="force,pos", comments=""
    )
    truth = jh.hinf_norm(jh.StateSpace(Ad, Bd, C, D, dt=1 / FS), method="slicot")
    return dict(folder=folder, truth=truth, u=u, y=y)


# ----------------------------------------------------------------------------- parser


def test_every_subcommand_has_help_and_the_version_is_printed(capsys):
    rc, out, _ = run(capsys, "--help")
    assert rc == 0
    for name, _add, _run in COMMANDS:
        assert name in out
        rc, sub, _ = run(capsys, name, "--help")
        assert rc == 0 and sub.startswith(f"usage: jaxhinf {name}"), sub
    rc, out, _ = run(capsys, "estimate", "--help")
    for option in ("--data", "--input", "--periods", "--bins", "--orders", "--peak", "--json"):
        assert option in out
    rc, out, _ = run(capsys, "--version")
    assert rc == 0 and out.strip() == f"jaxhinf {jh.__version__}"


def test_console_entry_runs_as_a_module():
    out = subprocess.run(
        [sys.executable, "-m", "jaxhinf", "--help"], capture_output=True, text=True, check=False
    )
    assert out.returncode == 0, out.stderr
    assert all(name in out.stdout for name, _a, _r in COMMANDS)


def test_parse_errors_are_one_line(capsys):
    user_error(capsys, "estimate", r"--data", "estimate")  # required
    user_error(capsys, "estimate", r"argument --orders: expected comma-separated integers",
               "estimate", "--data", "x.npz", "--orders", "2,x")  # fmt: skip
    user_error(capsys, "estimate", r"argument --bins: expected FIRST:LAST",
               "estimate", "--data", "x.npz", "--bins", "5-450")  # fmt: skip
    user_error(capsys, "estimate", r"argument --bins: need 1 <= FIRST < LAST",
               "estimate", "--data", "x.npz", "--bins", "450:5")  # fmt: skip
    user_error(capsys, "estimate", r"argument --window: expected a positive integer",
               "estimate", "--data", "x.npz", "--window", "0")  # fmt: skip
    user_error(capsys, "estimate", r"argument --dt: expected a positive number",
               "estimate", "--data", "x.npz", "--dt", "-0.001")  # fmt: skip
    user_error(capsys, "estimate", r"argument --peak: invalid choice",
               "estimate", "--data", "x.npz", "--peak", "exact")  # fmt: skip
    user_error(capsys, "bench", r"unrecognized arguments: --fast",
               "bench", "--fast")  # fmt: skip


def test_internal_failures_are_bug_reports_not_user_errors(monkeypatch, capsys):
    """Exit 1 with the stage, the reason and the versions; ``--debug`` gives the traceback."""
    from jaxhinf._errors import stage

    def bug(args):
        with stage("local models"):
            np.roots([np.nan, 1.0])  # numpy's LinAlgError is a ValueError, not a user mistake

    monkeypatch.setattr(cli_estimate, "estimate", bug)
    assert main(["estimate", "--data", str(DATA)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("jaxhinf estimate: internal failure in stage 'local models': LinAlgError")
    assert "not a mistake in your input" in err and "numpy " in err and "--debug" in err
    with pytest.raises(np.linalg.LinAlgError):
        main(["estimate", "--data", str(DATA), "--debug"])

    def numeric(args):
        raise jh.SolverError("SLICOT AB13DD failed")

    monkeypatch.setattr(cli_estimate, "estimate", numeric)
    assert main(["estimate", "--data", str(DATA)]) == 1
    assert "internal failure: SolverError: SLICOT AB13DD failed" in capsys.readouterr().err

    def user(args):
        raise jh.ShapeError("u must have 2 channels")

    monkeypatch.setattr(cli_estimate, "estimate", user)
    assert main(["estimate", "--data", str(DATA)]) == 2
    assert capsys.readouterr().err == "jaxhinf estimate: error: u must have 2 channels\n"


def test_stage_keeps_the_innermost_label():
    from jaxhinf._errors import stage, stage_of

    with pytest.raises(KeyError) as info:
        with stage("outer"), stage("inner"):
            raise KeyError("x")
    assert stage_of(info.value) == "inner"
    assert stage_of(KeyError("y")) is None


# ----------------------------------------------------------------------------- estimate


@pytest.mark.slow
def test_estimate_on_real_data_with_json_and_plot(capsys, tmp_path):
    rc, out, err = run(capsys, "estimate", *REAL, "--json", tmp_path / "r.json",
                       "--plot", tmp_path / "r.png")  # fmt: skip
    assert rc == 0, err
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["input"] == ["iq_ref"] and r["output"] == ["theta_s"]
    assert (r["N"], r["n_periods"], r["periods_used"], r["dt"]) == (1000, 20, 19, 1 / FS)
    assert r["bins"] == LINES.tolist() and r["bins_source"].startswith("detected")
    assert (r["method"], r["orders"], r["window"]) == ("lrm", [2, 2, 2], 8)
    assert r["peak_method"] == "fast" and r["dof"] == 17 - 8  # 17 lines, 8 parameters
    ig, ag = r["inter_grid"], r["at_grid"]
    assert np.isfinite(ig["gamma"]) and ig["gamma"] >= ag["gamma"] > 0
    assert ig["dB"] == pytest.approx(20 * np.log10(ig["gamma"]))
    # inside the band or half a line (1 Hz) beyond its edges, in Hz
    assert 9.0 - 1e-9 <= ig["frequency"] <= 901.0 and ag["frequency"] in 2.0 * LINES
    assert set(r) >= {"certified", "status", "n_certified", "time_s", "file"}
    assert f"{ig['gamma']:.6g}" in out and f"{ag['gamma']:.6g}" in out and "Hz" in out
    png = (tmp_path / "r.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


@pytest.mark.slow  # an end-to-end command-line run (compilation-bound): .ci/slow
def test_estimate_npz_finds_a_resonance_between_the_lines(capsys, resonance, tmp_path):
    truth = resonance["truth"]
    rc, out, err = run(capsys, "estimate", "--data", resonance["folder"] / "rec.npz",
                       "--periods", P, "--peak", "lmi", "--json", tmp_path / "r.json")  # fmt: skip
    assert rc == 0, err
    r = json.loads((tmp_path / "r.json").read_text())
    ig, ag = r["inter_grid"], r["at_grid"]
    assert r["dt"] == 1 / FS and r["input"] == ["u"] and r["output"] == ["y"]  # defaults
    assert ig["gamma"] == pytest.approx(truth.gamma, rel=0.02)
    assert ig["frequency"] == pytest.approx(truth.frequency * FS / (2 * np.pi), abs=0.2)
    assert ag["gamma"] < 0.95 * truth.gamma  # the lines miss the peak
    assert r["certified"] and r["status"].startswith("certified") and r["n_certified"] >= 1
    assert "certified  yes" in out


def test_estimate_csv_with_named_columns_explicit_bins_and_dt(capsys, resonance, tmp_path):
    truth = resonance["truth"]
    path = resonance["folder"] / "rec.csv"
    base = ["estimate", "--data", path, "--input", "force", "--output", "pos", "--periods", P]
    rc, out, err = run(capsys, *base, "--dt", 1 / FS, "--bins", "5:450")
    assert rc == 0, err
    gamma = float(re.search(r"inter-grid (\S+) \(", out).group(1))
    assert gamma == pytest.approx(truth.gamma, rel=0.02)
    assert "lines 5..450" in out and "given" in out and "Hz" in out
    # no sample time: frequencies in rad/sample
    rc, out, err = run(capsys, *base, "--quiet", "--json", tmp_path / "r.json")
    assert rc == 0 and out == "", err
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["dt"] is None and r["frequency_unit"] == "rad/sample"
    assert r["inter_grid"]["frequency"] == pytest.approx(truth.frequency, abs=0.1 * 2 * np.pi / N)


def test_estimate_lpm_and_multichannel_records(capsys, resonance, tmp_path):
    # (n_experiments, channels, N) variables: two experiments, two outputs named separately
    u, y = resonance["u"], resonance["y"]
    path = tmp_path / "two.npz"
    two = lambda x: np.stack([x, 2 * x])[:, None]  # noqa: E731  (a linear system: 2u gives 2y)
    np.savez(path, u=two(u), y1=two(y), y2=two(-y))
    rc, out, err = run(capsys, "estimate", "--data", path, "--output", "y1,y2", "--dt", 1 / FS,
                       "--method", "lpm", "--orders", "2", "--peak", "grid")  # fmt: skip
    assert rc == 0, err
    assert "output y1,y2 (2 channels), 2 experiment(s)" in out
    assert "lpm, orders (2, 2)" in out
    # lpm's own names, as lpm(order=, transient_order=) takes them
    rc, out, err = run(capsys, "estimate", "--data", path, "--output", "y1,y2", "--dt", 1 / FS,
                       "--method", "lpm", "--order", "2", "--transient-order", "1",
                       "--peak", "grid")  # fmt: skip
    assert rc == 0, err
    assert "lpm, orders (2, 1)" in out
    # the orders of one family are refused for the other, and two spellings at once
    user_error(capsys, "estimate", r"--order is for --method lpm; lrm takes --orders",
               "estimate", "--data", path, "--output", "y1", "--order", "2")  # fmt: skip
    user_error(capsys, "estimate", r"give --orders or --transient-order, not both",
               "estimate", "--data", path, "--output", "y1", "--method", "lpm", "--orders", "2",
               "--transient-order", "1")  # fmt: skip
    user_error(capsys, "estimate", r"argument --order: expected an integer >= 0, got '-1'",
               "estimate", "--data", path, "--order", "-1")  # fmt: skip


# ----------------------------------------------------------------------------- user mistakes


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory, resonance):
    d = tmp_path_factory.mktemp("bad")
    (d / "rec.txt").write_text("u y\n")
    (d / "garbage.mat").write_bytes(b"this is not a MATLAB file at all" * 10)
    (d / "garbage.npz").write_bytes(b"PK\x03\x04 not really a zip")
    (d / "text.csv").write_text("u,y\n1.0,2.0\n3.0,oops\n")
    (d / "noheader.csv").write_text("1.0,2.0\n3.0,4.0\n")
    (d / "empty.csv").write_text("u,y\n")
    u, y = resonance["u"], resonance["y"]
    np.savez(d / "short.npz", u=u, y=y[:-1])
    np.savez(d / "nan.npz", u=u, y=np.where(np.arange(y.size) == 1234, np.nan, y))
    np.savez(d / "tiny.npz", u=u[:40], y=y[:40])
    np.savez(d / "zero.npz", u=np.zeros(64), y=np.zeros(64))
    np.savez(d / "rec.npz", u=u, y=y, fs=FS)
    # files that lie about themselves (issue 17): each is refused before anything is allocated
    with open(d / "bare.npz", "wb") as f:
        np.save(f, u)  # a .npy under a .npz name
    with zipfile.ZipFile(d / "huge.npz", "w") as z:  # a header claiming 10^12 elements
        buf = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            buf, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)}
        )
        z.writestr("u.npy", buf.getvalue())
        z.writestr("y.npy", b"")
    np.savez(d / "complex.npz", u=u + 1j, y=y)
    np.savez(d / "string.npz", u=np.array(["a"] * 64), y=y)
    np.savez(d / "overflow.npz", u=np.full(3000, 1e308), y=y)
    (d / "long.csv").write_text("u" * (2**17 + 10) + ",y\n1,2\n")  # past csv's field limit
    (d / "text.mat").write_text("MATLAB 5.0 MAT-file, but only text after this\n" * 4)
    scipy.io.savemat(d / "ok.mat", {"u": u, "y": y}, do_compression=False)
    mat = bytearray((d / "ok.mat").read_bytes())
    size_at, dims_at = 132, 128 + 8 + 16 + 8  # the first element's byte count and dimensions
    huge_dims = bytearray(mat)
    struct.pack_into("<ii", huge_dims, dims_at, 1, 10**9)
    (d / "hugedims.mat").write_bytes(huge_dims)
    struct.pack_into("<I", mat, size_at, 2**31)
    (d / "hugesize.mat").write_bytes(mat)
    return d


@pytest.mark.parametrize(
    "name, args, pattern",
    [
        ("missing.npz", [], r"missing\.npz: no such file"),
        ("rec.txt", [], r"unsupported file type '\.txt'; expected one of \.npz, \.mat, \.csv"),
        ("garbage.mat", [], r"garbage\.mat: cannot read it as a \.mat file"),
        ("garbage.npz", [], r"cannot read it as a \.npz file"),
        ("text.csv", [], r"cannot read it as a \.csv file .*could not convert string 'oops'"),
        ("noheader.csv", [], r"first row must name the columns"),
        ("empty.csv", [], r"empty\.csv: no data rows below the header row"),
        ("short.npz", [], r"has 1 experiment\(s\) of 3000 samples but the output y has 1 of 2999"),
        ("nan.npz", [], r"variable 'y' contains 1 NaN or Inf value\(s\) \(first at sample 1234"),
        ("rec.npz", ["--output", "pos"], r"no variable 'pos' for the output; the file has: fs, u, y"),
        ("rec.npz", ["--periods", "7"], r"--periods 7 does not divide the record length 3000"),
        ("rec.npz", ["--periods", "3", "--window", "300"], r"--window 300 needs .* 601 lines .* 446"),
        ("rec.npz", ["--orders", "2,2"], r"--orders for lrm takes \(numerator, denominator, transient\)"),
        ("rec.npz", ["--method", "lpm", "--orders", "1,2,3"], r"--orders for lpm takes order"),
        ("rec.npz", ["--periods", "3", "--bins", "5:500"], r"--bins 5:500 goes past .* 499"),
        ("tiny.npz", ["--window", "2"], r"cannot be fitted: no degrees of freedom"),
        ("zero.npz", [], r"is zero: no excited line"),
        ("bare.npz", [], r"bare\.npz: a \.npy file \(one unnamed array\), not a \.npz archive"),
        ("huge.npz", [], r"array 'u' declares shape \(1000000000000,\) .* but holds 0 bytes"),
        ("complex.npz", [], r"variable 'u' \(the default input\) is not an array of real numbers \(complex"),
        ("string.npz", [], r"variable 'u' \(the default input\) is not an array of real numbers \(<U1\)"),
        ("overflow.npz", [], r"the input spectrum overflows \(the largest \|sample\| is 1e\+308\)"),
        ("long.csv", [], r"cannot read the header row as CSV \(field larger than field limit"),
        ("text.mat", [], r"text\.mat: an element at byte 128 declares \d+ bytes, beyond the end"),
        ("hugedims.mat", [], r"declares dimensions \(1, 1000000000\) .* but its element holds"),
        ("hugesize.mat", [], r"declares 2147483648 bytes, beyond the end of the file"),
    ],
)  # fmt: skip
def test_user_mistakes_give_one_clear_line(capsys, bad_files, name, args, pattern):
    user_error(capsys, "estimate", pattern, "estimate", "--data", bad_files / name, *args)


def test_a_missing_variable_lists_the_available_ones(capsys):
    line = user_error(capsys, "estimate", r"default 'u' is not in the file", "estimate",
                      "--data", DATA)  # fmt: skip
    assert "iq_ref" in line and "theta_s" in line and "--input" in line
    user_error(capsys, "estimate", r"variable 'itp' is not a numeric array \(<U1\)", "estimate",
               "--data", DATA, "--input", "iq_ref", "--output", "itp")  # fmt: skip


def test_unwritable_outputs_are_rejected_before_the_computation(capsys, resonance, tmp_path):
    data = ["estimate", "--data", resonance["folder"] / "rec.npz"]
    user_error(capsys, "estimate", r"--json .*r\.json: the directory .*nowhere does not exist",
               *data, "--json", tmp_path / "nowhere" / "r.json")  # fmt: skip
    user_error(capsys, "estimate", r"--plot .*: is a directory", *data, "--plot", tmp_path)
    user_error(capsys, "estimate", r"unknown figure format 'xyz'; expected one of .*png",
               *data, "--plot", tmp_path / "fig.xyz")  # fmt: skip


# ----------------------------------------------------------------------------- bench


def test_bench_lists_and_rejects_unknown_names(capfd):
    assert main(["bench", "--list"]) == 0
    out, _ = capfd.readouterr()
    listed = out.split()
    root = Path(cli_bench.__file__).resolve().parents[2]
    expected = sorted(p.stem for p in (root / "bench").glob("*.py") if not p.stem.startswith("_"))
    assert listed == expected and len(listed) >= 1
    assert main(["bench", "no_such_benchmark"]) == 2
    out, err = capfd.readouterr()
    assert err.strip() == (
        f"jaxhinf bench: error: unknown benchmark(s) no_such_benchmark; available: "
        f"{', '.join(expected)}"
    )


def test_gpu_script_parses_and_runs_the_host_cpu_part_too():
    # bench/gpu.sh runs only where a device is lent; a syntax error there would waste that run
    script = Path(__file__).resolve().parent.parent / "bench" / "gpu.sh"
    subprocess.run(["bash", "-n", script], check=True, timeout=SUBPROCESS_TIMEOUT)
    text = script.read_text()
    assert "JAX_PLATFORMS=cpu" in text and "simulation_cpu_host.json" in text


@pytest.mark.slow
@pytest.mark.parametrize("name", cli_bench.bench_names(Path(__file__).resolve().parent.parent))
def test_bench_harness_runs_at_quick_sizes(name):
    """``python -m bench NAME --quick``: every benchmark runs, checks its answers and writes its
    results (to bench/results/quick/, outside version control), so that the harness cannot rot."""
    root = Path(__file__).resolve().parent.parent
    proc = subprocess.run([sys.executable, "-m", "bench", name, "--quick"], cwd=root,
                          capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert (root / "bench" / "results" / "quick" / f"{name}.json").stat().st_size > 0


def test_bench_needs_a_source_checkout(capsys, monkeypatch, tmp_path):
    site = tmp_path / "site-packages" / "jaxhinf"
    site.mkdir(parents=True)
    with pytest.raises(ValueError, match="lives in bench/ of a source checkout"):
        cli_bench.find_checkout(site, tmp_path)
    (tmp_path / "bench").mkdir()
    (tmp_path / "bench" / "__main__.py").write_text("")
    assert cli_bench.find_checkout(site, tmp_path) == tmp_path.resolve()
    # end to end: an installed package, run from a directory without bench/
    monkeypatch.setattr(cli_bench, "__file__", str(site / "_cli" / "_bench.py"))
    monkeypatch.chdir(site)
    user_error(capsys, "bench", r"run from a checkout of jaxhinf", "bench", "--list")
