"""Checkpoints of a Monte Carlo run: one ``.npz`` per completed chunk and a JSON manifest.

Every write goes to a temporary file in the same directory, is flushed to disk and then renamed
over the target (``os.replace`` is atomic on POSIX and Windows), so a run killed at any instant
leaves either the old or the new file, never a torn one. A chunk counts as done only once the
manifest that lists it has been replaced; a chunk file written just before a kill is not listed
and is simply computed and written again.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from .._errors import InputError

FORMAT = "jaxhinf-montecarlo/1"
MANIFEST = "manifest.json"


class Checkpoint:
    """The checkpoint directory of one run (created if missing).

    ``header`` identifies the run (number of realizations, fingerprint of the keys, batch size,
    result structure); a directory that holds another run is refused rather than mixed in.
    """

    def __init__(self, directory, header: dict, resume: bool):
        self.dir = Path(directory)
        if self.dir.exists() and not self.dir.is_dir():
            raise InputError(f"checkpoint must be a directory, got the file {str(self.dir)!r}")
        self.dir.mkdir(parents=True, exist_ok=True)
        self.header = {"format": FORMAT, **header}
        self.chunks: list[dict] = []
        path = self.dir / MANIFEST
        if path.exists():
            try:
                old = json.loads(path.read_text())
            except (OSError, json.JSONDecodeError) as err:
                raise InputError(f"checkpoint manifest {str(path)!r} is unreadable: {err}") from err
            if not resume:
                raise InputError(
                    f"checkpoint directory {str(self.dir)!r} already holds a run; pass "
                    "resume=True to continue it or choose an empty directory"
                )
            for name, value in self.header.items():
                if old.get(name) != value:
                    raise InputError(
                        f"checkpoint {str(self.dir)!r} belongs to another run: its {name} is "
                        f"{old.get(name)!r}, this run's is {value!r}"
                    )
            self.chunks = [c for c in old.get("chunks", []) if (self.dir / c["file"]).exists()]

    def done(self) -> list[tuple[int, int]]:
        """The ``[start, stop)`` ranges of realizations already on disk."""
        return [(c["start"], c["stop"]) for c in self.chunks]

    def load(self, names: list[str]):
        """Yield ``(start, stop, leaves)`` for every completed chunk."""
        for c in self.chunks:
            with np.load(self.dir / c["file"]) as z:
                yield c["start"], c["stop"], [z[name] for name in names]

    def save(self, start: int, stop: int, names: list[str], leaves: list[np.ndarray]) -> None:
        """Write one completed chunk, then the manifest that lists it."""
        name = f"chunk_{start:012d}_{stop:012d}.npz"
        atomic_write(
            self.dir / name, lambda f: np.savez(f, **dict(zip(names, leaves, strict=True)))
        )
        self.chunks.append({"start": start, "stop": stop, "file": name})
        manifest = {**self.header, "chunks": sorted(self.chunks, key=lambda c: c["start"])}
        text = json.dumps(manifest, indent=1).encode()
        atomic_write(self.dir / MANIFEST, lambda f: f.write(text))
