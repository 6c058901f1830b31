"""State-space systems as JAX pytrees, conversions and zero-order-hold discretization."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, TypeAlias

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .. import kernels
from .._checks import check_finite, is_concrete
from .._errors import InputError, InputTypeError, SampleTimeError, ShapeError

if TYPE_CHECKING:
    import control
    from scipy.signal import dlti, lti

#: A system argument: what :func:`as_statespace` accepts (a :class:`StateSpace`, a
#: python-control system, a ``scipy.signal`` ``lti``/``dlti``, an ``(A, B, C, D[, dt])`` tuple).
SystemLike: TypeAlias = (
    "StateSpace | control.StateSpace | control.TransferFunction | lti | dlti | tuple[Any, ...]"
)


def check_dt(dt: Any) -> float | None:
    """``dt`` as a float sample time (``None``: continuous), or an error naming ``dt``."""
    if dt is None:
        return None
    if dt is True:  # python-control's "discrete, unspecified sample time"
        return 1.0
    if isinstance(dt, bool) or not isinstance(dt, int | float | np.floating | np.integer):
        raise InputTypeError(f"dt must be a positive float or None (continuous time), got {dt!r}")
    if not dt > 0 or not np.isfinite(dt):
        raise SampleTimeError(f"dt must be a positive finite float or None, got {dt!r}")
    return float(dt)


def _numeric(name: str, X):
    """``X`` as an array of numbers, or an error naming the matrix (not numpy's or JAX's)."""
    if isinstance(X, jax.Array):
        return X
    try:
        arr = np.asarray(X)
    except ValueError as err:  # ragged nested lists
        raise ShapeError(f"{name} must be a rectangular matrix of numbers: {err}") from None
    if arr.dtype.kind not in "biufc":
        raise InputTypeError(f"{name} must hold numbers, got an array of dtype {arr.dtype}")
    return arr


@jax.tree_util.register_pytree_node_class
class StateSpace:
    """Linear time-invariant system ``x+ = A x + B u, y = C x + D u``; a JAX pytree.

    Leading batch dimensions of the matrices broadcast: one ``StateSpace`` can hold many systems
    of the same size. The matrices are the pytree leaves and ``dt`` is static, so systems pass
    through ``jit``, ``vmap`` and ``grad``.

    Parameters
    ----------
    A : array_like, shape (..., n, n)
        State matrix.
    B : array_like, shape (..., n, q)
        Input matrix.
    C : array_like, shape (..., p, n)
        Output matrix.
    D : array_like, shape (..., p, q)
        Feedthrough matrix.
    dt : float or None, optional
        Sample time; ``None`` means continuous time (``dx/dt = A x + B u``). The default 1.0 is
        a discrete-time system with frequencies in rad/sample.

    Attributes
    ----------
    A, B, C, D : jax.Array
        The matrices, in a common floating dtype (batch dimensions as given, not broadcast).
    dt : float or None
        Sample time; ``None`` for continuous time.
    n_states : int
        Number of states ``n``.
    n_inputs : int
        Number of inputs ``q``.
    n_outputs : int
        Number of outputs ``p``.
    shape : tuple of int
        ``(n_outputs, n_inputs)``, like python-control.
    batch_shape : tuple of int
        The broadcast batch dimensions of the matrices (``()`` for a single system).
    is_discrete : bool
        Whether the system is discrete time (``dt`` is not ``None``).

    See Also
    --------
    as_statespace : a python-control, scipy or tuple system as a ``StateSpace``.
    c2d : zero-order-hold discretization of a continuous-time one.
    freqresp : its frequency response.
    sigma_max : the largest singular value of that response, over frequency.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> sys = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=0.01)
    >>> sys.shape, sys.n_states, sys.n_inputs, sys.n_outputs
    ((1, 1), 1, 1, 1)
    >>> sys.batch_shape, sys.is_discrete
    ((), True)
    """

    def __init__(
        self, A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, dt: float | None = 1.0
    ):
        A, B, C, D = (_numeric(name, X) for name, X in zip("ABCD", (A, B, C, D)))
        dtype = jnp.result_type(A, B, C, D, float)
        A, B, C, D = (jnp.asarray(X, dtype) for X in (A, B, C, D))
        for name, X in zip("ABCD", (A, B, C, D)):
            if X.ndim < 2:
                raise ShapeError(
                    f"{name} must be a matrix with shape (..., rows, cols), got shape {X.shape}"
                )
        n, q, p = A.shape[-1], B.shape[-1], C.shape[-2]
        expected = {"A": (n, n), "B": (n, q), "C": (p, n), "D": (p, q)}
        for name, X in zip("ABCD", (A, B, C, D)):
            if X.shape[-2:] != expected[name]:
                raise ShapeError(
                    f"{name} must have shape (..., {expected[name][0]}, {expected[name][1]}) for a "
                    f"system with {n} states, {q} inputs and {p} outputs, got {X.shape}"
                )
        try:
            jnp.broadcast_shapes(*(X.shape[:-2] for X in (A, B, C, D)))
        except ValueError as err:
            raise ShapeError(
                f"batch dimensions of A, B, C, D do not broadcast: "
                f"{[X.shape[:-2] for X in (A, B, C, D)]}"
            ) from err
        for name, X in zip("ABCD", (A, B, C, D)):
            check_finite(name, X)
        self.A, self.B, self.C, self.D = A, B, C, D
        self.dt = check_dt(dt)

    # pytree protocol: unflatten bypasses the checks (leaves may be tracers or sentinels).
    def tree_flatten(self) -> tuple[tuple[jax.Array, ...], float | None]:
        return (self.A, self.B, self.C, self.D), self.dt

    @classmethod
    def tree_unflatten(cls, dt: float | None, leaves: Sequence[Any]) -> StateSpace:
        obj = object.__new__(cls)
        obj.A, obj.B, obj.C, obj.D = leaves
        obj.dt = dt
        return obj

    @property
    def n_states(self) -> int:
        """Number of states ``n`` (the size of ``A``)."""
        return self.A.shape[-1]

    @property
    def n_inputs(self) -> int:
        """Number of inputs ``q`` (the columns of ``B`` and ``D``)."""
        return self.B.shape[-1]

    @property
    def n_outputs(self) -> int:
        """Number of outputs ``p`` (the rows of ``C`` and ``D``)."""
        return self.C.shape[-2]

    @property
    def shape(self) -> tuple[int, int]:
        """``(n_outputs, n_inputs)``, like python-control."""
        return (self.n_outputs, self.n_inputs)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """The broadcast batch dimensions of ``A``, ``B``, ``C``, ``D`` (``()``: one system)."""
        return jnp.broadcast_shapes(*(X.shape[:-2] for X in (self.A, self.B, self.C, self.D)))

    @property
    def is_discrete(self) -> bool:
        """Whether the system is discrete time (``dt`` is not ``None``)."""
        return self.dt is not None

    def __repr__(self) -> str:
        batch = f", batch_shape={self.batch_shape}" if self.batch_shape else ""
        return (
            f"StateSpace(n_states={self.n_states}, n_inputs={self.n_inputs}, "
            f"n_outputs={self.n_outputs}, dt={self.dt}{batch})"
        )

    def __getitem__(self, index) -> StateSpace:
        """Index the batch dimensions (not the channels)."""
        batch = self.batch_shape
        mats = [
            jnp.broadcast_to(X, batch + X.shape[-2:])[index]
            for X in (self.A, self.B, self.C, self.D)
        ]
        return StateSpace.tree_unflatten(self.dt, mats)

    def to_control(self) -> control.StateSpace:
        """The same system as a ``control.StateSpace`` (unbatched systems only)."""
        import control

        if self.batch_shape:
            raise ShapeError(
                f"to_control needs a single system, this one has batch_shape {self.batch_shape}"
            )
        mats = [np.asarray(X) for X in (self.A, self.B, self.C, self.D)]
        return control.ss(*mats, 0 if self.dt is None else self.dt)

    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A`` (numpy, batched), shape ``(..., n)``."""
        return np.linalg.eigvals(np.asarray(self.A))


def as_statespace(obj: Any, dt: Any = ...) -> StateSpace:
    """Convert a python-control, scipy or tuple description into a :class:`StateSpace`.

    Accepts a ``StateSpace``, a ``control.StateSpace`` or ``control.TransferFunction``, a
    ``scipy.signal`` ``dlti``/``lti`` object, or a tuple ``(A, B, C, D)`` / ``(A, B, C, D, dt)``.

    Parameters
    ----------
    obj : StateSpace, tuple or LTI object
        The system: a ``StateSpace``, a ``control.StateSpace`` or ``control.TransferFunction``,
        a ``scipy.signal`` ``dlti``/``lti`` object, or a tuple ``(A, B, C, D)`` /
        ``(A, B, C, D, dt)``.
    dt : float or None, optional
        The sample time of the result, as for :class:`StateSpace`: a float is discrete time,
        ``None`` continuous time. Left out, the object's own is kept (a 4-tuple has none of
        its own and gets ``StateSpace``'s default 1.0).

    Returns
    -------
    sys : StateSpace
        The same system (``obj`` itself when it is one and ``dt`` does not change it).

    See Also
    --------
    StateSpace : the class it returns.
    c2d : discretize the continuous-time system it gives.
    jaxhinf.load_system : read a system saved to a file.

    Examples
    --------
    >>> import control, jaxhinf as jh
    >>> sys = jh.as_statespace(control.tf([1.0], [1.0, -0.5], 0.1))
    >>> sys.n_states, sys.dt
    (1, 0.1)
    >>> jh.as_statespace(([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), dt=None).dt is None
    True
    """

    def pick(own):
        return own if dt is ... else dt

    if isinstance(obj, StateSpace):
        return obj if dt is ... or dt == obj.dt else StateSpace(obj.A, obj.B, obj.C, obj.D, dt)
    if isinstance(obj, tuple | list):
        if len(obj) == 4:
            return StateSpace(*obj, dt=pick(1.0))
        if len(obj) == 5:
            return StateSpace(*obj[:4], dt=pick(obj[4]))
        raise ShapeError(
            f"a tuple system must be (A, B, C, D) or (A, B, C, D, dt), got length {len(obj)}"
        )
    try:
        import control

        if isinstance(obj, control.TransferFunction):
            try:
                obj = control.ss(obj)
            except ValueError as err:  # an improper transfer function has no state space
                raise InputError(f"sys: {err}") from None
        if isinstance(obj, control.StateSpace):
            sys_dt = None if obj.dt in (0, None) else obj.dt
            return StateSpace(obj.A, obj.B, obj.C, obj.D, dt=pick(sys_dt))
    except ImportError:  # pragma: no cover - control is a core dependency
        pass
    import scipy.signal as ss

    if isinstance(obj, ss.dlti | ss.lti):
        s = obj.to_ss()
        return StateSpace(s.A, s.B, s.C, s.D, dt=pick(getattr(obj, "dt", None)))
    raise InputTypeError(
        "expected a jaxhinf.StateSpace, control.StateSpace/TransferFunction, scipy.signal "
        f"lti/dlti or an (A, B, C, D[, dt]) tuple, got {type(obj).__name__}"
    )


def c2d(sys: StateSpace, dt: float) -> StateSpace:
    """Zero-order-hold discretization of a continuous-time system (differentiable).

    ``[[Ad, Bd], [0, I]] = expm([[A, B], [0, 0]] dt)``; ``C`` and ``D`` are unchanged.

    Parameters
    ----------
    sys : StateSpace
        Continuous-time system (``dt=None``); batch dimensions lead.
    dt : float
        Sample time in seconds.

    Returns
    -------
    sysd : StateSpace
        The discrete-time system with sample time ``dt``, same states, inputs and outputs.

    See Also
    --------
    StateSpace : the systems it takes and returns.
    as_statespace : convert a python-control or scipy system first.
    jaxhinf.kernels.c2d_zoh : the same on bare matrices (inside ``jit``).

    Examples
    --------
    >>> import jaxhinf as jh
    >>> sysd = jh.c2d(jh.StateSpace([[-1.0]], [[1.0]], [[1.0]], [[0.0]], dt=None), 0.1)
    >>> round(float(sysd.A[0, 0]), 6)
    0.904837
    """
    sys = as_statespace(sys)
    if sys.dt is not None:
        raise SampleTimeError(f"c2d needs a continuous-time system (dt=None), got dt={sys.dt}")
    dt = check_dt(dt)
    if dt is None:
        raise SampleTimeError("c2d needs a sample time dt > 0, got None")
    Ad, Bd = kernels.c2d_zoh(sys.A, sys.B, dt)
    return StateSpace.tree_unflatten(dt, (Ad, Bd, sys.C, sys.D))


def is_stable(sys: StateSpace, margin: float = 0.0) -> np.ndarray | bool:
    """Asymptotic stability: all poles with ``|z| < 1 - margin`` (discrete) or ``Re s < -margin``.

    Parameters
    ----------
    sys : StateSpace
        A system or a batch of systems (or anything :func:`as_statespace` accepts).
    margin : float, optional
        Required distance of the poles from the stability boundary. Default 0.

    Returns
    -------
    stable : bool or numpy.ndarray of bool
        A bool for a single system, an array of the batch shape for a batch.

    See Also
    --------
    StateSpace : the systems it checks (``poles()`` gives the eigenvalues).
    hinf_norm : whose ``gamma`` is ``inf`` for an unstable system.
    UnstableSystemError : what an estimation that needs a stable system raises.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> jh.is_stable(jh.StateSpace([[0.999]], [[1.0]], [[1.0]], [[0.0]]))
    True
    """
    sys = as_statespace(sys)
    if not is_concrete(sys.A):
        raise InputTypeError("is_stable needs concrete matrices; call it outside jit")
    p = sys.poles()
    if sys.n_states == 0:
        out = np.ones(sys.A.shape[:-2], bool)
    elif sys.dt is None:
        out = np.all(p.real < -margin, axis=-1)
    else:
        out = np.all(np.abs(p) < 1.0 - margin, axis=-1)
    return bool(out) if out.ndim == 0 else out


def common_dt(*systems: StateSpace) -> float | None:
    """The sample time shared by ``systems``; raises :class:`SampleTimeError` if they differ."""
    dts = {s.dt for s in systems}
    if len(dts) > 1:
        raise SampleTimeError(f"systems have different sample times {sorted(dts, key=str)}")
    return dts.pop()
