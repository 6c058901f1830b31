"""JAX's persistent compilation cache as jaxhinf turns it on (issue 29, item 4).

Each case is a fresh interpreter (the cache is process-wide JAX state), with its own
``JAXHINF_CACHE_DIR``. Hits are counted with JAX's own monitoring events, not inferred from time.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from jaxhinf._compile_cache import host_tag

#: run a jaxhinf entry point, then print the cache's hits and misses as JAX records them
_PROBE = """
import json, sys
from jax._src import monitoring
hits = []
monitoring.register_event_listener(
    lambda event, **kw: hits.append(event) if event.startswith("/jax/compilation_cache/") else None
)
{body}
print(json.dumps({{"hits": hits.count("/jax/compilation_cache/cache_hits"),
                  "misses": hits.count("/jax/compilation_cache/cache_misses")}}))
"""

_MONTECARLO = """
import jax, jax.numpy as jnp
import jaxhinf as jh
def study(key):
    return {"m": jnp.linalg.norm(jax.random.normal(key, (64, 64)), 2)}
res = jh.montecarlo.run(study, 16, key=jax.random.key(0), batch_size=8, progress=False)
print("mean", float(res.results["m"].mean()), file=sys.stderr)
"""


def _run(body, env_extra, cwd):
    # without the suite's own JAX cache settings (conftest.py), as a user's shell has them
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("JAXHINF_", "JAX_COMPILATION_CACHE", "JAX_PERSISTENT_CACHE"))}  # fmt: skip
    env.update(env_extra)
    out = subprocess.run([sys.executable, "-c", _PROBE.format(body=body)], capture_output=True,
                         text=True, env=env, cwd=cwd, timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1]), out.stderr


def _entries(folder: Path) -> set[str]:
    return {p.name for p in folder.rglob("*-cache")}


@pytest.mark.slow  # several fresh interpreters: .ci/slow
def test_a_second_montecarlo_run_loads_what_the_first_compiled(tmp_path):
    env = {"JAXHINF_CACHE_DIR": str(tmp_path / "c")}
    first, err1 = _run(_MONTECARLO, env, tmp_path)
    folder = tmp_path / "c" / host_tag()
    written = _entries(folder)
    assert first["hits"] == 0 and first["misses"] >= 1 and len(written) >= 1
    assert (folder.stat().st_mode & 0o777) == 0o700
    second, err2 = _run(_MONTECARLO, env, tmp_path)
    # every program of the first run is found: nothing compiled, nothing new written
    assert second["misses"] == 0 and second["hits"] >= 1
    assert _entries(folder) == written
    assert err1.splitlines()[-1] == err2.splitlines()[-1]  # the same numbers from the cache


def test_the_opt_out_and_a_user_setting_are_respected(tmp_path):
    env = {"JAXHINF_CACHE_DIR": str(tmp_path / "c"), "JAXHINF_NO_COMPILATION_CACHE": "1"}
    counts, _ = _run(_MONTECARLO, env, tmp_path)
    assert counts == {"hits": 0, "misses": 0} and not (tmp_path / "c").exists()
    # a user who configured JAX's cache keeps it, in the program or in the environment, and
    # jaxhinf writes nowhere else
    own = tmp_path / "own"
    tail = "\nprint('dir', jax.config.jax_compilation_cache_dir, file=sys.stderr)\n"
    set_in_program = f"import jax\njax.config.update('jax_compilation_cache_dir', {str(own)!r})\n"
    for body, extra in [(set_in_program + _MONTECARLO, {}),
                        (_MONTECARLO, {"JAX_COMPILATION_CACHE_DIR": str(own)})]:  # fmt: skip
        _, err = _run(body + tail, {"JAXHINF_CACHE_DIR": str(tmp_path / "c"), **extra}, tmp_path)
        assert err.splitlines()[-1] == f"dir {own}" and not (tmp_path / "c").exists()


@pytest.mark.slow  # several fresh interpreters: .ci/slow
def test_the_size_bound_is_kept(tmp_path):
    # programs of different shapes, each a cache entry of a few kB: the bound evicts the oldest
    body = """
import jax, jax.numpy as jnp
from jaxhinf._compile_cache import enable_compilation_cache
print(enable_compilation_cache(), file=sys.stderr)
for n in range(2, 30):
    jax.jit(lambda x: jnp.linalg.qr(x @ x.T)[1].sum())(jnp.ones((n, n))).block_until_ready()
"""
    bound = 40_000
    env = {"JAXHINF_CACHE_DIR": str(tmp_path / "c"), "JAXHINF_CACHE_MAX_SIZE": str(bound)}
    counts, err = _run(body, env, tmp_path)
    folder = tmp_path / "c" / host_tag()
    assert err.strip().splitlines()[-1] == str(folder)
    sizes = [p.stat().st_size for p in folder.glob("*-cache")]
    assert counts["misses"] >= 28 and sum(sizes) <= bound and 1 <= len(sizes) < 28


@pytest.mark.parametrize("case", ["symlink", "group-writable", "a file", "parent writable"])
def test_an_untrusted_directory_is_not_used(tmp_path, case):
    target = tmp_path / "c"
    if case == "symlink":
        (tmp_path / "elsewhere" / host_tag()).mkdir(parents=True, mode=0o700)
        target.symlink_to(tmp_path / "elsewhere")
        bad = target  # the directory above the programs' is the link
    elif case == "group-writable":
        (target / host_tag()).mkdir(parents=True)
        os.chmod(target / host_tag(), 0o770)
        bad = target / host_tag()
    elif case == "a file":
        target.mkdir()
        (target / host_tag()).write_text("not a directory")
        bad = target / host_tag()
    else:
        target.mkdir(mode=0o777)
        os.chmod(target, 0o777)
        bad = target
    body = (
        "import warnings\nwarnings.simplefilter('always')\n"
        "from jaxhinf._compile_cache import enable_compilation_cache\n"
        "print('->', enable_compilation_cache(), file=sys.stderr)\n" + _MONTECARLO
    )
    counts, err = _run(body, {"JAXHINF_CACHE_DIR": str(target)}, tmp_path)
    assert "-> None" in err and counts == {"hits": 0, "misses": 0}
    warning = next(line for line in err.splitlines() if "compilation cache is not used" in line)
    assert f"{bad}: " in warning and "JAXHINF_CACHE_DIR" in warning
    assert not list((tmp_path).rglob("*-cache"))


@pytest.mark.parametrize("value", ["lots", "0", "-5"])
def test_a_bad_size_bound_turns_the_cache_off_with_a_warning(tmp_path, value):
    body = (
        "import warnings\nwarnings.simplefilter('always')\n"
        "from jaxhinf._compile_cache import enable_compilation_cache\n"
        "print('->', enable_compilation_cache(), file=sys.stderr)\n"
    )
    env = {"JAXHINF_CACHE_DIR": str(tmp_path / "c"), "JAXHINF_CACHE_MAX_SIZE": value}
    _, err = _run(body, env, tmp_path)
    assert (
        "-> None" in err
        and f"JAXHINF_CACHE_MAX_SIZE must be a positive number of bytes, got {value!r}" in err
    )


def test_a_bad_max_size_argument_is_refused():
    from jaxhinf._compile_cache import enable_compilation_cache

    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="max_size must be a positive number of bytes"):
            enable_compilation_cache("/nonexistent-never-made", max_size=bad)
    assert not Path("/nonexistent-never-made").exists()


@pytest.mark.slow  # several fresh interpreters: .ci/slow
def test_every_command_uses_the_cache(tmp_path):
    # jaxhinf estimate on a short periodic record (scipy's filter, no JAX), twice
    body = """
import numpy as np, scipy.signal
rng = np.random.default_rng(0)
spec = np.zeros(129, complex)
spec[1:100] = np.exp(2j * np.pi * rng.random(99))
u = np.tile(np.fft.irfft(spec, 256), 3)
y = scipy.signal.lfilter([0.1, 0.05], [1.0, -1.6, 0.8], u)
np.savez("rec.npz", u=u, y=y, fs=1.0)
from jaxhinf._cli import main
assert main(["estimate", "--data", "rec.npz", "--periods", "3"]) == 0
"""
    env = {"JAXHINF_CACHE_DIR": str(tmp_path / "c")}
    first, _ = _run(body, env, tmp_path)
    second, _ = _run(body, env, tmp_path)
    assert first["misses"] >= 1 and second["misses"] == 0 and second["hits"] == first["misses"]
