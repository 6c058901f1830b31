"""``jaxhinf montecarlo --coordinator HOST:PORT --num-processes K --process-id I`` end to end.

Every job here is K local processes of one CPU device each, started as ``python -m jaxhinf``:
2 and 3 processes give bitwise the results of one; a process killed mid-study ends the others
with a non-zero status within the ``--timeout`` (no hang), and running the same commands again
resumes from the checkpoint, bitwise equal to an uninterrupted run; every option mistake is one
line and status 2. Each wait has a deadline and every process is killed in a ``finally``.
"""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from jaxhinf.montecarlo._distributed import LOST

TIMEOUT = 5  # --timeout of the jobs (seconds without a heartbeat: a process counts as lost)
DEADLINE = 240  # a whole job on 2 busy cores: start, compilation, run, summary
CONFIG = {
    "study": "power_iteration",
    "system": {"A": [[1.6, -0.8], [1.0, 0.0]], "B": [[1.0], [0.0]], "C": [[0.1, 0.05]],
               "D": [[0.0]], "dt": 1},
    "n": 768, "N": 128, "n_iter": 4, "noise_std": 0.05, "truth": "none",
    "batch_size": 8, "chunk_size": 16,
}  # fmt: skip
DONE = re.compile(r"(\d+) realizations \((\d+) from the checkpoint\)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env() -> dict:
    # outside any cluster job: --distributed must not find one in the test's own environment
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("SLURM_", "OMPI_", "PMI_", "PMIX_"))}  # fmt: skip
    env.update(XLA_FLAGS="--xla_force_host_platform_device_count=1", JAX_PLATFORMS="cpu")
    return env


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    path = tmp_path_factory.mktemp("study") / "study.json"
    path.write_text(json.dumps(CONFIG))
    return path


class Job:
    """K processes of one ``jaxhinf montecarlo`` command (K = 1: no job options)."""

    def __init__(self, config, k, where, *extra, checkpoints=None):
        self.dir, self.procs, self.logs = where, [], []
        where.mkdir(parents=True, exist_ok=True)
        port = _free_port()
        for i in range(k):
            job = []
            if k > 1:
                job = ["--coordinator", f"127.0.0.1:{port}", "--num-processes", str(k),
                       "--process-id", str(i), "--timeout", str(TIMEOUT)]  # fmt: skip
            if checkpoints is not None:
                job += ["--checkpoint", str(checkpoints[i])]
            out, err = open(where / f"out{i}.txt", "w"), open(where / f"err{i}.txt", "w")
            self.logs += [out, err]
            cmd = [sys.executable, "-m", "jaxhinf", "montecarlo", str(config), "--no-progress",
                   "--bootstrap", "20", "--out", str(where / "out"), *extra, *job]  # fmt: skip
            self.procs.append(subprocess.Popen(cmd, env=_env(), stdout=out, stderr=err))

    def wait(self, deadline=DEADLINE, procs=None) -> list[int]:
        """The exit statuses; every process still running at ``deadline`` fails the test."""
        procs = self.procs if procs is None else procs
        end = time.monotonic() + deadline
        for p in procs:
            try:
                p.wait(timeout=max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                pytest.fail(f"process {self.procs.index(p)} still runs after {deadline} s")
        return [p.returncode for p in procs]

    def kill(self):
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)  # a stopped process dies only once continued
                p.kill()
                p.wait(timeout=30)
        for f in self.logs:
            f.close()

    def text(self, i=0, stream="out") -> str:
        return (self.dir / f"{stream}{i}.txt").read_text()

    def done(self) -> tuple[int, int]:
        """``(realizations, resumed)`` as process 0 printed them."""
        m = DONE.search(self.text())
        assert m, self.text() + self.text(0, "err")
        return int(m[1]), int(m[2])

    def results(self) -> dict:
        with np.load(self.dir / "out" / "results.npz") as z:
            return dict(z)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.kill()


def _run(config, k, where, *extra, **kw) -> "Job":
    with Job(config, k, where, *extra, **kw) as job:
        assert job.wait() == [0] * k, [job.text(i, "err")[-2000:] for i in range(k)]
    return job


def _same(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b) and "gamma" in a
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@pytest.fixture(scope="module")
def single(config, tmp_path_factory):
    """The study in one process: the results every job must reproduce bit for bit."""
    return _run(config, 1, tmp_path_factory.mktemp("single")).results()


@pytest.mark.slow  # K interpreters each import JAX and compile: .ci/slow
@pytest.mark.parametrize("k", [2, 3])
def test_k_processes_give_the_bits_of_one(config, single, tmp_path, k):
    job = _run(config, k, tmp_path)
    assert f"on {k} device(s) of {k} processes" in job.text()
    assert job.done() == (CONFIG["n"], 0)
    for i in range(1, k):  # only process 0 reports and writes
        assert "realizations" not in job.text(i)
    _same(job.results(), single)


def _wait_for_a_chunk(job: Job, ckpt, deadline=DEADLINE) -> None:
    end = time.monotonic() + deadline
    while not (ckpt / "manifest.json").exists():  # written once a chunk is complete
        assert all(p.poll() is None for p in job.procs), "a process ended before a chunk"
        assert time.monotonic() < end, f"no checkpoint chunk after {deadline} s"
        time.sleep(0.02)


@pytest.mark.slow
@pytest.mark.parametrize(
    "k, victim, sig",
    [
        (2, 1, signal.SIGKILL),
        (2, 0, signal.SIGKILL),
        # a frozen process (a host gone silent: no connection reset) is found by the heartbeats
        (2, 1, signal.SIGSTOP),
        (3, 1, signal.SIGKILL),
    ],
)
def test_a_lost_process_ends_the_job_and_the_rerun_resumes(
    config, single, tmp_path, k, victim, sig
):
    ckpt = tmp_path / "ckpt"
    with Job(config, k, tmp_path / "first", checkpoints=[ckpt] * k) as first:
        _wait_for_a_chunk(first, ckpt)
        first.procs[victim].send_signal(sig)
        t0 = time.monotonic()
        others = [p for i, p in enumerate(first.procs) if i != victim]
        status = first.wait(deadline=3 * TIMEOUT + 5, procs=others)
        elapsed = time.monotonic() - t0
    # the survivor left with LOST (its collective with the dead process failed) or was ended
    # by JAX's coordination service (SIGABRT) when the heartbeats stopped
    assert all(s in (LOST, -signal.SIGABRT) for s in status), status
    assert elapsed < 3 * TIMEOUT + 5
    for i, s in zip([i for i in range(k) if i != victim], status):
        if s == LOST:
            assert "run the same commands again to resume" in first.text(i, "err")
    n_chunks = len(json.loads((ckpt / "manifest.json").read_text())["chunks"])
    assert 0 < n_chunks

    # a process given another directory sees another checkpoint: refused, not mixed in
    with Job(config, 2, tmp_path / "apart", checkpoints=[ckpt, tmp_path / "empty"]) as apart:
        assert apart.wait() == [2, 2]
        assert "see different checkpoints" in apart.text(1, "err")

    again = _run(config, k, tmp_path / "again", checkpoints=[ckpt] * k)
    n, resumed = again.done()
    assert n == CONFIG["n"] and 0 < resumed < n
    _same(again.results(), single)


ONE_LINE = "jaxhinf montecarlo: error:"


@pytest.mark.parametrize(
    "options, config_extra, message",
    [
        (["--coordinator", "127.0.0.1:1234", "--process-id", "0"], {}, "--num-processes is missing"),
        (["--coordinator", "127.0.0.1:99999"], {}, "argument --coordinator: expected HOST:PORT"),
        (["--coordinator", "node17"], {}, "argument --coordinator: expected HOST:PORT"),
        (["--coordinator", "127.0.0.1:1234", "--num-processes", "2", "--process-id", "2"], {},
         r"--process-id must be in 0\.\.1 \(--num-processes is 2\), got 2"),
        (["--distributed"], {}, "--distributed found no SLURM or Open MPI job"),
        ([], {"distributed": True}, "--distributed found no SLURM or Open MPI job"),
        ([], {"distributed_timeout": 0}, "distributed_timeout must be a number of seconds >= 1"),
        ([], {"distributed_timeout": "60"}, "distributed_timeout must be a number of seconds"),
        ([], {"distributed": "yes"}, "distributed must be true or false"),
    ],
)  # fmt: skip
def test_job_mistakes_are_one_line_and_status_2(tmp_path, options, config_extra, message):
    path = tmp_path / "study.json"
    path.write_text(json.dumps({**CONFIG, **config_extra}))
    cmd = [sys.executable, "-m", "jaxhinf", "montecarlo", str(path), "--no-progress", *options]
    p = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=120)
    err = p.stderr.strip()
    assert p.returncode == 2, err
    assert err.startswith(ONE_LINE) and "\n" not in err, err
    assert re.search(message, err), err
