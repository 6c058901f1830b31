"""``jaxhinf montecarlo CONFIG`` and ``jaxhinf avis`` end to end, and every user mistake."""

import json
import re

import numpy as np
import pytest
from check_avis_report import check as check_avis_report

from jaxhinf._cli import main

SMALL = {"study": "power_iteration", "system": "two_mass", "n": 24, "N": 128, "n_iter": 4,
         "snr": 100, "batch_size": 8}  # fmt: skip


def _write(path, config):
    path.write_text(json.dumps(config))
    return path


def test_montecarlo_json_runs_writes_and_resumes(tmp_path, capsys):
    cfg = _write(tmp_path / "s.json", {**SMALL, "checkpoint": "ck"})
    out = tmp_path / "out"
    assert (
        main(["montecarlo", str(cfg), "--out", str(out), "--no-progress", "--bootstrap", "50"]) == 0
    )
    text = capsys.readouterr().out
    assert "| `gamma` | 24 | 0 |" in text and "24 realizations (0 from the checkpoint)" in text
    for f in ("summary.md", "summary.json", "results.npz", "montecarlo.png"):
        assert (out / f).stat().st_size > 100, f
    summary = json.loads((out / "summary.json").read_text())
    gamma = np.load(out / "results.npz")["gamma"]
    assert gamma.shape == (24,) and np.isclose(summary["fields"]["gamma"]["mean"], gamma.mean())
    assert (tmp_path / "ck" / "manifest.json").exists()  # relative to the config file
    # the second run finds every realization in the checkpoint
    assert main(["montecarlo", str(cfg), "--no-progress", "--bootstrap", "50"]) == 0
    assert "24 realizations (24 from the checkpoint)" in capsys.readouterr().out


def test_montecarlo_toml_lrm_peak_with_a_system_file(tmp_path, capsys):
    np.savez(tmp_path / "g.npz", A=[[1.6, -0.8], [1.0, 0.0]], B=[[1.0], [0.0]],
             C=[[0.1, 0.05]], D=[[0.0]], dt=1.0)  # fmt: skip
    (tmp_path / "s.toml").write_text(
        'study = "lrm_peak"\nsystem = {file = "g.npz"}\nn = 8\nN = 128\nnoise_std = 0.001\n'
        "n_window = 6\norders = [2, 2, 2]\nbatch_size = 8\n"
    )
    assert main(["montecarlo", str(tmp_path / "s.toml"), "--no-progress", "--bootstrap", "50"]) == 0
    text = capsys.readouterr().out
    row = next(line for line in text.splitlines() if line.startswith("| `gamma_inter` |"))
    mean = float(row.split("|")[4].split("±")[0])
    assert abs(mean - 1.63947) < 0.01 * 1.63947  # hinf_norm (SLICOT) of this resonance


@pytest.mark.parametrize(
    "content, suffix, message",
    [
        (None, ".json", "does not exist"),
        ("{}", ".yaml", "must be a .json or .toml file"),
        ("{not json", ".json", "is not valid JSON"),
        ("[1, 2]", ".json", "must hold a table"),
        (json.dumps({**SMALL, "nn": 3}), ".json", r"unknown setting\(s\) \['nn'\]"),
        (json.dumps({**SMALL, "study": "x"}), ".json", "study must be one of"),
        (json.dumps({k: v for k, v in SMALL.items() if k != "N"}), ".json", "lacks 'N'"),
        (json.dumps({**SMALL, "system": "three_mass"}), ".json", "system must be"),
        (json.dumps({**SMALL, "system": {"file": "nope.npz"}}), ".json", "does not exist"),
        (json.dumps({**SMALL, "truth": "exact"}), ".json", "truth must be"),
        (json.dumps({**SMALL, "snr": None}), ".json", "needs noise_std= or snr="),
        (json.dumps({**SMALL, "method": "newton"}), ".json", "method"),
        (json.dumps({**SMALL, "study": "lrm_peak", "snr": 1}), ".json", "unknown setting"),
    ],
)
def test_montecarlo_user_errors_are_one_line(tmp_path, capsys, content, suffix, message):
    cfg = tmp_path / f"s{suffix}"
    if content is not None:
        cfg.write_text(content)
    assert main(["montecarlo", str(cfg), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jaxhinf montecarlo: error:") and "\n" not in err
    assert re.search(message, err), err


def test_montecarlo_bad_options_and_system_file(tmp_path, capsys):
    cfg = _write(tmp_path / "s.json", SMALL)
    assert main(["montecarlo", str(cfg), "--n", "0"]) == 2
    assert "expected a positive integer" in capsys.readouterr().err
    np.savez(tmp_path / "g.npz", A=[[0.5]])
    _write(cfg, {**SMALL, "system": {"file": "g.npz"}})
    assert main(["montecarlo", str(cfg), "--no-progress"]) == 2
    assert "lacks ['B', 'C', 'D', 'dt']" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.mainjob
def test_avis_main_job_quick_writes_the_report_table_one_and_figures(tmp_path, capsys, monkeypatch):
    """``jaxhinf avis --quick --out DIR``: the study of examples/avis_uncertainty.py (a thin
    wrapper of the same ``jaxhinf.robust.avis_study`` and ``write_avis_report``)."""
    monkeypatch.chdir(tmp_path)  # no --out: the report goes to ./avis-report, and it says so
    assert main(["avis", "--quick", "--samples", "20"]) == 0
    text = capsys.readouterr().out
    out = tmp_path / "avis-report"
    assert f"the report goes to {out}" in text
    for method in ("SLICOT AB13DD", "FRF grid", "LRM", "Procedure 2 (paper)",
                   "Procedure 2 (lanczos)"):  # fmt: skip
        assert re.search(rf"^\| {re.escape(method)}", text, re.M), method
    assert "| C_RP |" in text
    check_avis_report(out)  # the checks CI runs on the full study's report


def test_avis_user_errors(capsys):
    assert main(["avis", "--snr", "-1"]) == 2
    assert "--snr must be > 0" in capsys.readouterr().err
    assert main(["avis", "--fit", "magic"]) == 2
    assert "invalid choice" in capsys.readouterr().err
    assert main(["avis", "--samples", "0"]) == 2
    assert "expected a positive integer" in capsys.readouterr().err


def test_avis_out_must_be_a_directory(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["avis", "--out", str(tmp_path / "file")]) == 2
    assert (
        capsys.readouterr().err
        == f"jaxhinf avis: error: --out {tmp_path / 'file'}: exists and is not a directory\n"
    )


@pytest.mark.parametrize("command", ["montecarlo", "avis"])
def test_help(command, capsys):
    assert main([command, "--help"]) == 0
    assert f"usage: jaxhinf {command}" in capsys.readouterr().out


def test_avis_numeric_failure_names_the_stage(monkeypatch, capsys, tmp_path):
    """A failure inside the study is an internal failure (exit 1) naming the stage, never a
    one-line 'user error' (numpy's LinAlgError is a ValueError)."""
    from jaxhinf.robust._avis_study import _setup

    def broken(*args, **kwargs):
        raise np.linalg.LinAlgError("Array must not contain infs or NaNs")

    monkeypatch.setattr(_setup, "control_relevant_fit", broken)  # where the study calls it
    assert main(["avis", "--quick", "--out", str(tmp_path / "r")]) == 1
    err = capsys.readouterr().err
    assert err.startswith(
        "jaxhinf avis: internal failure in stage 'nominal model P^ (25)': LinAlgError: Array "
        "must not contain infs or NaNs\n"
    )
    assert "--debug" in err and "jax " in err


@pytest.mark.parametrize("change", [{"n_iter": 2}, {"snr": 10}, {"N": 64}])
def test_montecarlo_resume_with_an_edited_config_is_refused(tmp_path, capsys, change):
    cfg = _write(tmp_path / "s.json", {**SMALL, "checkpoint": "ck"})
    assert main(["montecarlo", str(cfg), "--no-progress", "--bootstrap", "20"]) == 0
    capsys.readouterr()
    _write(tmp_path / "s.json", {**SMALL, "checkpoint": "ck", **change})
    assert main(["montecarlo", str(cfg), "--no-progress", "--bootstrap", "20"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxhinf montecarlo: error: checkpoint") and "another study" in err
    assert err.count("\n") == 1
