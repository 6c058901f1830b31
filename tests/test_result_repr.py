"""Results print short and name their statuses by words, the same words everywhere.

``repr`` of every public result is one line (its leading fields), ``str`` one line per field,
no array is printed in full, and a status prints as its word of the one status table
(:class:`jaxhinf.Status`, whose codes ``jaxhinf.STATUS_MESSAGES`` explains): in a result, in the
Python Monte Carlo summary and in the ``jaxhinf montecarlo`` summary alike.
"""

import dataclasses
import json
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxhinf as jh
import jaxhinf.robust as rb
from jaxhinf import montecarlo, plants, tuning
from jaxhinf._cli import main
from jaxhinf._result import describe

# one worker builds the module fixture (about a minute of real runs), not each of them
pytestmark = pytest.mark.xdist_group("result_repr")

REPR_MAX = 200  # characters of a repr line: a summary, not the data
REPR_MAX_BATCH = 240  # a batch's line: each field a shape and a range
LINE_MAX = 110  # characters of one field's line in str()
WORDS = {str(s) for s in jh.Status}


def _public_result_classes():
    found = {}
    for module in (jh, rb, tuning, montecarlo):
        for name in dir(module):
            obj = getattr(module, name)
            if isinstance(obj, type) and getattr(obj, "__jaxhinf_result__", False):
                found[name] = obj
    return found


CLASSES = _public_result_classes()


@pytest.fixture(scope="module")
def real():
    """One result of every kind from a small real run (what a user prints)."""
    out = {}
    out["HinfResult"] = jh.hinf_norm(plants.two_mass())
    exp = jh.Experiment.from_system(plants.two_mass(), 128)
    u0 = jax.random.normal(jax.random.key(0), (2, 128))
    out["PowerIterationResult"] = jh.power_iteration(exp, u0, n_iter=4, method="lanczos")
    out["PowerIterationResult batch"] = jh.power_iteration(
        exp, jax.random.normal(jax.random.key(1), (8, 2, 128)), n_iter=4
    )
    sys = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    ms = jh.multisine(64, np.arange(1, 32), key=jax.random.key(0))
    out["Multisine"] = ms
    U, Y = jh.dft(ms.u, ms.bins), jh.dft(jh.simulate(sys, ms.u), ms.bins)
    models = jh.lrm(U, Y, 3, (1, 1, 1), frequency=2 * np.pi * ms.bins / 64)
    out["LocalModels"] = models
    out["Descriptor"] = models.descriptor()
    out["LocalPeakResult"] = jh.local_peak(models)
    out["LocalHinfResult"] = jh.hinf_from_local_models(models)
    E, A = np.eye(1), np.array([[0.2 + 0.01j]])
    B, C, D = np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))
    out["LinfResult"] = jh.finite_frequency_linf(E, A, B, C, D, -1.0, 1.0)
    ms4 = jh.multisine(64, np.arange(1, 32), n_periods=4, key=jax.random.key(3))
    y4 = jh.simulate(sys, ms4.u) + 1e-3 * jax.random.normal(jax.random.key(4), ms4.u.shape)
    out["RecordsEstimate"] = jh.hinf_from_records(ms4.u, y4, window=3, orders=(1, 1, 1),
                                                  sensitivity=False)  # fmt: skip
    Uf = jnp.ones((1, 8, 1, 3), complex)
    mc = montecarlo.run(lambda k: {"gamma": jax.random.normal(k), "status": jnp.int32(1)}, 16,
                        key=jax.random.key(5), progress=False)  # fmt: skip
    out["MonteCarloResult"] = mc
    out["Summary"] = montecarlo.summarize(mc.results, n_bootstrap=50)
    out["FieldSummary"] = out["Summary"].fields["gamma"]
    out["CountSummary"] = out["Summary"].counts["status"]
    out["FrfEstimate"] = jh.h1(Uf, 2 * Uf + 0.1 * jax.random.normal(jax.random.key(2), Uf.shape))

    P = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    K = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[0.4]])
    out["CriterionResult"] = rb.criterion(P, K)
    dy = rb.dual_youla(P, K)
    out["WorstCaseResult"] = dy.worst_case(0.3, n_samples=4)
    out["RobustPerformance"] = rb.worst_case_performance(dy, K, 0.1, n_samples=4, n_grid=40)
    out["SynthesisResult"] = rb.hinf_synthesis(P)
    out["RobustSynthesisResult"] = rb.robust_synthesis(dy, 0.2, n_iter=1, n_grid=40, n_samples=4)
    out["CoprimeFactorization"] = rb.normalized_rcf(
        jh.StateSpace([[1.2]], [[1.0]], [[1.0]], [[0.0]])
    )
    P2 = jh.StateSpace([[1.2, -0.5], [1.0, 0.0]], [[1.0], [0.0]], [[0.3, 0.2]], [[0.0]])
    K0 = jh.StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[0.5]])
    out["NominalFit"] = rb.control_relevant_fit(P2, K0, order=2, n_grid=60)

    plant, rho0, r = plants.trms_vertical(), [0.012, 0.001], tuning.paper_reference()[:300]
    out["BaselineResult"] = tuning.ift(plant, rho0, r, n_iter=1, key=jax.random.key(0))
    rr = jnp.concatenate([jnp.zeros(6), jnp.full(200, 0.1)])
    yy = jnp.concatenate([jnp.zeros(7), 0.1 * (1 - 0.8 ** jnp.arange(1, 200))])
    out["TrainingResult"] = tuning.train_narx(yy, rr, jax.random.key(0), n_iter=2)
    n = 4
    data = tuning.ClosedLoopData(r=jnp.ones(n), y=jnp.zeros(n), u=jnp.zeros(n),
                                 du=jnp.array([0.0, 0.03, 0.0, 0.0]), e=jnp.ones(n),
                                 u_init=jnp.zeros(()))  # fmt: skip
    z = jnp.zeros((2, n))
    sens = tuning.Sensitivities(dr=z, mu=jnp.ones(2), dy=jnp.ones((2, n)), du=z,
                                ddu=jnp.ones((2, n)), d2y=jnp.zeros((2, 2, n)),
                                d2u=jnp.zeros((2, 2, n)))  # fmt: skip
    out["Sensitivities"] = sens
    out["CostEstimate"] = tuning.cost_and_gradient(data, sens, du_bounds=(-0.02, 0.02),
                                                   penalty=10.0)  # fmt: skip
    loop = tuning.run_closed_loop(plant, rho0, r)
    out["ClosedLoopModels"] = tuning.identify_closed_loop(loop, jax.random.key(0), n_iter=1)
    out["IDDAResult"] = tuning.idda(plant, rho0, r, steps=tuning.StepOptions(max_iter=1),
                                    key=jax.random.key(0), nn_key=jax.random.key(1),
                                    exact=False)  # fmt: skip
    out["IDDAHistory"] = out["IDDAResult"].history
    return out


def _check_short(res, limit=REPR_MAX):
    text = repr(res)
    name = type(res).__name__
    assert "\n" not in text and text.startswith(f"{name}(") and text.endswith(")"), text
    assert len(text) < limit, (len(text), text)
    assert "array(" not in text and "Array(" not in text, text
    lines = str(res).splitlines()
    fields = [f.name for f in dataclasses.fields(res)]
    assert lines[0] == name and len(lines) == 1 + len(fields), lines
    for field, line in zip(fields, lines[1:]):
        assert line.split()[0] == field, line
        nested = getattr(type(getattr(res, field)), "__jaxhinf_result__", False)
        assert len(line) < (REPR_MAX if nested else LINE_MAX), line  # a nested result: its repr
        assert "array(" not in line and "Array(" not in line, line


@pytest.mark.parametrize("name", ["LinfResult", "LocalHinfResult", "RecordsEstimate"])
def test_no_result_holds_a_string_array_as_a_leaf(real, name):
    """Statuses are integer codes of the one table (``status_name`` gives the words): every
    pytree leaf of a result is numeric, so ``tree_map`` and ``jit`` see only numbers."""
    res = real[name]
    for leaf in jax.tree_util.tree_leaves(res):
        arr = np.asarray(leaf)
        assert arr.dtype.kind in "biufc", (name, arr.dtype)
    local = res.local if name == "RecordsEstimate" else res
    codes = np.asarray(local.status)
    assert codes.dtype.kind == "i"
    np.testing.assert_array_equal(local.status_name, jh.Status.names(codes))
    assert set(local.status_name.ravel()) <= WORDS


def test_failed_lmis_say_why_in_notes_and_keep_the_failed_code(monkeypatch):
    """A model no realization and solver can certify: status FAILED, the reasons in notes."""
    from jaxhinf._local import _kyp

    def fail(R, mode, t_fixed, solver, margin, tight=False):
        return "solver_error (planted)", None, None, None, 0.0

    monkeypatch.setattr(_kyp, "_solve", fail)
    E, A = np.eye(1), np.array([[0.2 + 0.01j]])
    B, C, D = np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))
    with pytest.warns(RuntimeWarning, match=r"1 model\(s\) not solved: model 0: modal/CLARABEL"):
        r = jh.finite_frequency_linf(E, A, B, C, D, -1.0, 1.0, method="lmi", executor="serial")
    assert int(r.status) == jh.Status.FAILED.code and str(r.status_name) == "failed"
    assert len(r.notes) == 1 and "solver_error (planted)" in r.notes[0]
    assert not bool(r.certified) and np.isnan(r.gamma)


def test_every_public_result_class_is_built_from_a_real_run(real):
    """The fixture covers every public result; the two of the sensitivity and periodicity
    checks are covered by the filled instances below (they have no small standalone run here)."""
    built = {type(r).__name__ for r in real.values()}
    assert set(CLASSES) - built <= {"ModelSensitivity", "PeriodicityResult"}


@pytest.mark.parametrize("name", [
    "HinfResult", "PowerIterationResult", "PowerIterationResult batch", "Multisine",
    "LocalModels", "Descriptor", "LocalPeakResult", "LocalHinfResult", "LinfResult",
    "RecordsEstimate",
    "FrfEstimate", "CriterionResult", "WorstCaseResult", "RobustPerformance", "SynthesisResult",
    "RobustSynthesisResult", "CoprimeFactorization", "NominalFit", "BaselineResult",
    "TrainingResult", "Sensitivities", "CostEstimate", "ClosedLoopModels", "IDDAResult",
    "FieldSummary", "CountSummary",
])  # fmt: skip
def test_repr_is_one_short_line_and_str_a_line_per_field(real, name):
    _check_short(real[name], REPR_MAX_BATCH if name.endswith("batch") else REPR_MAX)


# their own repr and str (the results' field names and status counts; the markdown report) take
# scalars and dicts by construction, not arrays: test_montecarlo checks them
OWN_PRINT = {"MonteCarloResult", "Summary"}


@pytest.mark.parametrize("name", sorted(set(CLASSES) - OWN_PRINT))
def test_every_class_prints_short_with_large_arrays_in_every_field(name):
    """A field holding 1200 values (a batch, a spectrum) prints as shape and range, never in
    full; a status field of codes prints as counts of words."""
    cls = CLASSES[name]
    big = np.linspace(0.0, 1.0, 1200).reshape(300, 4)
    fill = {f.name: (np.full((300, 4), 2) if f.name == "status" else big)
            for f in dataclasses.fields(cls)}  # fmt: skip
    res = cls(**fill)
    _check_short(res, REPR_MAX_BATCH)
    for text in (repr(res), str(res)):
        assert "0.000834" not in text and "0.9992" not in text  # no inner value is printed
    if "status" in fill:
        assert "status={max_iter: 1200}" in repr(res)


def test_the_local_estimate_prints_a_line_not_its_arrays(real):
    """The observed problem: print() of a LocalHinfResult was 200+ lines of arrays."""
    est = real["LocalHinfResult"]
    assert len(str(est).splitlines()) == 1 + len(dataclasses.fields(est))
    assert re.fullmatch(r"LocalHinfResult\(gamma=\S+, gamma_lower=\S+, frequency=\S+, "
                        r"status=\{converged: 31\}, n_certified=0, method='fast'\)",
                        repr(est)), repr(est)  # fmt: skip
    assert re.search(r"^  gamma_k +\(31,\) float64 mean \S+ \[min \S+, max \S+\]$", str(est), re.M)


def test_status_words_are_the_table_s(real):
    res = real["PowerIterationResult"]
    assert int(res.status) == jh.Status.MAX_ITER.code
    assert "status=max_iter," in repr(res) and re.search(r"^  status +max_iter$", str(res), re.M)
    for code, message in jh.STATUS_MESSAGES.items():
        status = jh.Status.from_code(code)
        assert status.message == message and str(status) in WORDS
        one = res.replace(status=jnp.asarray(code, jnp.int32))
        assert f"status={status}," in repr(one)
        assert describe(np.int32(code), status=True) == str(status)
    batch = real["PowerIterationResult batch"]
    assert "status={max_iter: 8}" in repr(batch)
    mixed = batch.replace(status=jnp.array([1, 2, 2, 5, 1, 1, 2, 2], jnp.int32))
    assert "status={converged: 3, max_iter: 4, nonfinite: 1}" in repr(mixed)
    # a status kept as a word (a Status member or a string) prints the same word
    assert "status=converged" in repr(real["LinfResult"])
    assert "status=ok" in repr(real["NominalFit"])
    assert re.search(r"status=(converged|max_iter|unstable|no_decrease|filter),",
                     repr(real["IDDAResult"]))  # fmt: skip
    # many distinct values (not codes of ours) are cut, not listed
    many = batch.replace(status=jnp.arange(8) + 100)
    assert "+4 more}" in repr(many) and len(repr(many)) < len(repr(batch)) + 40


def test_repr_of_traced_results_inside_jit_and_vmap():
    exp = jh.Experiment.from_system(jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]]), 32)
    seen = []

    def run(u0):
        res = jh.power_iteration(exp, u0, n_iter=2, throw=False)
        seen.append((repr(res), str(res)))
        return res.gamma

    u0 = jax.random.normal(jax.random.key(0), (1, 32))
    jax.jit(run)(u0)
    jax.vmap(run)(jnp.stack([u0, 2 * u0]))
    assert len(seen) == 2
    for text, table in seen:
        assert "\n" not in text and len(text) < REPR_MAX_BATCH, text
        assert "gamma=() float64 traced" in text and "status=() int32 traced" in text, text
        assert "method='paper'" in text  # static metadata prints as it is
        assert len(table.splitlines()) == 1 + len(dataclasses.fields(jh.PowerIterationResult))


SMALL = {"study": "power_iteration", "system": "two_mass", "n": 8, "N": 64, "n_iter": 3,
         "snr": 100, "batch_size": 8}  # fmt: skip


def _status_lines(text):
    return [line for line in text.splitlines() if line.startswith(("- `status`", "- `converged`"))]


@pytest.mark.slow  # an end-to-end command-line run (compilation-bound): .ci/slow
def test_the_montecarlo_cli_and_the_python_summary_say_the_same_words(tmp_path, capsys):
    cfg = tmp_path / "s.json"
    cfg.write_text(json.dumps(SMALL))
    out = tmp_path / "out"
    assert main(["montecarlo", str(cfg), "--no-progress", "--bootstrap", "20",
                 "--out", str(out)]) == 0  # fmt: skip
    cli = _status_lines(capsys.readouterr().out)
    assert cli == [
        "- `converged` (n=8) counts: false: 8",
        "- `status` (n=8) counts: max_iter: 8",
        "- `status` outcome: converged: 0 of 8; stopped by max_iter: 8",
    ], cli
    assert _status_lines((out / "summary.md").read_text()) == cli
    stored = json.loads((out / "summary.json").read_text())["counts"]["status"]
    assert stored["labels"]["2"] == "max_iter" and stored["converged"] == 0

    # the same study by hand in Python: the same lines, and the repr counts the same words
    study = montecarlo.power_iteration_study(plants.two_mass(), 64, n_iter=3, snr=100)
    res = montecarlo.run(study, 8, key=jax.random.key(0), progress=False)
    assert _status_lines(res.summary(n_bootstrap=20).to_markdown()) == cli
    assert _status_lines(montecarlo.summarize(res, n_bootstrap=20).to_markdown()) == cli
    # bare results (no study labels): the status table names the codes all the same
    assert _status_lines(montecarlo.summarize(res.results, n_bootstrap=20).to_markdown()) == cli
    assert "status={max_iter: 8}, converged=0 of 8" in repr(res)
    _, summary, _ = montecarlo.run_config(cfg, progress=False, n_bootstrap=20)
    assert _status_lines(summary.to_markdown()) == cli


def test_the_summary_counts_converged_runs():
    status = np.array([1] * 5 + [2] * 14 + [5])
    md = montecarlo.summarize({"status": status}, n_bootstrap=10).to_markdown()
    assert "- `status` (n=20) counts: converged: 5, max_iter: 14, nonfinite: 1" in md
    assert "- `status` outcome: converged: 5 of 20; stopped by max_iter: 14; nonfinite: 1" in md
    # a result's own convergence test (a boolean `converged` beside the status) is the count
    own = np.arange(20) < 17
    s = montecarlo.summarize({"a": {"status": status, "converged": own}}, n_bootstrap=10)
    assert "- `a.converged` (n=20) counts: false: 3, true: 17" in s.to_markdown()
    assert "- `a.status` outcome: converged: 17 of 20; stopped by max_iter: 14" in s.to_markdown()
    assert s.to_dict()["counts"]["a.status"]["converged"] == 17
    # integers that are not all codes of the table are no status of ours: left as numbers
    md = montecarlo.summarize({"status": np.array([-1, 0, 2])}, n_bootstrap=10).to_markdown()
    assert "- `status` (n=3) counts: -1: 1, 0: 1, 2: 1" in md and "outcome" not in md
