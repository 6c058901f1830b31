"""jaxhinf.montecarlo.run: bitwise reproducibility, sharding, checkpoints, kill and resume, hosts."""

import hashlib
import inspect
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _reference import SUBPROCESS_TIMEOUT

import jaxhinf as jh

WORKER = Path(__file__).parent / "mc_worker.py"


def _worker(out, devices, n, *extra, wait=True):
    cmd = [sys.executable, str(WORKER), str(out), str(devices), str(n), *map(str, extra)]
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    if not wait:
        return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return dict(np.load(out))


def _same(a, b, fields=("gamma", "status", "key")):
    for f in fields:
        assert a[f].dtype == b[f].dtype and np.array_equal(a[f], b[f]), f


def _gauss(key):
    x = jax.random.normal(key, (50,))
    return {"mean": jnp.mean(x), "sq": {"m2": jnp.mean(x**2)}, "key": jax.random.key_data(key)}


def test_keys_are_fold_in_and_chunking_does_not_change_a_bit():
    key = jax.random.key(3)
    ref = jh.montecarlo.run(_gauss, 300, key=key, batch_size=16, progress=False)
    expect = jax.vmap(lambda i: jax.random.fold_in(key, i))(jnp.arange(300))
    assert np.array_equal(ref.results["key"], np.asarray(jax.random.key_data(expect)))
    assert ref.results["mean"].shape == (300,) and ref.results["sq"]["m2"].shape == (300,)
    # the sample mean of 50 standard normals: std 1/sqrt(50)
    assert abs(ref.results["mean"].std() - 50**-0.5) < 0.015
    for chunk in (1, 7, 16, 301):
        other = jh.montecarlo.run(_gauss, 300, key=key, batch_size=16, chunk_size=chunk,
                                  progress=False)  # fmt: skip
        assert jax.tree.all(jax.tree.map(np.array_equal, ref.results, other.results))
    # the same keys passed explicitly (typed) give the same study
    explicit = jh.montecarlo.run(_gauss, expect, batch_size=16, progress=False)
    assert np.array_equal(explicit.results["mean"], ref.results["mean"])
    assert ref.n_computed == 300 and ref.n_resumed == 0 and ref.n_devices == jax.device_count()


def test_the_chunk_size_does_not_change_the_arithmetic_done():
    """A small chunk used to pad each chunk to the default block (n = 200, chunk 20: 10 blocks
    of 256 evaluated). Now a chunk is whole steps and the default block is at most n: only the
    last block is padded, whatever the chunk, and the bits do not depend on the chunk."""
    key = jax.random.key(4)
    ref = jh.montecarlo.run(_gauss, 200, key=key, progress=False)
    step = ref.batch_size * ref.n_devices
    assert ref.batch_size <= 200 and ref.n_evaluated == -(-200 // step) * step < 200 + step
    for chunk in (1, 20, 37, 64, 200, 1000):
        res = jh.montecarlo.run(_gauss, 200, key=key, chunk_size=chunk, progress=False)
        assert res.batch_size == ref.batch_size and res.chunk_size == -(-chunk // step) * step
        assert res.n_evaluated == ref.n_evaluated and res.n_computed == 200, (chunk, res)
        assert jax.tree.all(jax.tree.map(np.array_equal, ref.results, res.results))
    # an explicit block: a chunk of 20 with blocks of 8 is 3 steps of 8 (and 4 with 2 devices)
    small = jh.montecarlo.run(_gauss, 200, key=key, batch_size=8, chunk_size=20, progress=False)
    assert small.chunk_size == -(-20 // (8 * small.n_devices)) * 8 * small.n_devices
    assert small.n_evaluated == -(-200 // (8 * small.n_devices)) * 8 * small.n_devices


def test_raw_prngkey_keys_reach_the_study_raw():
    seen = []

    def study(key):
        seen.append(key.dtype)
        return jax.random.uniform(key)

    res = jh.montecarlo.run(study, 20, key=jax.random.PRNGKey(1), batch_size=4, progress=False)
    assert seen[0] == jnp.uint32
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(1), i))(jnp.arange(20))
    assert np.array_equal(res.results, np.asarray(jax.vmap(jax.random.uniform)(keys)))
    raw = jh.montecarlo.run(study, np.asarray(keys), batch_size=8, progress=False)
    assert np.array_equal(raw.results, res.results)


def test_progress_bar_counts_realizations(capsys):
    jh.montecarlo.run(_gauss, 40, key=jax.random.key(0), batch_size=8, chunk_size=8,
                      description="gauss")  # fmt: skip
    err = capsys.readouterr().err
    assert "gauss" in err and "40.0/40.0" in err and "real/s" in err


def test_default_batch_is_sized_to_the_memory_limit():
    def big(key):  # ~ 8 MB of temporaries per realization
        x = jax.random.normal(key, (1000, 1000))
        return jnp.sum(x * x)

    small = jh.montecarlo.run(big, 32, key=jax.random.key(0), memory_limit=40 << 20,
                              progress=False)  # fmt: skip
    large = jh.montecarlo.run(big, 32, key=jax.random.key(0), progress=False)
    assert small.batch_size < large.batch_size <= 32 and small.batch_size <= 4
    assert np.allclose(small.results, large.results, rtol=1e-12)


@pytest.mark.slow
def test_four_devices_give_the_bits_of_one(tmp_path):
    one = _worker(tmp_path / "one.npz", 1, 300, "--chunk", 50)
    four = _worker(tmp_path / "four.npz", 4, 300, "--chunk", 64)
    assert int(one["n_devices"]) == 1 and int(four["n_devices"]) == 4
    _same(one, four)
    assert np.all(one["status"] >= 0) and np.all(np.isfinite(one["gamma"]))


@pytest.mark.slow
def test_sigkill_then_resume_computes_every_realization_once(tmp_path):
    ckpt, n = tmp_path / "ckpt", 1200
    proc = _worker(tmp_path / "killed.npz", 2, n, "--checkpoint", ckpt, "--chunk", 40, wait=False)
    manifest = ckpt / "manifest.json"
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if manifest.exists() and len(json.loads(manifest.read_text())["chunks"]) >= 3:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the run finished before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = json.loads(manifest.read_text())["chunks"]
    assert 3 <= len(done) < n // 40
    # resume on another device count; every realization once, bitwise as an uninterrupted run
    resumed = _worker(tmp_path / "resumed.npz", 1, n, "--checkpoint", ckpt, "--chunk", 40)
    n_done = sum(c["stop"] - c["start"] for c in done)
    assert int(resumed["n_resumed"]) == n_done and int(resumed["n_computed"]) == n - n_done
    chunks = sorted(json.loads(manifest.read_text())["chunks"], key=lambda c: c["start"])
    starts = [c["start"] for c in chunks]
    stops = [c["stop"] for c in chunks]
    assert starts[0] == 0 and stops[-1] == n and starts[1:] == stops[:-1]
    keys = {tuple(k) for k in resumed["key"]}
    assert len(keys) == n
    fresh = _worker(tmp_path / "fresh.npz", 2, n, "--chunk", 400)
    _same(resumed, fresh)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_process_distributed_run_merges_like_one_process(tmp_path):
    n, port = 200, _free_port()
    args = ("--process", "--processes", 2, "--port", port, "--chunk", 48)
    procs = [
        _worker(tmp_path / "dist.npz", 2, n, *args[:1], i, *args[1:], wait=False) for i in range(2)
    ]
    for p in procs:
        _, err = p.communicate(timeout=SUBPROCESS_TIMEOUT)
        assert p.returncode == 0, err.decode()[-3000:]
    dist = dict(np.load(tmp_path / "dist.npz"))
    assert int(dist["n_processes"]) == 2 and int(dist["n_devices"]) == 4
    single = _worker(tmp_path / "single.npz", 1, n, "--chunk", 100)
    _same(dist, single)


# --------------------------------------------------------------------------- bad input


def test_bad_input_is_refused(tmp_path):
    k = jax.random.key(0)
    with pytest.raises(ValueError, match="needs key="):
        jh.montecarlo.run(_gauss, 10)
    with pytest.raises(ValueError, match="not both"):
        jh.montecarlo.run(_gauss, jax.random.split(k, 3), key=k)
    with pytest.raises(ValueError, match="n must be"):
        jh.montecarlo.run(_gauss, 0, key=k)
    with pytest.raises(TypeError, match="raw uint32 key data"):
        jh.montecarlo.run(_gauss, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="empty"):
        jh.montecarlo.run(_gauss, np.zeros((0, 2), np.uint32))
    with pytest.raises(ValueError, match="1-d array of keys"):
        jh.montecarlo.run(_gauss, jax.random.split(k, (2, 3)))
    with pytest.raises(TypeError, match="study must be a callable"):
        jh.montecarlo.run("gamma", 10, key=k)
    with pytest.raises(TypeError, match=r"key must be a jax\.random key"):
        jh.montecarlo.run(_gauss, 10, key=3)
    with pytest.raises(ValueError, match="batch_size must be"):
        jh.montecarlo.run(_gauss, 10, key=k, batch_size=0)
    with pytest.raises(ValueError, match="chunk_size must be"):
        jh.montecarlo.run(_gauss, 10, key=k, chunk_size=-1)

    def broken(key):
        return jnp.ones(3) @ jnp.ones(4)

    with pytest.raises(TypeError) as err:
        jh.montecarlo.run(broken, 10, key=k)
    assert any("montecarlo.run traced it" in note for note in err.value.__notes__)
    with pytest.raises(ValueError, match="returned no arrays"):
        jh.montecarlo.run(lambda key: {}, 10, key=k)


def test_checkpoint_of_another_run_is_refused(tmp_path):
    k = jax.random.key(0)
    ckpt = tmp_path / "c"
    first = jh.montecarlo.run(_gauss, 24, key=k, batch_size=8, checkpoint=ckpt, progress=False)
    assert first.n_computed == 24
    again = jh.montecarlo.run(_gauss, 24, key=k, checkpoint=ckpt, progress=False)
    assert again.n_computed == 0 and again.n_resumed == 24 and again.batch_size == 8
    assert again.compile_time == 0  # nothing left to compute: nothing compiled
    assert np.array_equal(again.results["mean"], first.results["mean"])
    with pytest.raises(ValueError, match="its n is 24"):
        jh.montecarlo.run(_gauss, 25, key=k, batch_size=8, checkpoint=ckpt, progress=False)
    with pytest.raises(ValueError, match="its keys is"):
        jh.montecarlo.run(_gauss, 24, key=jax.random.key(1), batch_size=8, checkpoint=ckpt)
    with pytest.raises(ValueError, match="its batch_size is 8"):
        jh.montecarlo.run(_gauss, 24, key=k, batch_size=4, checkpoint=ckpt, progress=False)
    with pytest.raises(ValueError, match="its structure is"):
        jh.montecarlo.run(lambda key: jax.random.normal(key), 24, key=k, batch_size=8,
                          checkpoint=ckpt)  # fmt: skip
    with pytest.raises(ValueError, match="already holds a run"):
        jh.montecarlo.run(_gauss, 24, key=k, checkpoint=ckpt, resume=False)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="must be a directory"):
        jh.montecarlo.run(_gauss, 4, key=k, checkpoint=tmp_path / "file")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "manifest.json").write_text("{not json")
    with pytest.raises(ValueError, match="unreadable"):
        jh.montecarlo.run(_gauss, 4, key=k, checkpoint=tmp_path / "bad")


# --------------------------------------------------------------------------- documentation

MC_PUBLIC = [
    getattr(jh.montecarlo, name)
    for name in sorted(dir(jh.montecarlo))
    if not name.startswith("_") and inspect.isfunction(getattr(jh.montecarlo, name))
]


@pytest.mark.parametrize("fn", MC_PUBLIC, ids=lambda f: f.__name__)
def test_montecarlo_functions_document_their_arguments(fn):
    doc = inspect.getdoc(fn) or ""
    assert "Examples" in doc, f"{fn.__name__} has no Examples section"
    for name in inspect.signature(fn).parameters:
        if name not in ("kwargs",):
            assert name in doc, f"{fn.__name__}: argument {name!r} is not documented"


# ------------------------------------------------------- checkpoints are untrusted on resume


def _run_to(ckpt, study=_gauss, n=24, **kw):
    return jh.montecarlo.run(study, n, key=jax.random.key(0), batch_size=4, chunk_size=8,
                             checkpoint=ckpt, progress=False, **kw)  # fmt: skip


def _manifest(ckpt):
    return json.loads((ckpt / "manifest.json").read_text())


def _chunks(ckpt):
    return sorted(ckpt.glob("chunk_*.npz"))


def test_a_clean_resume_is_bitwise_and_every_tampering_is_refused(tmp_path):
    clean = _run_to(tmp_path / "clean")
    ckpt = tmp_path / "c"
    _run_to(ckpt)
    again = _run_to(ckpt)
    assert again.n_resumed == 24 and all(
        np.array_equal(a, b) for a, b in zip(jax.tree_util.tree_leaves(again.results),
                                             jax.tree_util.tree_leaves(clean.results))
    )  # fmt: skip
    first, second, third = _chunks(ckpt)
    good = {p: p.read_bytes() for p in (first, second, third)}
    manifest = (ckpt / "manifest.json").read_text()

    def restore():
        for p, data in good.items():
            p.write_bytes(data)
        (ckpt / "manifest.json").write_text(manifest)

    def refused(match):
        with pytest.raises(jh.InputError, match=match):
            _run_to(ckpt)
        restore()

    # an edited chunk, same shape
    with np.load(first) as z:
        leaves = {k: z[k].copy() for k in z.files}
    leaves["leaf1"][0] += 1.0  # leaf1 is "mean" (leaves in key order: key, mean, sq)
    np.savez(first, **leaves)
    refused(rf"chunk '{first.name}' .* does not match its manifest \(SHA-256\)")
    # two chunk files swapped
    first.write_bytes(good[second])
    second.write_bytes(good[first])
    refused("does not match its manifest")
    # another run's chunk copied in
    other = tmp_path / "other"
    jh.montecarlo.run(_gauss, 24, key=jax.random.key(5), batch_size=4, chunk_size=8,
                      checkpoint=other, progress=False)  # fmt: skip
    first.write_bytes(_chunks(other)[0].read_bytes())
    refused("does not match its manifest")
    # a changed leaf shape or dtype, with the manifest's hash made to match
    for change in (lambda a: a[:, None], lambda a: a.astype(np.float32)):
        leaves2 = dict(leaves)
        leaves2["leaf1"] = change(leaves["leaf1"])
        np.savez(first, **leaves2)
        m = _manifest(ckpt)
        m["chunks"][0]["sha256"] = hashlib.sha256(first.read_bytes()).hexdigest()
        (ckpt / "manifest.json").write_text(json.dumps(m))
        refused(rf"chunk '.*{first.name}' is not valid: leaf1 has shape")
    # overlapping ranges, a file outside the directory, a malformed entry
    for edit, match in (
        (lambda m: m["chunks"][1].update(start=4), "overlaps another"),
        (lambda m: m["chunks"][0].update(file=str(other / first.name)), "is not 'chunk_"),
        (lambda m: m["chunks"][0].update(file="../x.npz"), "is not 'chunk_"),
        (lambda m: m["chunks"][0].pop("sha256"), "not {start, stop, file, sha256}"),
    ):
        m = _manifest(ckpt)
        edit(m)
        (ckpt / "manifest.json").write_text(json.dumps(m))
        refused(match)
    # and after all that the directory resumes cleanly again
    assert np.array_equal(_run_to(ckpt).results["mean"], clean.results["mean"])


def test_a_checkpoint_of_a_different_study_is_refused(tmp_path):
    """Same keys, same result structure, other closed-over constants or another program."""

    def study_with(scale, shift=0.0):
        c = jnp.asarray(np.linspace(0.0, 1.0, 50))

        def study(key):
            x = scale * jax.random.normal(key, (50,)) + shift * c
            return {"mean": jnp.mean(x), "sq": {"m2": jnp.mean(x**2)},
                    "key": jax.random.key_data(key)}  # fmt: skip

        return study

    _run_to(tmp_path / "c", study_with(1.0))
    assert _run_to(tmp_path / "c", study_with(1.0)).n_resumed == 24  # the same study resumes
    for other in (study_with(2.0), study_with(1.0, shift=1.0)):
        with pytest.raises(jh.InputError, match="belongs to another study"):
            _run_to(tmp_path / "c", other)


def test_one_writer_at_a_time_and_stale_temporaries_are_removed(tmp_path):
    from jaxhinf.montecarlo._checkpoint import Checkpoint

    ckpt = tmp_path / "c"
    _run_to(ckpt)
    holder = Checkpoint(ckpt, {"n": 24}, resume=True, lock=True)
    try:
        with pytest.raises(
            jh.InputError, match=rf"in use by another run \(process {os.getpid()}\)"
        ):
            _run_to(ckpt)
    finally:
        holder.close()
    (ckpt / ".chunk_000000000000_000000000008.npz.abcd.tmp").write_bytes(b"torn")
    (ckpt / ".manifest.json.efgh.tmp").write_bytes(b"torn")
    assert _run_to(ckpt).n_resumed == 24
    assert not list(ckpt.glob(".*.tmp"))


def test_power_iteration_study_names_its_status_and_the_bar_shows_compilation(capsys):
    g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    study = jh.montecarlo.power_iteration_study(g, 64, n_iter=3, noise_std=0.01)
    res = jh.montecarlo.run(study, 16, key=jax.random.key(0), progress=True, batch_size=4)
    err = capsys.readouterr().err
    assert "monte carlo (compiling)" in err and "4.00/16.0" in err and "16.0/16.0" in err
    md = res.summary(n_bootstrap=10).to_markdown()
    assert "- `status` (n=16) counts: max_iter: 16" in md
    assert "- `status` outcome: converged: 0 of 16; stopped by max_iter: 16" in md


def test_checkpoint_writes_never_follow_a_planted_symlink(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    ckpt = tmp_path / "c"
    ckpt.mkdir()
    for name in ("chunk_000000000000_000000000008.npz", ".manifest.json.tmp"):
        (ckpt / name).symlink_to(victim)  # at a target, and at a guessable temporary name
    res = _run_to(ckpt)
    assert victim.read_text() == "precious" and res.n_computed == 24
    assert not (ckpt / "chunk_000000000000_000000000008.npz").is_symlink()
    assert _run_to(ckpt).n_resumed == 24
    (ckpt / "manifest.json").unlink()
    (ckpt / "manifest.json").symlink_to(victim)  # a manifest that is not one: refused, unread
    with pytest.raises(jh.InputError, match=r"manifest .* is unreadable"):
        _run_to(ckpt)
    assert victim.read_text() == "precious"
