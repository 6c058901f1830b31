"""Settings for every test the suite collects: tests/ and the docstrings of jaxhinf/ and kernels/."""

import os
import tempfile

os.environ.setdefault("JAXHINF_X64", "1")
# One XLA compilation cache for the session's processes: the two xdist workers, and the
# subprocesses of the example, multi-process and process-pool tests (they inherit the
# environment), compile many of the same kernels at the same shapes. Keys include the program,
# the jax version and the flags, so a stale entry cannot be used; JAX_COMPILATION_CACHE_DIR set
# by the caller wins.
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", os.path.join(tempfile.gettempdir(), "jaxhinf-test-xla-cache")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")

import jaxhinf  # noqa: F401  (enables float64 before any test or example builds arrays)
