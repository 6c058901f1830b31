"""A power campaign says whether its estimate converged and what could make it wrong (issue 27):
``status``, ``report.md`` and ``report.json``; Procedure 1 reports the records' own norm ratio."""

from __future__ import annotations

import json

import control
import jax
import numpy as np
import scipy.linalg
from _campaign_steps import DT, ok, step

import jaxhinf as jh
from jaxhinf._campaign._files import read_signals


def _mode_plant(tmp_path, freq_hz=50.0, zeta=0.02):
    """A lightly damped mode sampled at 1 kHz (tau = 1 / (zeta wn dt) = 159 samples at 50 Hz)."""
    wn = 2 * np.pi * freq_hz
    G = control.c2d(control.ss(control.tf([wn**2], [1, 2 * zeta * wn, wn**2])), DT, "zoh")
    A, B, C, D = (np.asarray(M, float) for M in (G.A, G.B, G.C, G.D))
    path = tmp_path / "plant.npz"
    jh.save_system(path, jh.StateSpace(A, B, C, D, dt=DT))
    return (A, B, C, D), path


def _run(tmp_path, name, plant_file, N, n_iter, method="paper"):
    d = tmp_path / name
    ok("campaign", "init", d, "--procedure", 1, "--inputs", 1, "--outputs", 1, "--samples", N,
       "--dt", DT, "--iterations", n_iter, "--method", method, "--seed", 5)  # fmt: skip
    while step(d, plant_file):
        pass
    status = ok("campaign", "status", d)
    ok("campaign", "report", d)
    return d, status, json.loads((d / "report.json").read_text()), (d / "report.md").read_text()


def test_a_campaign_stopped_early_says_not_converged(tmp_path):
    _, plant = _mode_plant(tmp_path)
    d, status, rep, md = _run(tmp_path, "c", plant, 256, 3)
    assert rep["converged"] is False and rep["status"] == "max_iter"
    assert any("not converged" in w for w in rep["warnings"])
    line = next(ln for ln in status.splitlines() if ln.strip().startswith("converged"))
    assert line.split()[1] == "no"
    assert "**no**" in md and "## Warnings" in md and "not converged" in md
    assert "![convergence](convergence.png)" in md and (d / "convergence.png").stat().st_size > 5000
    # the history table has one row per iteration, with (17) beside the reported ratio
    rows = [ln for ln in md.splitlines() if ln.startswith("| ") and ln[2].isdigit()]
    assert len(rows) == 3 and all(ln.count("|") == 5 for ln in rows)


def test_a_converged_campaign_says_so_and_agrees_with_the_records_and_power_iteration(tmp_path):
    # tau = 64 samples, N = 32 tau: the finite-time norm is within 1 % of the H-infinity norm
    abcd, plant = _mode_plant(tmp_path, freq_hz=50.0, zeta=0.05)
    N = 2048
    d, status, rep, md = _run(tmp_path, "c", plant, N, 30)
    assert rep["converged"] is True and not rep["warnings"]
    line = next(ln for ln in status.splitlines() if ln.strip().startswith("converged"))
    assert line.split()[1] == "yes" and "warning" not in status
    assert "None." in md.split("## Warnings")[1].split("##")[0]
    # the reported history is each experiment's own ||y|| / ||u||, read from the files
    ratios = []
    records = jh.Campaign(d).accepted_records()[:, 0]
    for k, y in enumerate(records, 1):
        u = read_signals(d / "excitations" / f"exc-{k:04d}.csv", N, 1).signals["u1"]
        ratios.append(np.linalg.norm(y) / np.linalg.norm(u))
    np.testing.assert_allclose(rep["history"], ratios, rtol=1e-9)
    # ... and that of power_iteration from the same initial input on the same plant
    exp = jh.Experiment.from_system(jh.StateSpace(*abcd, dt=DT), N)
    ref = jh.power_iteration(exp, jax.random.normal(jax.random.PRNGKey(5), (1, N)), n_iter=30)
    np.testing.assert_allclose(rep["history"], np.asarray(ref.history), rtol=1e-9)
    np.testing.assert_allclose(rep["paper_history"], np.asarray(ref.paper_history), rtol=1e-6)
    # within 2 % of the finite-time norm (dense SVD), never above
    h = np.asarray(jh.markov(jh.StateSpace(*abcd, dt=DT), N))[:, 0, 0]
    s = np.linalg.svd(np.tril(scipy.linalg.toeplitz(h)), compute_uv=False)[0]
    assert 0.98 * s <= rep["gamma"] <= s * (1 + 1e-9)


def test_a_short_record_is_named_in_the_report(tmp_path):
    _, plant = _mode_plant(tmp_path)  # tau = 159 samples: N = 512 is ~20 % short
    _, status, rep, md = _run(tmp_path, "c", plant, 512, 12, method="lanczos")
    assert rep["shortfall"] > 0.1
    assert any("short for the peak" in w and "N = 512" in w for w in rep["warnings"])
    assert "short for the peak" in status and "short for the peak" in md
    assert "paper_history" not in rep  # lanczos has no published estimator
