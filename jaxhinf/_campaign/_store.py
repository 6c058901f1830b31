"""The campaign directory: its files, the writer's lock, and atomic state changes.

::

    DIR/campaign.json          the description (written once by init)
    DIR/state.npz              power campaigns: the PowerIteration state (PowerIteration.save)
    DIR/progress.json          multisine campaigns: how many records were accepted
    DIR/controller.npz, model.npz   Procedure 4: C and the nominal model P^
    DIR/excitations/exc-0005.csv    what the rig applies in experiment 5
    DIR/records/rec-0005.csv        where the rig writes what it measured
    DIR/accepted/rec-0005.npz       the accepted records (the outputs, as told)
    DIR/.lock                  fcntl.flock: one writer at a time

A change of the campaign's progress is one atomic rename of ``state.npz`` (or
``progress.json``): the accepted copy of a record is written first, so a process killed at any
point leaves either the old state (the experiment is asked again, the same excitation, and
told again) or the new one; nothing is lost or counted twice. The number of the experiment
waited for is derived from the state itself, never stored beside it.

Nothing outside the directory is read, written or removed: every file is opened relative to a
descriptor of the directory (``dir_fd``) without following a symbolic link (``O_NOFOLLOW``), a
subdirectory, the lock or a campaign file that is a link is refused with one line, and the
clean-up of temporary files removes only those of the campaign's own writes
(``.NAME.RANDOM.tmp`` of :func:`~jaxhinf._atomic.atomic_write`) inside the real directories.
Writers that take a path (``write_signals``, ``PowerIteration.save``, ``save_system``) get one
whose every component below ``DIR`` was checked (``lstat``) after the lock was taken.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import io
import json
import os
import stat
from pathlib import Path

from .._atomic import atomic_write_at, temporary_pattern
from .._errors import CampaignLocked, InputError

SPEC, STATE, PROGRESS, LOCK = "campaign.json", "state.npz", "progress.json", ".lock"
CONTROLLER, MODEL = "controller.npz", "model.npz"
EXCITATIONS, RECORDS, ACCEPTED = "excitations", "records", "accepted"
SUBDIRECTORIES = (EXCITATIONS, RECORDS, ACCEPTED)
#: the campaign's own files at the top of DIR (a link there is refused, not followed)
_TOP_FILES = (SPEC, STATE, PROGRESS, CONTROLLER, MODEL)
#: the temporaries of the campaign's own atomic writes, per directory (records/ is the rig's)
_TEMPORARIES = {
    "": temporary_pattern(r"campaign\.json|state\.npz|progress\.json|controller\.npz|model\.npz"
                          r"|convergence\.png|report\.md|report\.json|records\.npz"),
    EXCITATIONS: temporary_pattern(r"exc-[0-9]{4,}\.(?:csv|mat|npz)"),
    ACCEPTED: temporary_pattern(r"rec-[0-9]{4,}\.npz"),
}  # fmt: skip
_O_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_O_DIR = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | _O_CLOEXEC
#: most bytes of campaign.json (a multisine's lines are listed) and of progress.json
JSON_LIMITS = {SPEC: 1 << 28, PROGRESS: 1 << 16}


class CampaignDirectory:
    """Paths of a campaign directory, its lock, and reads and writes that stay inside it
    (see the module docstring).

    Examples
    --------
    >>> import tempfile
    >>> from jaxhinf._campaign._store import CampaignDirectory
    >>> with tempfile.TemporaryDirectory() as d:
    ...     cd = CampaignDirectory(d)
    ...     with cd.locked(creating=True):
    ...         _ = cd.make_subdirectories()
    ...         print(cd.excitation(5, "csv").name, cd.record(5, "csv").name)
    exc-0005.csv rec-0005.csv
    """

    def __init__(self, path):
        self.path = Path(path)
        self._fd = None  # the directory's descriptor while the lock is held

    # ------------------------------------------------------------------ paths (checked)
    def file(self, name) -> Path:
        """``DIR/name`` (a file at the top of the directory: nothing to check below DIR)."""
        return self.path / name

    def excitation(self, sequence: int, ext: str) -> Path:
        return self.subdirectory(EXCITATIONS) / f"exc-{sequence:04d}.{ext}"

    def record(self, sequence: int, ext: str) -> Path:
        return self.subdirectory(RECORDS) / f"rec-{sequence:04d}.{ext}"

    def accepted(self, sequence: int) -> Path:
        return self.subdirectory(ACCEPTED) / f"rec-{sequence:04d}.npz"

    def subdirectory(self, sub: str) -> Path:
        """``DIR/sub``, refused unless it is a real directory (not a link to one elsewhere)."""
        with self._root() as fd:
            self._check_directory(fd, sub)
        return self.path / sub

    def check_exists(self) -> None:
        """Refuse a directory that holds no campaign (or whose description is a link)."""
        try:
            with self._root() as fd:
                st = os.stat(SPEC, dir_fd=fd, follow_symlinks=False)
        except FileNotFoundError:
            st = None
        if st is None or stat.S_ISDIR(st.st_mode):
            raise InputError(f"{self.path}: not a campaign directory (no {SPEC}; start one with "
                             "'jaxhinf campaign init')")  # fmt: skip
        self._check_file_mode(self.file(SPEC), st)

    def check_layout(self) -> None:
        """Refuse a directory whose subdirectories or campaign files are links (or missing or
        of the wrong kind): the one-line refusal of every command, before it reads or writes."""
        with self._root() as fd:
            for sub in SUBDIRECTORIES:
                self._check_directory(fd, sub)
            for name in _TOP_FILES:
                try:
                    st = os.stat(name, dir_fd=fd, follow_symlinks=False)
                except FileNotFoundError:
                    continue
                self._check_file_mode(self.file(name), st)

    def check_file(self, name) -> Path:
        """``DIR/name`` for a reader that takes a path: refused unless a regular file."""
        with self._root() as fd:
            try:
                st = os.stat(name, dir_fd=fd, follow_symlinks=False)
            except FileNotFoundError:
                raise InputError(f"{self.file(name)}: missing; the campaign directory is "
                                 "incomplete") from None  # fmt: skip
        self._check_file_mode(self.file(name), st)
        return self.file(name)

    def _check_directory(self, fd: int, sub: str) -> None:
        try:
            st = os.stat(sub, dir_fd=fd, follow_symlinks=False)
        except FileNotFoundError:
            raise InputError(f"{self.path / sub}: missing; the campaign directory is "
                             "incomplete") from None  # fmt: skip
        if stat.S_ISLNK(st.st_mode):
            raise InputError(f"{self.path / sub}: a symbolic link; a campaign's {sub}/ must be a "
                             "directory inside it (the link is not followed)")  # fmt: skip
        if not stat.S_ISDIR(st.st_mode):
            raise InputError(f"{self.path / sub}: not a directory")

    @staticmethod
    def _check_file_mode(path: Path, st: os.stat_result) -> None:
        if stat.S_ISLNK(st.st_mode):
            raise InputError(f"{path}: a symbolic link; the campaign's files must lie in its "
                             "directory (the link is not followed)")  # fmt: skip
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"{path}: not a regular file")

    # ------------------------------------------------------------------ descriptors
    @contextlib.contextmanager
    def _root(self):
        """The directory's descriptor: the one held with the lock, else a fresh one."""
        if self._fd is not None:
            yield self._fd
            return
        fd = self._open_root()
        try:
            yield fd
        finally:
            os.close(fd)

    def _open_root(self) -> int:
        try:
            return os.open(self.path, _O_DIR)
        except FileNotFoundError:
            raise InputError(f"{self.path}: not a campaign directory (no such directory; start "
                             "one with 'jaxhinf campaign init')") from None  # fmt: skip
        except NotADirectoryError:
            raise InputError(f"{self.path}: not a directory") from None

    @contextlib.contextmanager
    def _dir(self, sub: str = ""):
        """A descriptor of ``DIR`` or of its subdirectory ``sub``, opened without following
        a link."""
        with self._root() as root:
            if not sub:
                yield root
                return
            try:
                fd = os.open(sub, _O_DIR | os.O_NOFOLLOW, dir_fd=root)
            except OSError as err:
                if err.errno not in (errno.ENOTDIR, errno.ELOOP, errno.ENOENT):
                    raise
                self._check_directory(root, sub)  # the one-line refusal
                raise
            try:
                yield fd
            finally:
                os.close(fd)

    # ------------------------------------------------------------------ the lock
    @contextlib.contextmanager
    def locked(self, shared: bool = False, creating: bool = False):
        """Hold the directory's lock: exclusive for writers, shared for readers; a second
        writer gets :class:`CampaignLocked` at once instead of waiting. The layout is checked
        (:meth:`check_layout`) once the lock is held, except while ``creating`` it."""
        root = self._open_root()
        lock = None
        try:
            lock = self._open_lock(root)
            try:
                fcntl.flock(lock, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
            except OSError as err:
                if err.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                raise CampaignLocked(f"{self.path}: another jaxhinf campaign command is writing "
                                     "to this campaign; wait for it to finish") from None  # fmt: skip
            self._fd = root
            if not creating:
                self.check_layout()
            yield self
        finally:
            self._fd = None
            if lock is not None:
                os.close(lock)  # closing releases the lock
            os.close(root)

    def _open_lock(self, root: int) -> int:
        flags = os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | _O_CLOEXEC
        try:
            fd = os.open(LOCK, flags, 0o644, dir_fd=root)
        except OSError as err:
            if err.errno == errno.EISDIR:
                raise InputError(f"{self.file(LOCK)}: not a regular file") from None
            if err.errno != errno.ELOOP:
                raise
            raise InputError(f"{self.file(LOCK)}: a symbolic link; the campaign's lock must be "
                             "a file in its directory (remove the link)") from None  # fmt: skip
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise InputError(f"{self.file(LOCK)}: not a regular file")
        return fd

    def make_subdirectories(self) -> list[str]:
        """Create ``excitations/``, ``records/`` and ``accepted/`` (init); the names made."""
        made = []
        with self._root() as fd:
            for sub in SUBDIRECTORIES:
                os.mkdir(sub, 0o777, dir_fd=fd)
                made.append(sub)
        return made

    def remove_stale_temporaries(self) -> None:
        """Remove the temporary files of the campaign's own writes killed before their rename
        (only the lock holder writes, so none of them is in use): in ``DIR``, ``excitations/``
        and ``accepted/``, regular files named as :data:`_TEMPORARIES` says, nothing else."""
        for sub, pattern in _TEMPORARIES.items():
            with self._dir(sub) as fd:
                for name in os.listdir(fd):
                    if pattern.fullmatch(name):
                        st = os.stat(name, dir_fd=fd, follow_symlinks=False)
                        if stat.S_ISREG(st.st_mode):
                            with contextlib.suppress(FileNotFoundError):
                                os.unlink(name, dir_fd=fd)

    def remove(self, names, subdirectories=()) -> None:
        """Remove the files ``names`` and the (empty) ``subdirectories`` of ``DIR``: what a
        failed init made, nothing else."""
        with self._root() as fd:
            for name in names:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(name, dir_fd=fd)
            for sub in subdirectories:
                with contextlib.suppress(FileNotFoundError):
                    os.rmdir(sub, dir_fd=fd)

    # ------------------------------------------------------------------ reads and writes
    def open_file(self, name: str, sub: str = "") -> io.BufferedReader:
        """``DIR/sub/name`` open for reading (no link followed; a regular file), its ``.name``
        the path for messages."""
        path = self.path / sub / name
        with self._dir(sub) as fd:
            try:
                f = os.open(name, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | _O_CLOEXEC,
                            dir_fd=fd)  # fmt: skip
            except FileNotFoundError:
                raise InputError(f"{path}: missing; the campaign directory is incomplete") from None
            except OSError as err:
                if err.errno != errno.ELOOP:
                    raise
                self._check_file_mode(path, os.stat(name, dir_fd=fd, follow_symlinks=False))
                raise
        try:
            self._check_file_mode(path, os.fstat(f))
        except BaseException:
            os.close(f)
            raise
        raw = io.FileIO(f, "rb")
        raw.name = str(path)
        return io.BufferedReader(raw)

    def read_bytes(self, name: str, limit: int) -> bytes:
        """The bytes of ``DIR/name`` (refused beyond ``limit``)."""
        with self.open_file(name) as f:
            data = f.read(limit + 1)
        if len(data) > limit:
            raise InputError(f"{self.file(name)}: more than {limit} bytes; not a campaign file")
        return data

    def write_bytes(self, name: str, data: bytes, sub: str = "") -> None:
        """Write ``DIR/sub/name`` atomically, relative to the directory's descriptor."""
        with self._dir(sub) as fd:
            atomic_write_at(fd, name, lambda f: f.write(data))

    def write_json(self, name, obj) -> None:
        self.write_bytes(name, (json.dumps(obj, indent=2) + "\n").encode())

    def read_json(self, name) -> object:
        data = self.read_bytes(name, JSON_LIMITS.get(name, 1 << 20))
        try:
            return json.loads(data.decode("utf-8"))
        except UnicodeDecodeError as err:
            raise InputError(f"{self.file(name)}: not UTF-8 text (byte {err.start})") from None
        except json.JSONDecodeError as err:
            raise InputError(f"{self.file(name)}: not JSON (line {err.lineno}, column "
                             f"{err.colno}: {err.msg})") from None  # fmt: skip
