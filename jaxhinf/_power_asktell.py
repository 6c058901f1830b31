"""Ask/tell driver of the power iterations for experiments on real hardware."""

from __future__ import annotations

import json
import os
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from . import _power as core
from ._checks import check_positive_int
from ._errors import InputError, NonFiniteError, ShapeError
from ._power_iteration import PowerIterationResult, check_resolution, make_config, result_from_state

_FORMAT = "jaxhinf.PowerIteration/1"


@partial(jax.jit, static_argnames=("phase", "cfg"))
def _inputs(state, phase, cfg):
    if phase == 0:
        return core.forward_input(state, cfg)
    return core.transposed_inputs(state, cfg)


@partial(jax.jit, static_argnames=("cfg", "phase"))
def _advance(state, Y, cfg, phase):
    return core.after_forward(state, Y, cfg) if phase == 0 else core.after_transposed(state, Y, cfg)


class PowerIteration:
    """Ask/tell power iterations (Procedures 1 and 2, or Lanczos) for one experiment at a time.

    The same state machine as :func:`power_iteration`, driven from Python: ``ask()`` gives the
    next experiment's input (already scaled to the constraint (23)), the user runs it on the
    system and hands the measured output to ``tell(y)``. ``save`` and ``load`` write and read the
    whole state (plain ``.npz`` with a JSON header, no pickle), so a campaign interrupted after
    any experiment resumes exactly where it stopped.

    Parameters
    ----------
    n_inputs, n_outputs : ``q`` and ``p`` of the system under test.
    N : samples per experiment.
    method : ``"paper"`` or ``"lanczos"`` (see :func:`power_iteration`).
    n_iter : maximum number of iterations.
    u0 : (q, N) initial input; default white noise from ``key`` (as in the paper, Sec. V-C).
    key : ``jax.random`` key for the default ``u0``.
    constraint, level, rtol, max_experiments, max_samples, krylov_dim, resolution :
        as for :func:`power_iteration`.
    dt : sample time in seconds (for frequencies in Hz).

    Examples
    --------
    >>> import jax, jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> est = jh.PowerIteration(1, 1, 256, method="lanczos", n_iter=30, key=jax.random.PRNGKey(0))
    >>> while not est.done:
    ...     u = est.ask()                 # run this on the hardware ...
    ...     est.tell(jh.simulate(g, u))   # ... and report what was measured
    >>> round(float(est.result().gamma), 2), est.n_experiments
    (2.0, 30)
    """

    def __init__(
        self,
        n_inputs: int,
        n_outputs: int,
        N: int,
        method: str = "paper",
        n_iter: int = 40,
        u0=None,
        key=None,
        constraint: str = "energy",
        level=None,
        rtol: float = 0.0,
        max_experiments: int | None = None,
        max_samples: int | None = None,
        krylov_dim: int = 20,
        resolution: float | None = None,
        dt: float | None = None,
    ):
        q = check_positive_int("n_inputs", n_inputs)
        p = check_positive_int("n_outputs", n_outputs)
        N = check_positive_int("N", N)
        check_resolution(N, resolution, dt)
        self._cfg = make_config(
            q, p, N, method, n_iter, krylov_dim, constraint, rtol, max_experiments, max_samples
        )
        if u0 is None:
            if key is None:
                raise InputError("give an initial input u0 or a key to draw white noise from")
            u0 = jax.random.normal(key, (q, N))
        u0 = jnp.asarray(u0, jnp.result_type(float))
        if u0.shape != (q, N):
            raise ShapeError(f"u0 must have shape ({q}, {N}) (n_inputs, N), got {u0.shape}")
        if not bool(jnp.all(jnp.isfinite(u0))):
            raise NonFiniteError("u0 must be finite; it contains NaN or Inf")
        measure = core.constraint_measure(u0, constraint)
        if not float(measure) > 0:
            raise InputError("u0 must be nonzero (a zero input excites nothing)")
        level = measure if level is None else jnp.asarray(level, u0.dtype)
        if not float(level) > 0:
            raise InputError(f"level must be > 0, got {level!r}")
        self._dt = dt
        self._state = core.init(u0, level, self._cfg)
        self._phase = 0
        self._pending = None  # inputs of the current phase, (k, q, N)
        self._received: list[np.ndarray] = []

    # ------------------------------------------------------------------ protocol
    @property
    def done(self) -> bool:
        """True once a stopping rule has fired (no more experiments are needed)."""
        return int(self._state.status) != core.RUNNING

    @property
    def n_experiments(self) -> int:
        """Experiments told so far."""
        return int(self._state.n_experiments) + len(self._received)

    def ask(self) -> jax.Array:
        """Input ``(q, N)`` of the next experiment, scaled to the input constraint."""
        if self.done:
            raise RuntimeError(
                f"the estimation has finished ({core.STATUS_MESSAGES[int(self._state.status)]})"
            )
        if self._pending is None:
            self._pending = _inputs(self._state, self._phase, self._cfg)
        return self._pending[len(self._received)]

    def tell(self, y) -> None:
        """Report the measured output ``(p, N)`` of the experiment last asked for."""
        if self.done:
            raise RuntimeError("the estimation has finished; no experiment was asked for")
        if self._pending is None:
            raise RuntimeError("tell() before ask(): ask for the experiment's input first")
        p, N = self._cfg.n_outputs, self._cfg.N
        y = np.asarray(y, dtype=np.result_type(float))
        if y.shape != (p, N):
            raise ShapeError(f"y must have shape ({p}, {N}) (n_outputs, N), got {y.shape}")
        if not np.all(np.isfinite(y)):
            raise NonFiniteError("y must be finite; the experiment returned NaN or Inf (repeat it)")
        self._received.append(y)
        if len(self._received) == self._pending.shape[0]:
            Y = jnp.asarray(np.stack(self._received))
            self._state = _advance(self._state, Y, self._cfg, self._phase)
            self._phase = 0 if (self._phase == 1 or self._cfg.symmetric) else 1
            self._pending, self._received = None, []

    def result(self) -> PowerIterationResult:
        """The estimate so far (final once ``done``)."""
        batched = jax.tree_util.tree_map(lambda a: a[None], self._state)
        r = result_from_state(batched, self._cfg, self._dt)
        return r._replace(**{f: getattr(r, f)[0] for f in r._fields if f != "method"})

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | os.PathLike) -> None:
        """Write the whole state to ``path`` (``.npz``; written atomically)."""
        header = {
            "format": _FORMAT,
            "config": self._cfg._asdict(),
            "dt": self._dt,
            "phase": self._phase,
            "n_received": len(self._received),
        }
        arrays = {f"state_{k}": np.asarray(v) for k, v in self._state._asdict().items()}
        arrays["received"] = (
            np.stack(self._received)
            if self._received
            else np.zeros((0, self._cfg.n_outputs, self._cfg.N))
        )
        arrays["header"] = np.array(json.dumps(header))
        path = os.fspath(path)
        tmp = path + ".tmp.npz"
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> PowerIteration:
        """Resume a campaign saved with :meth:`save`."""
        with np.load(os.fspath(path), allow_pickle=False) as data:
            header = json.loads(str(data["header"]))
            if header.get("format") != _FORMAT:
                raise InputError(
                    f"{path} is not a saved PowerIteration (format {header.get('format')!r})"
                )
            cfg = core.Config(**header["config"])
            state = core.State(**{k: jnp.asarray(data[f"state_{k}"]) for k in core.State._fields})
            received = [np.array(r) for r in data["received"]]
        obj = cls.__new__(cls)
        obj._cfg, obj._dt, obj._state, obj._phase = cfg, header["dt"], state, header["phase"]
        obj._received = received
        obj._pending = _inputs(state, obj._phase, cfg) if received else None
        return obj
