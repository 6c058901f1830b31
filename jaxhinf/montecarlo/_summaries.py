"""What a Monte Carlo summary holds: :class:`FieldSummary`, :class:`CountSummary`, :class:`Summary`."""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import field
from pathlib import Path

from .._result import result
from .._status import Status, format_counts, outcome
from ._bootstrap import ConfidenceInterval
from ._report import jsonable, summary_markdown


# plain numbers, every field static: a summary is read, not transformed
@result(static=("name", "n", "n_nonfinite", "mean", "mean_ci", "mean_ci_bootstrap", "std",
                "std_ci", "sem", "quantiles", "quantile_cis", "min", "max", "truth", "bias",
                "bias_ci", "relative_bias", "rmse"))  # fmt: skip
class FieldSummary:
    """Statistics of one floating field over its finite realizations.

    ``Summary.fields[name]``: the moments, quantiles and extremes, each with a confidence
    interval, and bias and RMSE against a truth.

    Attributes
    ----------
    name : str
        Field name (``"a.b"`` for nested dicts, ``"u[1]"`` for an element).
    n, n_nonfinite : int
        Number of finite realizations; ``n_nonfinite`` NaN/Inf ones were excluded.
    mean : float
        The mean.
    mean_ci, mean_ci_bootstrap : ConfidenceInterval
        The mean's t-interval (from the standard error) and its bootstrap interval.
    std : float
        The sample standard deviation (``ddof=1``).
    std_ci : ConfidenceInterval
        Its bootstrap interval.
    sem : float
        The standard error of the mean, ``std / sqrt(n)``.
    quantiles : dict of float to float
        Level -> value.
    quantile_cis : dict of float to ConfidenceInterval
        Level -> bootstrap interval.
    min, max : float
        Extremes of the finite values.
    truth, bias, relative_bias, rmse : float or None
        With a truth, ``bias = mean - truth``, ``relative_bias = bias / |truth|`` (NaN for a
        zero truth) and ``rmse = sqrt(mean((x - truth)^2))``; otherwise None.
    bias_ci : ConfidenceInterval or None
        With a truth, the interval of ``bias``: the t-interval of the mean shifted by the
        truth; otherwise None.

    See Also
    --------
    Summary : holds one per floating field, in ``fields``.
    CountSummary : the counterpart for integer fields.
    bootstrap_ci : the bootstrap intervals, for one statistic.
    ConfidenceInterval : the type of every interval here.

    Examples
    --------
    >>> import numpy as np
    >>> from jaxhinf import montecarlo
    >>> rng = np.random.default_rng(0)
    >>> results = {"gamma": 2.0 + 0.1 * rng.standard_normal(500),
    ...            "status": np.r_[np.ones(5, int), np.zeros(495, int)]}
    >>> s = montecarlo.summarize(results, truth={"gamma": 2.0}, n_bootstrap=100)
    >>> g = s.fields["gamma"]  # float fields: moments, intervals, bias and RMSE against truth
    >>> g.n, round(g.mean, 4), round(g.std, 4), bool(g.mean_ci.low < 2.0 < g.mean_ci.high)
    (500, 1.9973, 0.1015, True)
    >>> round(g.mean_ci.low, 3), round(g.mean_ci.high, 3)  # t-interval of the mean
    (1.988, 2.006)
    """

    name: str
    n: int
    n_nonfinite: int
    mean: float
    mean_ci: ConfidenceInterval
    mean_ci_bootstrap: ConfidenceInterval
    std: float
    std_ci: ConfidenceInterval
    sem: float
    quantiles: dict[float, float]
    quantile_cis: dict[float, ConfidenceInterval]
    min: float
    max: float
    truth: float | None = None
    bias: float | None = None
    bias_ci: ConfidenceInterval | None = None
    relative_bias: float | None = None
    rmse: float | None = None

    def to_dict(self) -> dict:
        """Plain JSON types (NaN as None); quantiles keyed by ``str(level)``."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["quantiles"] = {
            str(q): {"value": v, "ci": self.quantile_cis[q]} for q, v in self.quantiles.items()
        }
        del out["quantile_cis"]
        return jsonable(out)


@result(static=("name", "n", "counts", "labels", "converged"))
class CountSummary:
    """Counts of the values of an integer (or boolean) field, e.g. status codes.

    ``labels`` names the values where the study says what they are; a field named ``status``
    names its codes by the one status table (:class:`jaxhinf.Status`) unless told otherwise,
    a boolean field ``false`` and ``true``. The markdown of a status says how many realizations
    converged and how many stopped on a budget; ``converged`` is the count of a boolean
    ``converged`` field beside the status (a result's own convergence test), which it then
    reports in place of the count of the ``converged`` status.

    See Also
    --------
    Summary : holds one per integer field, in ``counts``.
    FieldSummary : the counterpart for floating fields.
    jaxhinf.Status : the status table that names the codes of a ``status`` field.

    Examples
    --------
    >>> import numpy as np
    >>> from jaxhinf import montecarlo
    >>> rng = np.random.default_rng(0)
    >>> results = {"gamma": 2.0 + 0.1 * rng.standard_normal(500),
    ...            "status": np.r_[np.ones(5, int), np.zeros(495, int)]}
    >>> s = montecarlo.summarize(results, truth={"gamma": 2.0}, n_bootstrap=100)
    >>> c = s.counts["status"]  # integer fields are counted
    >>> c.name, c.n, c.counts
    ('status', 500, {0: 495, 1: 5})
    >>> s = montecarlo.summarize({"status": np.r_[np.ones(5, int), np.full(15, 2)]})
    >>> print(s.counts["status"].to_markdown())
    - `status` (n=20) counts: converged: 5, max_iter: 15
    - `status` outcome: converged: 5 of 20; stopped by max_iter: 15
    """

    name: str
    n: int
    counts: dict[int, int]
    labels: dict[int, str] = field(default_factory=dict)
    converged: int | None = None

    def to_dict(self) -> dict:
        out = {"name": self.name, "n": self.n, "counts": self.counts, "labels": self.labels}
        if self.converged is not None:
            out["converged"] = self.converged
        return jsonable(out)

    def words(self) -> dict[str, int]:
        """The counts keyed by each value's label (its number where it has none)."""
        return {self.labels.get(k, str(k)): v for k, v in self.counts.items()}

    def outcome(self) -> str | None:
        """For a status field: ``"converged: 190 of 200; stopped by max_iter: 10"``, else None."""
        if not self.labels or not set(self.labels.values()) <= set(Status):
            return None
        return outcome(self.words(), self.converged)

    def to_markdown(self) -> str:
        """``- `status` (n=200) counts: max_iter: 200``, and the outcome line of a status."""
        line = f"- `{self.name}` (n={self.n}) counts: {format_counts(self.words())}"
        result = self.outcome()
        return line if result is None else f"{line}\n- `{self.name}` outcome: {result}"


@result(static=("fields", "counts", "notes", "confidence", "n_bootstrap", "method",
                "quantile_levels"))  # fmt: skip
class Summary:
    """What :func:`summarize` returns; ``str()`` gives the markdown report.

    One :class:`FieldSummary` per floating field and one :class:`CountSummary` per integer
    field; :meth:`to_json` and :meth:`to_markdown` write them out.

    Attributes
    ----------
    fields : dict of str to FieldSummary
        Name -> :class:`FieldSummary` (floating fields).
    counts : dict of str to CountSummary
        Name -> :class:`CountSummary` (integer and boolean fields).
    notes : tuple of str
        Leaves that were skipped, and why.
    confidence : float
        The confidence level of the intervals (a setting used).
    n_bootstrap : int
        Bootstrap resamples (a setting used).
    method : {"percentile", "bca"}
        The bootstrap interval method (a setting used).
    quantile_levels : tuple of float
        The quantile levels (a setting used).

    See Also
    --------
    summarize : the function that returns it.
    FieldSummary, CountSummary : its entries.
    MonteCarloResult : a run's result; its ``summary`` returns one.
    bootstrap_ci : the interval of one statistic of one sample.

    Examples
    --------
    >>> import numpy as np
    >>> from jaxhinf import montecarlo
    >>> rng = np.random.default_rng(0)
    >>> results = {"gamma": 2.0 + 0.1 * rng.standard_normal(500),
    ...            "status": np.r_[np.ones(5, int), np.zeros(495, int)]}
    >>> s = montecarlo.summarize(results, truth={"gamma": 2.0}, n_bootstrap=100)
    >>> sorted(s.fields), sorted(s.counts), s.confidence
    (['gamma'], ['status'], 0.95)
    >>> print(s.to_markdown().splitlines()[0].replace("; ", ";\\n"))
    Monte Carlo summary: 95% intervals (t for the mean;
    percentile bootstrap, 100 resamples, otherwise)
    """

    fields: dict[str, FieldSummary]
    counts: dict[str, CountSummary] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    confidence: float = 0.95
    n_bootstrap: int = 1000
    method: str = "percentile"
    quantile_levels: tuple[float, ...] = (0.05, 0.5, 0.95)

    def to_dict(self) -> dict:
        """Plain JSON-serializable types (NaN as None)."""
        return {
            "confidence": self.confidence,
            "n_bootstrap": self.n_bootstrap,
            "method": self.method,
            "quantile_levels": list(self.quantile_levels),
            "fields": {k: v.to_dict() for k, v in self.fields.items()},
            "counts": {k: v.to_dict() for k, v in self.counts.items()},
            "notes": list(self.notes),
        }

    def to_json(self, path: str | os.PathLike | None = None, indent: int | None = 2) -> str:
        """The summary as strict JSON (NaN written as null); also written to ``path`` if given."""
        text = json.dumps(self.to_dict(), indent=indent, allow_nan=False)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text

    def to_markdown(self) -> str:
        """One table of the floating fields, then a line per integer field and per note."""
        return summary_markdown(self)

    def __str__(self) -> str:
        return self.to_markdown()
