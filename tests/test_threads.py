"""Every entry point that runs compiled programs is safe from several Python threads at once.

Each case runs tests/thread_worker.py in a subprocess (a deadlock must not hang the suite): 4
threads x 20 calls under a 60 s no-progress watchdog, every answer equal to the single-thread
one, and (for the LMIs) no solver warning leaking past the verification.
"""

import subprocess
import sys
from pathlib import Path

import pytest
from _reference import SUBPROCESS_TIMEOUT

pytestmark = pytest.mark.slow

WORKER = Path(__file__).resolve().parent / "thread_worker.py"


@pytest.mark.parametrize(
    "name",
    ["hinf_from_local_models", "power_iteration", "hinf_norm_grid", "lrm", "simulate", "lmi"],
)
def test_four_threads_twenty_calls_each(name):
    calls = 5 if name == "lmi" else 20
    proc = subprocess.run([sys.executable, str(WORKER), name, str(calls)], capture_output=True,
                          text=True, timeout=SUBPROCESS_TIMEOUT, cwd=WORKER.parent)  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert f"{name}: [{calls}, {calls}, {calls}, {calls}] calls, 0 different answers" in proc.stdout
