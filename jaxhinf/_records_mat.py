"""The MATLAB reader of untrusted records (``.mat`` v4 to v7): every element a v5 file declares
is checked against the limits before scipy reads it (see :mod:`jaxhinf._records`)."""

from __future__ import annotations

import io
import struct
import zlib

import numpy as np

from ._errors import RecordError, token

# MATLAB v5 class codes -> bytes per element (mxDOUBLE ... mxUINT64)
_MAT_CLASS_BYTES = {6: 8, 7: 4, 8: 1, 9: 1, 10: 2, 11: 2, 12: 4, 13: 4, 14: 8, 15: 8}


def read_mat(name: str, data: bytes, limits) -> dict:
    """The variables of a MATLAB file (v4 to v7), every declared size checked first: the
    top-level elements against the file (:func:`_check_mat5`), then the variables' declared
    shapes (:func:`scipy.io.whosmat` decompresses only their headers) against ``limits`` (the
    ``Limits`` of :mod:`jaxhinf._records`)."""
    import scipy.io

    if data[:10] == b"MATLAB 5.0" and len(data) >= 128:
        _check_mat5(name, data, limits)
    try:
        listing = scipy.io.whosmat(io.BytesIO(data))
    except NotImplementedError:  # scipy's answer to MATLAB v7.3 (HDF5) files
        raise RecordError(f"{name}: cannot read it as a .mat file (a MATLAB v7.3 file); save it "
                          "from MATLAB with save(..., '-v7')") from None  # fmt: skip
    except MemoryError:
        raise RecordError(f"{name}: declares more data than fits in memory") from None
    except Exception as err:  # scipy's parser on arbitrary bytes raises many kinds
        raise _mat_error(name, err) from None
    if limits.max_arrays is not None and len(listing) > limits.max_arrays:
        raise RecordError(f"{name}: {len(listing)} variables, more than the {limits.max_arrays} "
                          f"{limits.what} holds")  # fmt: skip
    if limits.max_elements is not None:
        for var, shape, cls in listing:
            most = limits.max_text if cls == "char" else limits.max_elements
            if int(np.prod(shape, dtype=object)) > most:
                than = f"the {most} characters a field may take" if cls == "char" else limits.what
                raise RecordError(f"{name}: variable {token(var)} declares shape {tuple(shape)}, "
                                  f"more than {than}")  # fmt: skip
    try:
        raw = scipy.io.loadmat(io.BytesIO(data))
    except MemoryError:
        raise RecordError(f"{name}: declares more data than fits in memory") from None
    except Exception as err:
        raise _mat_error(name, err) from None
    return {k: v for k, v in raw.items() if not k.startswith("__")}


def _mat_error(name, err):
    return RecordError(f"{name}: cannot read it as a .mat file ({type(err).__name__}: "
                       f"{token(str(err), 60)}); save it with save(f, ..., '-v7')")  # fmt: skip


def _check_mat5(name, data: bytes, limits) -> None:
    """Walk a MATLAB v5 file's top-level elements and check every declared size against the
    bytes that hold it and against ``limits`` before scipy allocates anything."""
    order = "<" if data[126:128] == b"IM" else ">"
    pos, total, max_bytes = 128, 0, limits.max_bytes
    while pos + 8 <= len(data):
        kind, nbytes = struct.unpack(order + "II", data[pos : pos + 8])
        if nbytes > len(data) - pos - 8:
            raise RecordError(f"{name}: an element at byte {pos} declares {nbytes} bytes, beyond "
                              "the end of the file")  # fmt: skip
        body = data[pos + 8 : pos + 8 + nbytes]
        if kind == 15:  # miCOMPRESSED: the matrix header is at the start of the stream
            try:
                head = zlib.decompressobj().decompress(body, 256)
            except zlib.error:
                raise RecordError(f"{name}: a compressed element at byte {pos} is "
                                  "corrupt") from None  # fmt: skip
            if len(head) >= 8:
                inner, inner_bytes = struct.unpack(order + "II", head[:8])
                if inner == 14:
                    _check_matrix(name, pos, head[8:], order, inner_bytes, limits, compressed=True)
                total += inner_bytes
                if inner_bytes > max_bytes:
                    raise RecordError(f"{name}: a compressed element at byte {pos} declares "
                                      f"{inner_bytes} bytes (more than {max_bytes})")  # fmt: skip
                if inner == 14:  # within max_bytes: the whole matrix, for its parts
                    try:
                        full = zlib.decompressobj().decompress(body, inner_bytes + 8)
                    except zlib.error:
                        raise RecordError(f"{name}: a compressed element at byte {pos} is "
                                          "corrupt") from None  # fmt: skip
                    _check_parts(name, pos, full[8 : 8 + inner_bytes], order)
        else:
            total += nbytes
            if kind == 14:
                _check_matrix(name, pos, body, order, nbytes, limits)
                _check_parts(name, pos, body, order)
        if total > max_bytes:
            raise RecordError(f"{name}: the variables declare more than {max_bytes} bytes")
        pos += 8 + nbytes + (0 if kind == 15 else -nbytes % 8)  # compressed: no padding


def _check_matrix(name, pos, body, order, nbytes, limits, compressed=False):
    """A miMATRIX: array flags, the dimensions, the name. The shape must fit ``limits`` (the
    most telling refusal, so first), a compressed one's bytes ``limits.max_bytes``, and the
    product of the dimensions times the class's element size must fit in the element."""
    if len(body) < 24:
        return
    _, _, flags, _ = struct.unpack(order + "IIII", body[:16])
    dim_kind, dim_bytes = struct.unpack(order + "II", body[16:24])
    if dim_kind != 5 or dim_bytes % 4 or dim_bytes < 8 or len(body) < 24 + dim_bytes:
        # scipy's reader trusts this layout (a dimensions element of 94 bytes crashed it)
        raise RecordError(f"{name}: the variable at byte {pos} has no valid dimensions "
                          "element")  # fmt: skip
    dims = struct.unpack(order + f"{dim_bytes // 4}i", body[24 : 24 + dim_bytes])
    count = int(np.prod([max(d, 0) for d in dims], dtype=object))
    cls = flags & 0xFF
    if limits.max_elements is not None:
        most = limits.max_text if cls == 4 else limits.max_elements  # 4: mxCHAR
        if count > most:
            var = _matrix_name(body, 24 + dim_bytes + (-dim_bytes % 8), order)
            what = f"variable {token(var)}" if var is not None else f"a variable at byte {pos}"
            than = f"the {most} characters a field may take" if cls == 4 else limits.what
            raise RecordError(f"{name}: {what} declares shape {dims}, more than {than}")
    if compressed and nbytes > limits.max_bytes:
        raise RecordError(f"{name}: a compressed element at byte {pos} declares {nbytes} bytes "
                          f"(more than {limits.max_bytes})")  # fmt: skip
    item = _MAT_CLASS_BYTES.get(cls)
    if item is None:
        return  # cells, structs, chars, sparse: their sizes are checked by whosmat's listing
    # MATLAB may store a double matrix in a narrower type (int16, uint8, ...): at least one
    # byte per element is stored; the class's size is what reading it allocates
    if count > nbytes or count * item > limits.max_bytes:
        raise RecordError(f"{name}: a variable at byte {pos} declares dimensions {dims} "
                          f"({count} elements) but its element holds {nbytes} bytes")  # fmt: skip


# MATLAB v5 data types -> bytes per element (miINT8 ... miUINT64)
_MI_BYTES = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 9: 8, 12: 8, 13: 8}


def _subelement(body, at, order):
    """``(type, size, where its data starts, where the next one starts)`` of the sub-element
    at ``at``, or None when its tag does not fit."""
    if len(body) < at + 8:
        return None
    tag, n = struct.unpack(order + "II", body[at : at + 8])
    if tag >> 16:  # small data element: the size in the upper half, the data in 4 bytes
        return tag & 0xFFFF, tag >> 16, at + 4, at + 8
    return tag, n, at + 8, at + 8 + n + (-n % 8)


def _check_parts(name, pos, body, order):
    """The parts of a numeric miMATRIX (flags, dimensions, name, real part, imaginary part when
    the complex flag is set) must each lie inside it and hold what the dimensions declare:
    scipy's reader trusts them (a complex flag without an imaginary part crashed it)."""
    parts, at = [], 0
    while len(parts) < 5:
        part = _subelement(body, at, order)
        if part is None:
            break
        _, size, start, _ = part
        if (start == at + 4 and size > 4) or start + size > len(body):  # scipy trusts sizes
            raise RecordError(f"{name}: part {len(parts) + 1} of the variable at byte {pos} "
                              f"declares {size} bytes, beyond its element")  # fmt: skip
        parts.append(part)
        at = part[3]
    if len(parts) < 3 or parts[0][1] < 8 or parts[1][0] != 5:
        return  # not a numeric matrix scipy reads as one; its own error follows
    flags = struct.unpack(order + "I", body[parts[0][2] : parts[0][2] + 4])[0]
    char = (flags & 0xFF) == 4  # mxCHAR: its data may be UTF-8, -16 or -32 text
    if not char and (flags & 0xFF) not in _MAT_CLASS_BYTES:
        return  # cells, structs, sparse: not records (their errors are scipy's)
    _, size, start, _ = parts[1]
    if start + size > len(body):
        return  # the dimensions are checked by _check_matrix; scipy's own error follows
    dims = struct.unpack(order + f"{size // 4}i", body[start : start + size // 4 * 4])
    count = int(np.prod([max(d, 0) for d in dims], dtype=object))
    needed = 5 if flags & 0x800 else 4  # 0x800: the complex flag
    for k, role in ((3, "real part"), (4, "imaginary part"))[: needed - 3]:
        if len(parts) <= k or parts[k][2] + parts[k][1] > len(body):
            raise RecordError(f"{name}: the variable at byte {pos} has no {role} inside its "
                              "element")  # fmt: skip
        item = _MI_BYTES.get(parts[k][0])
        if char and (item is not None or parts[k][0] in (16, 17, 18)):
            continue  # text: a known type inside the element (UTF-8 has no fixed size)
        if item is None:
            raise RecordError(f"{name}: the {role} of the variable at byte {pos} has data of "
                              f"an unknown type ({parts[k][0]})")  # fmt: skip
        if parts[k][1] != count * item:
            raise RecordError(f"{name}: the {role} of the variable at byte {pos} holds "
                              f"{parts[k][1]} bytes, not the {count} elements of its "
                              "dimensions")  # fmt: skip


def _matrix_name(body, at, order):
    """The array name of a miMATRIX (a miINT8 element, maybe in the small format), or None."""
    if len(body) < at + 8:
        return None
    tag, n = struct.unpack(order + "II", body[at : at + 8])
    if tag >> 16:  # small data element: the size in the upper half, the data in 4 bytes
        kind, n, start = tag & 0xFFFF, tag >> 16, at + 4
    else:
        kind, start = tag, at + 8
    if kind != 1 or n > 4 + (tag >> 16 == 0) * 60 or len(body) < start + n:
        return None
    return body[start : start + n].decode("ascii", "replace")
