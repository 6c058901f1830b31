"""Checkpoints of a Monte Carlo run: one ``.npz`` per completed chunk and a JSON manifest.

Every write goes to a fresh temporary file in the same directory, is flushed to disk and then
renamed over the target (:func:`jaxhinf._atomic.atomic_write`), so a run killed at any instant
leaves either the old or the new file, never a torn one. A chunk counts as done only once the
manifest that lists it has been replaced; a chunk file written just before a kill is not listed
and is simply computed and written again.

The directory is untrusted on resume. The manifest identifies the run (the keys, the study's
traced computation and closed-over constants, the batch size, the result structure) and lists
every chunk with its range and the SHA-256 of its file; a resumed chunk must match all of it
(its name, a range inside ``[0, n)`` that overlaps no other, its hash, its arrays' names, shapes
and dtypes), or the run is refused with an error naming the chunk. One run at a time: the
writing process holds an advisory lock on ``.lock`` for the whole run.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from .._errors import InputError

FORMAT = "jaxhinf-montecarlo/2"
MANIFEST = "manifest.json"
LOCK = ".lock"


def chunk_name(start: int, stop: int) -> str:
    return f"chunk_{start:012d}_{stop:012d}.npz"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class _DirectoryLock:
    """An advisory exclusive lock on ``directory/.lock`` (``fcntl.flock``; POSIX), with the
    holder's process id in the file for the message a second writer gets."""

    def __init__(self, directory: Path):
        self.path = directory / LOCK
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows: no advisory locks here
            return
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(self.fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(self.fd)
            raise InputError(
                f"checkpoint directory {str(directory)!r} is in use by another run (process "
                f"{holder}); wait for it to finish or choose another directory"
            ) from None
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, str(os.getpid()).encode(), 0)

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # closing drops the flock
            self.fd = None


class Checkpoint:
    """The checkpoint directory of one run (created if missing).

    ``header`` identifies the run (number of realizations, fingerprints of the keys and of the
    study, batch size, result structure and leaves); a directory that holds another run is
    refused rather than mixed in. ``lock``: hold the directory's lock (the writing process).
    """

    def __init__(self, directory, header: dict, resume: bool, lock: bool = True):
        self.dir = Path(directory)
        if self.dir.exists() and not self.dir.is_dir():
            raise InputError(f"checkpoint must be a directory, got the file {str(self.dir)!r}")
        self.dir.mkdir(parents=True, exist_ok=True)
        self.header = {"format": FORMAT, **header}
        self.chunks: list[dict] = []
        self._lock = _DirectoryLock(self.dir) if lock else None
        try:
            if lock:  # temporaries of a killed run: nobody else can be writing them now
                for stale in self.dir.glob(".*.tmp"):
                    stale.unlink(missing_ok=True)
            self._open(resume)
        except BaseException:
            self.close()
            raise

    def _open(self, resume: bool) -> None:
        path = self.dir / MANIFEST
        if not path.exists():
            return
        try:
            old = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise InputError(f"checkpoint manifest {str(path)!r} is unreadable: {err}") from err
        if not isinstance(old, dict):
            raise InputError(f"checkpoint manifest {str(path)!r} is not a JSON object")
        if not resume:
            raise InputError(
                f"checkpoint directory {str(self.dir)!r} already holds a run; pass "
                "resume=True to continue it or choose an empty directory"
            )
        for name, value in self.header.items():
            if name == "study" and old.get(name) != value:
                raise InputError(
                    f"checkpoint {str(self.dir)!r} belongs to another study: its traced "
                    "computation or closed-over constants (the system, noise, record length, "
                    f"iterations) differ (fingerprint {old.get(name)!r}, this run's {value!r})"
                )
            if old.get(name) != value:
                raise InputError(
                    f"checkpoint {str(self.dir)!r} belongs to another run: its {name} is "
                    f"{old.get(name)!r}, this run's is {value!r}"
                )
        chunks = old.get("chunks")
        if not isinstance(chunks, list):
            raise InputError(f"checkpoint manifest {str(path)!r} has no list of chunks")
        n, end = self.header["n"], 0
        for c in sorted(chunks, key=lambda c: c.get("start", -1) if isinstance(c, dict) else -1):
            self._check_entry(c, n, end)
            end = c["stop"]
            if not (self.dir / c["file"]).exists():
                continue  # deleted: computed again
            if _sha256(self.dir / c["file"]) != c["sha256"]:
                raise InputError(
                    f"checkpoint chunk {c['file']!r} in {str(self.dir)!r} does not match its "
                    "manifest (SHA-256): the file was changed or replaced; delete it to have "
                    "those realizations computed again"
                )
            self.chunks.append(c)

    def _check_entry(self, c, n: int, end: int) -> None:
        where = f"checkpoint {str(self.dir)!r}"
        if not (isinstance(c, dict) and set(c) == {"start", "stop", "file", "sha256"}):
            raise InputError(
                f"{where}: a manifest entry is not {{start, stop, file, sha256}}: {c!r}"
            )
        a, b = c["start"], c["stop"]
        if not (type(a) is int and type(b) is int and end <= a < b <= n):
            raise InputError(
                f"{where}: chunk range [{a!r}, {b!r}) overlaps another or is outside [0, {n})"
            )
        if c["file"] != chunk_name(a, b):  # a plain name in this directory, nothing else
            raise InputError(f"{where}: chunk file {c['file']!r} is not {chunk_name(a, b)!r}")
        if not (isinstance(c["sha256"], str) and len(c["sha256"]) == 64):
            raise InputError(f"{where}: chunk {c['file']!r} has no SHA-256")

    def done(self) -> list[tuple[int, int]]:
        """The ``[start, stop)`` ranges of realizations already on disk."""
        return [(c["start"], c["stop"]) for c in self.chunks]

    def load(self, names: list[str]):
        """Yield ``(start, stop, leaves)`` for every completed chunk, each checked against the
        header's leaves (names, shapes, dtypes) before use."""
        specs = self.header["leaves"]
        for c in self.chunks:
            path = self.dir / c["file"]
            rows = c["stop"] - c["start"]
            try:
                with np.load(path, allow_pickle=False) as z:
                    if sorted(z.files) != sorted(names):
                        raise ValueError(f"arrays {sorted(z.files)}, expected {sorted(names)}")
                    leaves = []
                    for name, (shape, dtype) in zip(names, specs, strict=True):
                        leaf = z[name]
                        if leaf.shape != (rows, *shape) or str(leaf.dtype) != dtype:
                            raise ValueError(
                                f"{name} has shape {leaf.shape} and dtype {leaf.dtype}, expected "
                                f"{(rows, *shape)} and {dtype}"
                            )
                        leaves.append(leaf)
            except (OSError, ValueError, EOFError) as err:
                raise InputError(f"checkpoint chunk {str(path)!r} is not valid: {err}") from None
            yield c["start"], c["stop"], leaves

    def save(self, start: int, stop: int, names: list[str], leaves: list[np.ndarray]) -> None:
        """Write one completed chunk, then the manifest that lists it (with its hash)."""
        name = chunk_name(start, stop)
        buf = io.BytesIO()
        np.savez(buf, **dict(zip(names, leaves, strict=True)))
        data = buf.getvalue()
        atomic_write(self.dir / name, lambda f: f.write(data))
        entry = {"start": start, "stop": stop, "file": name,
                 "sha256": hashlib.sha256(data).hexdigest()}  # fmt: skip
        self.chunks.append(entry)
        manifest = {**self.header, "chunks": sorted(self.chunks, key=lambda c: c["start"])}
        text = json.dumps(manifest, indent=1).encode()
        atomic_write(self.dir / MANIFEST, lambda f: f.write(text))

    def close(self) -> None:
        """Release the directory's lock (the run is over)."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None
