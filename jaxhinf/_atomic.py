"""Crash-safe file writes shared by the campaign state and the Monte Carlo checkpoints."""

from __future__ import annotations

import os
import signal
import tempfile
from pathlib import Path

#: Test hook: with ``JAXHINF_CRASH_AT=k`` the process SIGKILLs itself at the k-th crash point
#: (every write, fsync and rename of :func:`atomic_write` is one), so tests can stop a campaign
#: exactly there, which a timer cannot do reliably.
_CRASH_ENV = "JAXHINF_CRASH_AT"
_points_passed = 0


def crash_point() -> None:
    """Count one crash point; SIGKILL this process at the one ``JAXHINF_CRASH_AT`` names.

    Examples
    --------
    >>> crash_point()  # without JAXHINF_CRASH_AT set it only counts
    """
    global _points_passed
    _points_passed += 1
    target = os.environ.get(_CRASH_ENV)
    if target and _points_passed == int(target):
        os.kill(os.getpid(), signal.SIGKILL)


def atomic_write(path, write) -> None:
    """Write ``path`` through ``write(binary_file)`` so that a reader sees the old or the new file.

    The temporary file is created by ``tempfile.mkstemp`` in the target's directory (a fresh,
    unpredictable name opened with ``O_EXCL``: a planted file or symlink cannot be written
    through), flushed and fsynced, then renamed over the target with ``os.replace`` (atomic on
    POSIX and Windows; a symlink at ``path`` is replaced, not followed), and the directory is
    fsynced so that the rename survives a power cut. On any failure the temporary file is
    removed.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            crash_point()
            os.fsync(f.fileno())
        crash_point()
        os.replace(tmp, path)
        crash_point()
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_directory(path.parent)


def _fsync_directory(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # e.g. Windows: directories cannot be opened; the rename is still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
