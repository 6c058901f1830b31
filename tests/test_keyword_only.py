"""Keyword-only options (issue 30, item 6): the first signatures' positional calls still work,
with a FutureWarning naming the keywords to write, and give the same answers."""

from __future__ import annotations

import numpy as np
import pytest

import jaxhinf as jh
from jaxhinf import montecarlo, tuning


def test_positional_options_warn_and_give_the_same_answer():
    sys_ = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=1.0)  # H-inf norm 2 at w = 0
    with pytest.warns(FutureWarning, match=r"hinf_norm: pass method by keyword \(method=\.\.\.\)"):
        old = jh.hinf_norm(sys_, "grid")
    new = jh.hinf_norm(sys_, method="grid")
    assert old.method == new.method == "grid" and float(old.gamma) == float(new.gamma)
    assert abs(float(new.gamma) - 2.0) < 1e-12
    x = np.random.default_rng(0).standard_normal(200)
    with pytest.warns(FutureWarning, match=r"pass n_bootstrap, confidence by keyword"):
        a = montecarlo.bootstrap_ci(x, "mean", 200, 0.9)
    b = montecarlo.bootstrap_ci(x, "mean", n_bootstrap=200, confidence=0.9)
    assert (a.low, a.high) == (b.low, b.high)
    with pytest.warns(FutureWarning, match=r"paper_reference: pass amplitude by keyword"):
        r = tuning.paper_reference(0.1, 0.2)
    np.testing.assert_array_equal(r, tuning.paper_reference(0.1, amplitude=0.2))
    u = np.ones((1, 5))
    with pytest.warns(FutureWarning, match=r"simulate: pass method by keyword"):
        y = jh.simulate(sys_, u, None, "scan")
    np.testing.assert_array_equal(y, jh.simulate(sys_, u, method="scan"))
    with pytest.raises(TypeError, match="takes at most 5 positional arguments"):
        jh.hinf_norm(sys_, "grid", 1e-12, 2048, None, "extra")
    with pytest.raises(TypeError, match=r"got multiple values for \['method'\]"):
        jh.hinf_norm(sys_, "grid", method="slicot")
