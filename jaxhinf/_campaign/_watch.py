"""``watch``: one process that drives a campaign from the rig's records as they arrive.

``jaxhinf campaign watch DIR`` holds the campaign's lock for its whole run (a second ``watch``,
``tell`` or ``next`` is refused), writes the excitation of the experiment waited for, waits for
the rig's record of it in ``DIR/records/``, tells it and writes the next excitation at once,
until the campaign finishes. It is ``next`` and ``tell`` in a loop without an interpreter and
JAX's start-up per step; every change of the directory is still one of
:meth:`Campaign.next_excitation` or :meth:`Campaign.tell`, so a watch killed at any point
(SIGKILL included) restarts where it stopped and ends byte for byte where the step-by-step
campaign ends.

A record is taken once it is *complete*: renamed into place by the rig (the recommended
way: the rig writes ``rec-0005.csv.tmp`` then renames it), or, for a rig that writes in place,
unchanged (inode, size, modification time) for ``settle`` seconds. A refused record is left
where it is, the refusal is one line on stderr and in ``DIR/watch.log``, and the watch waits
for a new version of that file (another inode, size or modification time) instead of refusing
the same bytes again. Any other error (one that does not name the record: an edited
``campaign.json``, a state of another campaign) ends the watch with that error.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from typing import NamedTuple

from .._errors import InputError
from ._campaign import Campaign
from ._store import CampaignDirectory

#: the watch's own log, one timestamped line per event (not part of the campaign's state)
LOG = "watch.log"


class WatchResult(NamedTuple):
    """How a :func:`watch` run ended.

    Attributes
    ----------
    told : int
        Records accepted by this run.
    refused : int
        Records refused by this run (each logged, each left in place).
    finished : bool
        True when the campaign has finished (nothing more to measure).
    stopped : {"timeout", "stopped"} or None
        Why it ended before that: ``"timeout"``, ``"stopped"`` (the ``stop`` event was set,
        e.g. by SIGINT/SIGTERM), or ``None`` when finished.
    """

    told: int
    refused: int
    finished: bool
    stopped: str | None


class _HeldDirectory(CampaignDirectory):
    """The campaign directory whose exclusive lock the watch holds for its whole run.

    ``Campaign.tell`` and ``next_excitation`` take the directory's lock themselves; a second
    ``flock`` on a new descriptor conflicts even within one process, so once the watch holds
    the lock the campaign's own locked sections enter without taking it again.
    """

    _depth = 0

    @contextlib.contextmanager
    def locked(self, shared: bool = False, **options):
        if self._depth:
            check = getattr(self, "check_layout", None)
            if check is not None:
                check()  # what every locked step checks first, at every step of the watch
            yield self
            return
        with super().locked(shared=shared, **options) as held:
            self._depth = 1
            try:
                yield held
            finally:
                self._depth = 0


def _signature(path) -> tuple | None:
    """What identifies one version of a file: device, inode, size, modification time
    (``lstat``: a symlink is looked at, not followed; ``tell`` decides what it is worth)."""
    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        return None
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


def watch(path, *, poll: float = 0.02, settle: float = 0.05, timeout: float | None = None,
          stop: threading.Event | None = None, out=None, err=None) -> WatchResult:  # fmt: skip
    """Drive the campaign in directory ``path`` from the rig's records until it finishes.

    Parameters
    ----------
    path : str or Path
        The campaign directory (``jaxhinf campaign init``).
    poll : float, optional
        Seconds between two looks at the record waited for (default 0.02).
    settle : float, optional
        A record not renamed into place counts as complete once unchanged this long
        (seconds, default 0.05); one older than that when first seen is taken at once.
    timeout : float or None, optional
        Give up (``stopped="timeout"``) when no record has been accepted for this many
        seconds; ``None`` (the default): wait for ever.
    stop : threading.Event or None, optional
        A :class:`threading.Event` (anything with ``is_set()``) that ends the run cleanly
        between two steps; the command line sets it on SIGINT and SIGTERM. Only ``is_set`` is
        called, so a signal handler may set it.
    out, err : file-like, optional
        Text streams for progress and refusals (default ``sys.stdout``, ``sys.stderr``).

    Returns
    -------
    result : WatchResult
        How the run ended: the records told and refused, and whether (or why not) the
        campaign finished.

    Examples
    --------
    >>> import io, os, tempfile, threading, time, jaxhinf as jh
    >>> from jaxhinf._campaign._watch import watch
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=0.01)
    >>> spec = jh.CampaignSpec.power("demo", 1, 1, 1, 64, 0.01, n_iter=3)
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = jh.Campaign.create(d, spec)
    ...     def rig():  # a simulated rig answering each excitation as it appears
    ...         for k in (1, 2, 3):
    ...             exc = f"{d}/excitations/exc-{k:04d}.csv"
    ...             while not os.path.exists(exc):
    ...                 time.sleep(0.01)
    ...             jh.CampaignRig(g).answer(exc, f"{d}/records/rec-{k:04d}.csv")
    ...     t = threading.Thread(target=rig)
    ...     t.start()
    ...     result = watch(d, out=io.StringIO(), timeout=60)
    ...     t.join()
    >>> result
    WatchResult(told=3, refused=0, finished=True, stopped=None)
    """
    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    stop = threading.Event() if stop is None else stop
    for name, v in (("poll", poll), ("settle", settle)):
        if not (isinstance(v, int | float) and 0 < v < 3600):
            raise InputError(f"{name} must be a number of seconds in (0, 3600), got {v!r}")
    if timeout is not None and not (isinstance(timeout, int | float) and timeout > 0):
        raise InputError(f"timeout must be a positive number of seconds, got {timeout!r}")
    c = Campaign(path)
    c.directory = _HeldDirectory(c.directory.path)
    told = refused = 0
    with c.directory.locked():
        log = _Log(c.directory.file(LOG))
        try:
            log.write(f"watch started (pid {os.getpid()})")
            seq = c.waiting()
            if seq is not None:
                exc = c.next_excitation()  # again, identically, after a restart
                print(f"experiment {exc.sequence}: apply {exc.path}", file=out, flush=True)
            last_accept = time.monotonic()
            refused_version = None  # the version of the waited record last refused
            while seq is not None:
                deadline = None if timeout is None else last_accept + timeout
                version = _wait_complete(exc.record, refused_version, poll, settle, deadline, stop)
                if version is None:
                    why = "stopped" if stop.is_set() else "timeout"
                    log.write(f"{why} waiting for {exc.record.name}")
                    return WatchResult(told, refused, False, why)
                try:
                    c.tell(exc.record)
                except InputError as e:
                    if exc.record.name not in str(e):
                        raise  # not the record (an edited campaign.json, a foreign state): stop
                    refused += 1  # the record is refused: it stays for the user to see
                    refused_version = version
                    why = " ".join(str(e).split()).removeprefix(f"{exc.record}: ")
                    line = f"refused {exc.record.name}: {why}"
                    log.write(line)
                    print(f"jaxhinf campaign watch: {line}; waiting for a new version of it",
                          file=err, flush=True)  # fmt: skip
                    continue
                told += 1
                refused_version = None
                last_accept = time.monotonic()
                log.write(f"accepted {exc.record.name}")
                seq = c.waiting()
                if seq is None:
                    break
                exc = c.next_excitation()  # at once: the rig may start the next experiment
                print(f"experiment {exc.sequence - 1} accepted; experiment {exc.sequence}: "
                      f"apply {exc.path}", file=out, flush=True)  # fmt: skip
                if stop.is_set():
                    log.write("stopped")
                    return WatchResult(told, refused, False, "stopped")
            log.write("campaign finished")
            print("campaign finished", file=out, flush=True)
            return WatchResult(told, refused, True, None)
        finally:
            log.close()


def _wait_complete(record, refused_version, poll, settle, deadline, stop) -> tuple | None:
    """Wait until ``record`` holds a complete version other than ``refused_version``; that
    version's signature, or ``None`` on ``stop`` or past ``deadline`` (monotonic)."""
    seen, seen_at = None, 0.0
    while not stop.is_set():
        now = time.monotonic()
        if deadline is not None and now >= deadline:
            return None
        v = _signature(record)
        if v is not None and v != refused_version:
            if v != seen:
                if time.time() - v[3] * 1e-9 >= settle:
                    return v  # already unchanged for settle seconds when first seen
                seen, seen_at = v, now
            elif now - seen_at >= settle:
                return v  # unchanged for settle seconds since first seen
        else:
            seen = None
        time.sleep(min(poll, settle))  # not stop.wait: a signal handler may set stop
    return None


class _Log:
    """``DIR/watch.log``, appended one line at a time (never through a symlink)."""

    def __init__(self, path):
        flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
        self.fd = os.open(path, flags, 0o644)

    def write(self, line: str) -> None:
        now = time.time()
        stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(now)) + f".{int(now % 1 * 1000):03d}"
        os.write(self.fd, f"{stamp} {line}\n".encode())

    def close(self) -> None:
        os.close(self.fd)
