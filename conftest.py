"""Settings for every test the suite collects: tests/ and the docstrings of jaxhinf/ and kernels/."""

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("JAXHINF_X64", "1")
# One XLA compilation cache for the session's processes: the two xdist workers, and the
# subprocesses of the example, multi-process and process-pool tests (they inherit the
# environment), compile many of the same kernels at the same shapes. A fresh directory per
# session (set here, in the controller, before the workers start), so that no run reads what
# another run, or a process killed mid-write by a test, left; a size bound, because only then
# does JAX lock the directory for every read and write (without one, a worker could read an
# entry another is still writing). JAX_COMPILATION_CACHE_DIR set by the caller wins.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="jaxhinf-test-xla-cache-")
    atexit.register(shutil.rmtree, os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)
    os.environ.setdefault("JAX_COMPILATION_CACHE_MAX_SIZE", str(4 << 30))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")

import jaxhinf  # noqa: F401  (enables float64 before any test or example builds arrays)
