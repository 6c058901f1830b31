"""Reading measured input/output records for the command line (``jaxhinf estimate``).

Three formats, chosen by the file's extension:

- ``.npz`` (numpy), one array per variable;
- ``.mat`` (MATLAB up to v7, read by :func:`scipy.io.loadmat`), one matrix per variable;
- ``.csv`` with a header row naming the columns; every column is one signal.

A variable holds one or more channels of a record, shaped ``(N,)``, ``(channels, N)``,
``(N, channels)`` (a 2-d array is read with time along its longer axis, so MATLAB's column
vectors ``(N, 1)`` work) or ``(n_experiments, channels, N)``. Several comma-separated names
stack their channels. The sample time comes from the ``dt`` argument, else from a scalar
variable ``dt`` or ``Ts`` (seconds) or ``fs`` (Hz) in the file.
"""

from __future__ import annotations

import csv
import warnings
import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ._errors import InputError, ShapeError

FORMATS = (".npz", ".mat", ".csv")


class DataError(InputError):
    """A data file cannot be read, or lacks what was asked of it."""


class IOData(NamedTuple):
    """Measured records (returned by :func:`load_io_data`).

    Attributes
    ----------
    u : (n_experiments, q, N) float array
        The input channels, in the order their names were given.
    y : (n_experiments, p, N) float array
        The output channels.
    dt : float or None
        Sample time in seconds, ``None`` when neither given nor found in the file.
    input, output : tuple of str
        The variable names that gave ``u`` and ``y``.
    path : str
        The file read.
    variables : tuple of str
        Every numeric variable in the file (for messages).
    """

    u: np.ndarray
    y: np.ndarray
    dt: float | None
    input: tuple
    output: tuple
    path: str
    variables: tuple


def _read_npz(path):
    with np.load(path, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def _read_mat(path):
    import scipy.io

    d = scipy.io.loadmat(path)
    return {k: v for k, v in d.items() if not k.startswith("__")}


def _read_csv(path):
    with open(path, newline="") as f:
        header = next(csv.reader(f), None)
    if not header:
        raise DataError(f"{path}: the file is empty; expected a header row of column names")
    names = [h.strip() for h in header]
    if any(not n for n in names) or len(set(names)) != len(names):
        raise DataError(f"{path}: the header row must name every column once, got {header!r}")
    try:
        float(names[0])
    except ValueError:
        pass
    else:  # a number where a name should be: the header row is missing
        raise DataError(f"{path}: the first row must name the columns, got {header!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "input contained no data": said below
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=float)
    if data.size == 0:
        raise DataError(f"{path}: no data rows below the header row")
    if data.shape[1] != len(names):
        raise DataError(f"{path}: {len(names)} column names but {data.shape[1]} data columns")
    return {n: data[:, i] for i, n in enumerate(names)}


_READERS = {".npz": _read_npz, ".mat": _read_mat, ".csv": _read_csv}


def read_variables(path) -> dict:
    """Every numeric variable of a data file, by name.

    Parameters
    ----------
    path : str or Path
        A ``.npz``, ``.mat`` or ``.csv`` file.

    Returns
    -------
    dict of str to float array
        Non-numeric variables (strings, structs, cells) are left out (see :func:`_read`).

    Raises
    ------
    DataError
        For a missing file, an unsupported extension or a file the reader cannot parse.
    """
    return _read(path)[0]


def _read(path):
    """``(numeric variables as float arrays, {name: dtype} of the others)``."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in _READERS:
        raise DataError(
            f"{path}: unsupported file type {ext or '(no extension)'!r}; expected one of "
            f"{', '.join(FORMATS)}"
        )
    if not p.is_file():
        raise DataError(f"{path}: no such file")
    from scipy.io.matlab import MatReadError

    try:
        raw = _READERS[ext](p)
    except DataError:
        raise
    except NotImplementedError as err:  # scipy's answer to MATLAB v7.3 (HDF5) files
        raise DataError(
            f"{path}: cannot read it as a {ext} file ({err}); save it from MATLAB with "
            "save(..., '-v7')"
        ) from err
    except (OSError, ValueError, EOFError, MatReadError, zipfile.BadZipFile) as err:
        # the parsers' own messages ("could not convert string 'x' to float64 at row 3") say
        # what is wrong; prefix what we were doing
        raise DataError(f"{path}: cannot read it as a {ext} file ({err})") from err
    out, other = {}, {}
    for name, value in raw.items():
        a = np.asarray(value)
        if a.dtype.kind in "biuf" and a.size > 0:
            out[name] = a.astype(float)
        else:
            other[name] = "empty" if a.size == 0 else str(a.dtype)
    return out, other


def _as_records(name, a):
    """One variable as ``(n_experiments, channels, N)``."""
    a = np.squeeze(a) if a.ndim > 3 else a
    if a.ndim == 1:
        return a[None, None, :]
    if a.ndim == 2:
        return (a.T if a.shape[0] > a.shape[1] else a)[None]  # time along the longer axis
    if a.ndim == 3:
        return a
    raise ShapeError(
        f"variable {name!r} has shape {a.shape}; expected (N,), (channels, N), (N, channels) "
        "or (n_experiments, channels, N)"
    )


def _select(variables, other, names, role, default, path):
    available = ", ".join(sorted(variables)) or "(none)"
    if names is None:
        if default not in variables:
            raise DataError(
                f"{path}: no {role} named; the default {default!r} is not in the file; choose "
                f"with --{role} NAME[,NAME...] from the variables: {available}"
            )
        names = default
    names = tuple(n.strip() for n in names.split(",")) if isinstance(names, str) else tuple(names)
    missing = [n for n in names if n not in variables]
    if not names or "" in names:
        raise DataError(f"--{role} must be comma-separated variable names, got {names!r}")
    if missing and missing[0] in other:
        raise DataError(
            f"{path}: variable {missing[0]!r} is not a numeric array ({other[missing[0]]}); "
            f"the numeric variables are: {available}"
        )
    if missing:
        raise DataError(
            f"{path}: no variable {', '.join(map(repr, missing))} for the {role}; the file has: "
            f"{available}"
        )
    parts = [_as_records(n, variables[n]) for n in names]
    E, N = parts[0].shape[0], parts[0].shape[-1]
    for n, a in zip(names, parts):
        if a.shape[0] != E or a.shape[-1] != N:
            raise ShapeError(
                f"{role} variables disagree: {names[0]!r} gives {E} experiment(s) of {N} samples, "
                f"{n!r} gives {a.shape[0]} of {a.shape[-1]}"
            )
        bad = ~np.isfinite(a)
        if bad.any():
            e, c, t = (int(i[0]) for i in np.nonzero(bad))
            raise DataError(
                f"{path}: variable {n!r} contains {int(bad.sum())} NaN or Inf value(s) "
                f"(first at sample {t}" + (f", channel {c}" if a.shape[1] > 1 else "")
                + (f", experiment {e}" if E > 1 else "") + "); the data must be finite"
            )  # fmt: skip
    return np.concatenate(parts, axis=1), names


def _sample_time(variables, path):
    for name, scale in (("dt", False), ("Ts", False), ("fs", True)):
        if name in variables:
            v = np.unique(np.ravel(variables[name]))
            if v.size != 1 or not np.isfinite(v[0]) or v[0] <= 0:
                raise DataError(
                    f"{path}: variable {name!r} must be one positive number "
                    f"({'sample rate in Hz' if scale else 'sample time in seconds'}), got "
                    f"{np.ravel(variables[name])[:4]}"
                )
            return 1.0 / float(v[0]) if scale else float(v[0])
    return None


def load_io_data(path, input=None, output=None, dt=None) -> IOData:
    """Read input/output records from a ``.npz``, ``.mat`` or ``.csv`` file.

    Parameters
    ----------
    path : str or Path
        The data file (the format follows the extension; see the module docstring).
    input, output : str or sequence of str, optional
        Variable names of the input and output channels (a comma-separated string is split);
        ``"u"`` and ``"y"`` by default.
    dt : float, optional
        Sample time in seconds; overrides ``dt``/``Ts``/``fs`` variables in the file.

    Returns
    -------
    IOData

    Raises
    ------
    DataError
        Missing or unreadable file, unknown variable (the message lists the file's variables),
        non-finite samples, a bad sample time.
    ShapeError
        Shapes that are not records, or input and output records of different length or
        number of experiments.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> from jaxhinf._data_io import load_io_data
    >>> path = os.path.join(tempfile.mkdtemp(), "rec.npz")
    >>> np.savez(path, u=np.ones(8), y=np.zeros((8, 1)), fs=100.0)
    >>> d = load_io_data(path)
    >>> d.u.shape, d.y.shape, d.dt
    ((1, 1, 8), (1, 1, 8), 0.01)
    """
    variables, other = _read(path)
    u, names_u = _select(variables, other, input, "input", "u", path)
    y, names_y = _select(variables, other, output, "output", "y", path)
    if u.shape[0] != y.shape[0] or u.shape[-1] != y.shape[-1]:
        raise ShapeError(
            f"{path}: the input {','.join(names_u)} has {u.shape[0]} experiment(s) of "
            f"{u.shape[-1]} samples but the output {','.join(names_y)} has {y.shape[0]} of "
            f"{y.shape[-1]}; input and output must be recorded together (same shape in time)"
        )
    if dt is None:
        dt = _sample_time(variables, path)
    elif not (np.isfinite(dt) and dt > 0):
        raise DataError(f"dt must be a positive number of seconds, got {dt!r}")
    return IOData(u, y, dt, names_u, names_y, str(path), tuple(sorted(variables)))
