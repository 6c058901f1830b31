"""Shared by the campaign tests and their worker: a small plant, and a campaign driven through
the command line (``jaxhinf._cli.main``, the console entry point) one step at a time."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
from _reference import random_stable_system

DT = 0.001


def small_plant(p=2, q=2, seed=7):
    import jaxhinf as jh

    A, B, C, D = random_stable_system(np.random.default_rng(seed), 3, p, q, radius=(0.3, 0.8))
    return jh.StateSpace(A, B, C, D, dt=DT)


def cli(*argv) -> tuple[int, str, str]:
    """Run ``jaxhinf ARGV`` in this process; ``(status, stdout, stderr)``."""
    from jaxhinf._cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def ok(*argv) -> str:
    rc, out, err = cli(*argv)
    assert rc == 0, (argv, out, err)
    return out


def waiting(directory) -> int | None:
    """The experiment the campaign waits for, from ``status`` (None once finished)."""
    out = ok("campaign", "status", directory, "--plot", Path(directory) / "status.png")
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("status"))
    return None if "finished" in line or "all measured" in line else int(line.split()[-1])


def step(directory, plant_file, *rig) -> bool:
    """One experiment: next, the simulated rig, tell. False once the campaign has finished."""
    rc, out, err = cli("campaign", "next", directory)
    if rc == 2 and "finished" in err:
        return False
    assert rc == 0, (out, err)
    record = out.split("the rig must write ")[1].split()[0]
    ok("campaign", "simulate", directory, "--plant", plant_file, *rig)
    ok("campaign", "tell", directory, record)
    return True


def files_digest(directory) -> dict:
    """Every file under ``directory`` (the lock file included) with its bytes' hash."""
    import hashlib

    return {
        str(f.relative_to(directory)): hashlib.sha256(f.read_bytes()).hexdigest()
        for f in sorted(Path(directory).rglob("*"))
        if f.is_file()
    }
