"""A first call compiles a few programs, not one per array operation.

Run eagerly, every JAX operation outside a jitted function is compiled into a program of its
own the first time its shapes are seen (about 0.05-0.1 s each on a 2-core machine): a first
``power_iteration`` call compiled 73-84 programs (its result assembly run eagerly), ``multisine``
27-33 and ``h1`` 20, seconds that every user's first call and every new shape paid; these tests
fail on that code. Counted after ``jax.clear_caches()`` with JAX's own compilation events
(tests/_reference.py's ``CompileCounter``)."""

import jax
import numpy as np
from _reference import CompileCounter

import jaxhinf as jh
from jaxhinf import plants


def _first_call(fn):
    jax.clear_caches()
    with CompileCounter() as counter:
        jax.block_until_ready(fn())
    return counter.count


def test_power_iteration_compiles_its_loop_and_a_few_helpers():
    exp = jh.Experiment.from_system(plants.two_mass(), 64, noise_std=0.01, key=jax.random.key(1))
    u0 = jax.random.normal(jax.random.key(0), (3, 2, 64))
    for method in ("paper", "lanczos"):
        # reshape, constraint measure, keys, the loop, the result: 5 (73 before)
        assert _first_call(lambda m=method: jh.power_iteration(exp, u0, n_iter=2, method=m)) <= 6


def test_multisine_dft_and_h1_compile_one_program_each_step():
    key = jax.random.key(0)
    ms = jh.multisine(32, np.arange(1, 16), n_inputs=2, key=key, rms=0.3)
    assert (
        _first_call(lambda: jh.multisine(32, np.arange(1, 16), n_inputs=2, key=key, rms=0.3).u) <= 8
    )  # fmt: skip  (27 before)
    assert _first_call(lambda: jh.dft(ms.u, ms.bins)) <= 2
    U = jh.dft(ms.u.reshape(2, 1, 2, 32), ms.bins)
    Y = 2 * U + 0.01
    assert _first_call(lambda: jh.h1(U, Y).frf) <= 6  # (20 before)
