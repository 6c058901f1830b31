"""JAX's persistent compilation cache for jaxhinf's commands and Monte Carlo runs.

A ``jaxhinf`` command is a new process: without a persistent cache it compiles every kernel
again (``jaxhinf estimate --peak lmi`` spent most of its time compiling around a short solve).
JAX can keep compiled programs on disk (``jax_compilation_cache_dir``); jaxhinf turns that on
for every command and for :func:`jaxhinf.montecarlo.run`, in the user's cache directory:

- ``$JAXHINF_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/jaxhinf/jax`` (``~/.cache/jaxhinf/jax``;
  ``~/Library/Caches/jaxhinf/jax`` on macOS, ``%LOCALAPPDATA%\\jaxhinf\\jax`` on Windows), in a
  subdirectory named after the processor (``x86_64-1a2b3c4d``): JAX's cache key does not hold
  the CPU's instruction set, and a home directory shared by the nodes of a cluster must not
  hand a program compiled for one node's CPU to another's;
- at most :data:`DEFAULT_MAX_SIZE` bytes (``$JAXHINF_CACHE_MAX_SIZE``; JAX removes the least
  recently used entries beyond it);
- ``JAXHINF_NO_COMPILATION_CACHE=1`` turns it off; a cache directory the user configured for
  JAX (``jax_compilation_cache_dir``) is used as it is and its settings are left alone.

JAX treats the cache as trusted (an entry is a compiled program that runs): a directory that is
a symbolic link, not the user's, or writable by others is not used, and a warning says why.
"""

from __future__ import annotations

import os
import stat
import sys
import warnings
from pathlib import Path

DEFAULT_MAX_SIZE = 2 << 30  # bytes
# every program, however fast it compiles: a command compiles hundreds of small eager ops that
# together cost seconds (a second jaxhinf estimate --peak lmi took 27 s after a 61 s first with a
# 0.1 s threshold, 8.8 s after a 29 s first with none, on a loaded 2-core machine)
MIN_COMPILE_TIME = 0.0
_ENV_DIR = "JAXHINF_CACHE_DIR"
_ENV_OFF = "JAXHINF_NO_COMPILATION_CACHE"
_ENV_SIZE = "JAXHINF_CACHE_MAX_SIZE"
_enabled: Path | None = None


def default_cache_dir() -> Path:
    """The directory jaxhinf keeps JAX's compiled programs in, unless told otherwise."""
    if os.environ.get(_ENV_DIR):
        return Path(os.environ[_ENV_DIR]).expanduser()
    if sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    elif sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "jaxhinf" / "jax"


def host_tag() -> str:
    """The processor's architecture and a hash of its instruction-set flags, e.g.
    ``"x86_64-1a2b3c4d"``: compiled CPU programs are only reused on the same kind of CPU."""
    import hashlib
    import platform

    flags = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            flags = next((line for line in f if line.startswith(("flags", "Features"))), flags)
    except OSError:
        pass
    digest = hashlib.sha256(flags.encode()).hexdigest()[:8]
    return f"{platform.machine() or 'cpu'}-{digest}"


def _untrusted(path: Path) -> str | None:
    """Why ``path`` may not hold compiled programs that this process will run, or ``None``."""
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        return "a symbolic link"
    if not stat.S_ISDIR(st.st_mode):
        return "not a directory"
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        return "owned by another user"
    if os.name == "posix" and st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return "writable by others"
    return None


def enable_compilation_cache(directory=None, *, max_size: int | None = None) -> Path | None:
    """Turn on JAX's persistent compilation cache; the directory used, or ``None`` when off.

    Parameters
    ----------
    directory : where to keep the compiled programs (default :func:`default_cache_dir`); the
        programs go in its subdirectory :func:`host_tag`. Created (mode ``0o700``) if missing.
    max_size : bytes the cache may hold (default ``$JAXHINF_CACHE_MAX_SIZE`` or
        :data:`DEFAULT_MAX_SIZE`).

    Returns ``None`` without changing anything when ``JAXHINF_NO_COMPILATION_CACHE`` is set
    (to anything but ``""`` or ``0``) or the directory cannot be trusted or made (a warning
    says which); the user's own ``jax_compilation_cache_dir``, when set, is returned as it is.
    Calling it again is cheap.

    Raises
    ------
    ValueError
        ``max_size`` is not a positive integer.

    Examples
    --------
    >>> import os, tempfile
    >>> from jaxhinf._compile_cache import enable_compilation_cache
    >>> os.environ["JAXHINF_NO_COMPILATION_CACHE"] = "1"
    >>> enable_compilation_cache(tempfile.mkdtemp()) is None
    True
    >>> del os.environ["JAXHINF_NO_COMPILATION_CACHE"]
    """
    global _enabled
    if max_size is not None and (
        isinstance(max_size, bool) or not isinstance(max_size, int) or max_size <= 0
    ):
        raise ValueError(f"max_size must be a positive number of bytes, got {max_size!r}")
    if os.environ.get(_ENV_OFF, "") not in ("", "0"):
        return None
    import jax

    own = jax.config.jax_compilation_cache_dir
    if own and (_enabled is None or Path(own) != _enabled):
        return Path(own)  # the user's setting
    path = Path(directory).expanduser() if directory is not None else default_cache_dir()
    path = path / host_tag()
    if _enabled is not None and path == _enabled:
        return path
    if max_size is None:
        try:
            max_size = int(os.environ.get(_ENV_SIZE) or DEFAULT_MAX_SIZE)
        except ValueError:
            max_size = 0
        if max_size <= 0:
            warnings.warn(f"{_ENV_SIZE} must be a positive number of bytes, got "
                          f"{os.environ.get(_ENV_SIZE)!r}; JAX's compilation cache is not used",
                          stacklevel=2)  # fmt: skip
            return None

    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        # the directory above too: whoever may rename entries there may swap ours
        bad, why = next(((p, w) for p in (path.parent, path) if (w := _untrusted(p))),
                        (path, None))  # fmt: skip
    except OSError as err:
        bad, why = path, f"cannot be made ({err.strerror or err})"
    if why is not None:
        warnings.warn(f"{bad}: {why}; JAX's compilation cache is not used (set "
                      f"{_ENV_DIR} to a directory of your own)", stacklevel=2)  # fmt: skip
        return None
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_compilation_cache_max_size", int(max_size))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME)
    _enabled = path
    return path
