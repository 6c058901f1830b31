"""Campaign commands: what ``jaxhinf campaign next``, ``tell`` and ``status`` cost against
starting Python and importing JAX.

Each command is its own interpreter, as a rig script runs it (``python -m jaxhinf campaign ...``
through ``subprocess``). The peer is ``python -c "import jax, numpy"``, the floor of any command
that uses JAX, timed in the same rounds: round ``k`` times the import, then ``next`` (writes
excitation ``k``), then ``tell`` of the record the simulated rig wrote for it (the rig runs in
this process and is not timed), then ``status``. Medians over the rounds, and each command's
median over the import's median. Campaigns: Procedure 2 on the 2x2 two-mass plant and
Procedure 1 on its (1, 1) channel, with ``method="paper"``.

``--quick``: N = 128 and 2 rounds per campaign (a smoke test of the harness).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

#: (label, procedure, p = q, N, rounds)
_CONFIGS = [
    ("Procedure 2, 2x2 two-mass, N = 1024", 2, 2, 1024, 9),
    ("Procedure 1, SISO two-mass (1,1), N = 4096", 1, 1, 4096, 9),
]
_QUICK = [("Procedure 2, 2x2 two-mass, N = 128", 2, 2, 128, 2)]

#: Measured by hand before the numpy ask/tell driver and the lazy subpackages (commit 5144d9b,
#: the same 2-core machine, Procedure 2 on the 2x2 two-mass plant, N = 1024, load about 1).
BEFORE = {"import jax, numpy": (1.62, 2.14), "next": (3.30, 3.62), "tell": (6.71, 7.84),
          "simulate": (5.85, 6.85)}  # fmt: skip


def _timed(argv: list[str]) -> float:
    t0 = time.perf_counter()
    out = subprocess.run(argv, capture_output=True, text=True, env=os.environ | {"PYTHONWARNINGS": "ignore"})
    elapsed = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed ({out.returncode}): {out.stderr.strip()[-400:]}")
    return elapsed


def _campaign(label, procedure, p, N, rounds, log) -> dict[str, Any]:
    from jaxhinf import Campaign, CampaignRig
    from jaxhinf.plants import two_mass

    plant = two_mass() if p == 2 else two_mass()[0:1, 0:1]
    py = sys.executable
    times: dict[str, list[float]] = {"import jax, numpy": [], "next": [], "tell": [], "status": []}
    with tempfile.TemporaryDirectory(prefix="jaxhinf-bench-campaign-") as tmp:
        d = str(Path(tmp) / "c")
        per = 1 if p == 1 else 1 + p * p
        iterations = -(-rounds // per)
        _timed([py, "-m", "jaxhinf", "campaign", "init", d, "--procedure", str(procedure),
                "--inputs", str(p), "--outputs", str(p), "--samples", str(N), "--dt", "0.001",
                "--iterations", str(iterations)])  # fmt: skip
        rig = CampaignRig(plant, noise_std=1e-3, seed=1)
        for k in range(1, rounds + 1):
            times["import jax, numpy"].append(_timed([py, "-c", "import jax, numpy"]))
            times["next"].append(_timed([py, "-m", "jaxhinf", "campaign", "next", d]))
            c = Campaign(d)
            exc = c.directory.excitation(k, c.spec.file_format)
            rec = c.directory.record(k, c.spec.file_format)
            rig.answer(exc, rec)
            times["tell"].append(_timed([py, "-m", "jaxhinf", "campaign", "tell", d, str(rec)]))
            times["status"].append(_timed([py, "-m", "jaxhinf", "campaign", "status", d]))
            log(f"  {label} round {k}: " + ", ".join(f"{n} {v[-1]:.2f} s" for n, v in times.items()))
    med = {n: statistics.median(v) for n, v in times.items()}
    base = med["import jax, numpy"]
    rows = [[label, n, len(v), med[n], min(v), max(v), med[n] / base] for n, v in times.items()]
    return {"times_s": times, "median_s": med, "ratio_to_import": {n: med[n] / base for n in med},
            "rows": rows}  # fmt: skip


def run(quick: bool = False) -> dict[str, Any]:
    load_start = os.getloadavg()

    def log(msg: str) -> None:
        print(msg, flush=True)

    parts = [_campaign(*cfg, log) for cfg in (_QUICK if quick else _CONFIGS)]
    rows = [r for part in parts for r in part["rows"]]
    load_end = os.getloadavg()
    notes = [
        "Every command is a fresh interpreter (python -m jaxhinf campaign ...); the peer "
        "python -c 'import jax, numpy' is timed in the same rounds. Ratio = the command's median "
        "over the import's median.",
        "Before this change (commit 5144d9b, measured by hand on this machine, two runs each, "
        "Procedure 2 2x2 N = 1024): "
        + ", ".join(f"{k} {a:.2f}-{b:.2f} s" for k, (a, b) in BEFORE.items())
        + "; tell compiled the state update and the result, next the input scaling.",
        f"Load average (1, 5, 15 min) at start {tuple(round(x, 2) for x in load_start)}, at end "
        f"{tuple(round(x, 2) for x in load_end)}: other processes share this 2-core machine.",
    ]
    return {
        "description": "What a campaign command costs when a rig script runs it: jaxhinf "
        "campaign next, tell and status, each in its own interpreter, against starting Python "
        "and importing JAX in the same rounds.",
        "campaigns": parts,
        "tables": [{
            "title": "Campaign commands against python -c 'import jax, numpy' (medians)",
            "columns": ["campaign", "command", "runs", "median s", "min s", "max s",
                        "median / import median"],
            "rows": rows,
            "notes": notes,
        }],
    }
