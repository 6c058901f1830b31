"""Names the Python API and the command line now share; the old spellings are still accepted."""

from __future__ import annotations

import numpy as np
import pytest

import jaxhinf as jh


def test_the_rms_constraint_was_called_power_and_still_is_accepted(tmp_path):
    """``constraint="rms"`` (the command line's name); ``"power"`` warns and means the same, and
    files written under the old name (a saved PowerIteration, a campaign.json) still load."""
    import json

    sys = jh.StateSpace(np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]),
                        np.array([[0.0]]), dt=1.0)  # fmt: skip
    exp = jh.Experiment.from_system(sys, 32)
    u0 = np.cos(np.arange(32.0))[None]
    new = jh.power_iteration(exp, u0, n_iter=3, constraint="rms", level=0.5)
    with pytest.warns(FutureWarning, match=r"constraint='power' is now called 'rms'"):
        old = jh.power_iteration(exp, u0, n_iter=3, constraint="power", level=0.5)
    np.testing.assert_array_equal(np.asarray(old.history), np.asarray(new.history))
    u = np.asarray(new.u)
    assert np.sqrt((u**2).sum() / 32) == pytest.approx(0.5, rel=1e-12)  # rms of the input
    # a state saved before the rename says "power" in its header: it loads as "rms"
    est = jh.PowerIteration(1, 1, 32, n_iter=2, u0=u0, constraint="rms", level=0.5)
    est.save(tmp_path / "s.npz")
    with np.load(tmp_path / "s.npz") as f:
        arrays = dict(f)
    header = json.loads(str(arrays["header"]))
    header["config"]["constraint"] = "power"
    arrays["header"] = np.array(json.dumps(header))
    np.savez(tmp_path / "old.npz", **arrays)
    assert jh.PowerIteration.load(tmp_path / "old.npz").ask().shape == (1, 32)
    # and a campaign.json written before the rename
    spec = jh.CampaignSpec.power("c0ffee", 1, 1, 1, 32, 0.001, constraint="rms", level=0.5)
    d = json.loads(spec.to_json())
    d["constraint"] = "power"
    assert jh.CampaignSpec.from_json(json.dumps(d)).constraint == "rms"
    with pytest.raises(jh.InputError, match="must be one of"):
        jh.power_iteration(exp, u0, n_iter=3, constraint="watts")
