"""Campaign watch: latency from the rig's record to the next excitation, against next/tell commands.

``jaxhinf campaign watch DIR`` runs as a user runs it (``python -m jaxhinf``, its default
``--poll 0.02 --settle 0.05``) while this process is the rig: it polls for
``excitations/exc-K.csv`` every millisecond, answers it with the simulated rig
(``CampaignRig``, the two-mass plant of ``jaxhinf.plants.two_mass``) into a hidden file of
``records/`` and renames that into ``rec-K.csv``. The latency of experiment K is the time from
that rename to the moment ``exc-(K+1).csv`` is seen: what the rig waits between two experiments.
The first record's latency (its ``tell`` is the process's first: a compilation would show
there) is reported apart from the median of the others. Peer, measured in the same run on a copy of the same
campaign: the step-by-step commands a script would run instead, ``jaxhinf campaign tell DIR
REC`` then ``jaxhinf campaign next DIR`` (each its own interpreter). Before timing, the watched
campaign's ``state.npz`` is checked to be byte-identical to the same campaign told in this
process through ``Campaign``. ``--quick``: one small campaign, the peer on one experiment.
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

#: (label, procedure, p = q, N, iterations) of the watched campaigns
_CONFIGS = [
    ("Procedure 2, 2x2 two-mass, N = 1024, 4 iterations", 2, 2, 1024, 4),
    ("Procedure 1, SISO (two-mass 1,1), N = 4096, 10 iterations", 1, 1, 4096, 10),
]
_QUICK = [("Procedure 2, 2x2 two-mass, N = 128, 1 iteration", 2, 2, 128, 1)]


def _plant(p):
    from jaxhinf.plants import two_mass

    g = two_mass()
    return g if p == 2 else g[0:1, 0:1]


def _init(d, procedure, p, N, iterations):
    from jaxhinf._cli import main

    rc = main(["campaign", "init", str(d), "--procedure", str(procedure), "--inputs", str(p),
               "--outputs", str(p), "--samples", str(N), "--dt", "0.001", "--iterations",
               str(iterations), "--seed", "5"])  # fmt: skip
    if rc:
        raise RuntimeError(f"campaign init failed ({rc})")


def _answer(rig, d: Path, k: int) -> float:
    """Answer exc-K into a hidden file of records/, rename it into rec-K.csv; the rename's
    time (``perf_counter``)."""
    hidden = d / "records" / f".rig-{k:04d}.csv"  # not the name watch waits for
    rig.answer(d / "excitations" / f"exc-{k:04d}.csv", hidden)
    os.replace(hidden, d / "records" / f"rec-{k:04d}.csv")
    return time.perf_counter()


def _wait_file(path: Path, proc=None, limit=600.0) -> float | None:
    end = time.perf_counter() + limit
    while not path.exists():
        if proc is not None and proc.poll() is not None:
            return None
        if time.perf_counter() > end:
            raise RuntimeError(f"{path} did not appear in {limit:.0f} s")
        time.sleep(0.001)
    return time.perf_counter()


def _watch_latencies(d: Path, rig) -> tuple[list[float], float]:
    """Run watch on ``d`` as the rig's partner: (latencies in s, wall time of the run)."""
    t0 = time.perf_counter()
    with open(d.parent / f"{d.name}-watch.out", "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "jaxhinf", "campaign", "watch", str(d),
                                 "--timeout", "300"], stdout=out, stderr=subprocess.STDOUT)  # fmt: skip
        latencies, k = [], 1
        try:
            if _wait_file(d / "excitations" / "exc-0001.csv", proc) is None:
                raise RuntimeError("watch exited before its first excitation")
            while True:
                told = _answer(rig, d, k)
                seen = _wait_file(d / "excitations" / f"exc-{k + 1:04d}.csv", proc)
                if seen is None:
                    break  # the campaign finished (or watch failed: checked below)
                latencies.append(seen - told)
                k += 1
            proc.wait(timeout=300)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    if proc.returncode != 0:
        raise RuntimeError(f"watch exited {proc.returncode}: "
                           f"{(d.parent / f'{d.name}-watch.out').read_text()[-2000:]}")  # fmt: skip
    return latencies, time.perf_counter() - t0


def _in_process(d: Path, rig) -> None:
    """The same campaign told through ``Campaign`` in this process (the reference)."""
    import jaxhinf as jh

    c = jh.Campaign(d)
    while c.waiting() is not None:
        exc = c.next_excitation()
        rig.answer(exc.path, exc.record)
        c.tell(exc.record)


def _step_latencies(d: Path, rig, n: int) -> list[float]:
    """``jaxhinf campaign tell`` + ``next`` as two commands, after each of ``n`` records."""
    run = lambda *a: subprocess.run([sys.executable, "-m", "jaxhinf", "campaign", *map(str, a)],  # noqa: E731
                                    check=True, capture_output=True, text=True)  # fmt: skip
    import jaxhinf as jh

    jh.Campaign(d).next_excitation()  # the first excitation: not timed, no command needed
    out = []
    for k in range(1, n + 1):
        told = _answer(rig, d, k)
        run("tell", d, d / "records" / f"rec-{k:04d}.csv")
        run("next", d)
        out.append(time.perf_counter() - told)
    return out


def run(quick: bool = False) -> dict[str, Any]:
    import jaxhinf as jh

    rows, configs = [], []
    n_peer = 1 if quick else 3
    for label, procedure, p, N, iterations in _QUICK if quick else _CONFIGS:
        rig = jh.CampaignRig(_plant(p), noise_std=1e-3, seed=1)
        with tempfile.TemporaryDirectory() as tmp:
            base = Path(tmp) / "base"
            _init(base, procedure, p, N, iterations)
            for name in ("watched", "reference", "steps"):
                shutil.copytree(base, Path(tmp) / name)  # one campaign id for all three
            _in_process(Path(tmp) / "reference", rig)
            lat, wall = _watch_latencies(Path(tmp) / "watched", rig)
            ref = (Path(tmp) / "reference" / "state.npz").read_bytes()
            if (Path(tmp) / "watched" / "state.npz").read_bytes() != ref:
                raise AssertionError(f"{label}: the watched campaign's state differs from the "
                                     "in-process campaign's")  # fmt: skip
            steps = _step_latencies(Path(tmp) / "steps", rig, n_peer)
        rest = lat[1:] or lat
        median, peer = statistics.median(rest), statistics.median(steps)
        rows.append([label, len(lat) + 1, f"{1000 * median:.0f}", f"{1000 * max(rest):.0f}",
                     f"{1000 * lat[0]:.0f}", f"{peer:.2f}", f"{peer / median:.0f}x",
                     f"{wall:.1f}"])  # fmt: skip
        configs.append({"label": label, "procedure": procedure, "p": p, "q": p, "N": N,
                        "iterations": iterations, "experiments": len(lat) + 1,
                        "latencies_s": lat, "median_latency_s": median,
                        "first_latency_s": lat[0], "step_commands_s": steps,
                        "watch_wall_s": wall})  # fmt: skip
        print(f"  {label}: watch median {1000 * median:.0f} ms (first {1000 * lat[0]:.0f} ms), "
              f"tell + next commands {peer:.2f} s", flush=True)  # fmt: skip
    table = {
        "title": "Record to next excitation: jaxhinf campaign watch against tell + next commands",
        "columns": ["campaign", "experiments", "watch median [ms]", "watch max [ms]",
                    "watch first [ms]", "tell + next commands [s]", "speed-up",
                    "watch run [s]"],
        "rows": rows,
        "notes": [
            "watch: from the rig's rename of rec-K.csv to exc-(K+1).csv seen (polled every 1"
            " ms), default --poll 0.02 --settle 0.05: a record is taken once unchanged for 50"
            " ms (half a poll more on average), then tell, the next excitation's ask and their"
            " fsynced writes take the rest. 'first': the run's first record, whose tell is the"
            " process's first (it would show a compilation; the campaign path compiles"
            " nothing); median and max over the others. Target (issue 28): median under 0.5 s.",
            f"tell + next commands: the median over {n_peer} experiment(s) of the two commands"
            " run one after the other, each a new interpreter that imports JAX.",
            "'watch run': the whole watched campaign, interpreter start and import included.",
        ],
    }  # fmt: skip
    return {
        "description": __doc__.splitlines()[0],
        "config": {"poll_s": 0.02, "settle_s": 0.05, "peer_experiments": n_peer},
        "campaigns": configs,
        "tables": [table],
    }
