"""Summaries of Monte Carlo results: every field of a results pytree, as markdown or JSON.

:func:`summarize` reports each field (mean, standard deviation, quantiles, each with a bootstrap
interval from :mod:`._bootstrap`; bias and RMSE against a truth; counts of integer codes) as a
:class:`Summary`. Numpy (float64) on the host; it never touches JAX.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
import zlib
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import special

from .._deprecation import keyword_only_after
from .._errors import InputError, InputTypeError
from .._status import Status
from ._bootstrap import (
    ConfidenceInterval,
    Statistic,
    check_confidence,
    check_level,
    check_method,
    check_n_bootstrap,
    interval,
    jackknife_acceleration,
    moment_replicates,
    quantile_replicates,
    sorted_quantile,
)
from ._summaries import CountSummary, FieldSummary, Summary

_MAX_ELEMENTS = 16  # trailing elements up to which a leaf is summarized element by element


def _flatten(tree, prefix: str = "") -> Iterable[tuple[str, Any]]:
    """(name, leaf) pairs: dict keys joined by ``.``, sequence items by index."""

    def join(key) -> str:
        return f"{prefix}.{key}" if prefix else str(key)

    if isinstance(tree, Mapping):
        for key, value in tree.items():
            yield from _flatten(value, join(key))
    elif isinstance(tree, tuple) and hasattr(tree, "_fields"):  # NamedTuple
        for key, value in zip(tree._fields, tree):
            yield from _flatten(value, join(key))
    elif dataclasses.is_dataclass(tree) and not isinstance(tree, type):
        for f in dataclasses.fields(tree):
            yield from _flatten(getattr(tree, f.name), join(f.name))
    elif isinstance(tree, list | tuple):
        for i, value in enumerate(tree):
            yield from _flatten(value, join(i))
    else:
        yield (prefix or "value"), tree


def _flatten_mapping(tree, prefix: str = "") -> Iterable[tuple[str, Any]]:
    """Like :func:`_flatten` but only dicts nest (a list is one array-valued truth)."""
    for key, value in tree.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            yield from _flatten_mapping(value, name)
        else:
            yield name, value


def _element_name(name: str, index: tuple[int, ...]) -> str:
    return f"{name}[{','.join(map(str, index))}]"


def _field_rng(seed, name: str):
    # one stream per field name: adding or removing a field leaves the others' intervals alone
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng([int(seed), zlib.crc32(name.encode())])


def _nan_ci() -> ConfidenceInterval:
    return ConfidenceInterval(math.nan, math.nan)


def _summarize_field(name, values, truth, levels, confidence, n_bootstrap, method, rng):
    finite = np.isfinite(values)
    x = values[finite].astype(np.float64)
    n = x.size
    n_nonfinite = values.size - n
    nan = math.nan
    out = dict(name=name, n=n, n_nonfinite=n_nonfinite)
    if n < 2:
        warnings.warn(
            f"field {name!r}: {n} finite value(s) among {values.size} realizations; its "
            "std and intervals need at least 2 and are NaN",
            RuntimeWarning,
            stacklevel=3,
        )
        only = float(x[0]) if n == 1 else nan
        out.update(
            mean=only,
            mean_ci=_nan_ci(),
            mean_ci_bootstrap=_nan_ci(),
            std=nan,
            std_ci=_nan_ci(),
            sem=nan,
            quantiles={q: only for q in levels},
            quantile_cis={q: _nan_ci() for q in levels},
            min=only,
            max=only,
        )
        if truth is not None:
            out.update(truth=truth, bias=only - truth, bias_ci=_nan_ci(), rmse=abs(only - truth))
            out["relative_bias"] = (only - truth) / abs(truth) if truth != 0 else nan
        return FieldSummary(**out)

    xs = np.sort(x)
    mean = float(x.mean())
    std = float(x.std(ddof=1))
    sem = std / math.sqrt(n)
    t = float(special.stdtrit(n - 1, 0.5 + confidence / 2))
    mean_ci = ConfidenceInterval(mean - t * sem, mean + t * sem)
    rep_mean, rep_var = moment_replicates(x, n_bootstrap, rng)

    def ci(reps, estimate, stat):
        return interval(
            reps, estimate, confidence, method, lambda: jackknife_acceleration(x, xs, stat, rng)
        )

    quantiles, quantile_cis = {}, {}
    for q in levels:
        quantiles[q] = sorted_quantile(xs, q)
        reps = quantile_replicates(xs, q, n_bootstrap, rng)
        quantile_cis[q] = ci(reps, quantiles[q], Statistic("quantile", q))
    out.update(
        mean=mean,
        mean_ci=mean_ci,
        mean_ci_bootstrap=ci(rep_mean, mean, Statistic("mean")),
        std=std,
        std_ci=ci(np.sqrt(rep_var), std, Statistic("std")),
        sem=sem,
        quantiles=quantiles,
        quantile_cis=quantile_cis,
        min=float(xs[0]),
        max=float(xs[-1]),
    )
    if truth is not None:
        bias = mean - truth
        out.update(
            truth=truth,
            bias=bias,
            bias_ci=ConfidenceInterval(mean_ci[0] - truth, mean_ci[1] - truth),
            relative_bias=bias / abs(truth) if truth != 0 else nan,
            rmse=float(np.sqrt(np.mean((x - truth) ** 2))),
        )
    return FieldSummary(**out)


def _default_labels(name: str, values) -> dict[int, str]:
    """``false``/``true`` for a boolean field; the words of the status codes for a field
    named ``status`` whose every value is a code (other integers are no status of ours)."""
    values = np.asarray(values)
    if values.dtype.kind == "b":
        return {int(v): str(bool(v)).lower() for v in values}
    if name.rsplit(".", 1)[-1] != "status" or values.dtype.kind not in "iu":
        return {}
    if not all(0 <= int(v) < len(Status) for v in values):
        return {}
    return {int(v): str(Status.from_code(v)) for v in values}


def _converged_beside(counts: dict) -> dict:
    """Give each status the count of a boolean ``converged`` field beside it, if there is one.

    ``"status"`` pairs with ``"converged"``, ``"a.status[1]"`` with ``"a.converged[1]"``.
    """
    out = dict(counts)
    for elem, c in counts.items():
        prefix, dot, last = elem.rpartition(".")
        if not last.startswith("status") or c.outcome() is None:
            continue
        partner = counts.get(f"{prefix}{dot}converged{last[len('status') :]}")
        if partner is not None and set(partner.labels.values()) <= {"false", "true"}:
            if partner.n == c.n and partner.labels:
                out[elem] = dataclasses.replace(c, converged=partner.counts.get(1, 0))
    return out


def _select(leaves: dict, fields) -> dict:
    if fields is None:
        return leaves
    wanted = [fields] if isinstance(fields, str) else list(fields)
    chosen = {}
    for f in wanted:
        if not isinstance(f, str):
            raise InputTypeError(f"fields must be field names (str), got {f!r}")
        hit = {k: v for k, v in leaves.items() if k == f or k.startswith(f + ".")}
        if not hit:
            raise InputError(
                f"fields names {f!r}, which is not in results; fields are {list(leaves)}"
            )
        chosen.update(hit)
    return chosen


def _truth_per_element(truth, floats: dict, integers: set, all_names: set) -> dict:
    """Map element name -> truth value from a scalar or a (nested) dict of truths."""
    if truth is None:
        return {}
    if not isinstance(truth, Mapping):
        if len(floats) != 1:
            raise InputError(
                f"truth is a single value but results have {len(floats)} floating fields "
                f"{list(floats)}; pass a dict field -> value"
            )
        truth = {next(iter(floats)): truth}
    elements = {}
    for key, value in _flatten_mapping(truth):
        try:
            value = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputTypeError(f"truth[{key!r}] must be a real number, got {value!r}") from None
        if not np.all(np.isfinite(value)):
            raise InputError(f"truth[{key!r}] must be finite, got {value}")
        if key in floats:
            trailing = floats[key]
            try:
                value = np.broadcast_to(value, trailing)
            except ValueError:
                raise InputError(
                    f"truth[{key!r}] has shape {value.shape}, which does not broadcast to the "
                    f"field's trailing shape {trailing}"
                ) from None
            for index in np.ndindex(trailing):
                elem = _element_name(key, index) if trailing else key
                elements[elem] = float(value[index])
        elif key in integers:
            raise InputError(f"truth names {key!r}, an integer field (it gets counts, no bias)")
        elif key in all_names:
            continue  # a field left out by `fields`, or skipped (too large): nothing to compare
        else:
            if value.ndim:
                raise InputError(f"truth[{key!r}] for an element must be a scalar, got {value}")
            elements[key] = float(value)  # checked against the element names by the caller
    return elements


@keyword_only_after(
    2, ("quantiles", "confidence", "n_bootstrap", "seed", "fields", "method", "labels")
)
def summarize(
    results: Any,
    truth: float | dict | None = None,
    *,
    quantiles: Sequence[float] = (0.05, 0.5, 0.95),
    confidence: float = 0.95,
    n_bootstrap: int = 1000,
    seed: int | None = 0,
    fields: str | Sequence[str] | None = None,
    method: str = "percentile",
    labels: dict | None = None,
) -> Summary:
    """Statistics of every field of a Monte Carlo results pytree.

    Parameters
    ----------
    results : pytree of array_like or MonteCarloResult
        A pytree (dict, nested dict, list, tuple, dataclass) of arrays, or a
        :class:`MonteCarloResult`. Every leaf has the realizations on its leading axis.
        Floating leaves of shape ``(n,)`` become one field; leaves ``(n, *trailing)`` with at
        most 16 trailing elements become one field per element (``"u[0,1]"``); larger ones
        are skipped with a note. Integer and boolean leaves get counts per value. Nested dict
        keys are joined as ``"a.b"``.
    truth : float or dict, optional
        A value for the single floating field, or a dict (may be nested) of field -> value
        (a scalar, or an array broadcasting to the field's trailing shape; element names such as
        ``"u[1]"`` work too). Names of fields left out by ``fields`` or skipped are ignored;
        names not in ``results`` are an error.
    quantiles : sequence of float, optional
        Quantile levels in [0, 1]. Default ``(0.05, 0.5, 0.95)``.
    confidence : float, optional
        Confidence level of every interval, in (0, 1). Default 0.95.
    n_bootstrap : int, optional
        Bootstrap resamples per interval. Default 1000.
    seed : int or None, optional
        Each field's resampling is seeded from ``(seed, field name)``, so results are
        deterministic and a field's intervals do not change when other fields come or go.
        Default 0.
    fields : str or sequence of str, optional
        Only these fields (a name also selects the leaves nested below it).
    method : {"percentile", "bca"}, optional
        Bootstrap interval for the mean, std and quantiles (see :func:`bootstrap_ci`).
        Default ``"percentile"``.
    labels : dict, optional
        Names of integer values per field, ``{"status": {2: "max_iter", ...}}``, shown in
        place of the numbers (the studies of :mod:`jaxhinf.montecarlo` give theirs to
        :meth:`MonteCarloResult.summary`). Without labels, a field named ``status`` (or
        ``"a.status"``) whose values are all status codes is named by the status table
        (:meth:`jaxhinf.Status.from_code`), and a boolean field by ``false`` and ``true``; a
        status's count line is followed by an outcome line (how many converged, by the
        boolean ``converged`` field beside it where there is one, and how many stopped on a
        budget).

    Returns
    -------
    summary : Summary
        ``fields`` (name -> :class:`FieldSummary`), ``counts`` (name -> :class:`CountSummary`),
        notes on skipped leaves and the settings; ``str()`` is the markdown report.

    See Also
    --------
    run : the Monte Carlo run whose results it summarizes.
    MonteCarloResult : a run's result; its ``summary`` calls this with the study's labels.
    Summary, FieldSummary, CountSummary : what it returns, per field.
    bootstrap_ci : the bootstrap interval of one statistic.

    Notes
    -----
    NaN and Inf realizations are excluded from every statistic and counted in ``n_nonfinite``.
    A field with fewer than 2 finite values warns (``RuntimeWarning``); its std, standard error
    and intervals are NaN, its mean, extremes and quantiles are its one value (NaN if none).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> gamma = 2.0 + 0.1 * rng.standard_normal(1000)
    >>> gamma[:3] = np.nan  # failed realizations
    >>> results = {"gamma": gamma, "status": np.r_[np.ones(3, int), np.zeros(997, int)]}
    >>> s = summarize(results, truth={"gamma": 2.0}, n_bootstrap=200)
    >>> g = s.fields["gamma"]
    >>> g.n, g.n_nonfinite, round(g.mean, 3), round(g.std, 3), round(g.bias, 4)
    (997, 3, 1.995, 0.098, -0.0049)
    >>> s.counts["status"].counts
    {0: 997, 1: 3}
    >>> print(s.to_markdown().splitlines()[2])
    | field | n | non-finite | mean ± 95% CI | std [CI] | bias [CI] | RMSE | q0.05 [CI] | q0.5 [CI] | q0.95 [CI] |
    """
    confidence = check_confidence(confidence)
    n_bootstrap = check_n_bootstrap(n_bootstrap)
    method = check_method(method)
    if isinstance(quantiles, int | float | np.integer | np.floating):
        quantiles = (quantiles,)
    levels = tuple(check_level("quantiles", q) for q in quantiles)
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0
    ):
        raise InputTypeError(f"seed must be a non-negative integer or None, got {seed!r}")

    leaves = {}
    for name, leaf in _flatten(results):
        if name in leaves:
            raise InputError(f"results has two leaves named {name!r}")
        leaves[name] = leaf
    all_names = set(leaves)
    leaves = _select(leaves, fields)

    notes: list[str] = []
    floats: dict[str, tuple[int, ...]] = {}  # name -> trailing shape
    integers: set[str] = set()
    arrays = {}
    for name, leaf in leaves.items():
        arr = np.asarray(leaf)
        trailing = arr.shape[1:]
        if arr.ndim == 0:
            notes.append(f"skipped `{name}`: a scalar, no realization axis")
        elif arr.dtype.kind not in "biuf":
            notes.append(f"skipped `{name}`: dtype {arr.dtype} is not real numbers")
        elif math.prod(trailing) > _MAX_ELEMENTS:
            notes.append(
                f"skipped `{name}`: trailing shape {trailing} has {math.prod(trailing)} elements "
                f"per realization (> {_MAX_ELEMENTS})"
            )
        else:
            arrays[name] = arr
            if arr.dtype.kind == "f":
                floats[name] = trailing
            else:
                integers.add(name)

    truths = _truth_per_element(truth, floats, integers, all_names)
    element_names = {
        (_element_name(name, i) if floats[name] else name)
        for name in floats
        for i in np.ndindex(floats[name])
    }
    unknown = sorted(set(truths) - element_names)
    if unknown:
        raise InputError(
            f"truth names {unknown}, not fields of results; floating fields are "
            f"{sorted(element_names)}"
        )

    summaries: dict[str, FieldSummary] = {}
    counts: dict[str, CountSummary] = {}
    for name, arr in arrays.items():
        for index in np.ndindex(arr.shape[1:]):
            elem = _element_name(name, index) if arr.ndim > 1 else name
            column = arr[(slice(None), *index)]
            if name in integers:
                values, freq = np.unique(column, return_counts=True)
                names = (labels or {}).get(elem) or (labels or {}).get(name)
                if names is None:
                    names = _default_labels(name, values)
                counts[elem] = CountSummary(
                    elem, int(column.size), {int(v): int(c) for v, c in zip(values, freq)},
                    {int(k): str(v) for k, v in names.items()},
                )  # fmt: skip
            else:
                summaries[elem] = _summarize_field(
                    elem,
                    column,
                    truths.get(elem),
                    levels,
                    confidence,
                    n_bootstrap,
                    method,
                    _field_rng(seed, elem),
                )
    return Summary(
        fields=summaries,
        counts=_converged_beside(counts),
        notes=tuple(notes),
        confidence=confidence,
        n_bootstrap=n_bootstrap,
        method=method,
        quantile_levels=levels,
    )
