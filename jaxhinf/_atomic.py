"""Crash-safe file writes shared by the campaign state and the Monte Carlo checkpoints."""

from __future__ import annotations

import contextlib
import os
import re
import secrets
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


#: the random part of a temporary's name: ``tempfile.mkstemp``'s alphabet (CPython draws 8 of
#: these); :func:`atomic_write_at` draws its own from the same alphabet
_RANDOM_CHARS = "abcdefghijklmnopqrstuvwxyz0123456789_"


def temporary_pattern(names: str) -> re.Pattern:
    r"""The names of the temporary files :func:`atomic_write` and :func:`atomic_write_at` create
    for targets whose names match the regular expression ``names``: ``.NAME.RANDOM.tmp``.

    Examples
    --------
    >>> t = temporary_pattern(r"state\.npz")
    >>> bool(t.fullmatch(".state.npz.k2x_9a0q.tmp")), bool(t.fullmatch(".other.npz.k2x_9a0q.tmp"))
    (True, False)
    """
    return re.compile(rf"\.(?:{names})\.[{_RANDOM_CHARS}]{{1,64}}\.tmp")


def atomic_write_at(dir_fd: int, name: str, write) -> None:
    """:func:`atomic_write` of the file ``name`` in the directory open as ``dir_fd``.

    Nothing is resolved by path: the temporary file ``.NAME.RANDOM.tmp`` is created in that
    directory with ``O_CREAT | O_EXCL | O_NOFOLLOW`` (mode 0600, as ``mkstemp``), renamed over
    ``name`` relative to the same descriptor (a symlink at ``name`` is replaced, not followed),
    and the directory is fsynced. The crash points are those of :func:`atomic_write`.
    """
    if not name or "/" in name or name in (".", ".."):
        raise ValueError(f"atomic_write_at: {name!r} is not a file name")
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        tmp = f".{name}.{''.join(secrets.choice(_RANDOM_CHARS) for _ in range(8))}.tmp"
        try:
            fd = os.open(tmp, flags, 0o600, dir_fd=dir_fd)
            break
        except FileExistsError:
            continue
    else:
        raise FileExistsError(f"no free temporary name for {name!r}")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            crash_point()
            os.fsync(f.fileno())
        crash_point()
        os.replace(tmp, name, src_dir_fd=dir_fd, dst_dir_fd=dir_fd)
        crash_point()
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp, dir_fd=dir_fd)
        raise
    with contextlib.suppress(OSError):
        os.fsync(dir_fd)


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
