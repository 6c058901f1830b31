"""The example scripts run end to end with --quick and produce their figures and tables."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from _gallery_artifacts import keep
from _reference import SUBPROCESS_TIMEOUT

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

pytestmark = pytest.mark.slow


def run_example(name: str, out: Path) -> str:
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_TIMEOUT,
        env=env,
        check=False,
    )
    assert proc.returncode == 0, f"{name} failed:\n{proc.stdout}\n{proc.stderr}"
    keep(name, out, proc.stdout, ["--quick", "--out", "OUT"])  # for the gallery, if asked
    return proc.stdout


def test_noise_study_quick(tmp_path):
    out = run_example("noise_study.py", tmp_path)
    assert (tmp_path / "noise_study.png").stat().st_size > 10_000
    text = (tmp_path / "noise_study.md").read_text()
    assert (tmp_path / "noise_study.json").exists()
    for snr in ("10", "1000"):
        for method in ("paper n=1", "paper n=4", "lanczos n=4"):
            assert re.search(rf"^\| 256 \| {snr} \| {method} \|", out, re.M), (snr, method)
    assert re.search(r"^\| 256 \| 100 \| paper n=4 \|", out, re.M)  # study B
    assert "Claims of Sec. III-C3" in text
    # the estimate from the exact eigenvector is unbiased (the paper's claim 1)
    assert re.search(r"\[holds\] paper n=1: essentially unbiased", out)
    assert re.search(r"\[holds\] paper n=1: variance proportional to lambda_e", out)
    assert re.search(r"\[holds\] paper n=1: std decreases with N", out)
    # the gallery publishes this run: three values of N, and no failing or unchecked claim
    for N in (128, 256, 512):
        assert re.search(rf"^\| {N} \| 10 \| paper n=1 \|", out, re.M), N
    assert "[FAILS]" not in out and "[n/a]" not in out


def test_local_models_quick(tmp_path):
    out = run_example("local_models.py", tmp_path)
    assert (tmp_path / "local_models.png").stat().st_size > 10_000
    err = {}
    for name in ("inter-grid SK", "inter-grid Levy", "at-grid"):
        m = re.search(rf"realizations, {name}: error ([-+0-9.]+) dB mean", out)
        err[name] = float(m.group(1))
    # Table I's claim: the inter-grid estimate is far closer to the true norm than the at-grid one
    assert abs(err["inter-grid SK"]) < 0.1 and err["at-grid"] < -1.0


def test_campaign_avis_quick(tmp_path):
    out = run_example("campaign_avis.py", tmp_path)
    est = float(re.search(r"\|\|Delta_o\|\| estimate ([0-9.]+)", out).group(1))
    truth = float(re.search(r"\|\|Delta_o\|\|_inf = ([0-9.]+)", out).group(1))
    assert "from 15 experiments (3840 samples)" in out  # 3 iterations of 1 + p q = 5
    assert 0.5 * truth < est < 1.02 * truth  # a finite-time (N = 256) lower bound, noisy
    assert len(list((tmp_path / "campaign" / "accepted").glob("rec-*.npz"))) == 15


def test_avis_uncertainty_quick_calls_the_library_and_writes_the_report(tmp_path):
    """The AVIS example runs :func:`jaxhinf.robust.avis_study` and ``write_avis_report`` (what
    ``jaxhinf avis`` runs) and its report passes the checks CI runs on the command's."""
    from check_avis_report import check

    out = run_example("avis_uncertainty.py", tmp_path)
    assert re.search(r"^Procedure 2 \(lanczos\), 10 iterations, N = 1024: ", out, re.M), out
    assert "| C_RP |" in out
    check(tmp_path)
