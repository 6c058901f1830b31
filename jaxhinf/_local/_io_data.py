"""Reading measured input/output records (:func:`read_io_data`; ``jaxhinf estimate --data``).

Three formats, chosen by the file's extension:

- ``.npz`` (numpy), one array per variable;
- ``.mat`` (MATLAB up to v7, read by :func:`scipy.io.loadmat`), one matrix per variable;
- ``.csv`` (UTF-8, a byte-order mark is skipped) with a header row naming the columns; every
  column is one signal. ``#`` lines before it are comments, and ``# dt: 0.001`` (or ``Ts``,
  ``fs``) gives the sample time, as in a campaign's records.

A variable holds one or more channels of a record, shaped ``(N,)``, ``(channels, N)``,
``(N, channels)`` (a 2-d array is read with time along its longer axis, so MATLAB's column
vectors ``(N, 1)`` work) or ``(n_experiments, channels, N)``. Several comma-separated names
stack their channels. The sample time comes from the ``dt`` argument, else from a scalar
variable ``dt`` or ``Ts`` (seconds) or ``fs`` (Hz) in the file.

The file is read by the reader of untrusted records (``jaxhinf/_records.py``): sizes checked
before anything is allocated, nothing unpickled, every refusal a :class:`RecordError`.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .._deprecation import keyword_only_after
from .._errors import RecordError, token
from .._records import FORMATS as FORMATS
from .._records import Limits, as_float64, read_record


class IOData(NamedTuple):
    """Measured input/output records (returned by :func:`read_io_data`).

    Attributes
    ----------
    u : numpy.ndarray
        The input channels, float, shape ``(n_experiments, q, N)``, in the order their names
        were given.
    y : numpy.ndarray
        The output channels, float, shape ``(n_experiments, p, N)``.
    dt : float or None
        Sample time in seconds, ``None`` when neither given nor found in the file.
    input, output : tuple of str
        The variable names that gave ``u`` and ``y``.
    path : str
        The file read.
    variables : tuple of str
        Every numeric variable in the file (for messages).

    See Also
    --------
    read_io_data : which returns it.
    hinf_from_records : the estimate from ``u`` and ``y`` (``dt=data.dt``).
    RecordsEstimate : what that estimate returns.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> import jaxhinf as jh
    >>> path = os.path.join(tempfile.mkdtemp(), "rec.npz")
    >>> np.savez(path, force=np.ones((2, 16)), pos=np.zeros(16), Ts=0.001)
    >>> d = jh.read_io_data(path, input="force", output="pos")
    >>> d.u.shape, d.y.shape, d.dt, d.input, d.variables
    ((1, 2, 16), (1, 1, 16), 0.001, ('force',), ('Ts', 'force', 'pos'))
    """

    u: np.ndarray
    y: np.ndarray
    dt: float | None
    input: tuple
    output: tuple
    path: str
    variables: tuple


#: The most bytes a data file may take and its arrays may declare (checked before reading them).
MAX_BYTES = 2**33

_SAMPLE_TIMES = ("dt", "Ts", "fs")


def _read(path):
    """``(numeric variables as float arrays, {name: description} of the others)``."""
    rec = read_record(path, Limits(max_bytes=MAX_BYTES, what="a data file"), fields=_SAMPLE_TIMES)
    out, other = {}, {}
    for name, value in rec.arrays.items():
        a = np.asarray(value)
        if a.dtype.kind in "biuf" and a.size > 0:
            out[name] = as_float64(rec.name, name, a)
        else:
            other[name] = "empty" if a.size == 0 else (
                f"complex ({a.dtype}): records are real" if a.dtype.kind == "c" else str(a.dtype)
            )  # fmt: skip
    if rec.format == ".csv":
        if not out:
            raise RecordError(f"{rec.name}: no data rows below the header row")
        for key, value in rec.fields.items():  # a campaign record's '# dt: 0.001' line
            if key in out or key in other:
                continue  # a column of that name is what the file says
            try:
                out[key] = np.array(float(value))
            except ValueError:
                raise RecordError(f"{rec.name}: header field {key!r} must be a number, got "
                                f"{token(value)}") from None  # fmt: skip
    return out, other


def _names(names, most=20):
    """Variable names of a file for a message: plain names bare, others as tokens, at most
    ``most`` of them."""
    shown = [n if re.fullmatch(r"[\w.+-]{1,40}", n, re.ASCII) else token(n, 24) for n in names]
    more = f", ... ({len(shown)} in all)" if len(shown) > most else ""
    return ", ".join(shown[:most]) + more


def _as_records(name, a, path):
    """One variable as ``(n_experiments, channels, N)``."""
    a = np.squeeze(a) if a.ndim > 3 else a
    if a.ndim == 1:
        return a[None, None, :]
    if a.ndim == 2:
        return (a.T if a.shape[0] > a.shape[1] else a)[None]  # time along the longer axis
    if a.ndim == 3:
        return a
    raise RecordError(
        f"{path}: variable {token(name)} has shape {a.shape}; expected (N,), (channels, N), (N, channels) "
        "or (n_experiments, channels, N)"
    )


def _select(variables, other, names, role, default, path):
    available = _names(sorted(variables)) or "(none)"
    if names is None:
        if default in other:
            raise RecordError(
                f"{path}: variable {token(default)} (the default {role}) is not an array of real "
                f"numbers ({other[default]}); the numeric variables are: {available}"
            )
        if default not in variables:
            raise RecordError(
                f"{path}: no {role} named; the default {token(default)} is not in the file; choose "
                f"with --{role} NAME[,NAME...] from the variables: {available}"
            )
        names = default
    names = tuple(n.strip() for n in names.split(",")) if isinstance(names, str) else tuple(names)
    missing = [n for n in names if n not in variables]
    if not names or "" in names:
        raise RecordError(f"--{role} must be comma-separated variable names, got {token(names)}")
    if missing and missing[0] in other:
        raise RecordError(
            f"{path}: variable {token(missing[0])} is not a numeric array ({other[missing[0]]}); "
            f"the numeric variables are: {available}"
        )
    if missing:
        raise RecordError(
            f"{path}: no variable {', '.join(map(token, missing[:5]))} for the {role}; the file has: "
            f"{available}"
        )
    parts = [_as_records(n, variables[n], path) for n in names]
    E, N = parts[0].shape[0], parts[0].shape[-1]
    for n, a in zip(names, parts):
        if a.shape[0] != E or a.shape[-1] != N:
            raise RecordError(
                f"{path}: {role} variables disagree: {token(names[0])} gives {E} experiment(s) "
                f"of {N} samples, {token(n)} gives {a.shape[0]} of {a.shape[-1]}"
            )
        bad = ~np.isfinite(a)
        if bad.any():
            e, c, t = (int(i[0]) for i in np.nonzero(bad))
            raise RecordError(
                f"{path}: variable {token(n)} contains {int(bad.sum())} NaN or Inf value(s) "
                f"(first at sample {t}" + (f", channel {c}" if a.shape[1] > 1 else "")
                + (f", experiment {e}" if E > 1 else "") + "); the data must be finite"
            )  # fmt: skip
    return np.concatenate(parts, axis=1), names


def _sample_time(variables, path):
    for name, scale in (("dt", False), ("Ts", False), ("fs", True)):
        if name in variables:
            v = np.unique(np.ravel(variables[name]))
            if v.size != 1 or not np.isfinite(v[0]) or v[0] <= 0:
                raise RecordError(
                    f"{path}: variable {name!r} must be one positive number "
                    f"({'sample rate in Hz' if scale else 'sample time in seconds'}), got "
                    f"{np.ravel(variables[name])[:4]}"
                )
            return 1.0 / float(v[0]) if scale else float(v[0])
    return None


@keyword_only_after(1, ("input", "output", "dt"))
def read_io_data(
    path: str | os.PathLike,
    *,
    input: str | Sequence[str] | None = None,
    output: str | Sequence[str] | None = None,
    dt: float | None = None,
) -> IOData:
    """Read input/output records from a ``.npz``, ``.mat`` or ``.csv`` file.

    Parameters
    ----------
    path : str or Path
        The data file; the format follows the extension: ``.npz`` (numpy), one array per
        variable; ``.mat`` (MATLAB up to v7), one matrix per variable; ``.csv`` (UTF-8) with a
        header row naming the columns, every column one signal, ``#`` comment lines before it
        (``# dt: 0.001``, or ``Ts``, ``fs``, gives the sample time, as in a campaign's records).
        Read as untrusted (:ref:`cli-record-files`): sizes checked before anything is
        allocated, nothing unpickled.
    input, output : str or sequence of str, optional
        Variable names of the input and output channels (a comma-separated string is split;
        several names stack their channels); ``"u"`` and ``"y"`` by default. A variable holds
        one or more channels of a record, shaped ``(N,)``, ``(channels, N)``, ``(N, channels)``
        (a 2-d array is read with time along its longer axis, so MATLAB's column vectors
        ``(N, 1)`` work) or ``(n_experiments, channels, N)``.
    dt : float, optional
        Sample time in seconds; overrides ``dt``/``Ts``/``fs`` variables in the file (``dt``
        or ``Ts`` in seconds, ``fs`` in Hz: scalar variables).

    Returns
    -------
    data : IOData
        The records ``u`` and ``y``, ``(n_experiments, channels, N)`` floats, the sample time
        ``dt`` in seconds (or ``None``) and the names of the variables read.

    Raises
    ------
    RecordError
        Every refusal: a missing or unreadable file, one that
        declares more than it holds, an unknown variable (the message lists the file's
        variables), shapes that are not records, input and output records of different length
        or number of experiments, non-finite samples, a bad sample time. The message names the
        file and the position and never quotes the file beyond a short token.

    See Also
    --------
    IOData : what it returns.
    hinf_from_records, RecordsEstimate : the estimate from the records read, with its checks.
    detect_periods : the periods of the records, before choosing what to fit.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> import jaxhinf as jh
    >>> path = os.path.join(tempfile.mkdtemp(), "rec.npz")
    >>> np.savez(path, u=np.ones(8), y=np.zeros((8, 1)), fs=100.0)
    >>> d = jh.read_io_data(path)
    >>> d.u.shape, d.y.shape, d.dt
    ((1, 1, 8), (1, 1, 8), 0.01)
    """
    variables, other = _read(path)
    u, names_u = _select(variables, other, input, "input", "u", path)
    y, names_y = _select(variables, other, output, "output", "y", path)
    if u.shape[0] != y.shape[0] or u.shape[-1] != y.shape[-1]:
        raise RecordError(
            f"{path}: the input {','.join(names_u)} has {u.shape[0]} experiment(s) of "
            f"{u.shape[-1]} samples but the output {','.join(names_y)} has {y.shape[0]} of "
            f"{y.shape[-1]}; input and output must be recorded together (same shape in time)"
        )
    if dt is None:
        dt = _sample_time(variables, path)
    elif not (np.isfinite(dt) and dt > 0):
        raise RecordError(f"dt must be a positive number of seconds, got {dt!r}")
    return IOData(u, y, dt, names_u, names_y, str(path), tuple(sorted(variables)))
