"""examples/lrm_kyp_msd.py runs end to end with --quick and reproduces Table I's claim."""

from __future__ import annotations

import re

import pytest
from test_examples import run_example  # one subprocess harness for every example

pytestmark = pytest.mark.slow  # 45-70 s on two cores


def _row(out: str, name: str) -> list[str]:
    line = next(ln for ln in out.splitlines() if ln.startswith(f"| {name} |"))
    return [c.strip() for c in line.strip("|").split("|")]


def test_lrm_kyp_msd_quick(tmp_path):
    out = run_example("lrm_kyp_msd.py", tmp_path)
    assert (tmp_path / "lrm_kyp_msd.png").stat().st_size > 10_000
    # the setup: stable loops, Delta_o realized as the formula says, peak between two lines
    assert re.search(r"stable: C_exp True, loop with P_o True, loop with P_hat True, "
                     r"Delta_o True", out)  # fmt: skip
    assert float(re.search(r"realization vs formula: max rel\. error ([0-9.e+-]+)", out)[1]) < 1e-8
    line = float(re.search(r"= line ([0-9.]+) \(lines", out)[1])
    assert 0.3 < line % 1 < 0.7
    # Table I: the certified inter-grid estimate is within 0.1 dB, the at-grid one misses
    inter = float(_row(out, "inter-grid (local models, LMI-certified)")[-1])
    at_grid = float(_row(out, "at-grid (lines only)")[-1])
    assert abs(inter) <= 0.1, inter
    assert at_grid <= -1.0, at_grid
    # the same over the noise realizations (mean error)
    assert abs(float(_row(out, "inter-grid (fast)")[1])) <= 0.1
    assert float(_row(out, "at-grid")[1]) <= -1.0
    # every certified LMI bound is >= the level-set value and within 1e-6 relative of it
    m = re.search(r"certified LMIs: (\d+) of (\d+)", out)
    assert int(m[1]) >= 1 and m[1] == m[2], m[0]
    m = re.search(r"fast lower bound - 1: min ([0-9.e+-]+), max ([0-9.e+-]+)", out)
    assert 0.0 <= float(m[1]) <= float(m[2]) <= 1e-6, m[0]
