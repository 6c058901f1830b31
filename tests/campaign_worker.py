"""Fork server for the SIGKILL test of ``jaxhinf campaign`` (tests/test_campaign_kill.py).

It imports jaxhinf's dependencies once (about 4 s of the 4.5 s of ``import jaxhinf``) but
not jaxhinf, whose import starts JAX's CPU backend (tuning/_nn.py computes at import), and a
child forked from a process with a running backend deadlocks in its first compilation (XLA's
thread pool does not survive fork). For every request
``RUN DIR PLANT CRASH_AT DELAY`` on stdin it forks a child that drives the campaign through
the command line (next, simulated rig, tell) until it finishes, the crash hook
``JAXHINF_CRASH_AT=CRASH_AT`` SIGKILLs it at that write/fsync/rename (0: never), or the server
SIGKILLs it after DELAY seconds (0: never). It answers ``DONE`` or ``KILLED`` on stdout.
"""

import os
import signal
import sys
import time

import control  # noqa: F401
import jax
import jax.numpy  # noqa: F401
import matplotlib
import scipy.io
import scipy.linalg
import scipy.signal  # noqa: F401
from jax._src import xla_bridge

#: a child that neither finishes nor is killed by then has hung
WATCHDOG_S = 120


def child(directory, plant, crash_at):
    if crash_at:
        os.environ["JAXHINF_CRASH_AT"] = str(crash_at)
    try:
        from _campaign_steps import step  # imports jaxhinf (0.6 s on top of its dependencies)

        while step(directory, plant):
            pass
    except BaseException as err:
        print(f"child failed: {err!r}", file=sys.stderr)
        os._exit(3)
    os._exit(0)


def main():
    matplotlib.use("Agg")
    assert not xla_bridge._backends, "JAX's backend started before fork"
    for line in sys.stdin:
        _, directory, plant, crash_at, delay = line.split()
        pid = os.fork()
        if pid == 0:
            child(directory, plant, int(crash_at))
        timer = float(delay) > 0  # else only the crash hook (or the watchdog) stops it
        end = time.monotonic() + (float(delay) if timer else WATCHDOG_S)
        status = None
        while status is None and time.monotonic() < end:
            reaped, st = os.waitpid(pid, os.WNOHANG)
            status = st if reaped else None
            time.sleep(0.005)
        if status is None:
            os.kill(pid, signal.SIGKILL)  # our own child, not yet reaped
            os.waitpid(pid, 0)
            print("KILLED" if timer else "HUNG", flush=True)
        elif os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL:
            print("KILLED", flush=True)  # by the crash hook
        else:
            print("DONE" if os.WEXITSTATUS(status) == 0 else f"FAILED {status}", flush=True)


if __name__ == "__main__":
    main()
