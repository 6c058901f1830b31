"""What the gallery's pages share: the slow run's artifacts, the loader, the real downloads.

Every script of ``examples/`` has a gallery page ``docs/gallery/<name>.py``. The quick ones run
while the site is built (:func:`load` imports the example, and the page calls its ``main``);
the others show the slow test group's run of the same script (:func:`slow_run`: its figures,
its printed output and the date, machine and commit of the run, kept in
``docs/_artifacts/<name>/`` by ``tests/_gallery_artifacts.py``). The calls are hidden on the
pages (``sphinx_gallery_start_ignore``), so a page shows the method, the command, the results and
the script. :func:`real_downloads` makes each page's download the script of ``examples/``.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
import tempfile
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
EXAMPLES = ROOT / "examples"
ARTIFACTS = DOCS / "_artifacts"


def load(name: str):
    """The module ``examples/<name>.py`` (not run: its ``main`` is the page's to call)."""
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def out_dir() -> Path:
    """A fresh folder for a page's figures (the image scraper reads the page's ``OUT``)."""
    return Path(tempfile.mkdtemp(prefix="jaxhinf-gallery-"))


def slow_run(name: str) -> Path:
    """Print the slow run's output of ``examples/<name>.py`` and return a folder with its figures.

    Raises ``FileNotFoundError`` when the artifacts are missing (a page never shows a
    placeholder: run ``.ci/slow``, which writes them).
    """
    src = ARTIFACTS / name
    run_file = src / "run.json"
    if not run_file.is_file():
        raise FileNotFoundError(f"{run_file}: no slow-run artifacts for examples/{name}.py "
                                "(run .ci/slow, which keeps them)")  # fmt: skip
    run = json.loads(run_file.read_text())
    out = out_dir()
    for png in sorted(src.glob("*.png")):
        shutil.copyfile(png, out / png.name)
    print(f"$ {run['command']}")
    print((src / "output.txt").read_text().rstrip())
    print(f"\n[run by {run['by']} on {run['date']}; {run['machine']}; "
          f"Python {run['python']}; commit {run['commit']}]")  # fmt: skip
    return out


_FOOTER = re.compile(
    r"(\.\. container:: sphx-glr-footer sphx-glr-footer-example\n)(?:\n|    .*\n|      .*\n)*"
)


def real_downloads(app) -> None:
    """Each example page offers ``examples/<name>.py`` itself, not the page's wrapper.

    Runs after sphinx-gallery has written ``auto_examples/`` (``builder-inited``, later
    priority); it rewrites the pages' download footers, idempotently.
    """
    gallery = DOCS / "auto_examples"
    for rst in gallery.glob("*.rst"):
        name = rst.stem
        script = EXAMPLES / f"{name}.py"
        if not script.is_file():
            continue  # a page of the gallery's own (procedure1_siso)
        text = rst.read_text()
        download = (
            "    .. container:: sphx-glr-download sphx-glr-download-python\n\n"
            f"      :download:`Download the script: examples/{name}.py "
            f"<../../examples/{name}.py>`\n\n"
        )
        new = _FOOTER.sub(lambda m, d=download: m.group(1) + "\n" + d, text, count=1)
        if new != text:
            rst.write_text(new)
