"""The one table of status codes: the integer a compiled program stores for each outcome.

Every kernel that reports a status and every jaxhinf result uses these codes, and
:class:`jaxhinf.Status` is built on this table (its ``code`` is the position here), so that an
integer means the same outcome everywhere. The first six are stored in saved campaigns and
Monte Carlo results: their order is fixed; new outcomes go at the end.
"""

from __future__ import annotations

STATUS_WORDS = (
    "running",
    "converged",
    "max_iter",
    "max_experiments",
    "max_samples",
    "nonfinite",
    "sampled",
    "pole",
    "certified",
    "certified-wide",
    "infeasible",
    "failed",
    "pruned",
    "rank-deficient",
    "unstable",
    "no_decrease",
    "filter",
    "ok",
    "partial",
)
"""Every status word, at the position of its integer code.

See Also
--------
:func:`status_code`
    the code of a word.
:class:`jaxhinf.Status`
    the enum built on this table, with a message per status.

Examples
--------
>>> from jaxhinf import kernels
>>> kernels.STATUS_WORDS[kernels.STATUS_CONVERGED], kernels.STATUS_WORDS.index("pole")
('converged', 7)
"""


def status_code(word: str) -> int:
    """The integer code of a status word of :data:`STATUS_WORDS`.

    Returns
    -------
    code : int
        The word's position in :data:`STATUS_WORDS`.

    See Also
    --------
    jaxhinf.Status : the enum of the same codes (``Status.from_code``).
    segment_peak : a kernel that reports one of these codes.

    Examples
    --------
    >>> from jaxhinf import kernels
    >>> kernels.status_code("max_iter")
    2
    """
    return STATUS_WORDS.index(word)
