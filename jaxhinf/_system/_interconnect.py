"""Series, parallel, feedback and linear-fractional interconnections of state-space systems.

All of them are one mechanism: append the systems (block-diagonal), then close a static
interconnection ``u = Q y + R r`` and select outputs ``S y``. Closing the algebraic loop needs
``I - Q D`` to be invertible (well-posedness), which is checked on concrete values.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._checks import is_concrete
from .._errors import IllPosedError, InputError, ShapeError
from ._statespace import StateSpace, as_statespace, common_dt


def _broadcast(*systems):
    batch = jnp.broadcast_shapes(*(s.batch_shape for s in systems))
    return batch, [
        [jnp.broadcast_to(X, batch + X.shape[-2:]) for X in (s.A, s.B, s.C, s.D)] for s in systems
    ]


def _block_diag(mats, batch):
    rows = sum(M.shape[-2] for M in mats)
    cols = sum(M.shape[-1] for M in mats)
    dtype = jnp.result_type(*mats)
    out = jnp.zeros(batch + (rows, cols), dtype)
    r = c = 0
    for M in mats:
        out = out.at[..., r : r + M.shape[-2], c : c + M.shape[-1]].set(M)
        r, c = r + M.shape[-2], c + M.shape[-1]
    return out


def append(*systems: StateSpace) -> StateSpace:
    """Block-diagonal stacking: inputs and outputs of ``systems`` side by side.

    Parameters
    ----------
    *systems : StateSpace
        Systems with a common sample time; their batch dimensions broadcast.

    Returns
    -------
    sys : StateSpace
        Inputs, outputs and states of ``systems`` in order; the ``D`` blocks on the diagonal.

    See Also
    --------
    series : the output of one system driving the next.
    parallel : two systems on the same input, outputs added.
    feedback : the closed loop of two systems.
    lft : a generalized plant closed by a controller.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> jh.append(g, g).shape
    (2, 2)
    """
    systems = [as_statespace(s) for s in systems]
    dt = common_dt(*systems)
    batch, mats = _broadcast(*systems)
    return StateSpace.tree_unflatten(
        dt, [_block_diag([m[k] for m in mats], batch) for k in range(4)]
    )


def _close(G: StateSpace, Q, R, S, what: str) -> StateSpace:
    A, B, C, D = G.A, G.B, G.C, G.D
    dtype = jnp.result_type(A, B, C, D)
    Q, R, S = (jnp.asarray(X, dtype) for X in (Q, R, S))
    loop = jnp.eye(Q.shape[0], dtype=dtype) - Q @ D
    if is_concrete(loop):
        cond = np.linalg.cond(np.asarray(loop))
        if not np.all(np.isfinite(cond)) or np.any(cond > 1e12):
            raise IllPosedError(
                f"{what} is not well posed: I - D_loop is singular (condition number {np.max(cond):.3g})"
            )
    F = jnp.linalg.inv(loop)
    FQ, FR = F @ Q, F @ R
    A_cl = A + B @ FQ @ C
    B_cl = B @ FR
    C_cl = S @ (C + D @ FQ @ C)
    D_cl = S @ D @ FR
    return StateSpace.tree_unflatten(G.dt, (A_cl, B_cl, C_cl, D_cl))


def series(sys1: StateSpace, sys2: StateSpace) -> StateSpace:
    """``sys2 * sys1``: the output of ``sys1`` drives ``sys2`` (python-control's order).

    Returns
    -------
    sys : StateSpace
        From the input of ``sys1`` to the output of ``sys2``; the states of ``sys1``, then of
        ``sys2``.

    See Also
    --------
    parallel : two systems on the same input, outputs added.
    feedback : the closed loop of two systems.
    lft : a generalized plant closed by a controller.
    append : systems side by side, block-diagonal.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> jh.series(g, g).n_states
    2
    """
    sys1, sys2 = as_statespace(sys1), as_statespace(sys2)
    if sys1.n_outputs != sys2.n_inputs:
        raise ShapeError(
            f"series: sys1 has {sys1.n_outputs} outputs but sys2 has {sys2.n_inputs} inputs"
        )
    G = append(sys1, sys2)
    p1, q1, p2, q2 = sys1.n_outputs, sys1.n_inputs, sys2.n_outputs, sys2.n_inputs
    Q = np.zeros((q1 + q2, p1 + p2))
    Q[q1:, :p1] = np.eye(p1)
    R = np.vstack([np.eye(q1), np.zeros((q2, q1))])
    S = np.hstack([np.zeros((p2, p1)), np.eye(p2)])
    return _close(G, Q, R, S, "series")


def parallel(sys1: StateSpace, sys2: StateSpace) -> StateSpace:
    """``sys1 + sys2``: same input, outputs added.

    Returns
    -------
    sys : StateSpace
        ``sys1 + sys2``; the states of ``sys1``, then of ``sys2``.

    See Also
    --------
    series : the output of one system driving the next.
    feedback : the closed loop of two systems.
    lft : a generalized plant closed by a controller.
    append : systems side by side, block-diagonal.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[1.0]])
    >>> float(jh.parallel(g, g).D[0, 0])
    2.0
    """
    sys1, sys2 = as_statespace(sys1), as_statespace(sys2)
    if sys1.shape != sys2.shape:
        raise ShapeError(f"parallel: sys1 has shape {sys1.shape} but sys2 has shape {sys2.shape}")
    G = append(sys1, sys2)
    p, q = sys1.shape
    R = np.vstack([np.eye(q), np.eye(q)])
    S = np.hstack([np.eye(p), np.eye(p)])
    return _close(G, np.zeros((2 * q, 2 * p)), R, S, "parallel")


def feedback(sys1: StateSpace, sys2: StateSpace | None = None, sign: int = -1) -> StateSpace:
    """Closed loop ``y = sys1 (r + sign * sys2 y)``; ``sign=-1`` is negative feedback.

    ``sys2=None`` means unit feedback (``sys2 = I``).

    Returns
    -------
    sys : StateSpace
        The closed loop from ``r`` to ``y``; the states of ``sys1``, then of ``sys2``.

    See Also
    --------
    series : the output of one system driving the next.
    parallel : two systems on the same input, outputs added.
    lft : a generalized plant closed by a controller.
    append : systems side by side, block-diagonal.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> float(jh.feedback(g).A[0, 0])
    -0.5
    """
    sys1 = as_statespace(sys1)
    if sign not in (-1, 1):
        raise InputError(f"sign must be -1 (negative) or +1 (positive feedback), got {sign!r}")
    if sys2 is None:
        p = sys1.n_outputs
        dtype = sys1.A.dtype
        sys2 = StateSpace.tree_unflatten(
            sys1.dt,
            (
                jnp.zeros((0, 0), dtype),
                jnp.zeros((0, p), dtype),
                jnp.zeros((p, 0), dtype),
                jnp.eye(p, dtype=dtype),
            ),
        )
    sys2 = as_statespace(sys2)
    if sys2.n_inputs != sys1.n_outputs or sys2.n_outputs != sys1.n_inputs:
        raise ShapeError(
            f"feedback: sys2 must map the {sys1.n_outputs} outputs of sys1 to its {sys1.n_inputs} "
            f"inputs, got sys2 with shape {sys2.shape}"
        )
    G = append(sys1, sys2)
    p, q = sys1.shape
    Q = np.zeros((q + p, p + q))
    Q[:q, p:] = sign * np.eye(q)  # u1 = r + sign * y2
    Q[q:, :p] = np.eye(p)  # u2 = y1
    R = np.vstack([np.eye(q), np.zeros((p, q))])
    S = np.hstack([np.eye(p), np.zeros((p, q))])
    return _close(G, Q, R, S, "feedback")


def lft(P: StateSpace, K: StateSpace, n_u: int | None = None, n_y: int | None = None) -> StateSpace:
    """Lower linear-fractional transformation ``F_l(P, K)``.

    ``P`` maps ``[w; u]`` to ``[z; y]``, where ``u`` are its last ``n_u`` inputs and ``y`` its last
    ``n_y`` outputs (default: the sizes of ``K``); ``K`` maps ``y`` to ``u``. Returns ``w -> z``.

    Returns
    -------
    sys : StateSpace
        ``F_l(P, K)`` from ``w`` to ``z``; the states of ``P``, then of ``K``.

    See Also
    --------
    series : the output of one system driving the next.
    parallel : two systems on the same input, outputs added.
    feedback : the closed loop of two systems.
    append : systems side by side, block-diagonal.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> P = jh.StateSpace([[0.5]], [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 0.0], [0.0, 0.0]])
    >>> K = jh.StateSpace([[0.0]], [[0.0]], [[0.0]], [[-0.2]])
    >>> round(float(jh.lft(P, K).A[0, 0]), 6)
    0.3
    """
    P, K = as_statespace(P), as_statespace(K)
    n_u = K.n_outputs if n_u is None else n_u
    n_y = K.n_inputs if n_y is None else n_y
    if (K.n_outputs, K.n_inputs) != (n_u, n_y):
        raise ShapeError(f"lft: K must have shape ({n_u}, {n_y}) (n_u, n_y), got {K.shape}")
    if n_u > P.n_inputs or n_y > P.n_outputs:
        raise ShapeError(
            f"lft: n_u={n_u}, n_y={n_y} exceed the {P.n_inputs} inputs / {P.n_outputs} outputs of P"
        )
    G = append(P, K)
    nw, nz = P.n_inputs - n_u, P.n_outputs - n_y
    n_in, n_out = P.n_inputs + n_y, P.n_outputs + n_u
    Q = np.zeros((n_in, n_out))
    Q[nw : nw + n_u, P.n_outputs :] = np.eye(n_u)  # u = y_K
    Q[P.n_inputs :, nz : nz + n_y] = np.eye(n_y)  # u_K = y
    R = np.zeros((n_in, nw))
    R[:nw] = np.eye(nw)
    S = np.zeros((nz, n_out))
    S[:, :nz] = np.eye(nz)
    return _close(G, Q, R, S, "lft")
