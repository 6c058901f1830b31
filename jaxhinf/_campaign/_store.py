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
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
from pathlib import Path

from .._atomic import atomic_write
from .._errors import InputError

SPEC, STATE, PROGRESS, LOCK = "campaign.json", "state.npz", "progress.json", ".lock"
CONTROLLER, MODEL = "controller.npz", "model.npz"
EXCITATIONS, RECORDS, ACCEPTED = "excitations", "records", "accepted"


class CampaignLocked(InputError):
    """Another process is changing the campaign directory."""


class CampaignDirectory:
    """Paths of a campaign directory and its lock (see the module docstring).

    Examples
    --------
    >>> import tempfile
    >>> from jaxhinf._campaign._store import CampaignDirectory
    >>> with tempfile.TemporaryDirectory() as d:
    ...     cd = CampaignDirectory(d)
    ...     with cd.locked():
    ...         print(cd.excitation(5, "csv").name, cd.record(5, "csv").name)
    exc-0005.csv rec-0005.csv
    """

    def __init__(self, path):
        self.path = Path(path)

    def file(self, name) -> Path:
        return self.path / name

    def excitation(self, sequence: int, ext: str) -> Path:
        return self.path / EXCITATIONS / f"exc-{sequence:04d}.{ext}"

    def record(self, sequence: int, ext: str) -> Path:
        return self.path / RECORDS / f"rec-{sequence:04d}.{ext}"

    def accepted(self, sequence: int) -> Path:
        return self.path / ACCEPTED / f"rec-{sequence:04d}.npz"

    def check_exists(self) -> None:
        if not self.file(SPEC).is_file():
            raise InputError(f"{self.path}: not a campaign directory (no {SPEC}; start one with "
                             "'jaxhinf campaign init')")  # fmt: skip

    @contextlib.contextmanager
    def locked(self, shared: bool = False):
        """Hold the directory's lock: exclusive for writers, shared for readers; a second
        writer gets :class:`CampaignLocked` at once instead of waiting."""
        self.path.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.file(LOCK), os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
            except OSError as err:
                if err.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                raise CampaignLocked(f"{self.path}: another jaxhinf campaign command is writing "
                                     "to this campaign; wait for it to finish") from None  # fmt: skip
            if not shared:
                self._remove_stale_temporaries()
            yield self
        finally:
            os.close(fd)  # closing releases the lock

    def _remove_stale_temporaries(self) -> None:
        """Temporary files of writes killed before their rename (only the lock holder writes,
        so none of them is in use)."""
        for sub in ("", EXCITATIONS, ACCEPTED):
            d = self.path / sub
            if d.is_dir():
                for f in d.glob(".*.tmp"):
                    f.unlink(missing_ok=True)

    def write_json(self, name, obj) -> None:
        atomic_write(self.file(name), lambda f: f.write((json.dumps(obj, indent=2) + "\n").encode()))

    def read_json(self, name) -> object:
        path = self.file(name)
        try:
            return json.loads(path.read_text())
        except FileNotFoundError:
            raise InputError(f"{path}: missing; the campaign directory is incomplete") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise InputError(f"{path}: not JSON ({err})") from None
