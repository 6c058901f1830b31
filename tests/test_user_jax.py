"""What ``import jaxhinf`` does to the user's JAX (issue 30, item 7), in fresh interpreters.

By default it turns on 64-bit floats and adds a deadlock guard to ``XLA_FLAGS`` (documented in
the package docstring, the README and the design page); ``JAXHINF_X64=0`` and
``JAXHINF_XLA_FLAGS=0`` leave both as the user set them, and the model-based truth
of what jaxhinf stores in float32 then is off (a lightly damped system's norm by 8e-5, not
1e-12: the reason for the default). Why there is no third way
(float64 inside jaxhinf, the user's float32 outside): ``jax.enable_x64`` as a context works on
eager calls, but inside a user's ``jit`` jaxhinf's float64 requests are truncated to float32
(shown below), and ``XLA_FLAGS`` is read once, when JAX's CPU backend starts, which may be
before jaxhinf is imported or long after.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

PROGRAM = r"""
import json, math, os, warnings
import numpy as np
before = os.environ.get("XLA_FLAGS")
import jax, jax.numpy as jnp
import jaxhinf as jh
import slycot
x = jnp.ones(3) * 0.1          # the user's program
w, r = 0.3, 0.9999             # a lightly damped pole pair at |z| = 0.9999
A = np.array([[2 * r * math.cos(w), -r * r], [1.0, 0.0]])
B, C, D = np.array([[1.0], [0.0]]), np.array([[0.0, 1e-3]]), np.zeros((1, 1))
truth = slycot.ab13dd("D", "I", "S", "D", 2, 1, 1, A, np.eye(2), B, C, D, 1e-12)[0]  # float64
res = jh.hinf_norm(jh.StateSpace(A, B, C, D, dt=1.0))
with warnings.catch_warnings(record=True) as seen:
    warnings.simplefilter("always")
    with jax.enable_x64(True):
        eager = str(jnp.asarray(1.0, jnp.float64).dtype)
    inside = str(jax.jit(lambda v: jnp.asarray(v, jnp.float64) * 2)(x).dtype)
print(json.dumps({"x64": bool(jax.config.jax_enable_x64), "dtype": str(x.dtype),
                  "flags_before": before, "flags_after": os.environ.get("XLA_FLAGS"),
                  "gamma": float(res.gamma), "truth": float(truth), "eager_x64": eager,
                  "inside_jit": inside,
                  "truncated": any("truncated" in str(m.message) for m in seen)}))
"""


def _run(**env_changes) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAXHINF_X64", "JAXHINF_XLA"))}
    env["XLA_FLAGS"] = "--xla_cpu_use_thunk_runtime=true"  # a flag of the user's own
    env.update(env_changes)
    out = subprocess.run([sys.executable, "-c", PROGRAM], env=env, capture_output=True,
                         text=True, timeout=300, check=True)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_opt_outs_leave_the_users_jax_alone_at_a_price():
    user = _run(JAXHINF_X64="0", JAXHINF_XLA_FLAGS="0")
    assert user["x64"] is False and user["dtype"] == "float32"
    assert user["flags_after"] == user["flags_before"] == "--xla_cpu_use_thunk_runtime=true"
    # the price, and why the default is float64: the system is stored in float32, which moves
    # a pole at |z| = 0.9999 by ~1e-8 of its 1e-4 distance to the circle; its norm is then off
    # by far more than SLICOT's 1e-12 (measured: 8.2e-5 relative)
    err = abs(user["gamma"] - user["truth"]) / user["truth"]
    assert err > 1e-8, err
    # the evidence for "no third way": x64 as a context works eagerly, not in the user's jit
    assert user["eager_x64"] == "float64"
    assert user["inside_jit"] == "float32" and user["truncated"]


def test_by_default_the_switches_are_made_and_said():
    default = _run()
    assert default["x64"] is True and default["dtype"] == "float64"
    assert default["flags_after"] == (
        "--xla_cpu_use_thunk_runtime=true --xla_cpu_enable_concurrency_optimized_scheduler=false"
    )
    np.testing.assert_allclose(default["gamma"], default["truth"], rtol=1e-9)
    import jaxhinf

    doc = jaxhinf.__doc__
    assert "JAXHINF_X64=0" in doc and "JAXHINF_XLA_FLAGS=0" in doc
