"""Crash-safe file writes shared by the campaign state and the Monte Carlo checkpoints."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def atomic_write(path, write) -> None:
    """Write ``path`` through ``write(binary_file)`` so that a reader sees the old or the new file.

    The temporary file is created by ``tempfile.mkstemp`` in the target's directory (a fresh,
    unpredictable name opened with ``O_EXCL``: a planted file or symlink cannot be written
    through), flushed and fsynced, then renamed over the target with ``os.replace`` (atomic on
    POSIX and Windows; a symlink at ``path`` is replaced, not followed). On any failure the
    temporary file is removed.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
