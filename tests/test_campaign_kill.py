"""``jaxhinf campaign`` killed with SIGKILL at 20 random points (at writes, fsyncs and renames
by the crash hook, and at random times) and resumed ends bitwise where an uninterrupted run
ends: the same state, the same excitations, the same accepted records, byte for byte."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _campaign_steps import DT, files_digest, ok, small_plant, step
from _reference import SUBPROCESS_TIMEOUT

import jaxhinf as jh

pytestmark = pytest.mark.slow
HERE = Path(__file__).resolve().parent


def test_sigkill_at_20_random_points_then_resume_is_bitwise_an_uninterrupted_run(tmp_path):
    jh.save_system(tmp_path / "plant.npz", small_plant())
    base = tmp_path / "base"
    ok("campaign", "init", base, "--procedure", 2, "--inputs", 2, "--outputs", 2, "--samples",
       256, "--dt", DT, "--iterations", 6)  # fmt: skip
    shutil.copytree(base, tmp_path / "killed")  # the same campaign id for both runs
    shutil.copytree(base, tmp_path / "reference")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
    server = subprocess.Popen([sys.executable, str(HERE / "campaign_worker.py")], cwd=HERE,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)  # fmt: skip
    while step(tmp_path / "reference", tmp_path / "plant.npz"):  # while the server imports
        pass
    rng = np.random.default_rng(21)
    answers, plan = [], []
    try:
        for i in range(20):  # alternately: at the k-th write/fsync/rename, after t seconds
            crash_at, delay = (int(rng.integers(1, 30)), 0.0) if i % 2 else (0, rng.uniform(0.3, 1.8))
            plan.append((crash_at, round(delay, 2)))
            server.stdin.write(f"RUN {tmp_path / 'killed'} {tmp_path / 'plant.npz'} {crash_at} {delay}\n")
            server.stdin.flush()
            answers.append(server.stdout.readline().strip())
        server.stdin.write(f"RUN {tmp_path / 'killed'} {tmp_path / 'plant.npz'} 0 0\n")
        server.stdin.flush()
        answers.append(server.stdout.readline().strip())
        server.stdin.close()
        server.wait(timeout=SUBPROCESS_TIMEOUT)
    finally:
        if server.poll() is None:
            server.kill()
    assert answers[:20].count("KILLED") == 20, list(zip(plan, answers))
    assert answers[20] == "DONE", answers
    killed, reference = files_digest(tmp_path / "killed"), files_digest(tmp_path / "reference")
    assert killed == reference  # state.npz, excitations, records, accepted: byte for byte
    assert len([k for k in reference if k.startswith("accepted/")]) == 6 * 5
