"""Excitation and record files: what a rig tool reads and what it writes back.

One file per experiment, all channels in it, in one of three formats (the campaign's
``--format``), each carrying the same header fields:

``campaign``  the campaign id (a record of another campaign is refused);
``sequence``  the experiment's number, 1, 2, ... (a record of another experiment is refused);
``dt``        sample time in seconds;
``channels``  comma-separated channel names, one signal per channel;
``return``    (excitations only) the file name the rig must write its record to;
``return_channels``  (excitations only) the channels the record must hold.

- CSV: ``# key: value`` comment lines, then one row of column names, then one row per sample
  (``%.17g``: the numbers survive the round trip exactly). A C rig writes it with ``fprintf``.
- MAT (MATLAB v5, ``scipy.io.savemat``): one ``(N, 1)`` variable per channel, named after it,
  and the header fields as variables (``return`` is ``return_file``). In MATLAB:
  ``save(f, 'y1', 'y2', 'campaign', 'sequence', 'dt', '-v7')``.
- NPZ (``numpy.savez``): one ``(N,)`` array per channel and the header fields as 0-d arrays.

Records are untrusted: sizes are checked before anything is read into memory, nothing is
unpickled, and every check of :func:`validate_record` names the file and what is wrong.
"""

from __future__ import annotations

import io
import os
import stat
import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .._atomic import atomic_write
from .._errors import InputError

_HEADER_KEYS = ("campaign", "sequence", "dt", "channels", "return", "return_channels")
_MAT_NAMES = {"return": "return_file"}  # ``return`` is a MATLAB keyword
#: bytes a CSV sample may take (``%.17g`` needs at most 24) and a header may take
_BYTES_PER_VALUE, _HEADER_BYTES = 64, 1 << 16


class RecordError(InputError):
    """A record file is not what the campaign asked for; the message names the file."""


class SignalFile(NamedTuple):
    """The contents of an excitation or record file.

    Attributes
    ----------
    header : dict of the header fields (``campaign``, ``sequence``, ``dt``, ...).
    signals : dict ``channel name -> (n_samples,) float64 array``, in file order.
    """

    header: dict
    signals: dict


def write_signals(path, header: dict, signals: dict) -> None:
    """Write ``signals`` (name -> (n,) array) with ``header`` in the format of ``path``'s
    extension, atomically.

    Examples
    --------
    >>> import os, tempfile, numpy as np
    >>> from jaxhinf._campaign._files import read_signals, write_signals
    >>> with tempfile.TemporaryDirectory() as d:
    ...     f = os.path.join(d, "e.csv")
    ...     write_signals(f, {"campaign": "c1", "sequence": 1, "dt": 0.5}, {"u1": np.arange(3.0)})
    ...     r = read_signals(f, max_samples=3, max_channels=1)
    >>> r.header["sequence"], r.signals["u1"].tolist()
    (1, [0.0, 1.0, 2.0])
    """
    ext = Path(path).suffix.lower()
    names = list(signals)
    header = {**header, "channels": ",".join(names)}
    cols = [np.asarray(signals[n], np.float64).ravel() for n in names]
    if ext == ".csv":

        def write(f):
            text = io.StringIO()
            text.write("# jaxhinf signals\n")
            for k, v in header.items():
                text.write(f"# {k}: {v!r}\n" if isinstance(v, float) else f"# {k}: {v}\n")
            text.write(",".join(names) + "\n")
            np.savetxt(text, np.stack(cols, axis=1), fmt="%.17g", delimiter=",")
            f.write(text.getvalue().encode())
    elif ext == ".mat":
        import scipy.io

        data = {_MAT_NAMES.get(k, k): v for k, v in header.items()}
        data.update({n: c[:, None] for n, c in zip(names, cols)})

        def write(f):
            scipy.io.savemat(f, data, format="5", oned_as="column")
    elif ext == ".npz":
        data = {k: np.array(v) for k, v in header.items()}
        data.update(dict(zip(names, cols)))

        def write(f):
            np.savez(f, **data)
    else:
        raise InputError(f"{path}: unknown file format {ext!r}; expected .csv, .mat or .npz")
    atomic_write(os.fspath(path), write)


def read_signals(source, max_samples: int, max_channels: int) -> SignalFile:
    """Read an excitation or record file, refusing one larger than ``max_channels`` channels
    of ``max_samples`` samples could need before reading it (see :func:`write_signals`).

    ``source`` is a path, or a binary file object opened by the caller (e.g. relative to a
    directory file descriptor) whose ``.name`` names it in messages and whose extension gives
    the format; it is read from its current position and not closed.
    """
    if hasattr(source, "read"):
        name = _display_name(source)
        ext = Path(name).suffix.lower()
        _check_format(name, ext)
        try:
            st = os.fstat(source.fileno())
        except (AttributeError, OSError, io.UnsupportedOperation):
            st = None  # an in-memory file: its size is checked while reading
        if st is not None and not stat.S_ISREG(st.st_mode):
            raise RecordError(f"{name}: not a regular file")
        limit = _size_limit(max_samples, max_channels)
        if st is not None:
            _check_size(name, st.st_size, limit, max_samples, max_channels)
        data = source.read(limit + 1)
        _check_size(name, len(data), limit, max_samples, max_channels)
    else:
        name = os.fspath(source)
        p = Path(name)
        ext = p.suffix.lower()
        _check_format(name, ext)
        if not p.is_file():
            raise RecordError(f"{name}: no such file")
        limit = _size_limit(max_samples, max_channels)
        _check_size(name, p.stat().st_size, limit, max_samples, max_channels)
        data = p.read_bytes()
    reader = {".csv": _read_csv, ".mat": _read_mat, ".npz": _read_npz}[ext]
    header, signals = reader(name, data, max_samples, max_channels)
    return SignalFile(_parse_header(name, header), signals)


def _display_name(f) -> str:
    name = getattr(f, "name", None)
    return os.fsdecode(name) if isinstance(name, (str, bytes, os.PathLike)) else "(file object)"


def _check_format(name, ext):
    if ext not in (".csv", ".mat", ".npz"):
        raise RecordError(f"{name}: unknown file format {ext or '(no extension)'!r}; expected "
                          ".csv, .mat or .npz")  # fmt: skip


def _size_limit(max_samples, max_channels):
    return _HEADER_BYTES + (max_channels + 2) * (max_samples + 16) * _BYTES_PER_VALUE


def _check_size(name, size, limit, max_samples, max_channels):
    if size > limit:
        raise RecordError(f"{name}: {size} bytes, more than a record of {max_channels} channel(s) "
                          f"of {max_samples} samples can take ({limit})")  # fmt: skip


def _parse_header(name, raw: dict) -> dict:
    out = {}
    for k, v in raw.items():
        if k == "sequence":
            try:
                f = float(v)
            except (TypeError, ValueError):
                raise RecordError(f"{name}: sequence must be a whole number, got {v!r}") from None
            if not (np.isfinite(f) and f == int(f) and f >= 0):
                raise RecordError(f"{name}: sequence must be a whole number, got {v!r}")
            out[k] = int(f)
        elif k == "dt":
            try:
                out[k] = float(v)
            except (TypeError, ValueError):
                raise RecordError(f"{name}: dt must be a number of seconds, got {v!r}") from None
        else:
            out[k] = str(v).strip()
    return out


def _read_csv(name, data: bytes, max_samples, max_channels):
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise RecordError(f"{name}: not a text file ({err})") from None
    lines = text.splitlines()
    header, i = {}, 0
    while i < len(lines) and (lines[i].startswith("#") or not lines[i].strip()):
        key, sep, value = lines[i].lstrip("#").partition(":")
        if sep and key.strip() in _HEADER_KEYS:
            header[key.strip()] = value.strip()
        i += 1
    if i == len(lines):
        raise RecordError(f"{name}: no row of column names after the '#' header lines")
    names = [c.strip() for c in lines[i].split(",")]
    if len(names) > max_channels or any(not n for n in names) or len(set(names)) != len(names):
        raise RecordError(f"{name}: the column row must name at most {max_channels} distinct "
                          f"channels, got {lines[i][:80]!r}")  # fmt: skip
    rows = [ln for ln in lines[i + 1 :] if ln.strip()]
    if len(rows) > max_samples:
        raise RecordError(f"{name}: {len(rows)} samples, more than the {max_samples} expected")
    try:
        values = np.loadtxt(io.StringIO("\n".join(rows)), delimiter=",", ndmin=2,
                            dtype=np.float64) if rows else np.zeros((0, len(names)))  # fmt: skip
    except ValueError as err:
        raise RecordError(f"{name}: the samples are not numbers ({err})") from None
    if values.shape[1] != len(names):
        raise RecordError(f"{name}: {len(names)} column names but {values.shape[1]} columns")
    return header, {n: values[:, j].copy() for j, n in enumerate(names)}


def _scalar(name, key, v):
    a = np.asarray(v)
    if a.dtype.kind == "U":
        return "".join(np.ravel(a).tolist())
    if a.dtype.kind in "biuf" and a.size == 1:
        return a.item()
    raise RecordError(f"{name}: header field {key!r} must be one number or a string")


# a header field's text (a campaign id, channel names, a file name) is never longer than this
_MAX_TEXT = 4096


def _read_mat(name, data: bytes, max_samples, max_channels):
    import scipy.io

    # MATLAB's -v7 files are compressed: a small file can declare a huge array. The variables'
    # declared shapes are read first (whosmat decompresses only their headers), and nothing is
    # loaded unless each fits a record.
    try:
        listing = scipy.io.whosmat(io.BytesIO(data))
    except Exception as err:  # scipy's parser on arbitrary bytes raises many kinds
        raise RecordError(f"{name}: cannot read it as a .mat file ({type(err).__name__}: "
                          f"{err}); save it with save(f, ..., '-v7')") from None  # fmt: skip
    if len(listing) > max_channels + len(_HEADER_KEYS):
        raise RecordError(f"{name}: {len(listing)} variables, more than a record holds")
    for var, shape, _ in listing:
        if int(np.prod(shape, dtype=object)) > max(max_samples, _MAX_TEXT):
            raise RecordError(f"{name}: variable {var!r} declares shape {tuple(shape)}, more "
                              f"than a record of {max_samples} samples")  # fmt: skip
    try:
        raw = scipy.io.loadmat(io.BytesIO(data))
    except Exception as err:  # scipy's parser on arbitrary bytes raises many kinds
        raise RecordError(f"{name}: cannot read it as a .mat file ({type(err).__name__}: "
                          f"{err}); save it with save(f, ..., '-v7')") from None  # fmt: skip
    keys = {_MAT_NAMES.get(k, k): k for k in _HEADER_KEYS}
    header = {k: _scalar(name, k, raw[m]) for k, m in keys.items() if m in raw}
    signals = {}
    for k, v in raw.items():
        if k.startswith("__") or k in keys.values():
            continue
        a = np.asarray(v)
        if a.dtype.kind not in "biuf":
            raise RecordError(f"{name}: variable {k!r} is not a real numeric array ({a.dtype})")
        if a.ndim != 2 or min(a.shape) > 1:
            raise RecordError(f"{name}: variable {k!r} must be one channel, a column or a row "
                              f"vector, got shape {a.shape}")  # fmt: skip
        signals[k] = a.astype(np.float64).ravel()
    order = [c.strip() for c in str(header.get("channels", "")).split(",") if c.strip()]
    signals = {k: signals[k] for k in order if k in signals} | signals  # the file's own order
    if len(signals) > max_channels:
        raise RecordError(f"{name}: {len(signals)} channel variables, more than {max_channels}")
    return header, signals


def _read_npz(name, data: bytes, max_samples, max_channels):
    if not data.startswith(b"PK"):
        raise RecordError(f"{name}: not a .npz archive (save it with numpy.savez)")
    header, signals = {}, {}
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            members = z.infolist()
            if len(members) > max_channels + len(_HEADER_KEYS):
                raise RecordError(f"{name}: {len(members)} arrays, more than a record holds")
            for info in members:
                key = info.filename.removesuffix(".npy")
                with z.open(info) as fp:
                    version = np.lib.format.read_magic(fp)
                    read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                            else np.lib.format.read_array_header_2_0)  # fmt: skip
                    shape, _, dtype = read(fp)
                if dtype.hasobject:
                    raise RecordError(f"{name}: array {key!r} holds Python objects (it would need "
                                      "pickle, which is never used)")  # fmt: skip
                count = int(np.prod(shape, dtype=object))
                if count > max_samples or count * dtype.itemsize > info.file_size:
                    raise RecordError(f"{name}: array {key!r} declares shape {shape}, more than "
                                      f"a record of {max_samples} samples")  # fmt: skip
                with z.open(info) as fp:
                    a = np.lib.format.read_array(fp, allow_pickle=False)
                if key in _HEADER_KEYS:
                    header[key] = _scalar(name, key, a)
                elif a.dtype.kind not in "biuf" or a.ndim > 2 or (a.ndim == 2 and min(a.shape) > 1):
                    raise RecordError(f"{name}: array {key!r} must be one real channel, got "
                                      f"{a.dtype} {a.shape}")  # fmt: skip
                else:
                    signals[key] = a.astype(np.float64).ravel()
    except (zipfile.BadZipFile, ValueError, EOFError, OSError) as err:
        raise RecordError(f"{name}: cannot read it as a .npz file ({err})") from None
    return header, signals


def validate_record(name, rec: SignalFile, *, campaign, sequence, dt, channels, allowed,
                    n_samples, output_range=None) -> np.ndarray:  # fmt: skip
    """Check a record against the experiment the campaign waits for; the ``(p, n)`` outputs.

    Every refusal is one :class:`RecordError` line that names the file and says why: another
    campaign, another experiment, a sample-time mismatch, missing or unknown channels, a wrong
    length, NaN or Inf, or a sample at the declared measurement range (clipped).

    Examples
    --------
    >>> import numpy as np
    >>> from jaxhinf._campaign._files import SignalFile, validate_record
    >>> rec = SignalFile({"campaign": "c1", "sequence": 2, "dt": 0.1}, {"y1": np.ones(4)})
    >>> try:
    ...     validate_record("r.csv", rec, campaign="c1", sequence=3, dt=0.1, channels=("y1",),
    ...                     allowed=(), n_samples=4)
    ... except ValueError as err:
    ...     print(err)
    r.csv: a record of experiment 2, which was already told; the campaign waits for experiment 3
    """
    h = rec.header
    for key in ("campaign", "sequence", "dt"):
        if key not in h:
            raise RecordError(f"{name}: no {key!r} field in the header; copy it from the "
                              "excitation file")  # fmt: skip
    if h["campaign"] != campaign:
        raise RecordError(f"{name}: a record of campaign {h['campaign']!r}, not of this campaign "
                          f"{campaign!r}")  # fmt: skip
    if h["sequence"] != sequence:
        when = "which was already told" if h["sequence"] < sequence else "not asked for yet"
        raise RecordError(f"{name}: a record of experiment {h['sequence']}, {when}; the campaign "
                          f"waits for experiment {sequence}")  # fmt: skip
    # 1e-6: a rig may print dt with %g (six digits); a real mismatch (1 kHz against 1.024 kHz
    # or 2 kHz) is a thousand times larger
    if not (np.isfinite(h["dt"]) and abs(h["dt"] - dt) <= 1e-6 * dt):
        raise RecordError(f"{name}: sample time {h['dt']!r} s, but the campaign's is {dt!r} s "
                          "(was the rig run at another rate?)")  # fmt: skip
    missing = [c for c in channels if c not in rec.signals]
    unknown = [c for c in rec.signals if c not in channels and c not in allowed]
    if missing or unknown:
        raise RecordError(
            f"{name}: channels {','.join(rec.signals) or '(none)'}; expected {','.join(channels)}"
            + (f" (missing {','.join(missing)})" if missing else "")
            + (f" (unknown {','.join(unknown)})" if unknown else "")
        )
    y = []
    for c in channels:
        s = rec.signals[c]
        if s.size != n_samples:
            raise RecordError(f"{name}: channel {c} has {s.size} samples, the experiment has "
                              f"{n_samples} (dropped or extra samples?)")  # fmt: skip
        bad = np.flatnonzero(~np.isfinite(s))
        if bad.size:
            raise RecordError(f"{name}: channel {c} has {bad.size} NaN or Inf value(s), first at "
                              f"sample {bad[0]}; repeat the experiment")  # fmt: skip
        if output_range is not None:
            hit = np.flatnonzero(np.abs(s) >= output_range)
            if hit.size:
                raise RecordError(
                    f"{name}: channel {c} reaches the declared range +-{output_range:g} at "
                    f"{hit.size} sample(s), first at sample {hit[0]} (clipped); lower the "
                    "excitation level (--constraint LEVEL) and repeat the experiment"
                )
        y.append(s)
    return np.stack(y)
