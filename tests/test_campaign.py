"""``jaxhinf campaign`` through the command line: a Procedure 2 campaign equals power_iteration
on the same experiments, every refusal of a record leaves the directory byte-identical, the
lock refuses a second writer, the library and the command line resume each other's campaigns,
Procedure 4 equals DualYoulaExperiment, and a multisine campaign's report is jaxhinf estimate's.
"""

from __future__ import annotations

import json
import re

import jax
import numpy as np
import pytest
import scipy.io
from _campaign_steps import DT, cli, files_digest, ok, small_plant, step

import jaxhinf as jh
from jaxhinf._campaign._files import read_signals
from jaxhinf._campaign._store import CampaignDirectory

N, NOISE, RIG_SEED = 256, 1e-3, 3


def _rig_noise(seq, shape):
    """The simulated rig's noise of experiment ``seq`` (its documented rule)."""
    return NOISE * np.asarray(jax.random.normal(jax.random.fold_in(jax.random.PRNGKey(RIG_SEED), seq), shape))


def test_procedure2_campaign_equals_power_iteration_and_library_resumes_it(tmp_path):
    plant = small_plant()
    plant_file = tmp_path / "plant.npz"
    jh.save_system(plant_file, plant)
    d = tmp_path / "c"
    ok("campaign", "init", d, "--procedure", 2, "--inputs", 2, "--outputs", 2, "--samples", N,
       "--dt", DT, "--iterations", 4, "--seed", 11)  # fmt: skip
    rig = ("--noise", NOISE, "--seed", RIG_SEED)
    for _ in range(7):  # iteration 1 and two experiments of iteration 2 by the command line
        assert step(d, plant_file, *rig)
    # ... three by the library, on the same state file ...
    est = jh.PowerIteration.load(d / "state.npz")
    for _ in range(3):
        seq = est.n_experiments + 1
        u = np.asarray(est.ask())
        est.tell(np.asarray(jh.simulate(plant, u)) + _rig_noise(seq, (2, N)))
    est.save(d / "state.npz")
    while step(d, plant_file, *rig):  # ... and the rest by the command line again
        pass
    report = json.loads((d / "report.json").read_text()) if (d / "report.json").exists() else None
    assert report is None
    ok("campaign", "report", d)
    report = json.loads((d / "report.json").read_text())

    # the reference: power_iteration, from the same initial input, on the same experiments
    count = [0]

    def experiment(u):  # (..., k, q, N) -> (..., k, p, N), experiment by experiment
        u = np.asarray(u).reshape(-1, 2, N)
        ys = []
        for x in u:
            count[0] += 1
            ys.append(np.asarray(jh.simulate(plant, x)) + _rig_noise(count[0], (2, N)))
        return np.stack(ys)[None]

    u0 = jax.random.normal(jax.random.PRNGKey(11), (1, 2, N))
    ref = jh.power_iteration(experiment, u0, n_iter=4, n_outputs=2, dt=DT)
    assert report["n_experiments"] == int(ref.n_experiments[0]) == 20
    history = np.asarray(ref.history[0])
    # float64, the same operations but batched by vmap in power_iteration: rounding only
    np.testing.assert_allclose(report["history"], history, rtol=1e-12, atol=0)
    assert abs(report["gamma"] - float(ref.gamma[0])) <= 1e-12 * float(ref.gamma[0])
    assert abs(report["frequency_hz"] - float(ref.frequency_hz[0])) < 1e-9
    assert (d / "report.md").read_text().startswith(f"# Campaign {report['campaign']}")
    out = ok("campaign", "status", d)
    assert "finished" in out and "20 experiment(s), 5120 samples" in out
    assert (d / "convergence.png").stat().st_size > 5000


@pytest.fixture(scope="module")
def siso(tmp_path_factory):
    """A SISO Procedure 1 campaign waiting for experiment 2, with a declared range, and the
    rig's good record of experiment 2."""
    tmp = tmp_path_factory.mktemp("siso")
    jh.save_system(tmp / "g.npz", jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=DT))
    d = tmp / "c"
    ok("campaign", "init", d, "--procedure", 1, "--inputs", 1, "--outputs", 1, "--samples", 64,
       "--dt", DT, "--iterations", 5, "--range", 10)  # fmt: skip
    assert step(d, tmp / "g.npz")
    ok("campaign", "next", d)
    ok("campaign", "simulate", d, "--plant", tmp / "g.npz")
    good = d / "records" / "rec-0002.csv"
    return d, tmp / "g.npz", good.read_text()


def _edit(text, **header):
    for k, v in header.items():
        text = re.sub(rf"^# {k}: .*$", f"# {k}: {v}", text, flags=re.M)
    return text


def _lines(text):
    head, _, body = text.partition("\ny1\n")
    return head, body.splitlines()


REFUSALS = {
    "length": (lambda t: t.rsplit("\n", 2)[0] + "\n", r"has 63 samples, the experiment has 64"),
    "channels": (lambda t: t.replace("\ny1\n", "\ny7\n"), r"expected y1 \(missing y1\) \(unknown y7\)"),
    "sequence ahead": (lambda t: _edit(t, sequence=3), r"experiment 3, not asked for yet"),
    "sequence told": (lambda t: _edit(t, sequence=1), r"experiment 1, which was already told"),
    "no sequence": (lambda t: re.sub(r"^# sequence: .*\n", "", t, flags=re.M), r"no 'sequence'"),
    "non-finite": (lambda t: t.replace("\n0\n", "\nnan\n", 1), r"NaN or Inf value\(s\), first at sample 0"),
    "clipping": (lambda t: _lines(t)[0] + "\ny1\n" + "\n".join(["10"] + _lines(t)[1][1:]) + "\n",
                 r"reaches the declared range \+-10 at 1 sample\(s\), first at sample 0 \(clipped\)"),
    "sample time": (lambda t: _edit(t, dt=0.002), r"sample time 0.002 s, but the campaign's is 0.001 s"),
    "campaign": (lambda t: _edit(t, campaign="0123abcd"), r"a record of campaign '0123abcd', not of"),
    "not numbers": (lambda t: t.replace("\n0\n", "\nzero\n", 1), r"not numbers"),
}  # fmt: skip


@pytest.mark.parametrize("name", list(REFUSALS))
def test_every_refusal_is_one_line_and_leaves_the_campaign_unchanged(siso, tmp_path, name):
    d, _, good = siso
    bad_text = REFUSALS[name][0](good)
    assert bad_text != good
    bad = tmp_path / "rec.csv"
    bad.write_text(bad_text)
    before = files_digest(d)
    rc, out, err = cli("campaign", "tell", d, bad)
    assert rc == 2 and out == "", (rc, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("jaxhinf campaign: error: "), err
    assert re.search(REFUSALS[name][1], lines[0]), lines[0]
    assert files_digest(d) == before


def test_the_rig_drop_and_clip_options_are_refused_and_a_second_writer_is_locked_out(siso, tmp_path):
    d, g, _ = siso
    before = files_digest(d)
    rec = tmp_path / "r.csv"
    ok("campaign", "simulate", d, "--plant", g, "--clip", 0.1)  # a saturated ADC at +-0.1
    y = read_signals(d / "records" / "rec-0002.csv", 64, 1).signals["y1"]
    assert np.max(np.abs(y)) == 0.1 and np.sum(np.abs(y) == 0.1) > 3
    ok("campaign", "simulate", d, "--plant", g, "--drop", 3)  # a lost buffer
    (d / "records" / "rec-0002.csv").replace(rec)
    rc, _, err = cli("campaign", "tell", d, rec)
    assert rc == 2 and "has 61 samples" in err, err
    with CampaignDirectory(d).locked():  # another process writing (flock: per open file)
        rc, _, err = cli("campaign", "tell", d, rec)
    assert rc == 2 and "another jaxhinf campaign command is writing" in err
    assert len(err.strip().splitlines()) == 1
    after = files_digest(d)
    before.pop("records/rec-0002.csv")  # moved away above: the rig's file, not the campaign's
    assert after == before


@pytest.mark.parametrize("fmt", ["mat", "npz"])
def test_mat_and_npz_records_written_as_matlab_and_numpy_rigs_would(tmp_path, fmt):
    g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=DT)
    d = tmp_path / "c"
    ok("campaign", "init", d, "--procedure", 1, "--inputs", 1, "--outputs", 1, "--samples", 64,
       "--dt", DT, "--iterations", 2, "--format", fmt, "--output-names", "theta")  # fmt: skip
    ok("campaign", "next", d)
    exc = d / "excitations" / f"exc-0001.{fmt}"
    if fmt == "mat":
        m = scipy.io.loadmat(exc)
        u, seq, cid = m["u1"].ravel(), float(m["sequence"].item()), str(m["campaign"][0])
        assert m["u1"].shape == (64, 1) and m["return_file"][0] == "rec-0001.mat"
        y = np.asarray(jh.simulate(g, u[None]))[0]
        # as MATLAB's save(f, 'theta', 'campaign', 'sequence', 'dt', '-v7') writes it
        scipy.io.savemat(tmp_path / "r.mat", {"theta": y[:, None], "campaign": cid,
                                              "sequence": seq, "dt": DT})  # fmt: skip
    else:
        with np.load(exc, allow_pickle=False) as z:
            u, seq, cid = z["u1"], int(z["sequence"]), str(z["campaign"])
        y = np.asarray(jh.simulate(g, u[None]))[0]
        np.savez(tmp_path / "r.npz", theta=y, campaign=cid, sequence=seq, dt=DT)
    out = ok("campaign", "tell", d, tmp_path / f"r.{fmt}")
    assert "experiment 1 accepted" in out
    np.savez(tmp_path / "evil.npz", theta=np.array([object()], dtype=object), campaign=cid)
    rc, _, err = cli("campaign", "tell", d, tmp_path / "evil.npz")
    assert rc == 2 and ("pickle" in err or "Python objects" in err), err
    if fmt == "mat":  # a compressed file that declares 8 MB of samples in 10 kB: not loaded
        scipy.io.savemat(tmp_path / "bomb.mat", {"theta": np.zeros((10**6, 1))},
                         do_compression=True)  # fmt: skip
        assert (tmp_path / "bomb.mat").stat().st_size < 20_000
        rc, _, err = cli("campaign", "tell", d, tmp_path / "bomb.mat")
        assert rc == 2 and "declares shape (1000000, 1), more than a record of 64" in err, err


def test_init_refuses_mistakes_with_one_line(tmp_path):
    cases = [
        (("--procedure", 1, "--inputs", 2, "--outputs", 2), "--procedure 1 is for SISO"),
        (("--procedure", 4, "--inputs", 1, "--outputs", 1), "--controller and --model are needed"),
        (("--design", "multisine", "--inputs", 1, "--outputs", 1), "needs --lines"),
        (("--procedure", 2, "--inputs", 2, "--outputs", 2, "--constraint", "peak"), "energy, rms"),
    ]
    for extra, pattern in cases:
        rc, _, err = cli("campaign", "init", tmp_path / "x", "--samples", 64, "--dt", DT, *extra)
        assert rc == 2 and pattern in err and len(err.strip().splitlines()) == 1, err
    ok("campaign", "init", tmp_path / "y", "--procedure", 1, "--inputs", 1, "--outputs", 1,
       "--samples", 64, "--dt", DT)  # fmt: skip
    rc, _, err = cli("campaign", "init", tmp_path / "y", "--procedure", 1, "--inputs", 1,
                     "--outputs", 1, "--samples", 64, "--dt", DT)  # fmt: skip
    assert rc == 2 and "not empty" in err
    rc, _, err = cli("campaign", "next", tmp_path / "nowhere")
    assert rc == 2 and "not a campaign directory" in err
    # the constraint (23) holds in the excitation file itself
    ok("campaign", "init", tmp_path / "z", "--procedure", 1, "--inputs", 1, "--outputs", 1,
       "--samples", 64, "--dt", DT, "--constraint", "amplitude", 0.5)  # fmt: skip
    ok("campaign", "next", tmp_path / "z")
    u = read_signals(tmp_path / "z" / "excitations" / "exc-0001.csv", 64, 1).signals["u1"]
    assert np.max(np.abs(u)) == pytest.approx(0.5, rel=1e-15)


def test_procedure4_campaign_equals_dual_youla_experiment(tmp_path):
    import jaxhinf.robust as rb

    P_hat = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=DT)
    P_o = jh.StateSpace([[0.6]], [[1.0]], [[1.1]], [[0.0]], dt=DT)
    C = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]], dt=DT)
    for name, sys in (("model", P_hat), ("plant", P_o), ("controller", C)):
        jh.save_system(tmp_path / f"{name}.npz", sys)
    d = tmp_path / "c"
    ok("campaign", "init", d, "--procedure", 4, "--inputs", 1, "--outputs", 1, "--samples", 32,
       "--dt", DT, "--iterations", 4, "--controller", tmp_path / "controller.npz",
       "--model", tmp_path / "model.npz")  # fmt: skip
    assert "r1" in (ok("campaign", "next", d) and (d / "excitations" / "exc-0001.csv").read_text())
    while step(d, tmp_path / "plant.npz"):
        pass
    s = json.loads((ok("campaign", "report", d), (d / "report.json").read_text())[1])
    exp = rb.DualYoulaExperiment(P_hat, C, rb.closed_loop_experiment(P_o, C))
    u0 = jax.random.normal(jax.random.PRNGKey(0), (1, 1, 32))
    ref = jh.power_iteration(exp, u0, n_iter=4, n_outputs=1, dt=DT)
    # the same filters (30)-(31) on the same signals; the campaign runs them one record at a
    # time, power_iteration batched: rounding only
    np.testing.assert_allclose(s["history"], np.asarray(ref.history[0]), rtol=1e-10)


def _resonance():
    """A lightly damped resonance at line 30.5 of N = 128 (between two lines)."""
    r, th = 0.97, 2 * np.pi * 30.5 / 128
    A = r * np.array([[np.cos(th), np.sin(th)], [-np.sin(th), np.cos(th)]])
    return jh.StateSpace(A, [[1.0], [0.0]], [[0.0, 1.0]], [[0.0]], dt=DT)


@pytest.mark.slow  # an end-to-end command-line run (compilation-bound): .ci/slow
def test_multisine_campaign_report_agrees_with_jaxhinf_estimate_which_detects_periods(tmp_path):
    plant = _resonance()
    jh.save_system(tmp_path / "g.npz", plant)
    d = tmp_path / "c"
    ok("campaign", "init", d, "--design", "multisine", "--inputs", 1, "--outputs", 1,
       "--samples", 128, "--dt", DT, "--lines", "2:60", "--periods", 20)  # fmt: skip
    while step(d, tmp_path / "g.npz", "--noise", 1e-4):
        pass
    ok("campaign", "report", d, "--peak", "fast", "--window", 4)
    rep = json.loads((d / "report.json").read_text())
    # the user's own run on the same records: 20 periods detected (not given)
    data = d / "records.npz"
    ok("estimate", "--data", data, "--window", 4, "--json", tmp_path / "e.json", "--quiet")
    est = json.loads((tmp_path / "e.json").read_text())
    assert est["n_periods"] == 20 and est["periods_source"] == "detected from the input"
    for key in ("inter_grid", "at_grid", "bins", "N", "n_periods", "warnings"):
        assert rep[key] == est[key], key
    truth = float(jh.hinf_norm(plant).gamma)
    assert rep["campaign"] == json.loads((d / "campaign.json").read_text())["id"]
    assert abs(rep["inter_grid"]["gamma"] - truth) < 0.02 * truth and not rep["warnings"]
    assert (d / "report.md").read_text().count("inter-grid") == 1
    # --periods still decides when given
    ok("estimate", "--data", data, "--window", 4, "--periods", 20, "--json", tmp_path / "g.json",
       "--quiet")  # fmt: skip
    assert json.loads((tmp_path / "g.json").read_text())["periods_source"] == "given"
    rc, _, err = cli("estimate", "--data", data, "--window", 4, "--periods", 3, "--quiet")
    assert rc == 2 and "--periods 3 does not divide the record length 2560" in err
    # a band that stops below the resonance: the peak sits at its last line, and it says so
    rc, out, err = cli("estimate", "--data", data, "--window", 4, "--bins", "2:25")
    assert rc == 0 and "may lie outside the measured band" in err, err
    assert "warning    the peak at" in out


def test_period_detection_and_band_edge_rule():
    from jaxhinf import band_edge_warning, detect_periods

    rng = np.random.default_rng(1)
    one = rng.standard_normal((2, 1000))
    assert detect_periods(np.tile(one, 20)) == 20  # 20 000 samples, 20 periods
    noisy = np.tile(one, 20) + 0.01 * rng.standard_normal((2, 20000))  # measured: 40 dB SNR
    assert detect_periods(noisy) == 20
    assert detect_periods(one) == 1 and detect_periods(np.zeros(64)) == 1
    bins = np.arange(5, 451)  # the case: lines at 10 Hz .. 900 Hz, peak at 9 Hz
    w9 = 2 * np.pi * 9 * 0.0005
    assert "below the first excited line" in band_edge_warning(bins, 1000, 0, w9, 0.0005)
    w_mid = 2 * np.pi * 100.5 / 1000
    assert band_edge_warning(bins, 1000, 96, w_mid, 0.0005) is None
    assert "at the edge" in band_edge_warning(bins, 1000, 445, 2 * np.pi * 450 / 1000, 0.0005)
