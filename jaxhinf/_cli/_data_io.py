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
import io
import warnings
import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .._errors import InputError, ShapeError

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


#: The most bytes a data file may declare for its arrays (checked before reading them).
MAX_BYTES = 2**33


def _read_npz(path):
    """The arrays of a ``.npz`` archive, each header checked against its member's size first."""
    with open(path, "rb") as f:
        magic = f.read(6)
    if magic == b"\x93NUMPY":
        raise DataError(f"{path}: a .npy file (one unnamed array), not a .npz archive; save the "
                        "records with numpy.savez(path, u=..., y=...)")  # fmt: skip
    if not zipfile.is_zipfile(path):
        raise DataError(f"{path}: cannot read it as a .npz file (not a zip archive)")
    out, total = {}, 0
    with zipfile.ZipFile(path) as z:
        for info in z.infolist():
            name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            total += info.file_size
            if total > MAX_BYTES:
                raise DataError(f"{path}: the arrays declare more than {MAX_BYTES} bytes")
            with z.open(info) as fp:
                try:
                    version = np.lib.format.read_magic(fp)
                    read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                            else np.lib.format.read_array_header_2_0)  # fmt: skip
                    shape, _, dtype = read(fp)
                except ValueError as err:
                    raise DataError(f"{path}: member {info.filename!r} is not a .npy array "
                                    f"({err})") from None  # fmt: skip
                if dtype.hasobject:
                    raise DataError(f"{path}: array {name!r} holds Python objects (it would need "
                                    "pickle, which is never used)")  # fmt: skip
                size = int(np.prod(shape, dtype=object)) * dtype.itemsize
                held = info.file_size - fp.tell()
                if size != held:
                    raise DataError(f"{path}: array {name!r} declares shape {shape} of {dtype} "
                                    f"({size} bytes) but holds {held} bytes")  # fmt: skip
            with z.open(info) as fp:
                out[name] = np.lib.format.read_array(fp, allow_pickle=False)
    return out


# MATLAB v5 class codes -> bytes per element (mxDOUBLE ... mxUINT64)
_MAT_CLASS_BYTES = {6: 8, 7: 4, 8: 1, 9: 1, 10: 2, 11: 2, 12: 4, 13: 4, 14: 8, 15: 8}


def _check_mat5(path, data: bytes) -> None:
    """Walk a MATLAB v5 file's top-level elements and check every declared size against the
    bytes that hold it (and :data:`MAX_BYTES`) before scipy allocates anything."""
    import struct
    import zlib

    order = "<" if data[126:128] == b"IM" else ">"
    pos = 128
    while pos + 8 <= len(data):
        kind, nbytes = struct.unpack(order + "II", data[pos : pos + 8])
        body = data[pos + 8 : pos + 8 + nbytes]
        if nbytes > len(data) - pos - 8:
            raise DataError(f"{path}: an element at byte {pos} declares {nbytes} bytes, beyond "
                            "the end of the file")  # fmt: skip
        if kind == 15:  # miCOMPRESSED: the matrix header is at the start of the stream
            try:
                head = zlib.decompressobj().decompress(body, 256)
            except zlib.error as err:
                raise DataError(f"{path}: a compressed element at byte {pos} is corrupt "
                                f"({err})") from None  # fmt: skip
            if len(head) >= 8:
                inner, inner_bytes = struct.unpack(order + "II", head[:8])
                if inner_bytes > MAX_BYTES:
                    raise DataError(f"{path}: a compressed element at byte {pos} declares "
                                    f"{inner_bytes} bytes (more than {MAX_BYTES})")  # fmt: skip
                if inner == 14:
                    _check_matrix(path, pos, head[8:], order, inner_bytes)
        elif kind == 14:
            _check_matrix(path, pos, body, order, nbytes)
        pos += 8 + nbytes + (0 if kind == 15 else -nbytes % 8)  # compressed: no padding


def _check_matrix(path, pos, body, order, nbytes):
    """A miMATRIX: array flags, then the dimensions; their product times the class's element
    size must fit in the element."""
    import struct

    if len(body) < 24:
        return
    _, _, flags, _ = struct.unpack(order + "IIII", body[:16])
    dim_kind, dim_bytes = struct.unpack(order + "II", body[16:24])
    if dim_kind != 5 or dim_bytes % 4 or len(body) < 24 + dim_bytes:
        return  # not the layout scipy reads either; scipy's own error follows
    dims = struct.unpack(order + f"{dim_bytes // 4}i", body[24 : 24 + dim_bytes])
    item = _MAT_CLASS_BYTES.get(flags & 0xFF)
    if item is None:
        return  # cells, structs, chars, sparse: not records (left out after reading)
    count = int(np.prod([max(d, 0) for d in dims], dtype=object))
    # MATLAB may store a double matrix in a narrower type (int16, uint8, ...): at least one
    # byte per element is stored; the class's size is what reading it allocates
    if count > nbytes or count * item > MAX_BYTES:
        raise DataError(f"{path}: a variable at byte {pos} declares dimensions {dims} "
                        f"({count} elements) but its element holds {nbytes} bytes")  # fmt: skip


def _read_mat(path):
    import scipy.io

    data = Path(path).read_bytes()
    if data[:10] == b"MATLAB 5.0" and len(data) >= 128:
        _check_mat5(path, data)
    try:
        d = scipy.io.loadmat(io.BytesIO(data))
    except MemoryError:
        raise DataError(f"{path}: declares more data than fits in memory") from None
    except Exception as err:  # scipy's parser on arbitrary bytes raises many kinds
        raise DataError(f"{path}: cannot read it as a .mat file ({type(err).__name__}: "
                        f"{err})") from None  # fmt: skip
    return {k: v for k, v in d.items() if not k.startswith("__")}


def _read_csv(path):
    try:
        with open(path, newline="") as f:
            header = next(csv.reader(f), None)
    except (csv.Error, UnicodeDecodeError) as err:  # e.g. a line beyond csv's field limit
        raise DataError(f"{path}: cannot read the header row as CSV ({err})") from None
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
            other[name] = "empty" if a.size == 0 else (
                f"complex ({a.dtype}): records are real" if a.dtype.kind == "c" else str(a.dtype)
            )  # fmt: skip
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
        if default in other:
            raise DataError(
                f"{path}: variable {default!r} (the default {role}) is not an array of real "
                f"numbers ({other[default]}); the numeric variables are: {available}"
            )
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
    >>> from jaxhinf._cli._data_io import load_io_data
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
