"""Reading untrusted record files: ``.csv``, ``.mat`` (MATLAB v4 to v7) and ``.npz``.

One reader for every file a user or a rig hands to jaxhinf (``jaxhinf estimate --data``, a
campaign's records, excitations and accepted files). It knows the formats, not what the
variables mean: the callers (``_local/_io_data.py``, ``_campaign/_files.py``) pick their
variables from the :class:`Record` it returns.

A file is untrusted, so:

- its size, and every size it declares (a ``.npy`` header, a MATLAB element, a compressed
  MATLAB variable, the number of rows and columns of a CSV), is checked against
  :class:`Limits` before the arrays are allocated;
- nothing is unpickled (``allow_pickle=False``; an array of Python objects is refused);
- a refusal is one :class:`~jaxhinf._errors.RecordError` whose message names the file and the
  position (line and column, a variable's name, a byte offset) and quotes what it found only as
  a short escaped token (:func:`~jaxhinf._errors.token`), never a line of the file.

CSV: UTF-8 (a byte-order mark is skipped), ``\\n``, ``\\r\\n`` or ``\\r`` line ends; leading
``#`` lines (``# key: value`` fields) and blank lines, then one row of column names, then one
row of numbers per sample; text after a ``#`` in a data row is a comment.

Only numpy is imported here; scipy is imported when a ``.mat`` file is read (the MATLAB reader
is ``_records_mat``).
"""

from __future__ import annotations

import csv
import io
import os
import re
import stat
import zipfile
import zlib
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ._errors import RecordError, token
from ._records_mat import read_mat

#: the extensions read, in the order messages list them
FORMATS = (".npz", ".mat", ".csv")


class Limits(NamedTuple):
    """What a file may declare before anything is allocated.

    Attributes
    ----------
    max_bytes : int
        The file's size and the bytes its arrays declare in all (uncompressed).
    max_elements : int or None
        Elements of one numeric array (rows of a CSV); ``None``: only ``max_bytes`` bounds it.
    max_arrays : int or None
        Arrays (variables, members, columns) in the file.
    max_text : int
        Characters of one text variable (a campaign id, channel names) when ``max_elements``
        is set.
    what : str
        What the file is meant to hold, for messages ("more than {what}").
    """

    max_bytes: int
    max_elements: int | None = None
    max_arrays: int | None = None
    max_text: int = 4096
    what: str = "a record"


class Record(NamedTuple):
    """The contents of a record file (returned by :func:`read_record`).

    Attributes
    ----------
    name : str
        The file, as messages name it.
    format : str
        ``".csv"``, ``".mat"`` or ``".npz"``.
    fields : dict
        A CSV's ``# key: value`` lines for the keys asked for (``str -> str``); empty for
        ``.mat`` and ``.npz``, whose fields are variables.
    arrays : dict
        ``name -> ndarray`` in file order: a CSV's columns (float64), every variable of a
        ``.mat`` file (as :func:`scipy.io.loadmat` gives it), every array of a ``.npz``.
    """

    name: str
    format: str
    fields: dict
    arrays: dict


def read_record(source, limits: Limits, *, fields=(), require=()) -> Record:
    """Read a ``.csv``, ``.mat`` or ``.npz`` record within ``limits``.

    Parameters
    ----------
    source : str, PathLike or binary file object
        A path, or a file opened by the caller (e.g. relative to a directory file descriptor);
        a file object's ``.name`` names it in messages and its extension gives the format. It
        is read from its current position and not closed.
    limits : Limits
    fields : sequence of str
        The ``# key: value`` keys of a CSV to collect (a key given twice is refused).
    require : sequence of str
        Fields that must be there (a CSV's ``#`` lines, a variable of a ``.mat`` or ``.npz``);
        a CSV missing one is refused before its rows are read.

    Raises
    ------
    RecordError
        Every refusal, naming the file and the position.

    Examples
    --------
    >>> import os, tempfile
    >>> from jaxhinf._records import Limits, read_record
    >>> path = os.path.join(tempfile.mkdtemp(), "r.csv")
    >>> with open(path, "w", encoding="utf-8-sig") as f:  # a byte-order mark, as Excel writes
    ...     _ = f.write("# dt: 0.5\\nu,y\\n1,2\\n3,4\\n")
    >>> r = read_record(path, Limits(max_bytes=1000), fields=("dt",))
    >>> r.fields, list(r.arrays), r.arrays["y"].tolist()
    ({'dt': '0.5'}, ['u', 'y'], [2.0, 4.0])
    >>> with open(path, "w") as f:
    ...     _ = f.write("u,y\\n1,2\\n3,oops" + "s" * 5000 + "\\n")
    >>> try:
    ...     read_record(path, Limits(max_bytes=10**6))
    ... except ValueError as err:
    ...     print(str(err).replace(path, "r.csv"))
    r.csv: line 3, column 2: cannot read it as a .csv file (the samples are not numbers: could not convert string of 5004 characters)
    """
    name, ext = _name_and_format(source)
    data = _read_bytes(source, name, limits.max_bytes)
    if ext == ".csv":
        return read_csv(name, data, limits, fields=fields, require=require)
    arrays = (read_npz if ext == ".npz" else read_mat)(name, data, limits)
    for key in require:
        if key not in arrays:
            raise RecordError(f"{name}: no {key!r} field in the header (a variable {key!r})")
    return Record(name, ext, {}, arrays)


def as_float64(name: str, key, a: np.ndarray) -> np.ndarray:
    """A real numeric array as float64, refusing values beyond float64's range (a long double
    of 1e400 would otherwise become Inf without a word)."""
    with np.errstate(over="ignore"):  # said below, with the index
        out = np.asarray(a).astype(np.float64)
    if a.dtype.kind == "f" and a.dtype.itemsize > 8:
        over = np.isinf(out) & np.isfinite(a)
        if over.any():
            at = np.unravel_index(int(np.argmax(over)), a.shape)
            raise RecordError(f"{name}: variable {token(key)} overflows float64 at index "
                              f"{tuple(int(i) for i in at)} (beyond 1.8e308)")  # fmt: skip
    return out


# ----------------------------------------------------------------------------- the file


def _name_and_format(source):
    if hasattr(source, "read"):
        raw = getattr(source, "name", None)
        name = os.fsdecode(raw) if isinstance(raw, (str, bytes, os.PathLike)) else "(file object)"
    else:
        name = os.fspath(source)
    ext = Path(name).suffix.lower()
    if ext not in FORMATS:
        raise RecordError(f"{name}: unsupported file type {token(ext or '(no extension)')}; "
                          f"expected one of {', '.join(FORMATS)}")  # fmt: skip
    return name, ext


def _read_bytes(source, name, limit) -> bytes:
    """The file's bytes, refusing anything but a regular file of at most ``limit`` bytes; a
    bounded read, so a file that grows after the check is refused too."""
    if hasattr(source, "read"):
        try:
            st = os.fstat(source.fileno())
        except (AttributeError, OSError, io.UnsupportedOperation):
            st = None  # an in-memory file: its size is checked by the bounded read
        if st is not None:
            _check_regular(name, st, limit)
        data = _bounded_read(source, limit)
    else:
        try:  # O_NONBLOCK: a FIFO planted under a record's name must not block the reader
            fd = os.open(name, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
        except FileNotFoundError:
            raise RecordError(f"{name}: no such file") from None
        except IsADirectoryError:
            raise RecordError(f"{name}: is a directory; expected a file") from None
        except OSError as err:
            raise RecordError(f"{name}: cannot open it ({err.strerror})") from None
        try:
            _check_regular(name, os.fstat(fd), limit)
        except RecordError:
            os.close(fd)
            raise
        with os.fdopen(fd, "rb") as f:
            data = _bounded_read(f, limit)
    if len(data) > limit:
        raise RecordError(f"{name}: more than {limit} bytes, more than the file may take")
    return data


def _bounded_read(f, limit, chunk=1 << 20) -> bytes:
    """At most ``limit + 1`` bytes, in chunks (a buffer of ``limit`` bytes is never asked for:
    the limit may be far larger than the file)."""
    parts, size = [], 0
    while size <= limit:
        part = f.read(min(chunk, limit + 1 - size))
        if not part:
            break
        if not isinstance(part, bytes):
            raise RecordError(f"{getattr(f, 'name', '(file object)')}: the file object is not "
                              "opened in binary mode")  # fmt: skip
        parts.append(part)
        size += len(part)
    return b"".join(parts)


def _check_regular(name, st, limit):
    if stat.S_ISDIR(st.st_mode):
        raise RecordError(f"{name}: is a directory; expected a file")
    if not stat.S_ISREG(st.st_mode):
        raise RecordError(f"{name}: not a regular file")
    if st.st_size > limit:
        raise RecordError(f"{name}: {st.st_size} bytes, more than the file may take ({limit})")


# ----------------------------------------------------------------------------- .csv

_CONVERT = re.compile(r"at row (\d+), column (\d+)")


def read_csv(name: str, data: bytes, limits: Limits, *, fields=(), require=()) -> Record:
    """A CSV record's ``# key: value`` fields and columns (see the module docstring)."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        raise RecordError(f"{name}: line {line}: not UTF-8 text (byte {err.start} cannot be "
                          "decoded); save it as UTF-8") from None  # fmt: skip
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    found, first, i = {}, {}, 0
    while i < len(lines) and (lines[i].startswith("#") or not lines[i].strip()):
        key, sep, value = lines[i].lstrip("#").partition(":")
        key = key.strip()
        if sep and key in fields:
            if key in found:
                raise RecordError(f"{name}: line {i + 1}: a second {key!r} field (the first is "
                                  f"on line {first[key]})")  # fmt: skip
            found[key], first[key] = value.strip(), i + 1
        i += 1
    for key in require:
        if key not in found:
            raise RecordError(f"{name}: no {key!r} field in the header (a '# {key}: ...' line "
                              "before the column names)")  # fmt: skip
    if i == len(lines):
        if not text.strip():
            raise RecordError(f"{name}: the file is empty; expected a header row of column names")
        raise RecordError(f"{name}: no row of column names after the '#' header lines")
    at = i + 1  # line numbers count from 1
    try:
        header = next(csv.reader([lines[i]]))
    except csv.Error as err:  # e.g. a name beyond csv's field limit
        raise RecordError(f"{name}: line {at}: cannot read the header row as CSV ({err})") from None
    names = [h.strip() for h in header]
    if limits.max_arrays is not None and len(names) > limits.max_arrays:
        raise RecordError(f"{name}: line {at}: {len(names)} columns, more than the "
                          f"{limits.max_arrays} {limits.what} holds")  # fmt: skip
    seen = {}
    for j, n in enumerate(names, 1):
        if not n:
            raise RecordError(f"{name}: line {at}, column {j}: a column without a name; the "
                              "header row must name every column once")  # fmt: skip
        if n in seen:
            raise RecordError(f"{name}: line {at}, column {j}: the header row must name every "
                              f"column once; {token(n)} is also column {seen[n]}")  # fmt: skip
        seen[n] = j
    try:
        float(names[0])
    except ValueError:
        pass
    else:  # a number where a name should be: the header row is missing
        raise RecordError(f"{name}: line {at}: the first row must name the columns, got the "
                          "number in column 1")  # fmt: skip
    rows, where = [], []
    for k in range(i + 1, len(lines)):
        row = lines[k].split("#", 1)[0]
        if row.strip():
            rows.append(row)
            where.append(k + 1)
    if limits.max_elements is not None and len(rows) > limits.max_elements:
        raise RecordError(f"{name}: {len(rows)} samples, more than the {limits.max_elements} "
                          "expected")  # fmt: skip
    commas = len(names) - 1
    for row, line in zip(rows, where):
        if row.count(",") != commas:
            raise RecordError(f"{name}: line {line}: {row.count(',') + 1} values, but the header "
                              f"row names {len(names)} columns")  # fmt: skip
    if rows:
        try:
            values = np.loadtxt(rows, delimiter=",", ndmin=2, dtype=np.float64, comments=None)
        except ValueError as err:
            m = _CONVERT.search(str(err))
            if m is None or int(m.group(1)) >= len(rows):  # not numpy's usual message
                raise RecordError(f"{name}: cannot read it as a .csv file (the samples are not "
                                  "numbers)") from None  # fmt: skip
            r, c = int(m.group(1)), int(m.group(2))
            cell = rows[r].split(",")[c - 1].strip() if c <= len(names) else ""
            raise RecordError(f"{name}: line {where[r]}, column {c}: cannot read it as a .csv "
                              "file (the samples are not numbers: could not convert string "
                              f"{_cell(cell)})") from None  # fmt: skip
    else:
        values = np.zeros((0, len(names)))
    for r, c in np.argwhere(np.isinf(values)):
        cell = rows[r].split(",")[c].strip()
        if cell.lstrip("+-").lower() not in ("inf", "infinity"):
            raise RecordError(f"{name}: line {where[r]}, column {c + 1}: {_cell(cell)} overflows "
                              "float64 (beyond 1.8e308)")  # fmt: skip
    arrays = {n: values[:, j].copy() for j, n in enumerate(names)}
    return Record(name, ".csv", found, arrays)


def _cell(text: str, most: int = 24) -> str:
    """A data cell for a message: quoted when short (a mistyped number), described otherwise
    (a long cell is not a typo; it may be a line of a file that is not a record at all)."""
    return token(text) if len(text) <= most else f"of {len(text)} characters"


# ----------------------------------------------------------------------------- .npz


def read_npz(name: str, data: bytes, limits: Limits) -> dict:
    """The arrays of a ``.npz`` archive, each ``.npy`` header checked against the bytes that
    hold it and against ``limits`` before the array is read."""
    if data.startswith(b"\x93NUMPY"):
        raise RecordError(f"{name}: a .npy file (one unnamed array), not a .npz archive; save the "
                          "records with numpy.savez(path, u=..., y=...)")  # fmt: skip
    if not data.startswith(b"PK"):
        raise RecordError(f"{name}: cannot read it as a .npz file (not a zip archive; save it "
                          "with numpy.savez)")  # fmt: skip
    out, total = {}, 0
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            members = z.infolist()
            if limits.max_arrays is not None and len(members) > limits.max_arrays:
                raise RecordError(f"{name}: {len(members)} arrays, more than the "
                                  f"{limits.max_arrays} {limits.what} holds")  # fmt: skip
            for info in members:
                key = info.filename.removesuffix(".npy")
                if key in out:
                    raise RecordError(f"{name}: array {token(key)} is in the archive twice")
                total += info.file_size
                if total > limits.max_bytes:
                    raise RecordError(f"{name}: the arrays declare more than {limits.max_bytes} "
                                      "bytes")  # fmt: skip
                with z.open(info) as fp:
                    shape, dtype, held = _npy_header(name, key, fp, info.file_size)
                _check_npy(name, key, shape, dtype, held, limits)
                with z.open(info) as fp:
                    out[key] = np.lib.format.read_array(fp, allow_pickle=False)
    except (zipfile.BadZipFile, zlib.error, ValueError, EOFError, OSError, NotImplementedError,
            RuntimeError) as err:  # RuntimeError: an "encrypted" member  # fmt: skip
        if isinstance(err, RecordError):
            raise
        raise RecordError(f"{name}: cannot read it as a .npz file "
                          f"({type(err).__name__}: {token(str(err), 60)})") from None  # fmt: skip
    return out


def _npy_header(name, key, fp, file_size):
    try:
        version = np.lib.format.read_magic(fp)
    except ValueError:
        raise RecordError(f"{name}: member {token(key)} is not a .npy array (no .npy "
                          "header)") from None  # fmt: skip
    read = {(1, 0): np.lib.format.read_array_header_1_0,
            (2, 0): np.lib.format.read_array_header_2_0}.get(version)  # fmt: skip
    if read is None:
        raise RecordError(f"{name}: array {token(key)} is in .npy format {version}; save it with "
                          "numpy.savez")  # fmt: skip
    try:
        shape, _, dtype = read(fp)
    except ValueError:  # numpy's message quotes the header
        raise RecordError(f"{name}: array {token(key)}: its .npy header cannot be "
                          "read") from None  # fmt: skip
    return shape, dtype, file_size - fp.tell()


def _check_npy(name, key, shape, dtype, held, limits):
    if dtype.hasobject:
        raise RecordError(f"{name}: array {token(key)} holds Python objects (it would need "
                          "pickle, which is never used)")  # fmt: skip
    count = int(np.prod(shape, dtype=object))  # Python integers: no overflow
    size = count * dtype.itemsize
    if size != held:
        raise RecordError(f"{name}: array {token(key)} declares shape {shape} of {dtype} "
                          f"({size} bytes) but holds {held} bytes")  # fmt: skip
    if limits.max_elements is None:
        return
    if dtype.kind in "US":
        chars = count * (dtype.itemsize // (4 if dtype.kind == "U" else 1))
        if chars > limits.max_text:
            raise RecordError(f"{name}: array {token(key)} declares {chars} characters, more than "
                              f"the {limits.max_text} a field may take")  # fmt: skip
    elif count > limits.max_elements:
        raise RecordError(f"{name}: array {token(key)} declares shape {shape}, more than "
                          f"{limits.what}")  # fmt: skip


# ----------------------------------------------------------------------------- .mat
