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

Records are untrusted: they are read by the one reader of records (``jaxhinf/_records.py``):
sizes are checked before anything is read into memory, nothing is unpickled, and every refusal
(of :func:`read_signals` and :func:`validate_record`) is a :class:`RecordError` that names the
file and the position and quotes the file only as a short escaped token.
"""

from __future__ import annotations

import io
import os
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .._atomic import atomic_write
from .._errors import InputError, RecordError, token
from .._records import Limits, as_float64, read_record

_HEADER_KEYS = ("campaign", "sequence", "dt", "channels", "return", "return_channels")
_MAT_NAMES = {"return": "return_file"}  # ``return`` is a MATLAB keyword
#: bytes a CSV sample may take (``%.17g`` needs at most 24) and a header may take
_BYTES_PER_VALUE, _HEADER_BYTES = 64, 1 << 16


class SignalFile(NamedTuple):
    """The contents of an excitation or record file.

    Attributes
    ----------
    header : dict
        The header fields (``campaign``, ``sequence``, ``dt``, ...).
    signals : dict
        ``channel name -> (n_samples,) float64 array``, in file order.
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
    the format; it is read from its current position and not closed. The ``campaign``,
    ``sequence`` and ``dt`` fields must be there (a CSV without them is refused before its rows
    are read). Every refusal is a :class:`RecordError` naming the file and the position.
    """
    limits = Limits(
        max_bytes=_HEADER_BYTES + (max_channels + 2) * (max_samples + 16) * _BYTES_PER_VALUE,
        max_elements=max_samples,
        max_arrays=max_channels + len(_HEADER_KEYS),
        max_text=_MAX_TEXT,
        what=f"a record of {max_samples} samples",
    )
    rec = read_record(source, limits, fields=_HEADER_KEYS, require=_REQUIRED)
    name = rec.name
    if rec.format == ".csv":
        header, signals = dict(rec.fields), rec.arrays
    else:
        keys = {_MAT_NAMES.get(k, k) if rec.format == ".mat" else k: k for k in _HEADER_KEYS}
        header, signals = {}, {}
        for var, a in rec.arrays.items():
            if var in keys:
                header[keys[var]] = _scalar(name, keys[var], a)
            elif a.dtype.kind not in "biuf":
                raise RecordError(f"{name}: variable {token(var)} is not a real numeric array "
                                  f"({a.dtype})")  # fmt: skip
            elif a.ndim > 2 or (a.ndim == 2 and min(a.shape) > 1):
                raise RecordError(f"{name}: variable {token(var)} must be one channel, a column "
                                  f"or a row vector, got shape {a.shape}")  # fmt: skip
            else:
                signals[var] = as_float64(name, var, a).ravel()
        order = [c.strip() for c in str(header.get("channels", "")).split(",") if c.strip()]
        signals = {k: signals[k] for k in order if k in signals} | signals  # then the file's order
    if len(signals) > max_channels:
        raise RecordError(f"{name}: {len(signals)} channels, more than {max_channels}")
    return SignalFile(_parse_header(name, header), signals)


def _parse_header(name, raw: dict) -> dict:
    out = {}
    for k, v in raw.items():
        if k == "sequence":
            try:
                f = float(v)
            except (TypeError, ValueError):
                f = None
            if f is None or not (np.isfinite(f) and f == int(f) and f >= 0):
                raise RecordError(f"{name}: header field 'sequence' must be a whole number, got "
                                  f"{token(v)}")  # fmt: skip
            out[k] = int(f)
        elif k == "dt":
            try:
                out[k] = float(v)
            except (TypeError, ValueError):
                raise RecordError(f"{name}: header field 'dt' must be a number of seconds, got "
                                  f"{token(v)}") from None  # fmt: skip
        else:
            out[k] = str(v).strip()
    return out


def _scalar(name, key, v):
    a = np.asarray(v)
    if a.dtype.kind == "U":
        return "".join(np.ravel(a).tolist())
    if a.dtype.kind in "biuf" and a.size == 1:
        return a.item()
    raise RecordError(f"{name}: header field {key!r} must be one number or a string")


# a header field's text (a campaign id, channel names, a file name) is never longer than this
_MAX_TEXT = 4096
_REQUIRED = ("campaign", "sequence", "dt")


def _plain(names) -> str:
    """Channel names of a file for a message: plain names bare, any other as a short token."""
    return ",".join(n if re.fullmatch(r"[\w.+-]{1,40}", n, re.ASCII) else token(n) for n in names)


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
        raise RecordError(f"{name}: a record of campaign {token(h['campaign'])}, not of this "
                          f"campaign {campaign!r}")  # fmt: skip
    if h["sequence"] != sequence:
        when = "which was already told" if h["sequence"] < sequence else "not asked for yet"
        raise RecordError(f"{name}: a record of experiment {h['sequence']}, {when}; the campaign "
                          f"waits for experiment {sequence}")  # fmt: skip
    # 1e-6: a rig may print dt with %g (six digits); a real mismatch (1 kHz against 1.024 kHz
    # or 2 kHz) is a thousand times larger
    if not (np.isfinite(h["dt"]) and abs(h["dt"] - dt) <= 1e-6 * dt):
        raise RecordError(f"{name}: sample time {token(h['dt'])} s, but the campaign's is {dt!r} s "
                          "(was the rig run at another rate?)")  # fmt: skip
    missing = [c for c in channels if c not in rec.signals]
    unknown = [c for c in rec.signals if c not in channels and c not in allowed]
    if missing or unknown:
        raise RecordError(
            f"{name}: channels {_plain(rec.signals) or '(none)'}; expected {','.join(channels)}"
            + (f" (missing {','.join(missing)})" if missing else "")
            + (f" (unknown {_plain(unknown)})" if unknown else "")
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
