"""JAX's persistent compilation cache: the first and the second run of a command.

Each command is its own interpreter, as a user runs it. A round gives the command a fresh cache
directory (``JAXHINF_CACHE_DIR``) and runs it three times: with the cache off
(``JAXHINF_NO_COMPILATION_CACHE=1``, what every run cost before), then twice with it (the first
fills the cache, the second loads from it). Medians over the rounds; the ratio is the second
run's median over the first's. Commands: ``jaxhinf estimate --peak lmi`` on a three-period
record of a lightly damped resonance (the data of ``tests/test_cli.py``), and ``jaxhinf
montecarlo`` of a Procedure 2 study on the two-mass plant.

``--quick`` (a smoke test of the harness): one round without the cache-off run, the default
peak method instead of the LMIs and a smaller Monte Carlo study.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def _resonance_record(path: Path) -> None:
    """The ``resonance`` record of tests/test_cli.py: scipy and numpy only, no JAX."""
    import numpy as np
    import scipy.signal

    fs, n, periods, lines = 2000.0, 1000, 3, np.arange(5, 451)
    w0, zeta = 2 * np.pi * 100.9, 0.02
    A, B = np.array([[0, 1], [-(w0**2), -2 * zeta * w0]]), np.array([[0], [w0**2]])
    Ad, Bd, *_ = scipy.signal.cont2discrete((A, B, np.array([[1.0, 0.0]]), np.zeros((1, 1))),
                                            1 / fs, method="zoh")  # fmt: skip
    rng = np.random.default_rng(0)
    spectrum = np.zeros(n // 2 + 1, complex)
    spectrum[lines] = np.exp(2j * np.pi * rng.random(lines.size))
    period = np.fft.irfft(spectrum, n)
    u = np.tile(period / np.std(period), periods)
    num, den = scipy.signal.ss2tf(Ad, Bd, np.array([[1.0, 0.0]]), np.zeros((1, 1)))
    y = scipy.signal.lfilter(num[0], den, u)
    y = y + 1e-3 * np.std(y) * rng.standard_normal(y.shape)
    np.savez(path, u=u, y=y, fs=fs)


def _env(cache: Path | None) -> dict[str, str]:
    # a user's shell: no cache settings of the caller's (the test suite sets JAX's own)
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("JAXHINF_", "JAX_COMPILATION_CACHE", "JAX_PERSISTENT_CACHE"))}  # fmt: skip
    env["PYTHONWARNINGS"] = "ignore"
    if cache is None:
        env["JAXHINF_NO_COMPILATION_CACHE"] = "1"
    else:
        env["JAXHINF_CACHE_DIR"] = str(cache)
    return env


def _timed(argv: list[str], env: dict[str, str], cwd: Path) -> float:
    t0 = time.perf_counter()
    out = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=cwd)
    elapsed = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed ({out.returncode}): {out.stderr[-400:]}")
    return elapsed


def _cache_size(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def run(quick: bool = False) -> dict[str, Any]:
    rounds = 1 if quick else 3
    load_start = os.getloadavg()
    py = sys.executable
    rows, raw = [], {}
    with tempfile.TemporaryDirectory(prefix="jaxhinf-bench-cache-") as tmp:
        work = Path(tmp)
        _resonance_record(work / "rec.npz")
        study = {"study": "power_iteration", "system": "two_mass", "n": 32 if quick else 128,
                 "N": 1024, "n_iter": 10, "snr": 100, "batch_size": 32}  # fmt: skip
        (work / "study.json").write_text(json.dumps(study))
        peak = [] if quick else ["--peak", "lmi"]
        commands = {
            f"jaxhinf estimate {' '.join(peak)} (N = 1000, 3 periods)".replace("  ", " "): [
                py, "-m", "jaxhinf", "estimate", "--data", "rec.npz", "--periods", "3", *peak],
            f"jaxhinf montecarlo (Procedure 2, two-mass, n = {study['n']}, N = 1024)": [
                py, "-m", "jaxhinf", "montecarlo", "study.json", "--no-progress",
                "--bootstrap", "100"],
        }  # fmt: skip
        for label, argv in commands.items():
            times: dict[str, list[float]] = {"cache off": [], "first": [], "second": []}
            sizes = []
            for k in range(rounds):
                cache = work / f"cache-{len(raw)}-{k}"
                if not quick:
                    times["cache off"].append(_timed(argv, _env(None), work))
                times["first"].append(_timed(argv, _env(cache), work))
                times["second"].append(_timed(argv, _env(cache), work))
                sizes.append(_cache_size(cache))
                print(f"  {label} round {k + 1}: "
                      + ", ".join(f"{n} {v[-1]:.1f} s" for n, v in times.items() if v), flush=True)  # fmt: skip
            med = {n: statistics.median(v) if v else float("nan") for n, v in times.items()}
            raw[label] = {"times_s": times, "cache_bytes": sizes}
            rows.append([label, rounds, med["cache off"], med["first"], med["second"],
                         med["second"] / med["first"], statistics.median(sizes) / 1e6])  # fmt: skip
    load_end = os.getloadavg()
    return {
        "description": "First and second run of a jaxhinf command with JAX's persistent "
        "compilation cache in a fresh directory, and the same command with the cache off.",
        "commands": raw,
        "tables": [
            {
                "title": "The persistent compilation cache: wall time of a command (medians)",
                "columns": [
                    "command",
                    "rounds",
                    "cache off s",
                    "first s",
                    "second s",
                    "second / first",
                    "cache MB",
                ],
                "rows": rows,
                "notes": [
                    "Each run is a fresh interpreter; a round is: cache off, then first and second "
                    "run in a fresh JAXHINF_CACHE_DIR.",
                    "The second run still starts Python, imports JAX and runs the solves; what it "
                    "saves is compilation.",
                    f"Load average (1, 5, 15 min) at start {tuple(round(x, 2) for x in load_start)}"
                    f", at end {tuple(round(x, 2) for x in load_end)}: a shared 2-core machine.",
                ],
            }
        ],
    }
