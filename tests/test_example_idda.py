"""examples/idda_trms.py runs end to end with --quick and prints/writes what it promises."""

from __future__ import annotations

import re

import pytest
from test_examples import run_example  # one subprocess harness for every example

pytestmark = pytest.mark.slow


def test_idda_trms_quick(tmp_path):
    out = run_example("idda_trms.py", tmp_path)
    for png in ("fig2_nn_training.png", "fig3_J1.png", "fig4_J2.png", "fig5_constrained.png"):
        assert (tmp_path / png).stat().st_size > 10_000, png
    # the NN gradient on the twin rotor at rho0 points the right way (angle below 5 deg)
    row = next(ln for ln in out.splitlines() if ln.startswith("| TRMS | none | 0.001 |"))
    angles = [float(c.split("/")[0]) for c in row.strip("|").split("|")[-1].split()]
    assert angles and max(angles) < 5.0, row
    # Table 1 analogue: the NN-tuned J1 controller improves on rho0 (J1 2.12e-4)
    j1 = next(ln for ln in out.splitlines() if ln.startswith("| J1 | nn |"))
    assert float(j1.split("|")[6]) < 1.2e-4, j1
    # beyond the paper: ARX models on prefiltered data reach the exact-gradient J1 (9.96e-5)
    arx = next(ln for ln in out.splitlines() if ln.startswith("| J1 | arx |"))
    assert float(arx.split("|")[6]) < 1.0e-4, arx
    assert "[holds] arx+sg gradient: (38) for J2" in out
    assert "| sd | nn | model |" in out and "| bfgs | nn | model |" in out
    assert "| bfgs | arx+sg | model |" in out
    # J2 with the paper's alpha (1 % step): lower (38) than J1 with the NN gradient
    assert "[holds] nn gradient: (38) for J2" in out
    # constrained case, BFGS with d u / d rho from the PI law: final Delta u within bounds
    row = next(ln for ln in out.splitlines() if ln.startswith("| bfgs | nn | controller |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[8] != "None" and float(cells[9]) <= 0.02, row
    for scenario in ("NN init", "NN init, safeguard", r"rho0 \+-3%, ARX"):
        assert re.search(rf"^\| {scenario} \| [0-9.e+-]+ \| [0-9.e+-]+ \|", out, re.M), scenario
    assert re.search(r"^\| ift \| 9 \|", out, re.M) and re.search(r"^\| spsa \| 17 \|", out, re.M)
    assert re.search(r"runtime: [0-9.]+ s", out)
