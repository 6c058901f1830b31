"""numpy state-space helpers of the robust-control layer (orchestration, not jitted kernels).

Every construction here works on concrete float64 matrices of single (unbatched) discrete-time
systems: the layer solves Riccati equations and calls SLICOT, which need concrete values anyway.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeAlias

import numpy as np
from jax.typing import ArrayLike

from .._errors import (
    IllPosedError,
    InputTypeError,
    SampleTimeError,
    ShapeError,
    UnstableSystemError,
)
from .._system._statespace import StateSpace, SystemLike, as_statespace

#: A weight of (7): ``None`` (identity), a matrix (a static gain) or a stable system.
WeightLike: TypeAlias = "SystemLike | ArrayLike | None"


def mats(sys: StateSpace) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The four matrices of ``sys`` as float64 numpy arrays."""
    return tuple(np.asarray(X, np.float64) for X in (sys.A, sys.B, sys.C, sys.D))


def ss(A, B, C, D, dt: float) -> StateSpace:
    """A StateSpace from numpy blocks (empty state dimensions allowed)."""
    A, B, C, D = (np.asarray(X, np.float64) for X in (A, B, C, D))
    return StateSpace(A, B, C, D, dt=dt)


def gain(D, dt: float) -> StateSpace:
    """The static system ``y = D u``."""
    D = np.atleast_2d(np.asarray(D, np.float64))
    p, q = D.shape
    return ss(np.zeros((0, 0)), np.zeros((0, q)), np.zeros((p, 0)), D, dt)


def check_system(name: str, sys, dt: float | None = None) -> StateSpace:
    """A single discrete-time system; ``dt`` (when given) must match."""
    try:
        sys = as_statespace(sys)
    except TypeError as err:
        raise InputTypeError(f"{name}: {err}") from err
    if sys.batch_shape:
        raise ShapeError(
            f"{name} must be a single system, got one with batch_shape {sys.batch_shape}"
        )
    if sys.dt is None:
        raise SampleTimeError(f"{name} must be a discrete-time system, got dt=None")
    if dt is not None and sys.dt != dt:
        raise SampleTimeError(
            f"{name} has sample time dt={sys.dt} but the other systems have dt={dt}"
        )
    return sys


def check_weight(name: str, W, n: int, dt: float) -> StateSpace:
    """A square ``n x n`` weight: ``None`` (identity), a matrix (static) or a system."""
    if W is None:
        return gain(np.eye(n), dt)
    # arrays, numbers and nested lists are static gains; tuples and system objects are systems
    if isinstance(W, np.ndarray | list | float | int):
        D = np.atleast_2d(np.asarray(W, np.float64))
        if D.shape != (n, n):
            raise ShapeError(f"{name} must be a {n} x {n} matrix or system, got shape {D.shape}")
        return gain(D, dt)
    W = check_system(name, W, dt)
    if W.shape != (n, n):
        raise ShapeError(f"{name} must be a {n} x {n} system, got shape {W.shape}")
    if W.n_states and np.max(np.abs(np.linalg.eigvals(mats(W)[0]))) >= 1.0:
        raise UnstableSystemError(f"{name} must be stable (weights are stable and minimum phase)")
    return W


def transpose(sys: StateSpace) -> StateSpace:
    """The transposed system ``G(z)^T``: realization ``(A^T, C^T, B^T, D^T)``."""
    A, B, C, D = mats(sys)
    return ss(A.T, C.T, B.T, D.T, sys.dt)


def block_diag(*Ms: np.ndarray) -> np.ndarray:
    rows = sum(M.shape[0] for M in Ms)
    cols = sum(M.shape[1] for M in Ms)
    out = np.zeros((rows, cols))
    r = c = 0
    for M in Ms:
        out[r : r + M.shape[0], c : c + M.shape[1]] = M
        r, c = r + M.shape[0], c + M.shape[1]
    return out


def connect(
    blocks: Sequence[StateSpace], K: np.ndarray, E: np.ndarray, F: np.ndarray, G: np.ndarray
) -> StateSpace:
    """Interconnection of ``blocks`` by static maps, the algebraic loop solved exactly.

    With ``y`` the stacked block outputs, ``v`` the stacked block inputs and ``w`` the external
    inputs: ``v = K y + E w`` and the external outputs are ``z = F y + G w``. The state is the
    stacked block states, so no state is duplicated and none is lost.
    """
    dt = blocks[0].dt
    A, B, C, D = (block_diag(*(mats(b)[k] for b in blocks)) for k in range(4))
    loop = np.eye(K.shape[0]) - K @ D
    cond = np.linalg.cond(loop) if loop.size else 1.0
    if not np.isfinite(cond) or cond > 1e12:
        raise IllPosedError(
            f"the interconnection is not well posed: I - K D is singular (condition {cond:.3g})"
        )
    L = np.linalg.inv(loop)  # v = L (K C x + E w)
    vx, vw = L @ K @ C, L @ E
    return ss(A + B @ vx, B @ vw, F @ (C + D @ vx), F @ D @ vw + G, dt)


def swap(sys: StateSpace, inputs: Sequence[int], outputs: Sequence[int]) -> StateSpace:
    """Exchange the roles of some inputs and outputs (a partial inverse).

    The returned system has inputs ``[other inputs; selected outputs]`` and outputs
    ``[other outputs; selected inputs]``; it needs the feedthrough from the selected inputs to
    the selected outputs to be invertible. With all inputs and outputs it is the inverse system.
    """
    A, B, C, D = mats(sys)
    i2, o2 = list(inputs), list(outputs)
    i1 = [i for i in range(B.shape[1]) if i not in i2]
    o1 = [o for o in range(C.shape[0]) if o not in o2]
    D22 = D[np.ix_(o2, i2)]
    if D22.shape[0] != D22.shape[1] or np.linalg.cond(D22) > 1e12:
        raise IllPosedError(
            "cannot invert the system: its feedthrough (D at z = infinity) is singular "
            f"(shape {D22.shape})"
        )
    Di = np.linalg.inv(D22)
    B1, B2, C1, C2 = B[:, i1], B[:, i2], C[o1], C[o2]
    D11, D12, D21 = D[np.ix_(o1, i1)], D[np.ix_(o1, i2)], D[np.ix_(o2, i1)]
    # w2 = Di (z2 - C2 x - D21 w1)
    An = A - B2 @ Di @ C2
    Bn = np.hstack([B1 - B2 @ Di @ D21, B2 @ Di])
    Cn = np.vstack([C1 - D12 @ Di @ C2, -Di @ C2])
    Dn = np.block([[D11 - D12 @ Di @ D21, D12 @ Di], [-Di @ D21, Di]])
    return ss(An, Bn, Cn, Dn, sys.dt)


def inverse(sys: StateSpace) -> StateSpace:
    """The inverse system ``G^{-1}`` (square, invertible feedthrough)."""
    p, q = sys.shape
    if p != q:
        raise ShapeError(f"only a square system has an inverse, got shape {sys.shape}")
    return swap(sys, range(q), range(p))


def cascade(*systems: StateSpace) -> StateSpace:
    """``systems[-1] * ... * systems[0]``: the output of each drives the next."""
    sizes_in = [s.n_inputs for s in systems]
    sizes_out = [s.n_outputs for s in systems]
    for k in range(len(systems) - 1):
        if sizes_out[k] != sizes_in[k + 1]:
            raise ShapeError(
                f"cannot connect a system with {sizes_out[k]} outputs to one with "
                f"{sizes_in[k + 1]} inputs"
            )
    nv, ny = sum(sizes_in), sum(sizes_out)
    K = np.zeros((nv, ny))
    vi, yi = np.cumsum([0, *sizes_in]), np.cumsum([0, *sizes_out])
    for k in range(1, len(systems)):
        K[vi[k] : vi[k + 1], yi[k - 1] : yi[k]] = np.eye(sizes_in[k])
    E = np.zeros((nv, sizes_in[0]))
    E[: sizes_in[0]] = np.eye(sizes_in[0])
    F = np.zeros((sizes_out[-1], ny))
    F[:, yi[-2] :] = np.eye(sizes_out[-1])
    return connect(systems, K, E, F, np.zeros((sizes_out[-1], sizes_in[0])))


def select(n: int, rows: Sequence[int] | slice) -> np.ndarray:
    """Rows of the ``n x n`` identity."""
    return np.eye(n)[rows]


def spectral_radius(A: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def freqresp_at(sys: StateSpace, z: np.ndarray) -> np.ndarray:
    """``C (zI - A)^{-1} B + D`` at the points ``z`` by dense solves, ``(K, p, q)``."""
    A, B, C, D = mats(sys)
    if A.shape[0] == 0:
        return np.broadcast_to(D, z.shape + D.shape).astype(complex)
    X = np.linalg.solve(
        z[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(B, z.shape + B.shape)
    )
    return C @ X + D
