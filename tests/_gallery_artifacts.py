"""The slow group's example runs, kept for the documentation's gallery.

The examples that take minutes even in their ``--quick`` mode are not run while the site is
built; their gallery pages show what the slow test group's run of the same script printed and
drew. ``.ci/slow`` sets ``JAXHINF_GALLERY_ARTIFACTS`` to the checkout's ``docs/_artifacts``;
:func:`keep` then copies every figure, the printed output and a ``run.json`` (the command, date,
machine and commit) of one example run into ``docs/_artifacts/<example>/``, replacing the last
run's. Without the variable it does nothing. No jaxhinf code here (the CPU's name comes
from the benchmark harness, which describes machines the same way).
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def machine() -> str:
    """The CPU model and the number of cores the run had, in words (the benchmarks' words)."""
    sys.path.insert(0, str(ROOT))
    from bench._harness import cpu_model

    return f"{cpu_model()}, {os.cpu_count()} cores, {platform.system()}"


def _commit() -> str:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, check=True, timeout=30)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def keep(name: str, out: Path, stdout: str, argv: list[str]) -> Path | None:
    """Copy the run of ``examples/<name>`` (its folder ``out``) into the artifacts, if asked."""
    dest_root = os.environ.get("JAXHINF_GALLERY_ARTIFACTS")
    if not dest_root:
        return None
    dest = Path(dest_root) / Path(name).stem
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    for png in sorted(Path(out).rglob("*.png")):
        shutil.copyfile(png, dest / "_".join(png.relative_to(out).parts))
    (dest / "output.txt").write_text(stdout)
    run = {
        "script": f"examples/{name}",
        "command": " ".join(["python", f"examples/{name}", *argv]),
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": machine(),
        "python": platform.python_version(),
        "commit": _commit(),
        "by": os.environ.get("JAXHINF_GALLERY_RUN_BY", "the example tests (tests/test_examples.py)"),
    }
    (dest / "run.json").write_text(json.dumps(run, indent=1) + "\n")
    return dest
