"""A sample of computation delay at a discrete system's inputs, as states."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._statespace import StateSpace


def add_input_delay(sys: StateSpace) -> StateSpace:
    """``sys z^{-1}``: one sample of delay at every input, as ``q`` extra states (the last
    ones), for a discrete ``sys``; the response is the input delayed by one sample."""
    return StateSpace.tree_unflatten(sys.dt, _delay_matrices(sys.A, sys.B, sys.C, sys.D))


@jax.jit
def _delay_matrices(A, B, C, D):
    n, q = A.shape[-1], B.shape[-1]
    A = jnp.block([[A, B], [jnp.zeros((q, n)), jnp.zeros((q, q))]])
    B = jnp.concatenate([jnp.zeros((n, q)), jnp.eye(q)])
    return A, B, jnp.concatenate([C, D], axis=1), jnp.zeros_like(D)
