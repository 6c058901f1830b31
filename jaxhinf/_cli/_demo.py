"""A small end-to-end study: the H-infinity norm of a two-mass motion system from data.

The plant is a lightly damped 2x2 two-mass-spring-damper (sampled at 1 kHz). Its norm is
estimated purely from experiments ``u -> y`` with Procedure 2 of Oomen et al. (2014) (one
experiment on the system, then the ``p q`` experiments of (21) on time-reversed signals, and
estimator (22)) and with Lanczos on the same experiments. The model-based truth is SLICOT
AB13DD; the finite-time norm (12) is checked independently by ARPACK on the lifted operator.
"""

from __future__ import annotations

import time

import jax
import numpy as np

from .._experiment import Experiment
from .._hinf import finite_time_norm, hinf_norm
from .._power._functional import power_iteration
from ..plants import two_mass


def demo_numbers(N: int = 4096, n_iter: int = 100, seed: int = 0) -> dict:
    """Run the study and return its numbers (also printed by ``python -m jaxhinf demo``)."""
    sys = two_mass()
    truth = hinf_norm(sys)
    grid = hinf_norm(sys, method="grid")
    experiment = Experiment.from_system(sys, N)
    u0 = jax.random.normal(jax.random.PRNGKey(seed), (sys.n_inputs, N))
    t0 = time.perf_counter()
    paper = power_iteration(experiment, u0, n_iter=n_iter, method="paper")
    paper.gamma.block_until_ready()
    elapsed = time.perf_counter() - t0
    lanczos = power_iteration(experiment, u0, n_iter=n_iter, method="lanczos")
    return {
        "slicot_gamma": float(truth.gamma),
        "slicot_frequency_hz": float(truth.frequency_hz),
        "grid_gamma": float(grid.gamma),
        "finite_time_norm": finite_time_norm(sys, N),
        "power_gamma": float(paper.gamma),
        "power_history": np.asarray(paper.history),
        "lanczos_history": np.asarray(lanczos.history),
        "power_frequency_hz": float(paper.frequency_hz),
        "power_converged": bool(paper.converged),
        "power_error_estimate": float(paper.error_estimate),
        "lanczos_converged": bool(lanczos.converged),
        "warnings": list(paper.warnings),
        "experiments": int(paper.n_experiments),
        "samples": int(paper.n_samples),
        "N": N,
        "seconds": elapsed,
    }


def print_demo() -> int:
    """Print the study's numbers and check them; 0 if the checks pass, else 1."""
    r = demo_numbers()
    rel = abs(r["power_gamma"] - r["slicot_gamma"]) / r["slicot_gamma"]
    rel_n = abs(r["power_gamma"] - r["finite_time_norm"]) / r["finite_time_norm"]
    print("jaxhinf demo: H-infinity norm of a 2x2 two-mass system (1 kHz) from experiments")
    print(
        f"  SLICOT AB13DD (model-based truth)   : {r['slicot_gamma']:.10g} at {r['slicot_frequency_hz']:.3f} Hz"
    )
    print(f"  JAX grid-and-refine (batched path)  : {r['grid_gamma']:.10g}")
    print(f"  finite-time norm (12), N = {r['N']} (ARPACK): {r['finite_time_norm']:.10g}")
    print("  iteration   Procedure 2 (paper)   Lanczos (same experiments)")
    for k in (0, 4, 9, 19, 39, len(r["power_history"]) - 1):
        print(f"  {k + 1:9d}   {r['power_history'][k]:.12f}        {r['lanczos_history'][k]:.12f}")
    print(f"  converged: Procedure 2 {'yes' if r['power_converged'] else 'no'} (estimated "
          f"{100 * r['power_error_estimate']:.2g} % from its limit), Lanczos "
          f"{'yes' if r['lanczos_converged'] else 'no'}")  # fmt: skip
    print(f"  dominant frequency of the worst-case input: {r['power_frequency_hz']:.3f} Hz")
    for w in r["warnings"]:
        print(f"  warning: {w}")
    print(f"  {r['experiments']} experiments of N = {r['N']} samples in {r['seconds']:.2f} s")
    print(f"  relative gap to the finite-time norm: {rel_n:.2e}; to the H-infinity norm: {rel:.2e}")
    tol = 1e-9
    ok = (
        r["power_gamma"] <= r["finite_time_norm"] * (1 + tol)
        and r["finite_time_norm"] <= r["slicot_gamma"] * (1 + tol)
        and abs(r["grid_gamma"] - r["slicot_gamma"]) <= 1e-9 * r["slicot_gamma"]
        and rel < 1e-2
    )
    print(
        "  check:", "PASS" if ok else "FAIL", "(estimate <= finite-time norm <= SLICOT, within 1 %)"
    )
    return 0 if ok else 1


def add_demo(subparsers):
    """``jaxhinf demo``: the end-to-end study of :func:`demo_numbers`."""
    return subparsers.add_parser(
        "demo",
        help="estimate an H-infinity norm from experiments and check it against SLICOT",
        description="Estimate the H-infinity norm of a lightly damped 2x2 two-mass system from "
        "experiments only (Procedure 2 of Oomen et al.) and check it against SLICOT and the "
        "finite-time norm; exits 1 if the check fails.",
    )


def run_demo(args) -> int:
    return print_demo()
