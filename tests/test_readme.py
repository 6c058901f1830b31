"""Every code block of README.md runs as written, each in a fresh interpreter.

The first ``bash`` block (install + main study, the test command) is what CI runs itself
(``.ci/run``); every other ``bash`` line and every ``python`` block runs here in a temporary
directory that sees the checkout's ``tests/`` and ``examples/``, as from the root of a checkout.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from _reference import SUBPROCESS_TIMEOUT

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
BLOCKS = re.findall(r"^```(python|bash)\n(.*?)^```", README, re.M | re.S)

pytestmark = pytest.mark.slow


def test_the_readme_starts_with_the_two_commands():
    kind, first = BLOCKS[0]
    lines = [ln.split("#")[0].strip() for ln in first.strip().splitlines()]
    assert kind == "bash" and lines == [
        'pip install -e ".[dev]" && jaxhinf avis',
        "python -m pytest -n 2 -q",
    ]


def _workdir(tmp_path: Path) -> Path:
    for name in ("tests", "examples"):
        (tmp_path / name).symlink_to(ROOT / name)
    return tmp_path


PYTHON = [code for kind, code in BLOCKS if kind == "python"]
BASH = [ln.strip() for kind, code in BLOCKS[1:] if kind == "bash" for ln in code.splitlines()
        if ln.strip() and not ln.lstrip().startswith("#")]  # fmt: skip


@pytest.mark.parametrize("index", range(len(PYTHON)))
def test_python_block_runs_in_a_fresh_interpreter(index, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-c", PYTHON[index]], cwd=_workdir(tmp_path), env=env,
                          capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT)  # fmt: skip
    assert proc.returncode == 0, f"block {index}:\n{PYTHON[index]}\n{proc.stderr[-3000:]}"
    assert proc.stdout.strip(), f"block {index} printed nothing"


@pytest.mark.parametrize("line", BASH)
def test_bash_line_runs(line, tmp_path):
    assert line.startswith("jaxhinf "), line  # only the package's command line
    env = dict(os.environ, MPLBACKEND="Agg")
    bindir = str(Path(sys.executable).parent)  # the venv's console scripts
    env["PATH"] = bindir + os.pathsep + env.get("PATH", "")
    proc = subprocess.run(line, shell=True, cwd=_workdir(tmp_path), env=env,
                          capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT)  # fmt: skip
    assert proc.returncode == 0, f"{line}\n{proc.stderr[-3000:]}"


def test_the_blocks_were_found():
    assert len(PYTHON) >= 6 and len(BASH) >= 2
