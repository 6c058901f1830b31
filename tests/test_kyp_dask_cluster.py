"""The KYP LMIs of the global estimate on a real Dask cluster (issue 29, item 5).

A ``dask scheduler`` and ``dask worker`` s, each its own process started here (as on a cluster,
``--scheduler-file`` for the address), and ``Client(scheduler_file=...).get_executor()`` as the
executor of :func:`jaxhinf.hinf_from_local_models`. The reference is a spawn process pool on the
same problem. They are not bitwise equal: a Dask worker's BLAS rounds otherwise than a pool
worker's (seen: 13 of 127 per-model bounds apart by up to 8e-7 relative, within the 1e-6 width
the LMI brackets are worked to), so every per-model bound must agree within twice the bracket
width (both brackets hold the same peak) and the certificates must be the same. A worker
SIGKILLed while it runs a batch of solves is survived: the scheduler reschedules the batch on
the other worker and the certified answer is the same.
"""

from __future__ import annotations

import concurrent.futures
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from test_kyp import _resonance_models

import jaxhinf as jh

distributed = pytest.importorskip("distributed")

# a scheduler and two workers, each its own interpreter (about a minute on two cores): .ci/slow
pytestmark = pytest.mark.slow

#: Limit of every wait here (a start, a run, a shutdown): only a hang reaches it.
HANG = 300.0


class _Cluster:
    """A scheduler and workers, each a ``python -m distributed.cli...`` subprocess."""

    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.file = tmp / "scheduler.json"
        self.procs: list[subprocess.Popen] = []
        self.workers: dict[str, subprocess.Popen] = {}  # name -> process
        # the workers import the jaxhinf this process imported, with this process's XLA_FLAGS
        # (set by `import jaxhinf`); the jobs' unpickling imports jaxhinf there (x64 and all)
        root = str(Path(jh.__file__).resolve().parent.parent)
        path = os.environ.get("PYTHONPATH")
        self.env = dict(os.environ, PYTHONPATH=root if not path else root + os.pathsep + path)
        self._start("scheduler", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                    "--port", "0", "--no-dashboard", "--scheduler-file", str(self.file),
                    "--idle-timeout", "600")  # fmt: skip
        deadline = time.monotonic() + HANG
        while not self._scheduler_file_ready():
            if self.procs[0].poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("the scheduler did not start:\n" + self.log("scheduler"))
            time.sleep(0.05)

    def _scheduler_file_ready(self) -> bool:
        try:
            return "address" in json.loads(self.file.read_text())
        except (OSError, ValueError):
            return False

    def _start(self, name, module, *args):
        log = open(self.tmp / f"{name}.log", "wb")
        proc = subprocess.Popen([sys.executable, "-m", module, *args], stdout=log,
                                stderr=subprocess.STDOUT, env=self.env, cwd=self.tmp)  # fmt: skip
        log.close()
        self.procs.append(proc)
        return proc

    def add_worker(self, name: str) -> subprocess.Popen:
        # --no-nanny: the process started here is the worker (a nanny would restart a killed
        # one); --death-timeout: it exits by itself if the scheduler goes away
        proc = self._start(name, "distributed.cli.dask_worker", "--scheduler-file",
                           str(self.file), "--nthreads", "1", "--no-nanny", "--name", name,
                           "--memory-limit", "0", "--local-directory", str(self.tmp),
                           "--death-timeout", "60")  # fmt: skip
        self.workers[name] = proc
        return proc

    def log(self, name: str) -> str:
        try:
            return (self.tmp / f"{name}.log").read_text(errors="replace")[-3000:]
        except OSError:
            return ""

    def logs(self) -> str:
        return "\n".join(f"--- {n}\n{self.log(n)}" for n in ["scheduler", *self.workers])

    def close(self):
        # SIGKILL: the results are in; a SIGTERMed worker whose scheduler also goes away waits
        # about 20 s to reconnect before it exits
        for proc in self.procs:
            if proc.poll() is None:
                proc.kill()
        for proc in self.procs:
            proc.wait(timeout=HANG)


@pytest.fixture
def cluster(tmp_path):
    """A scheduler, two one-thread workers and a client connected through the scheduler file."""
    c = _Cluster(tmp_path)
    try:
        for i in range(2):
            c.add_worker(f"w{i}")
        with distributed.Client(scheduler_file=str(c.file), timeout=HANG,
                                set_as_default=False) as client:  # fmt: skip
            try:
                client.wait_for_workers(2, timeout=HANG)
            except Exception as e:
                raise RuntimeError(f"workers did not join ({e}):\n{c.logs()}") from e
            c.client = client
            yield c
    finally:
        c.close()


def _in_thread(fn):
    """``fn()`` in a daemon thread; :func:`_join` waits for it (a hang fails, never blocks)."""
    out = {}

    def target():
        try:
            out["value"] = fn()
        except BaseException as e:
            out["error"] = e

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    return thread, out


def _join(thread, out, cluster, timeout=HANG):
    thread.join(timeout)
    assert not thread.is_alive(), f"the estimate hung for {timeout} s:\n{cluster.logs()}"
    if "error" in out:
        raise out["error"]
    return out["value"]


def _pool_reference(models, **kw):
    """The same estimate through a spawn process pool of two workers."""
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=ctx) as pool:
        return jh.hinf_from_local_models(models, executor=pool, **kw)


def _assert_same(out, ref, width):
    """The same certificates, and bounds within twice the bracket width ``width`` the LMIs are
    worked to (each bracket holds the model's peak; rounding differs between processes)."""
    np.testing.assert_array_equal(out.certified, ref.certified)
    assert out.n_certified == ref.n_certified
    assert set(out.status_name) | set(ref.status_name) <= {"certified", "certified-wide"}
    for name in ("gamma", "gamma_k"):
        np.testing.assert_allclose(getattr(out, name), getattr(ref, name), rtol=2 * width,
                                   atol=0, err_msg=name)  # fmt: skip
    # the lower bound and the frequencies come from the level-set method in this process
    for name in ("gamma_lower", "frequency"):
        np.testing.assert_array_equal(getattr(out, name), getattr(ref, name), err_msg=name)
    assert out.stats["realizations"] == ref.stats["realizations"]


def _probes():
    """Functions to run on the workers (``client.run``): nested, so cloudpickle ships them by
    value and the workers need not import this test module."""

    def env():
        """What ``import jaxhinf`` configured on a worker (``None`` before the import)."""
        import os
        import sys

        if "jaxhinf" not in sys.modules:
            return None
        jax = sys.modules["jax"]
        return bool(jax.config.read("jax_enable_x64")), os.environ.get("XLA_FLAGS", "")

    def warm():
        """Import what the first LMI would, so that a kill lands in the solves."""
        import cvxpy  # noqa: F401

        import jaxhinf._local._kyp  # noqa: F401

    def executing(dask_worker):
        return sorted(str(ts.key) for ts in dask_worker.state.executing)

    return env, warm, executing


_ENV, _WARM, _EXECUTING = _probes()


def test_dask_cluster_equals_process_pool(cluster):
    """127 LMIs (every local model certified) on two worker processes, as a process pool."""
    _, models = _resonance_models()
    kw = dict(method="lmi", certify_all=True)
    ref = _pool_reference(models, **kw)
    client = cluster.client
    assert set(client.run(_ENV).values()) == {None}  # fresh workers: no jaxhinf yet
    run = lambda: jh.hinf_from_local_models(models, executor=client.get_executor(), **kw)  # noqa: E731
    with distributed.get_task_stream(client) as stream:
        out = _join(*_in_thread(run), cluster)
    _assert_same(out, ref, 1e-6)  # the "lmi" bracket width
    assert out.n_certified == models.frequency.shape[0] == 127
    assert set(out.status_name) == {"certified", "certified-wide"}
    assert out.stats["realizations"].keys() == {"modal", "descriptor"}
    # both workers solved batches, and unpickling them imported jaxhinf as a user's import does
    ran = {r["worker"] for r in stream.data if str(r["key"]).startswith("lmi_peak_batch")}
    assert ran == set(client.scheduler_info()["workers"])
    for x64, flags in client.run(_ENV).values():
        assert x64 and "--xla_cpu_enable_concurrency_optimized_scheduler=false" in flags


def test_dask_cluster_survives_a_killed_worker(cluster):
    """SIGKILL one of two workers while it runs a batch of Algorithm 1's solves: the scheduler
    reschedules the batch on the other worker and the answer is the pool's."""
    _, models = _resonance_models(64)
    # 31 models of about 28 feasibility SDPs each: batches of about a second on two cores
    kw = dict(method="bisection", certify_all=True)
    ref = _pool_reference(models, **kw)
    client = cluster.client
    client.run(_WARM)  # cvxpy and the LMI module imported: the batches start with solves
    pids = client.run(os.getpid)
    run = lambda: jh.hinf_from_local_models(models, executor=client.get_executor(), **kw)  # noqa: E731
    with distributed.get_task_stream(client) as stream:
        thread, out = _in_thread(run)
        victim = key = None
        deadline = time.monotonic() + HANG
        while victim is None:  # the first batch seen running (it started within ~10 ms)
            assert thread.is_alive(), "the estimate ended before a batch was seen running"
            assert time.monotonic() < deadline, cluster.logs()
            for addr, keys in client.run(_EXECUTING).items():
                keys = [k for k in keys if k.startswith("lmi_peak_batch")]
                if keys:
                    victim, key = addr, keys[0]
                    break
            else:
                time.sleep(0.01)
        os.kill(pids[victim], signal.SIGKILL)
        while victim in client.scheduler_info()["workers"]:
            assert time.monotonic() < deadline, "the scheduler did not see the worker die"
            time.sleep(0.05)
        assert len(client.scheduler_info()["workers"]) == 1
        res = _join(thread, out, cluster)
    _assert_same(res, ref, 1e-7)  # Algorithm 1's stopping width
    assert res.n_certified == 31
    # the scheduler removed the worker unexpectedly with the batch running on it ...
    removed = [e for _, e in client.get_events("all") if e.get("action") == "remove-worker"]
    assert [e["worker"] for e in removed] == [victim]
    assert not removed[0]["expected"] and key in {str(k) for k in removed[0]["processing-tasks"]}
    # ... which had not finished there, and was run again on the surviving worker
    finished = [r["worker"] for r in stream.data if str(r["key"]) == key]
    assert finished == [w for w in pids if w != victim]
