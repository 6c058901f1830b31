"""Data-driven H-infinity norm estimation by time-reversal power iterations and Lanczos.

Oomen, van der Maas, Rojas, Hjalmarsson (2014), Sec. III. On records of ``N`` samples the
system is its lifted matrix ``Delta`` (13)/(18) and ``||Delta||_i2 = sigma_max(Delta)`` (12),
(14), which tends to the H-infinity norm as ``N -> oo``. Products with ``Delta`` are
experiments; products with ``Delta^T`` are experiments on time-reversed signals:

* SISO: ``T_N Delta`` is symmetric (15), its largest eigenvalue in magnitude is the norm (16):
  one experiment per product.
* MIMO: ``Delta^T = T_qN (sum_ij I_ij Delta I_ij) T_pN`` (19)-(21): ``p q`` experiments, each
  feeding output channel ``j`` of the reversed record into input ``i``.

Both estimators are written as one state machine over experiments (``init``, then per
iteration the forward experiment and, for MIMO, the ``p q`` transposed experiments, then an
update). The functional :func:`power_iteration` runs it under ``jit``/``vmap``; the ask/tell
:class:`~jaxhinf.PowerIteration` drives it one hardware experiment at a time, in numpy: every
function here takes its array namespace from its arguments (numpy arrays in, numpy out), so a
campaign command advances the state in milliseconds without compiling anything.

Methods: ``"paper"`` is Procedure 1 (SISO) and Procedure 2 (MIMO, estimator (22)) with the
experiments exactly as published. Procedure 1 reports the norm ratio ``||Delta u|| / ||u||`` of
each experiment rather than the Rayleigh quotient (17), which is kept in ``paper_history``:
``T_N Delta`` is symmetric with eigenvalues ``+-sigma`` of equal magnitude (a resonance gives
both), the iterate keeps a share of each, and (17) oscillates between them without reaching the
norm, while the ratio is the square root of a Rayleigh quotient of ``(T_N Delta)^2 = Delta^T
Delta`` and so converges monotonically from below. ``"lanczos"`` applies symmetric Lanczos with full
reorthogonalization to the same operator (``T_N Delta`` for SISO, ``Delta^T Delta`` for MIMO,
i.e. Golub-Kahan bidiagonalization in exact arithmetic), restarted every ``krylov_dim``
products with the current Ritz vector.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._status import Status

# termination status codes (the ``status`` field of states and results): the Status codes
_CODES = (Status.RUNNING, Status.CONVERGED, Status.MAX_ITER, Status.MAX_EXPERIMENTS,
          Status.MAX_SAMPLES, Status.NONFINITE)  # fmt: skip
RUNNING, CONVERGED, MAX_ITERATIONS, MAX_EXPERIMENTS, MAX_SAMPLES, NONFINITE = (
    s.code for s in _CODES
)
STATUS_NAMES = {s.code: str(s) for s in _CODES}
STATUS_MESSAGES = {s.code: s.message for s in _CODES}
METHODS = ("paper", "lanczos")
CONSTRAINTS = ("energy", "rms", "amplitude")
#: the constraints' former names (still accepted, with a FutureWarning): ``"power"`` is ``"rms"``,
#: the command line's name
RENAMED_CONSTRAINTS = {"power": "rms"}


def namespace(*arrays):
    """``numpy`` when every argument is a numpy array or scalar, else ``jax.numpy``."""
    return np if all(isinstance(a, np.ndarray | np.generic) for a in arrays) else jnp


def _put(a, index, value, drop: bool = False):
    """``a`` with ``a[index] = value`` (a copy; ``drop``: ignore an index past the end)."""
    if isinstance(a, np.ndarray):
        if drop and not int(index) < a.shape[0]:
            return a
        a = a.copy()
        a[index] = value
        return a
    return a.at[index].set(value, mode="drop") if drop else a.at[index].set(value)


class Config(NamedTuple):
    """Static configuration (hashable; part of the jit cache key)."""

    n_inputs: int
    n_outputs: int
    N: int
    method: str = "paper"
    n_iter: int = 40
    krylov_dim: int = 20
    constraint: str = "energy"
    rtol: float = 0.0
    max_experiments: int = 2**31 - 1
    max_samples: float = float("inf")

    @property
    def symmetric(self) -> bool:
        """SISO: iterate on the symmetric ``T_N Delta`` (Procedure 1)."""
        return self.n_inputs == 1 and self.n_outputs == 1

    @property
    def experiments_per_iteration(self) -> int:
        return 1 if self.symmetric else 1 + self.n_inputs * self.n_outputs

    @property
    def basis_size(self) -> int:
        return self.krylov_dim if self.method == "lanczos" else 0  # "paper" keeps no basis


def basis_index(n, cfg: Config):
    """Position in the Lanczos basis of the vector applied in iteration ``n``.

    The basis fills up to ``krylov_dim`` vectors, then every thick restart keeps ``n_keep``:
    the position depends on the iteration count only, so a batch of estimations shares it and
    the restart is a real branch, not a select over the whole batch.
    """
    m, keep = cfg.krylov_dim, n_keep(cfg)
    xp = namespace(n)
    return xp.asarray(xp.where(n < m, n, keep + (n - m) % (m - keep))).astype(xp.int32)


def n_keep(cfg: Config) -> int:
    """Ritz vectors kept by a thick restart."""
    return min(3, cfg.krylov_dim - 1)


class State(NamedTuple):
    """Loop state of one estimation (batch dimensions lead when vmapped)."""

    v: jax.Array  # (q, N) unit vector the operator is applied to next
    x: jax.Array  # (p, N) time-reversed forward output of the current iteration (MIMO)
    Q: jax.Array  # (m, q, N) Lanczos basis (m = 1 for "paper")
    Y: jax.Array  # (m, p, N) forward outputs Delta Q[i]
    W: jax.Array  # (m, q, N) images M Q[i] of the basis
    H: jax.Array  # (m, m) projected matrix Q M Q^T (lanczos)
    residual: jax.Array  # norm of the residual M u - theta u of the top Ritz pair (lanczos)
    gamma: jax.Array  # current estimate
    history: jax.Array  # (n_iter,) estimate after every iteration (nan before)
    paper_history: jax.Array  # (n_iter,) the published estimator: (17) signed, (22); nan lanczos
    frequency_history: jax.Array  # (n_iter,) dominant frequency of u_best (rad/sample)
    u_best: jax.Array  # (q, N) unit worst-case input direction (Ritz vector / iterate)
    y_best: jax.Array  # (p, N) its measured output Delta u_best
    iteration: jax.Array
    n_experiments: jax.Array
    status: jax.Array
    oscillating: jax.Array  # SISO paper: (17) is below the norm ratio (+-sigma mixing)
    level: jax.Array  # constraint level of (23) (energy, rms power or amplitude)


def constraint_measure(u: jax.Array, constraint: str) -> jax.Array:
    """The quantity (23) constrains, of the record(s) ``u`` (..., k, N) (batch dimensions lead):
    energy ``||u||_2``, rms power or peak amplitude."""
    xp = namespace(u)
    if constraint == "energy":
        return xp.sqrt(xp.sum(u**2, axis=(-2, -1)))
    if constraint in ("rms", "power"):  # root mean power over samples, summed over channels
        return xp.sqrt(xp.sum(u**2, axis=(-2, -1)) / u.shape[-1])
    return xp.max(xp.abs(u), axis=(-2, -1))  # amplitude


def scaling(raw: jax.Array, level: jax.Array, cfg: Config) -> jax.Array:
    """Normalization constant of (23): ``mu`` such that ``mu * raw`` meets the constraint.

    A zero record gets ``mu = 0`` (its experiment contributes nothing; see ``unscale``).
    """
    m = constraint_measure(raw, cfg.constraint)
    xp = namespace(m)
    return xp.where(m > 0, level / xp.where(m > 0, m, 1.0), 0.0)


def unscale(y: jax.Array, mu: jax.Array) -> jax.Array:
    """Undo (23) by linearity: ``Delta raw = (Delta (mu raw)) / mu``."""
    xp = namespace(y, mu)
    return xp.where(mu > 0, y / xp.where(mu > 0, mu, 1.0), 0.0)


def init(u0: jax.Array, level: jax.Array, cfg: Config) -> State:
    """Initial state from one initial input ``u0`` (q, N) and the constraint level."""
    q, p, N, m = cfg.n_inputs, cfg.n_outputs, cfg.N, cfg.basis_size
    xp = namespace(u0)
    dtype = u0.dtype
    v = u0 / xp.sqrt(xp.sum(u0**2))
    zeros_i = xp.zeros((), xp.int32)
    return State(
        v=v,
        x=xp.zeros((p, N), dtype),
        Q=_put(xp.zeros((m, q, N), dtype), 0, v) if m else xp.zeros((0, q, N), dtype),
        Y=xp.zeros((m, p, N), dtype),
        W=xp.zeros((m, q, N), dtype),
        H=xp.zeros((m, m), dtype),
        residual=xp.full((), xp.inf, dtype),
        gamma=xp.zeros((), dtype),
        history=xp.full((cfg.n_iter,), xp.nan, dtype),
        paper_history=xp.full((cfg.n_iter,), xp.nan, dtype),
        frequency_history=xp.full((cfg.n_iter,), xp.nan, dtype),
        u_best=v,
        y_best=xp.zeros((p, N), dtype),
        iteration=zeros_i,
        n_experiments=zeros_i.copy(),
        status=zeros_i.copy(),
        oscillating=xp.zeros((), bool),
        level=xp.asarray(level, dtype),
    )


# ------------------------------------------------------------------ experiments of an iteration


def forward_input(state: State, cfg: Config) -> jax.Array:
    """Step 2 of Procedures 1/2: the (scaled) input of the forward experiment, (1, q, N)."""
    return (scaling(state.v, state.level, cfg) * state.v)[None]


def _transposed_scaling(state: State, cfg: Config) -> jax.Array:
    """``mu`` of (23) for the transposed experiments, (p,): experiment (i, j) carries ``x_j``
    alone, so its constraint measure is that of ``x_j`` whatever the input channel ``i``."""
    return scaling(state.x[:, None], state.level, cfg)  # each x_j a record of its own


def transposed_inputs(state: State, cfg: Config) -> jax.Array:
    """Step 4 of Procedure 2: the record ``x_j`` (scaled) on input ``i`` for every (i, j), (qp, q, N)."""
    q, p = cfg.n_inputs, cfg.n_outputs
    scaled = _transposed_scaling(state, cfg)[:, None] * state.x  # (p, N)
    eye_q = namespace(state.x).eye(q, dtype=state.x.dtype)
    # experiment (i, j) has x_j on input channel i and zeros elsewhere (Fig. 6)
    return (eye_q[:, None, :, None] * scaled[None, :, None, :]).reshape(q * p, q, cfg.N)


def after_forward(state: State, Y0: jax.Array, cfg: Config, n=None) -> State:
    """Step 3: time-reverse the forward output; SISO completes the product ``T_N Delta v``.

    ``n`` is the iteration (default: the state's own count; batched drivers pass a shared one).
    """
    n = state.iteration if n is None else n
    xp = namespace(state.v, Y0)
    y = unscale(Y0[0], scaling(state.v, state.level, cfg))
    state = state._replace(x=xp.flip(y, -1), n_experiments=state.n_experiments + 1)
    if cfg.method == "lanczos":
        state = state._replace(Y=_put(state.Y, basis_index(n, cfg), y))
    if cfg.symmetric:
        return _update(state, xp.flip(y, -1), y, cfg, n)
    return state


def after_transposed(state: State, Y1: jax.Array, cfg: Config, n=None) -> State:
    """Steps 4-5 of Procedure 2: accumulate ``z_i += (Delta_ji x_j)``, reverse: ``Delta^T Delta v``.

    ``Y1`` holds the outputs of the ``q p`` experiments, ``(qp, p, N)``, or only the output
    ``j`` read from experiment ``(i, j)``, ``(qp, N)``.
    """
    q, p = cfg.n_inputs, cfg.n_outputs
    xp = namespace(state.v, Y1)
    if Y1.ndim == 2:  # (qp, N): each experiment reported only the output j that is read
        picked = Y1.reshape(q, p, cfg.N)
    else:
        picked = xp.einsum(
            "ijjn->ijn", Y1.reshape(q, p, p, cfg.N)
        )  # output j of experiment (i, j)
    mu = _transposed_scaling(state, cfg)
    z = xp.sum(unscale(picked, mu[None, :, None]), axis=1)
    state = state._replace(n_experiments=state.n_experiments + q * p)
    n = state.iteration if n is None else n
    return _update(state, xp.flip(z, -1), xp.flip(state.x, -1), cfg, n)


# ------------------------------------------------------------------ estimator updates


def _update(state: State, Mv: jax.Array, y: jax.Array, cfg: Config, n) -> State:
    """One operator product ``Mv`` is known: update the estimate and the next vector."""
    xp = namespace(state.v, Mv)
    finite = xp.all(xp.isfinite(Mv))
    Mv = xp.where(finite, Mv, 0.0)
    if cfg.method == "paper":
        new = _paper_update(state, Mv, y, cfg)
    else:
        new = _lanczos_update(state, Mv, cfg, basis_index(n, cfg))
    it = state.iteration
    gamma = xp.where(finite, new.gamma, state.gamma)
    history = _put(state.history, it, xp.where(finite, new.history_value, xp.nan))
    paper_history = _put(state.paper_history, it, xp.where(finite, new.paper_value, xp.nan))
    u_best = xp.where(finite, new.state.u_best, state.u_best)
    frequency_history = _put(
        state.frequency_history, it, xp.where(finite, dominant_frequency(u_best), xp.nan)
    )
    prev = xp.where(it > 0, state.gamma, xp.nan)
    change = xp.abs(gamma - prev) / xp.maximum(xp.abs(gamma), xp.finfo(gamma.dtype).tiny)
    n_exp = state.n_experiments
    next_exp = n_exp + cfg.experiments_per_iteration
    wide = np.float64 if xp is np or jax.config.jax_enable_x64 else np.float32
    status = xp.select(
        [
            ~finite,
            (it > 0) & (change < cfg.rtol),
            it + 1 >= cfg.n_iter,
            next_exp > cfg.max_experiments,
            next_exp.astype(wide) * cfg.N
            > cfg.max_samples,
        ],
        [NONFINITE, CONVERGED, MAX_ITERATIONS, MAX_EXPERIMENTS, MAX_SAMPLES],
        RUNNING,
    ).astype(xp.int32)
    # A non-finite product stops the estimation: the reported fields keep their last finite
    # values (the basis is not used again, so it is not worth copying).
    keep = lambda a, b: xp.where(finite, a, b)  # noqa: E731
    return new.state._replace(
        residual=keep(new.state.residual, state.residual),
        u_best=u_best,
        y_best=keep(new.state.y_best, state.y_best),
        gamma=gamma,
        history=history,
        paper_history=paper_history,
        frequency_history=frequency_history,
        iteration=it + 1,
        status=status,
    )


def dominant_frequency(u: jax.Array) -> jax.Array:
    """Frequency (rad/sample) of the peak of the periodogram of ``u`` (..., q, N), summed over
    channels: a multiple of the resolution ``2 pi / N``."""
    xp = namespace(u)
    spectrum = xp.sum(xp.abs(xp.fft.rfft(u, axis=-1)) ** 2, axis=-2)
    return 2 * np.pi * xp.argmax(spectrum, axis=-1).astype(u.dtype) / u.shape[-1]


class _Update(NamedTuple):
    state: State
    gamma: jax.Array
    history_value: jax.Array
    paper_value: jax.Array


def _paper_update(state: State, Mv, y, cfg: Config) -> _Update:
    v = state.v
    xp = namespace(v, Mv)
    rayleigh = xp.vdot(v, Mv) / xp.vdot(v, v)
    if cfg.symmetric:
        paper = rayleigh  # estimator (17), signed as published
        # The norm ratio of the same experiment, ||Delta v|| / ||v|| (T_N is orthogonal). (17)
        # is v^T M v for M = T_N Delta; when v mixes eigenvectors of +sigma and -sigma their
        # contributions cancel in (17) but add in ||M v||^2 = v^T M^2 v, so the ratio converges
        # (from below, monotonically without noise) where (17) oscillates.
        gamma = xp.sqrt(xp.vdot(Mv, Mv) / xp.vdot(v, v))
        oscillating = xp.abs(rayleigh) < (1 - 1e-3) * gamma
    else:
        paper = xp.sqrt(xp.maximum(rayleigh, 0.0))  # estimator (22)
        gamma = paper
        oscillating = state.oscillating
    norm = xp.sqrt(xp.vdot(Mv, Mv))
    v_next = Mv / xp.where(norm > 0, norm, 1.0)  # steps 4/6, normalized ((23), energy)
    new = state._replace(v=v_next, u_best=v, y_best=y, oscillating=oscillating)
    return _Update(new, gamma, gamma, paper)


def _lanczos_update(state: State, Mv, cfg: Config, k) -> _Update:
    """Rayleigh-Ritz on the Krylov basis with full reorthogonalization and thick restart.

    The basis ``Q`` (orthonormal), its images ``W = M Q`` and outputs ``Y = Delta Q`` are kept,
    and the projected matrix ``H = Q M Q^T`` is extended by one row and column per product
    (symmetrized; without noise it is the Lanczos tridiagonal). The next vector is the
    residual of the top Ritz pair, the next Lanczos vector in exact arithmetic. When the basis
    is full the ``n_keep`` best Ritz vectors are kept with their images and outputs (thick
    restart, Wu & Simon 2000), so no experiment is repeated.
    """
    m, keep = cfg.krylov_dim, n_keep(cfg)
    xp = namespace(state.v, Mv)
    Q, Y = state.Q, state.Y
    W = _put(state.W, k, Mv)
    active = xp.arange(m) <= k
    column = 0.5 * (xp.einsum("mqn,qn->m", Q, Mv) + xp.einsum("mqn,qn->m", W, state.v))
    column = xp.where(active, column, 0.0)
    H = _put(_put(state.H, (slice(None), k), column), k, column)
    theta, S = xp.linalg.eigh(H)
    # Only eigenpairs of the active block count: the zero rows/columns of the unused basis
    # slots add eigenvalues 0 whose eigenvectors live there. They must not rank first when
    # noise makes the active block indefinite (then an all-zero Ritz vector would stop the
    # iteration).
    in_block = xp.sum(xp.where(active[:, None], S**2, 0.0), axis=0) > 0.5
    score = xp.where(in_block, xp.abs(theta) if cfg.symmetric else theta, -xp.inf)
    order = xp.argsort(-score, stable=True)
    S = xp.where(active[:, None], S[:, order], 0.0)
    theta = theta[order]
    top, s = theta[0], S[:, 0]
    ritz = xp.einsum("m,mqn->qn", s, Q)
    ritz_y = xp.einsum("m,mpn->pn", s, Y)
    r = xp.einsum("m,mqn->qn", s, W) - top * ritz
    for _ in range(2):  # full reorthogonalization against the active basis
        coef = xp.where(active, xp.einsum("mqn,qn->m", Q, r), 0.0)
        r = r - xp.einsum("m,mqn->qn", coef, Q)
    rnorm = xp.sqrt(xp.vdot(r, r))
    v_next = r / xp.where(rnorm > 0, rnorm, 1.0)
    gamma = xp.abs(top) if cfg.symmetric else xp.sqrt(xp.maximum(top, 0.0))

    def extend(_):
        return _put(Q, k + 1, v_next, drop=True), W, Y, H

    def restart(_):
        # thick restart: the n_keep best Ritz vectors span the new basis; H becomes diagonal
        Sk = S[:, :keep]
        Q_r = _put(_put(xp.zeros_like(Q), slice(None, keep), xp.einsum("ml,mqn->lqn", Sk, Q)),
                   keep, v_next)  # fmt: skip
        W_r = _put(xp.zeros_like(W), slice(None, keep), xp.einsum("ml,mqn->lqn", Sk, W))
        Y_r = _put(xp.zeros_like(Y), slice(None, keep), xp.einsum("ml,mpn->lpn", Sk, Y))
        H_r = _put(xp.zeros_like(H), (slice(None, keep), slice(None, keep)), Sk.T @ H @ Sk)
        return Q_r, W_r, Y_r, H_r

    if xp is np:  # a Python branch; under jit a real one (the index is shared by the batch)
        Q, W, Y, H = restart(None) if k + 1 >= m else extend(None)
    else:
        Q, W, Y, H = jax.lax.cond(k + 1 >= m, restart, extend, None)
    new = state._replace(v=v_next, Q=Q, W=W, Y=Y, H=H, u_best=ritz, y_best=ritz_y, residual=rnorm)
    return _Update(new, gamma, gamma, xp.full_like(gamma, xp.nan))
