"""The one status enumeration of every estimator, with its messages.

A status is a :class:`Status` member; it is a ``str`` (``Status.CONVERGED == "converged"``), so
results print and compare as plain words. Inside compiled loops (the power iterations) a status
travels as its integer :attr:`Status.code`, its position in the one table of codes,
:data:`jaxhinf.kernels.STATUS_WORDS` (the kernels' statuses use the same codes);
:meth:`Status.from_code` turns it back.
"""

from __future__ import annotations

import enum

import numpy as np
from jax.typing import ArrayLike

from .kernels import STATUS_WORDS as _kernel_status_words


class Status(enum.StrEnum):
    """Why an estimator stopped, or what a per-bin result is.

    The power iterations: ``RUNNING``, ``CONVERGED``, ``MAX_ITER``, ``MAX_EXPERIMENTS``,
    ``MAX_SAMPLES``, ``NONFINITE`` (codes 0-5, stored in saved campaigns and Monte Carlo results,
    so their order is fixed). The finite-frequency norms and the global estimate [TO (5)]:
    ``SAMPLED``, ``POLE``, ``CERTIFIED``, ``CERTIFIED_WIDE``, ``INFEASIBLE``, ``FAILED``,
    ``PRUNED``, ``RANK_DEFICIENT``. IDDA: ``UNSTABLE``, ``NO_DECREASE``, ``FILTER`` (and
    ``CONVERGED``, ``MAX_ITER``). Fits: ``OK``, ``PARTIAL``. ``MESSAGES`` (and :attr:`message`)
    says what each means.

    See Also
    --------
    STATUS_MESSAGES : the messages of the power iterations' codes.
    PowerIterationResult : whose ``status`` holds a code.
    jaxhinf.LocalHinfResult : whose per-model ``status`` holds codes of this table.
    jaxhinf.kernels.STATUS_WORDS : the one table of codes, in code order.

    Examples
    --------
    >>> import numpy as np
    >>> from jaxhinf import Status
    >>> Status.MAX_ITER == "max_iter", Status.from_code(2) is Status.MAX_ITER, Status.MAX_ITER.code
    (True, True, 2)
    >>> Status.names(np.array([1, 5]))
    array(['converged', 'nonfinite'], dtype='<U15')
    """

    RUNNING = "running"
    CONVERGED = "converged"
    MAX_ITER = "max_iter"
    MAX_EXPERIMENTS = "max_experiments"
    MAX_SAMPLES = "max_samples"
    NONFINITE = "nonfinite"
    SAMPLED = "sampled"
    POLE = "pole"
    CERTIFIED = "certified"
    CERTIFIED_WIDE = "certified-wide"
    INFEASIBLE = "infeasible"
    FAILED = "failed"
    PRUNED = "pruned"
    RANK_DEFICIENT = "rank-deficient"
    UNSTABLE = "unstable"
    NO_DECREASE = "no_decrease"
    FILTER = "filter"
    OK = "ok"
    PARTIAL = "partial"

    @property
    def code(self) -> int:
        """The integer that stands for this status inside compiled code."""
        return _ORDER.index(self)

    @classmethod
    def from_code(cls, code: int | np.integer) -> Status:
        """The status of an integer code (a Python or NumPy integer)."""
        return _ORDER[int(code)]

    @classmethod
    def names(cls, codes: ArrayLike) -> np.ndarray:
        """An array of integer codes as an array of status words."""
        table = np.array([str(s) for s in _ORDER])
        return table[np.asarray(codes, int)]

    @property
    def message(self) -> str:
        """What this status means, in one sentence."""
        return MESSAGES[self]


# the codes are the positions in the kernels' table: one meaning per integer everywhere
_ORDER = tuple(Status(word) for word in _kernel_status_words)
if len(_ORDER) != len(Status):  # a member missing from the table: a bug, not a user error
    raise RuntimeError(f"jaxhinf.kernels.STATUS_WORDS lacks {sorted(set(Status) - set(_ORDER))}")

BUDGETS = (Status.MAX_ITER, Status.MAX_EXPERIMENTS, Status.MAX_SAMPLES)
"""The statuses of an iteration that stopped on a budget rather than on its stopping test."""


def status_word(value) -> str:
    """The word of one status: a :class:`Status`, an integer code or a string.

    A string is kept as it is, up to a colon (``"failed: ..."`` is ``"failed"``); an integer
    that is no code stays a number.

    Examples
    --------
    >>> from jaxhinf._status import status_word
    >>> status_word(2), status_word("failed: modal/clarabel: infeasible"), status_word(99)
    ('max_iter', 'failed', '99')
    """
    if isinstance(value, str | np.str_):
        return str(value).split(":", 1)[0]
    if isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_):
        return str(_ORDER[value]) if 0 <= value < len(_ORDER) else str(int(value))
    return str(value)


def status_counts(values) -> dict[str, int]:
    """How often each status occurs in ``values`` (codes, words or members), by word.

    Words of the table come first, in its order; other values follow in sorted order.

    Examples
    --------
    >>> import numpy as np
    >>> from jaxhinf._status import status_counts
    >>> status_counts(np.array([2, 1, 2, 2]))
    {'converged': 1, 'max_iter': 3}
    """
    arr = np.asarray(values)
    if arr.dtype.kind in "iu":
        words = [status_word(int(v)) for v in arr.ravel()]
    else:
        words = [status_word(v) for v in arr.ravel().tolist()]
    counts: dict[str, int] = {}
    for w in words:
        counts[w] = counts.get(w, 0) + 1
    rank = {str(s): i for i, s in enumerate(_ORDER)}
    return dict(sorted(counts.items(), key=lambda kv: (rank.get(kv[0], len(rank)), kv[0])))


def format_counts(counts) -> str:
    """``"converged: 1, max_iter: 3"``: the one way counts of statuses are printed."""
    return ", ".join(f"{word}: {n}" for word, n in counts.items())


def outcome(counts, converged: int | None = None) -> str | None:
    """How many converged and how many stopped on a budget (or otherwise), in one line.

    ``None`` when ``counts`` (word -> number, as :func:`status_counts` gives) holds no outcome
    of an iteration (neither ``converged`` nor a budget). ``converged``: the number that
    converged by a test of their own (a result's ``converged`` field) in place of the count of
    the ``converged`` status.

    Examples
    --------
    >>> from jaxhinf._status import outcome
    >>> outcome({"max_iter": 200})
    'converged: 0 of 200; stopped by max_iter: 200'
    >>> outcome({"converged": 190, "max_iter": 7, "nonfinite": 3})
    'converged: 190 of 200; stopped by max_iter: 7; nonfinite: 3'
    >>> outcome({"max_iter": 200}, converged=180)
    'converged: 180 of 200; stopped by max_iter: 200'
    """
    counts = {str(k): int(v) for k, v in counts.items()}
    budgets = {str(b) for b in BUDGETS}
    if Status.CONVERGED not in counts and not budgets & set(counts):
        return None
    total = sum(counts.values())
    if converged is None:
        converged = counts.get(Status.CONVERGED, 0)
    parts = [f"converged: {int(converged)} of {total}"]
    for word, n in counts.items():
        if word != Status.CONVERGED:
            parts.append(f"stopped by {word}: {n}" if word in budgets else f"{word}: {n}")
    return "; ".join(parts)


MESSAGES = {
    Status.RUNNING: "running",
    Status.CONVERGED: "converged: the estimator's stopping test passed (power iterations: the "
    "relative change of the estimate fell below rtol; IDDA: the gradient estimate fell below "
    "the tolerance (S5); level sets: the bracket closed to rtol)",
    Status.MAX_ITER: "stopped after n_iter iterations",
    Status.MAX_EXPERIMENTS: "stopped at max_experiments",
    Status.MAX_SAMPLES: "stopped at max_samples",
    Status.NONFINITE: "an experiment or a model gave NaN or Inf; the estimate is the last finite "
    "one",
    Status.SAMPLED: "the peak of a frequency grid with golden-section refinement (no bound)",
    Status.POLE: "a pole of the model lies on the frequency segment: the norm is infinite",
    Status.CERTIFIED: "the KYP LMI certifies an upper bound within the requested relative width",
    Status.CERTIFIED_WIDE: "the KYP LMI certifies an upper bound, but wider than requested (the "
    "solver's accuracy)",
    Status.INFEASIBLE: "the KYP LMI is infeasible at every level tried",
    Status.FAILED: "the SDP solvers failed on every realization (the reasons follow the colon)",
    Status.PRUNED: "this bin's sampled peak is below the best certified lower bound: no LMI needed",
    Status.RANK_DEFICIENT: "the local model is rank-deficient (its input does not excite the "
    "window) and is left out of the estimate",
    Status.UNSTABLE: "an iterate destabilized the loop and halving the step did not help; the "
    "last stabilizing iterate is returned",
    Status.NO_DECREASE: "with safeguard='cost', halving the step did not lower the measured "
    "augmented cost; the last accepted iterate is returned",
    Status.FILTER: "an iterate left |rho2 / rho1| < 1, where the perturbed-reference filter (5) "
    "is unstable, and halving the step did not help",
    Status.OK: "the fit took every step",
    Status.PARTIAL: "the fit returned a model, but a step was rejected or skipped, or the result "
    "is doubtful (the notes say which)",
}
