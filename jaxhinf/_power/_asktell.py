"""Ask/tell driver of the power iterations for experiments on real hardware."""

from __future__ import annotations

import json
import os
import zipfile

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._atomic import atomic_write
from .._checks import check_positive_int
from .._deprecation import keyword_only_after
from .._errors import InputError, InputTypeError, NonFiniteError, OrderError, ShapeError
from .._serial import serialized
from . import _core as core
from ._result import PowerIterationResult, check_resolution, make_config, result_from_state

_FORMAT = "jaxhinf.PowerIteration/2"
# /1 (before the norm-ratio estimate of Procedure 1) had no paper_history, frequency_history
_OLD_FORMATS = ("jaxhinf.PowerIteration/1",)


_META_LIMIT = 256  # characters of a meta key or value (a header is read before it is trusted)


def _check_meta(meta, what: str) -> None:
    """``meta`` must be a dict of short strings (at most 32 entries)."""
    if not isinstance(meta, dict) or len(meta) > 32:
        raise InputError(f"{what} must be a dict of at most 32 strings")
    for k, v in meta.items():
        if not (isinstance(k, str) and isinstance(v, str)):
            raise InputError(f"{what} keys and values must be strings")
        if len(k) > _META_LIMIT or len(v) > _META_LIMIT:
            raise InputError(f"{what} keys and values must have at most {_META_LIMIT} characters")


def _expected_state(cfg: core.Config) -> core.State:
    """Shapes and dtypes of the state ``cfg`` gives (``ShapeDtypeStruct``s; nothing allocated:
    a header's sizes are checked before the arrays they describe are trusted)."""
    q, p, N, m, n = cfg.n_inputs, cfg.n_outputs, cfg.N, cfg.basis_size, cfg.n_iter
    f, i = np.dtype(jnp.result_type(float)), np.dtype(np.int32)
    shapes = {"v": (q, N), "x": (p, N), "Q": (m, q, N), "Y": (m, p, N), "W": (m, q, N),
              "H": (m, m), "history": (n,), "paper_history": (n,), "frequency_history": (n,),
              "u_best": (q, N), "y_best": (p, N)}  # fmt: skip
    ints = ("iteration", "n_experiments", "status")
    return core.State(**{
        k: jax.ShapeDtypeStruct(shapes.get(k, ()),
                                i if k in ints else np.dtype(bool) if k == "oscillating" else f)
        for k in core.State._fields
    })  # fmt: skip


def _integral(x):
    """``max_samples`` is kept as a float (it may be inf); a finite one is a whole number."""
    return int(x) if isinstance(x, float) and x.is_integer() else x


# The ask/tell driver runs the state machine in numpy (its state holds numpy arrays, so every
# core function computes with numpy): one experiment's update is a few vector operations on
# N samples, which numpy does in microseconds while compiling it would cost seconds in every
# campaign command.


def _inputs(state, phase, cfg):
    if phase == 0:
        return core.forward_input(state, cfg)
    return core.transposed_inputs(state, cfg)


def _advance(state, Y, cfg, phase):
    return core.after_forward(state, Y, cfg) if phase == 0 else core.after_transposed(state, Y, cfg)


def _n_inputs(phase, cfg) -> int:
    """Experiments in a phase: the forward one, or the ``q p`` transposed ones."""
    return 1 if phase == 0 else cfg.n_inputs * cfg.n_outputs


class PowerIteration:
    """Ask/tell power iterations ([O14] Procedures 1 and 2, or Lanczos), one experiment at a time.

    The same state machine as :func:`power_iteration` (the estimators of [1]_), driven from
    Python: ``ask()`` gives the next experiment's input (already scaled to the constraint
    [O14 (23)]), the user runs it on the system and hands the measured output to ``tell(y)``.
    ``save`` and ``load`` write and read the whole state (plain ``.npz`` with a JSON header, no
    pickle), so a campaign interrupted after any experiment resumes exactly where it stopped.

    ``n_inputs``, ``n_outputs`` and ``N`` go by position or keyword, the others by keyword, in
    the order of :func:`power_iteration` (passing them by position still works, with a
    ``FutureWarning``).

    Parameters
    ----------
    n_inputs, n_outputs : int
        ``q`` and ``p`` of the system under test.
    N : int
        Samples per experiment.
    n_iter : int, optional
        Maximum number of iterations. Default 40.
    method : {"paper", "lanczos"}, optional
        ``"paper"`` (the default) or ``"lanczos"`` (see :func:`power_iteration`).
    u0 : array_like, shape (q, N), optional
        Initial input; default white noise from ``key`` (as in [O14] Sec. V-C).
    key : jax.Array or None, optional
        ``jax.random`` key for the default ``u0`` (needed when ``u0`` is not given).
    constraint, level, rtol, max_experiments, max_samples, krylov_dim, resolution : optional
        As for :func:`power_iteration`.
    dt : float or None, optional
        Sample time in seconds (for frequencies in Hz).

    See Also
    --------
    power_iteration : the same estimation in one compiled call (models, Monte Carlo studies).
    PowerIterationResult : what ``result()`` returns.
    Experiment : a pure experiment on a model, to rehearse a campaign before the hardware.
    finite_time_norm, hinf_norm : the model-based values it approaches (at ``N``; as ``N`` grows).
    hinf_from_local_models : the estimate from local models of measured FRFs instead.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven H∞
       norm estimation of multivariable systems with application to robust active vibration
       isolation," IEEE Trans. Control Syst. Technol., 2014, doi:10.1109/TCST.2014.2303047.
       Procedures 1 and 2, (12)-(23).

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

    @keyword_only_after(4, ("method", "n_iter", "u0", "key", "constraint", "level", "rtol",
                            "max_experiments", "max_samples", "krylov_dim", "resolution",
                            "dt"))  # the order before 0.1.0 made them keyword-only  # fmt: skip
    def __init__(
        self,
        n_inputs: int,
        n_outputs: int,
        N: int,
        *,
        n_iter: int = 40,
        method: str = "paper",
        u0: ArrayLike | None = None,
        key: jax.Array | None = None,
        constraint: str = "energy",
        level: ArrayLike | None = None,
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
        u0 = np.asarray(u0, jnp.result_type(float))
        if u0.shape != (q, N):
            raise ShapeError(f"u0 must have shape ({q}, {N}) (n_inputs, N), got {u0.shape}")
        if not bool(np.all(np.isfinite(u0))):
            raise NonFiniteError("u0 must be finite; it contains NaN or Inf")
        measure = core.constraint_measure(u0, constraint)
        if not float(measure) > 0:
            raise InputError("u0 must be nonzero (a zero input excites nothing)")
        level = measure if level is None else np.asarray(level, u0.dtype)
        if not float(level) > 0:
            raise InputError(f"level must be > 0, got {level!r}")
        self._dt = dt
        self._meta: dict[str, str] = {}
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

    @serialized
    def ask(self) -> np.ndarray:
        """Input ``(q, N)`` of the next experiment, scaled to the input constraint."""
        if self.done:
            raise OrderError(
                f"the estimation has finished ({core.STATUS_MESSAGES[int(self._state.status)]})"
            )
        if self._pending is None:
            self._pending = _inputs(self._state, self._phase, self._cfg)
        return self._pending[len(self._received)]

    @serialized
    def tell(self, y: ArrayLike) -> None:
        """Report the measured output ``(p, N)`` of the experiment last asked for."""
        if self.done:
            raise OrderError("the estimation has finished; no experiment was asked for")
        if self._pending is None:
            raise OrderError("tell() before ask(): ask for the experiment's input first")
        p, N = self._cfg.n_outputs, self._cfg.N
        y = np.asarray(y)
        if y.dtype.kind not in "biuf":
            raise InputTypeError(f"y must be real numbers, got an array of dtype {y.dtype}")
        y = y.astype(np.result_type(float))
        if y.shape != (p, N):
            raise ShapeError(f"y must have shape ({p}, {N}) (n_outputs, N), got {y.shape}")
        if not np.all(np.isfinite(y)):
            raise NonFiniteError("y must be finite; the experiment returned NaN or Inf (repeat it)")
        self._received.append(y)
        if len(self._received) == self._pending.shape[0]:
            self._state = _advance(self._state, np.stack(self._received), self._cfg, self._phase)
            self._phase = 0 if (self._phase == 1 or self._cfg.symmetric) else 1
            self._pending, self._received = None, []

    @serialized
    def result(self) -> PowerIterationResult:
        """The estimate so far (final once ``done``)."""
        batched = jax.tree_util.tree_map(lambda a: a[None], self._state)
        r = result_from_state(batched, self._cfg, self._dt)
        return jax.tree_util.tree_map(lambda a: a[0], r)

    # ------------------------------------------------------------------ persistence
    @property
    def meta(self) -> dict[str, str]:
        """The labels saved with the state (``save(path, meta=...)``; empty by default)."""
        return dict(self._meta)

    def save(self, path: str | os.PathLike, meta: dict[str, str] | None = None) -> None:
        """Write the whole state to ``path`` (``.npz`` with a JSON header; written atomically:
        a fresh temporary file in the same directory, fsynced, then renamed over ``path``).

        ``meta``: labels kept in the header and given back by :attr:`meta` after ``load``
        (string keys and values of at most 256 characters, e.g. a campaign's id and the hash
        of its specification); default: the labels the state was loaded or saved with.
        """
        if meta is not None:
            _check_meta(meta, "meta")
            self._meta = dict(meta)
        header = {
            "format": _FORMAT,
            "config": self._cfg._asdict(),
            "dt": self._dt,
            "phase": self._phase,
            "n_received": len(self._received),
            "meta": self._meta,
        }
        arrays = {f"state_{k}": np.asarray(v) for k, v in self._state._asdict().items()}
        arrays["received"] = (
            np.stack(self._received)
            if self._received
            else np.zeros((0, self._cfg.n_outputs, self._cfg.N))
        )
        arrays["header"] = np.array(json.dumps(header))
        atomic_write(os.fspath(path), lambda fh: np.savez(fh, **arrays))

    @classmethod
    def load(cls, path: str | os.PathLike) -> PowerIteration:
        """Resume a campaign saved with :meth:`save`.

        The file is untrusted: it must be a ``.npz`` (read without pickle) whose JSON header
        has exactly the saved fields, a configuration the constructor would accept, a phase the
        method has, and state arrays of exactly the shapes and dtypes that configuration gives
        (checked before any is used); otherwise :class:`jaxhinf.InputError` names the file and
        what is wrong.
        """
        name = os.fspath(path)
        try:
            with np.load(name, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except FileNotFoundError:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
            raise InputError(f"{name}: not a saved PowerIteration (.npz): {err}") from None
        return cls._from_arrays(name, arrays)

    @classmethod
    def _from_arrays(cls, name: str, arrays: dict) -> PowerIteration:
        def bad(what):
            return InputError(f"{name}: not a valid saved PowerIteration: {what}")

        if (
            "header" not in arrays
            or arrays["header"].shape != ()
            or arrays["header"].dtype.kind != "U"
        ):
            raise bad("no JSON header")
        try:
            header = json.loads(str(arrays["header"]))
        except json.JSONDecodeError as err:
            raise bad(f"the header is not JSON ({err})") from None
        if isinstance(header, dict) and header.get("format") in _OLD_FORMATS:
            raise InputError(
                f"{name}: saved by an older jaxhinf (format {header['format']!r}, before "
                f"{_FORMAT!r}) whose SISO estimate was the Rayleigh quotient (17); it cannot be "
                "resumed: start the estimation again"
            )
        if not isinstance(header, dict) or header.get("format") != _FORMAT:
            fmt = header.get("format") if isinstance(header, dict) else None
            raise InputError(f"{name}: not a saved PowerIteration (format {fmt!r})")
        fields = {"format", "config", "dt", "phase", "n_received", "meta"}
        if set(header) != fields:
            raise bad(f"the header must have the fields {sorted(fields)}, got {sorted(header)}")
        c = header["config"]
        if isinstance(c, dict) and c.get("constraint") in core.RENAMED_CONSTRAINTS:
            c = {**c, "constraint": core.RENAMED_CONSTRAINTS[c["constraint"]]}  # saved before
        if not isinstance(c, dict) or set(c) != set(core.Config._fields):
            raise bad(f"config must have the fields {list(core.Config._fields)}")
        try:  # the constructor's own checks, then the exact configuration it builds
            for k in ("n_inputs", "n_outputs", "N"):
                check_positive_int(f"config.{k}", c[k])
            cfg = make_config(
                c["n_inputs"], c["n_outputs"], c["N"], c["method"], c["n_iter"], c["krylov_dim"],
                c["constraint"], c["rtol"],
                None if c["max_experiments"] == 2**31 - 1 else c["max_experiments"],
                None if c["max_samples"] == float("inf") else _integral(c["max_samples"]),
            )  # fmt: skip
        except (InputError, TypeError) as err:
            raise bad(f"config: {err}") from None
        if cfg != core.Config(**c):
            raise bad(f"config {c} is not one PowerIteration builds")
        dt, phase, n_received = header["dt"], header["phase"], header["n_received"]
        try:
            _check_meta(header["meta"], "meta")
        except InputError as err:
            raise bad(str(err)) from None
        if dt is not None and not (isinstance(dt, int | float) and np.isfinite(dt) and dt > 0):
            raise bad(f"dt must be a positive number or null, got {dt!r}")
        if phase not in ((0,) if cfg.symmetric else (0, 1)) or isinstance(phase, bool):
            raise bad(f"phase {phase!r} (a {'SISO' if cfg.symmetric else 'MIMO'} campaign has "
                      f"phase {'0' if cfg.symmetric else '0 or 1'})")  # fmt: skip
        # the state: exactly the arrays, shapes and dtypes this configuration gives
        expected = _expected_state(cfg)
        want = {f"state_{k}": v for k, v in expected._asdict().items()}
        extra = set(arrays) - set(want) - {"header", "received"}
        missing = set(want) - set(arrays) | ({"received"} - set(arrays))
        if extra or missing:
            raise bad(f"arrays {sorted(missing)} missing, {sorted(extra)} unexpected")
        for k, spec in want.items():
            a = arrays[k]
            if a.shape != spec.shape or a.dtype != spec.dtype:
                raise bad(f"{k} has shape {a.shape} and dtype {a.dtype}, the configuration "
                          f"gives {spec.shape} and {spec.dtype}")  # fmt: skip
        state = core.State(**{k: np.array(arrays[f"state_{k}"]) for k in core.State._fields})
        if int(state.status) not in core.STATUS_MESSAGES:
            raise bad(f"status {int(state.status)} is not a status code")
        floats = [state.v, state.x, state.Q, state.Y, state.W, state.u_best, state.y_best]
        if not all(bool(np.all(np.isfinite(x))) for x in floats):
            raise bad("the state's signals are not finite")
        k_pending = _n_inputs(phase, cfg)
        received = arrays["received"]
        shape = (n_received, cfg.n_outputs, cfg.N)
        if (not isinstance(n_received, int) or isinstance(n_received, bool)
                or not 0 <= n_received < k_pending or received.shape != shape
                or received.dtype.kind != "f" or not np.all(np.isfinite(received))):  # fmt: skip
            raise bad(f"received must be {n_received} finite record(s) of shape "
                      f"{shape[1:]} (fewer than the {k_pending} of this phase), got "
                      f"{received.shape} {received.dtype}")  # fmt: skip
        obj = cls.__new__(cls)
        obj._cfg, obj._dt, obj._state, obj._phase = cfg, dt, state, phase
        obj._meta = dict(header["meta"])
        obj._received = [np.array(r, np.result_type(float)) for r in received]
        obj._pending = _inputs(state, phase, cfg) if obj._received else None
        return obj
