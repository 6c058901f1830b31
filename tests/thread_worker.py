"""Run one jaxhinf entry point from 4 Python threads x CALLS calls under a watchdog.

``python thread_worker.py NAME CALLS``; exit 0 when every call returned the single-thread
answer, 3 (with every thread's stack) when no call finished for 60 s: a deadlock.
"""

import faulthandler
import os
import sys
import threading
import time
import warnings

import jax
import numpy as np
from _reference import random_stable_system

import jaxhinf as jh

rng = np.random.default_rng(0)
G = jh.StateSpace(*random_stable_system(rng, 8, 2, 2, lightly_damped=3, zeta=1e-3))
N = 1024
ms = jh.multisine(N, np.arange(1, N // 2), n_inputs=2, key=jax.random.key(0))
w = 2 * np.pi * ms.bins / N
U = np.asarray(jh.dft(ms.u, ms.bins))
Y = np.asarray(jh.dft(jh.simulate(G, ms.u), ms.bins))
Y = Y + 1e-3 * np.max(abs(Y)) * rng.standard_normal(Y.shape)
models = jh.lrm(U, Y, 8, (2, 2, 2), frequency=w)
exp = jh.Experiment.from_system(G, 512, noise_std=1e-3, key=jax.random.key(1))
u0 = np.asarray(jax.random.normal(jax.random.key(2), (4, 2, 512)))
E, A, B, C, D = (np.asarray(X)[100] for X in (lambda d: (d.E, d.A, d.B, d.C, d.D))(
    models.descriptor()))  # fmt: skip
lo, hi = (float(np.asarray(x)[100]) for x in (models.descriptor().lower, models.descriptor().upper))

JOBS = {
    "hinf_from_local_models": lambda: float(jh.hinf_from_local_models(models).gamma),
    "power_iteration": lambda: float(
        jh.power_iteration(exp, u0, n_iter=10, method="lanczos").gamma[0]
    ),
    "hinf_norm_grid": lambda: float(jh.hinf_norm(G, method="grid").gamma),
    "lrm": lambda: complex(np.asarray(jh.lrm(U, Y, 8, (2, 2, 2), frequency=w).frf)[3, 0, 0]),
    "simulate": lambda: float(np.asarray(jh.simulate(G, u0)).sum()),
    "lmi": lambda: float(
        jh.finite_frequency_linf(E, A, B, C, D, lo, hi, method="lmi", executor="serial").gamma
    ),
}

name, calls = sys.argv[1], int(sys.argv[2])
job = JOBS[name]
if name == "lmi":  # every solve warns as an inaccurate one would: none may reach the caller
    import cvxpy

    solve = cvxpy.Problem.solve

    def noisy_solve(self, *args, **kwargs):
        warnings.warn("Solution may be inaccurate (planted by the test)", UserWarning, stacklevel=2)
        return solve(self, *args, **kwargs)

    cvxpy.Problem.solve = noisy_solve
expected = job()
done, wrong = [0] * 4, []


def work(i):
    for _ in range(calls):
        r = job()
        # a certified LMI bound is reproducible to the bracket width it is worked to (1e-6):
        # the first solve builds the parametrized SDP, later ones re-solve it
        if (abs(r / expected - 1) > 1e-6) if name == "lmi" else (r != expected):
            wrong.append(r)
        done[i] += 1


with warnings.catch_warnings(record=True) as leaked:
    warnings.simplefilter("always")
    threads = [threading.Thread(target=work, args=(i,), daemon=True) for i in range(4)]
    for t in threads:
        t.start()
    last = (0, time.time())
    while any(t.is_alive() for t in threads):
        time.sleep(0.5)
        if sum(done) != last[0]:
            last = (sum(done), time.time())
        elif time.time() - last[1] > 60:
            print(f"DEADLOCK: calls done per thread {done}", flush=True)
            faulthandler.dump_traceback(all_threads=True)
            os._exit(3)
inaccurate = [str(w.message) for w in leaked if "inaccurate" in str(w.message)]
print(f"{name}: {done} calls, {len(wrong)} different answers, {len(inaccurate)} leaked warnings")
sys.exit(1 if wrong or inaccurate or sum(done) != 4 * calls else 0)
