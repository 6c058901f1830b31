"""What IDDA returns: the history of its iterates as one pytree, and the result around it."""

from __future__ import annotations

import warnings

import jax
import numpy as np

from .._result import result
from .._status import Status
from ._closed_loop import ClosedLoopData

# the statuses idda returns, with their messages (members of the one jaxhinf.Status)
STATUS = {
    s: s.message
    for s in (Status.CONVERGED, Status.MAX_ITER, Status.UNSTABLE, Status.NO_DECREASE, Status.FILTER)
}
"""The statuses :func:`idda` can return, with what each means: ``{Status: message}``.

The keys are :class:`jaxhinf.Status` members; a result stores the integer code
(``IDDAResult.status``) and ``IDDAResult.status_name`` is the member.

See Also
--------
:class:`IDDAResult`
    its ``status`` and ``status_name``.
:class:`jaxhinf.Status`
    the one status table of jaxhinf.

Examples
--------
>>> from jaxhinf import tuning
>>> sorted(str(s) for s in tuning.STATUS)
['converged', 'filter', 'max_iter', 'no_decrease', 'unstable']
>>> tuning.STATUS["max_iter"]
'stopped after n_iter iterations'
"""


@result
class IDDAHistory:
    """One row per iterate ``rho_0 .. rho_n`` of :func:`idda` (a pytree of arrays).

    ``IDDAResult.history`` holds it; every field has the iterates on its leading axis, so the
    cost or the gradient error of a run plots directly against the iteration.

    Attributes
    ----------
    rho : numpy.ndarray, shape (n + 1, 2)
        The iterates.
    J_tilde : numpy.ndarray, shape (n + 1,)
        Measured augmented cost [R (29)] at every iterate.
    J : numpy.ndarray, shape (n + 1,)
        Measured cost [R (36)]/[R (37)] without the penalty.
    phi : numpy.ndarray, shape (n + 1,)
        Penalty ``phi`` of [R (29)].
    penalty : numpy.ndarray, shape (n + 1,)
        Penalty parameter ``p_j``.
    grad : numpy.ndarray, shape (n + 1, 2)
        Estimated gradient [R (26)] + [R (31)].
    grad_exact : numpy.ndarray, shape (n + 1, 2)
        Exact gradient (``jax.grad`` of the same simulated experiment, same noise); ``nan``
        where not computed.
    grad_angle_deg : numpy.ndarray, shape (n + 1,)
        Angle between the estimated and the exact gradient, degrees.
    grad_rel_error : numpy.ndarray, shape (n + 1,)
        ``||g_hat - g|| / ||g||``.
    max_du : numpy.ndarray, shape (n + 1,)
        ``max_k |Delta u(k)|`` measured.
    max_u : numpy.ndarray, shape (n + 1,)
        ``max_k |u(k)|`` measured.
    nn_error_y : numpy.ndarray, shape (n + 1, n_ilc + 1)
        ILC training-error norms of ``M_ry`` per iterate.
    bfgs_reset : numpy.ndarray of bool, shape (n + 1,)
        True where the BFGS matrix was reset (the active set changed; always at ``j = 0``).

    See Also
    --------
    IDDAResult : the result that holds it, as ``history``.
    idda : the run that fills it.
    IDDA : the ask/tell driver; ``IDDA.result().history`` is the run so far.

    Examples
    --------
    >>> import numpy as np
    >>> from jaxhinf import tuning
    >>> h = tuning.IDDAHistory.from_rows([{
    ...     "rho": np.array([0.012, 0.001]), "J_tilde": 1.0, "J": 1.0, "phi": 0.0,
    ...     "penalty": 0.0, "grad": np.array([3.0, 4.0]), "grad_exact": np.array([3.0, 4.0]),
    ...     "max_du": 0.1, "max_u": 1.0, "nn_error_y": np.ones(3), "bfgs_reset": True}])
    >>> h.rho.shape, h.grad_angle_deg.tolist(), h.grad_rel_error.tolist()
    ((1, 2), [0.0], [0.0])
    """

    _summary = ("rho", "J", "grad")

    rho: np.ndarray
    J_tilde: np.ndarray
    J: np.ndarray
    phi: np.ndarray
    penalty: np.ndarray
    grad: np.ndarray
    grad_exact: np.ndarray
    grad_angle_deg: np.ndarray
    grad_rel_error: np.ndarray
    max_du: np.ndarray
    max_u: np.ndarray
    nn_error_y: np.ndarray
    bfgs_reset: np.ndarray

    @classmethod
    def from_rows(cls, rows: list[dict]) -> IDDAHistory:
        """The history from one dict per iterate (the fields but the two gradient errors)."""
        if not rows:
            raise ValueError("an IDDA history needs at least one iterate")
        col = {k: np.asarray([row[k] for row in rows]) for k in rows[0]}
        g_hat, g_ex = col["grad"], col["grad_exact"]
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.linalg.norm(g_hat - g_ex, axis=1) / np.linalg.norm(g_ex, axis=1)
        angles = np.array([_angle(a, b) for a, b in zip(g_hat, g_ex, strict=True)])
        return cls(**col, grad_angle_deg=angles, grad_rel_error=rel)


def _angle(a, b) -> float:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0 or not np.isfinite(na * nb):
        return np.nan
    return float(np.degrees(np.arccos(np.clip(a @ b / (na * nb), -1, 1))))


# the flat history fields of the first IDDAResult: attribute -> IDDAHistory field
_OLD_FIELDS = {
    "history_rho": "rho", "history_J_tilde": "J_tilde", "history_J": "J",
    "history_phi": "phi", "history_penalty": "penalty", "history_grad": "grad",
    "history_grad_exact": "grad_exact", "grad_angle_deg": "grad_angle_deg",
    "grad_rel_error": "grad_rel_error", "history_max_du": "max_du",
    "history_max_u": "max_u", "nn_error_y": "nn_error_y", "bfgs_resets": "bfgs_reset",
}  # fmt: skip


@result(static=("status", "method", "cost", "notes"))
class IDDAResult:
    """Result of :func:`idda` and of :meth:`IDDA.result`.

    The tuned controller of the [R] steps S1–S5, why the run stopped and, in ``history``, every
    iterate. The first version's flat fields (``history_rho``, ``grad_angle_deg``, ...) still
    read, with a warning naming the :class:`IDDAHistory` field.

    Attributes
    ----------
    rho : numpy.ndarray, shape (2,)
        Final controller parameters ``rho_n``.
    n_iterations : int
        Number of updates (S4) done, ``n``.
    n_experiments : int
        Closed-loop experiments spent (one normal experiment per iterate, plus those of
        rejected steps).
    status : int
        A :class:`jaxhinf.Status` code; :attr:`status_name` is the member, ``"converged"``,
        ``"max_iter"``, ``"unstable"``, ``"no_decrease"`` or ``"filter"`` (messages in
        :data:`STATUS`).
    history : IDDAHistory
        One row per iterate ``rho_0 .. rho_n``.
    data : ClosedLoopData
        The last accepted normal experiment.
    method : {"sd", "bfgs"}
        The update rule of S4.
    cost : {"J1", "J2", "custom"}
        The cost minimized.
    notes : tuple of str
        Why the run stopped, in words.

    See Also
    --------
    idda : the tuning run that returns it.
    IDDA : the ask/tell driver; :meth:`IDDA.result` returns it too.
    IDDAHistory : the per-iterate record in ``history``.
    STATUS : the statuses ``status`` can take, with their messages.

    Examples
    --------
    >>> import jax
    >>> from jaxhinf import plants, tuning
    >>> plant = plants.trms_vertical()
    >>> res = tuning.idda(plant, [0.012, 0.001], tuning.paper_reference(),
    ...                   steps=tuning.StepOptions(max_iter=1), key=jax.random.PRNGKey(0),
    ...                   nn_key=jax.random.PRNGKey(1), exact=False)
    >>> res.rho.shape, res.n_iterations, res.cost, res.method, res.status_name in tuning.STATUS
    ((2,), 1, 'J1', 'sd', True)
    >>> res.history.rho.shape
    (2, 2)
    """

    _summary = ("rho", "status", "n_iterations", "n_experiments", "method", "cost")

    rho: np.ndarray
    n_iterations: int
    n_experiments: int
    status: int
    history: IDDAHistory
    data: ClosedLoopData
    method: str
    cost: str
    notes: tuple[str, ...] = ()

    @property
    def status_name(self) -> Status:
        """The :class:`jaxhinf.Status` member of ``status``."""
        return Status.from_code(self.status)

    def __getattr__(self, name: str) -> jax.Array:
        field = _OLD_FIELDS.get(name)
        if field is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        warnings.warn(
            f"IDDAResult.{name} is deprecated; read IDDAResult.history.{field}",
            FutureWarning,
            stacklevel=2,
        )
        return getattr(self.history, field)
