"""Procedure 4 from the README's text: the recipe's commands (``campaign systems`` for the AVIS
files, init, next/simulate/tell, ``report --reference-plant``) run as written, with a smaller N
and fewer iterations; the report's reference ``||Delta_o||_inf`` equals the peak of (29)
evaluated from frequency responses in numpy (no state-space Delta_o, no SLICOT), and the
unweighted Delta_o of a campaign is named apart from the weighted one of ``jaxhinf avis``.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from _campaign_steps import cli, ok
from _reference import SUBPROCESS_TIMEOUT
from scipy.optimize import minimize_scalar

import jaxhinf as jh
from jaxhinf import robust

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
SH = re.findall(r"^```sh\n(.*?)^```", README, re.M | re.S)
RECIPE = next(block for block in SH if "--procedure 4" in block)


def _commands(block: str, iterations: int, samples: int) -> list[str]:
    """The recipe's commands in order, the ``for k in $(seq ...)`` loop unrolled, with
    ``--iterations`` and ``--samples`` replaced (the loop's count scaled with the iterations)."""
    lines = [ln.split("  #")[0].strip() for ln in block.strip().splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith("#")]
    old = int(re.search(r"--iterations (\d+)", block).group(1))
    out, loop = [], None
    for ln in lines:
        ln = re.sub(r"--iterations \d+", f"--iterations {iterations}", ln)
        ln = re.sub(r"--samples \d+", f"--samples {samples}", ln)
        if m := re.fullmatch(r"for k in \$\(seq -f %04g 1 (\d+)\); do", ln):
            n = int(m.group(1))
            assert n % old == 0, ln
            loop = (n // old * iterations, [])
        elif ln == "done":
            for k in range(1, loop[0] + 1):
                out += [c.replace("$k", f"{k:04d}") for c in loop[1]]
            loop = None
        elif loop is not None:
            loop[1].append(ln)
        else:
            out.append(ln)
    assert loop is None and all(c.startswith("jaxhinf ") for c in out), out
    return out


def _frf(sys_, z):
    """``C (z I - A)^{-1} B + D`` at each ``z``, in numpy: ``(K, p, q)``."""
    A, B, C, D = (np.asarray(getattr(sys_, k)) for k in "ABCD")
    eye = np.eye(A.shape[0])
    return np.stack([C @ np.linalg.solve(zk * eye - A, B) + D for zk in z])


def _delta_peak(P_o, P_hat, C) -> float:
    """``max_w sigma_max(Delta_o)``, Delta_o = D_c^{-1} (I + P_o C)^{-1} (P_o - P^) D^ (29), from
    the frequency responses of the factors of the unweighted dual-Youla set: a dense grid,
    then a bounded scalar search around its largest value."""
    ms = robust.dual_youla(P_hat, C)
    p, q = P_hat.shape
    nd, ncdc = ms.model.stacked, ms.controller.stacked  # [N^; D^], [N_c; D_c]

    def sigma(w):
        z = np.exp(1j * np.atleast_1d(w))
        Po, Ph, Cz = _frf(P_o, z), _frf(P_hat, z), _frf(C, z)
        Dh, Dc = _frf(nd, z)[:, p:], _frf(ncdc, z)[:, q:]
        out = []
        for k in range(len(z)):
            loop = np.linalg.solve(np.eye(p) + Po[k] @ Cz[k], (Po[k] - Ph[k]) @ Dh[k])
            out.append(np.linalg.svd(np.linalg.solve(Dc[k], loop), compute_uv=False)[0])
        return np.array(out)

    grid = np.linspace(1e-4, np.pi - 1e-4, 6000)
    s = sigma(grid)
    k = int(np.argmax(s))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    best = minimize_scalar(lambda w: -sigma(w)[0], bounds=(lo, hi), method="bounded",
                           options={"xatol": 1e-12})  # fmt: skip
    return max(float(-best.fun), float(s[k]))


def test_the_readme_recipe_runs_and_reports_the_unweighted_reference(tmp_path, monkeypatch):
    commands = _commands(RECIPE, iterations=1, samples=256)
    assert commands[0].startswith("jaxhinf campaign systems")
    assert commands[-1].startswith("jaxhinf campaign report") and "--reference-plant" in commands[-1]
    monkeypatch.chdir(tmp_path)
    outs = [ok(*shlex.split(c)[1:]) for c in commands]
    assert "finished" in outs[-2], outs[-2]  # the last tell: the campaign has finished
    systems = shlex.split(commands[0])[3]
    init = shlex.split(commands[1])
    run = Path(init[3])
    report = json.loads((run / "report.json").read_text())
    ref = report["reference"]

    # the reference is the norm of the unweighted Delta_o of the files the campaign runs on
    P_o = jh.plants.avis(output="zphi")
    C = jh.load_system(Path(systems) / "controller.npz")
    P_hat = jh.load_system(Path(systems) / "model.npz")
    assert P_hat.n_states == 8 and C.shape == (2, 2)
    peak = _delta_peak(P_o, P_hat, C)
    print(f"report's reference {ref['hinf_norm']:.9g}, numpy FRF peak of (29) {peak:.9g}")
    assert abs(ref["hinf_norm"] - peak) <= 1e-6 * peak
    assert 25 < peak < 35  # the AVIS value: 30.2
    assert ref["finite_time_norm"] <= ref["hinf_norm"] * (1 + 1e-9) and ref["N"] == 256
    assert ref["estimate_over_hinf_norm"] == pytest.approx(report["gamma"] / ref["hinf_norm"])
    assert 0 < report["gamma"] <= ref["finite_time_norm"] * 1.05  # a lower bound, noise aside
    # the systems command printed the same value
    assert f"||Delta_o||_inf = {ref['hinf_norm']:.6g}" in outs[0]

    # named apart: the campaign's Delta_o is the unweighted one, jaxhinf avis's the weighted one
    from jaxhinf._cli._campaign_systems import UNWEIGHTED
    from jaxhinf.robust._avis_study._setup import WEIGHTED

    assert report["estimated"] == UNWEIGHTED == ref["system"]
    assert "unweighted" in UNWEIGHTED and "W = V = I" in UNWEIGHTED
    assert "unweighted" not in WEIGHTED and "weighted" in WEIGHTED
    md = (run / "report.md").read_text()
    assert UNWEIGHTED in md and "not the weighted Delta_o" in md
    assert f"{ref['hinf_norm']:.6g}" in md
    assert "unweighted" in ok("campaign", "status", run, "--plot", tmp_path / "s.png")


def test_systems_from_mat_and_python_control(tmp_path):
    """A .mat with only A, B, C, D (and --dt), a .mat with Ts, python-control objects through
    jh.save_system; the written files are the same systems, and the value printed is (29)'s."""
    import control

    P_o = jh.plants.two_mass()
    P_hat = robust.balanced_truncation(P_o, 2)
    K = control.tf([[[0.02, -0.018], [0.0]], [[0.0], [0.02, -0.018]]],
                   [[[1.0, -0.5], [1.0]], [[1.0], [1.0, -0.5]]], P_o.dt)  # fmt: skip
    scipy.io.savemat(tmp_path / "P.mat", {k: np.asarray(getattr(P_o, k)) for k in "ABCD"})
    scipy.io.savemat(tmp_path / "Phat.mat",
                     {**{k: np.asarray(getattr(P_hat, k)) for k in "ABCD"}, "Ts": P_o.dt})  # fmt: skip
    jh.save_system(tmp_path / "K.npz", K)
    out = ok("campaign", "systems", tmp_path / "sys", "--plant", tmp_path / "P.mat", "--controller",
             tmp_path / "K.npz", "--model", tmp_path / "Phat.mat", "--dt", P_o.dt)  # fmt: skip
    for name, sys_ in (("plant", P_o), ("model", P_hat), ("controller", jh.as_statespace(K))):
        got = jh.load_system(tmp_path / "sys" / f"{name}.npz")
        w = np.linspace(0.01, 3.0, 7)
        assert got.dt == P_o.dt
        np.testing.assert_allclose(np.asarray(jh.freqresp(got, w)), np.asarray(jh.freqresp(sys_, w)),
                                   rtol=1e-12, atol=1e-14)  # fmt: skip
    gamma = float(re.search(r"\|\|Delta_o\|\|_inf = ([0-9.e+-]+)", out).group(1))
    assert gamma == pytest.approx(_delta_peak(P_o, P_hat, jh.as_statespace(K)), rel=1e-5)

    # python-control with an unspecified sample time: refused without dt=, kept with it
    Kt = control.ss(0.5, 1.0, 0.02, 0.0, True)
    with pytest.raises(jh.InputError, match="unspecified"):
        jh.save_system(tmp_path / "k.npz", Kt)
    jh.save_system(tmp_path / "k.npz", Kt, dt=P_o.dt)
    assert jh.load_system(tmp_path / "k.npz").dt == P_o.dt
    with pytest.raises(jh.InputError, match="discrete-time"):
        jh.save_system(tmp_path / "c.npz", control.tf([1.0], [1.0, 1.0]))


@pytest.mark.parametrize("argv, message", [
    (["--plant", "two_mass", "--order", "2"], "--controller FILE is needed"),
    (["--plant", "avis"], "give --model FILE, or --order K"),
    (["--model", "M.mat", "--controller", "M.mat"], "no sample time"),
    (["--order", "2", "--controller", "M.mat"], "--order K reduces --plant"),
])  # fmt: skip
def test_systems_refusals_write_nothing(tmp_path, argv, message):
    scipy.io.savemat(tmp_path / "M.mat", {"A": [[0.5]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]]})
    argv = [str(tmp_path / a) if a.endswith(".mat") else a for a in argv]
    rc, _, err = cli("campaign", "systems", tmp_path / "sys", *argv)
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "sys").exists()


def test_systems_refuses_a_controller_that_does_not_stabilize_the_model(tmp_path):
    P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=0.01)
    jh.save_system(tmp_path / "P.npz", P)
    jh.save_system(tmp_path / "C.npz", jh.StateSpace(np.zeros((0, 0)), np.zeros((0, 1)),
                                                     np.zeros((1, 0)), [[-3.0]], dt=0.01))  # fmt: skip
    rc, _, err = cli("campaign", "systems", tmp_path / "sys", "--model", tmp_path / "P.npz",
                     "--controller", tmp_path / "C.npz")  # fmt: skip
    assert rc == 2 and "stabilize" in err, err
    assert not (tmp_path / "sys").exists()


@pytest.mark.slow
def test_the_readme_recipe_runs_verbatim_in_a_shell(tmp_path):
    """The block exactly as the README prints it, in bash, with the installed console script."""
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    proc = subprocess.run(["bash", "-euc", RECIPE], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=SUBPROCESS_TIMEOUT)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(next(tmp_path.glob("*/report.json")).read_text())
    assert report["reference"]["hinf_norm"] == pytest.approx(30.206, rel=1e-4)
    print(f"estimate {report['gamma']:.6g}, reference {report['reference']['hinf_norm']:.6g}")
