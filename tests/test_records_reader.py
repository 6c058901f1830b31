"""The one reader of untrusted record files (jaxhinf/_records.py), through both of its users:
``jaxhinf.read_io_data`` (what ``jaxhinf estimate`` reads) and the campaign's ``read_signals``.

Every refusal once, each a RecordError (an InputError) naming the file and the position; the
UTF-8 byte-order mark read by both; overflow refused; long values cut to a short token; a
secret planted in a file never in a message; a record path that is a symlink to a system-like
file refused without quoting it.
"""

from __future__ import annotations

import io
import os
import re
import struct
import zipfile

import numpy as np
import pytest
import scipy.io

from jaxhinf import read_io_data as load_io_data
from jaxhinf._campaign._files import read_signals, validate_record, write_signals
from jaxhinf._errors import InputError, RecordError, token
from jaxhinf._records import Limits, read_record

SECRET = "hunter2-SECRET-7f3a"  # planted in files; never in a message
HEADER = "# campaign: c1\n# sequence: 1\n# dt: 0.5\n"


def refused(call, pattern, *args, **kwargs) -> str:
    with pytest.raises(RecordError) as info:
        call(*args, **kwargs)
    msg = str(info.value)
    assert isinstance(info.value, InputError)
    assert re.search(pattern, msg), msg
    assert "\n" not in msg and SECRET not in msg, msg
    return msg


def campaign(path, samples=4, channels=2):
    return read_signals(path, samples, channels)


def estimate(path):
    return load_io_data(path)


def npy_bytes(a=None, header=None, body=b""):
    buf = io.BytesIO()
    if header is None:
        np.save(buf, a, allow_pickle=False)
        return buf.getvalue()
    np.lib.format.write_array_header_1_0(buf, header)
    return buf.getvalue() + body


def zip_of(path, **members):
    with zipfile.ZipFile(path, "w") as z:
        for k, v in members.items():
            z.writestr(f"{k}.npy", v)
    return path


# ----------------------------------------------------------------------------- token


def test_token_escapes_and_cuts():
    assert token("c1") == "'c1'"
    assert token("\x1b[2J\u202e") == r"'\x1b[2J\u202e'"  # a terminal escape, a bidi override
    long = token("x" * 5000)
    assert len(long) < 70 and long.endswith("... (5000 characters)")
    assert token(b"\x00" * 100, limit=10).endswith("(100 characters)")
    assert token(12.5) == "12.5"


# ----------------------------------------------------------------------------- good files


def test_the_bom_is_read_by_both_readers(tmp_path):
    est = tmp_path / "est.csv"
    est.write_bytes(b"\xef\xbb\xbfu,y\r\n" + b"".join(b"%d,%d\r\n" % (k, 2 * k) for k in range(8)))
    d = estimate(est)
    assert d.input == ("u",) and d.y[0, 0].tolist() == [2.0 * k for k in range(8)]
    rec = tmp_path / "rec.csv"
    rec.write_bytes(b"\xef\xbb\xbf" + (HEADER + "y1\n1\n2\n3\n4\n").encode())
    r = campaign(rec)
    assert r.header == {"campaign": "c1", "sequence": 1, "dt": 0.5}
    assert r.signals["y1"].tolist() == [1.0, 2.0, 3.0, 4.0]


@pytest.mark.parametrize("fmt", ["csv", "mat", "npz"])
def test_a_file_object_reads_as_its_path(tmp_path, fmt):
    path = tmp_path / f"r.{fmt}"
    write_signals(path, {"campaign": "c1", "sequence": 3, "dt": 0.25}, {"y1": np.arange(4.0)})
    by_path = campaign(path)
    with open(path, "rb") as f:
        by_file = campaign(f)
    mem = io.BytesIO(path.read_bytes())
    mem.name = f"mem.{fmt}"
    by_mem = campaign(mem)
    for r in (by_file, by_mem):
        assert r.header == by_path.header and r.signals.keys() == by_path.signals.keys()
        np.testing.assert_array_equal(r.signals["y1"], by_path.signals["y1"])
    mem = io.BytesIO(b"x" * 200_000)  # no fileno: the bounded read refuses it
    mem.name = "mem.csv"
    refused(read_signals, r"mem\.csv: more than \d+ bytes", mem, 0, 0)


def test_a_campaign_record_is_a_data_file_for_estimate(tmp_path):
    # the '# dt:' line of a campaign record gives estimate its sample time
    path = tmp_path / "rec.csv"
    write_signals(path, {"campaign": "c1", "sequence": 1, "dt": 0.001},
                  {"u": np.ones(16), "y": np.arange(16.0)})  # fmt: skip
    d = estimate(path)
    assert d.dt == 0.001 and d.u.shape == (1, 1, 16)
    path.write_text("# dt: fast\nu,y\n1,2\n")
    refused(estimate, r"rec\.csv: header field 'dt' must be a number, got 'fast'", path)


# ----------------------------------------------------------------------------- refusals


def test_refusals_of_the_file(tmp_path):
    refused(estimate, r"r\.txt: unsupported file type '\.txt'; expected one of \.npz, \.mat, \.csv",
            tmp_path / "r.txt")  # fmt: skip
    refused(campaign, r"'\(no extension\)'", tmp_path / "r")
    refused(campaign, r"nothere\.csv: no such file", tmp_path / "nothere.csv")
    (tmp_path / "d.csv").mkdir()
    refused(estimate, r"d\.csv: is a directory", tmp_path / "d.csv")
    os.mkfifo(tmp_path / "fifo.csv")  # opened without blocking, then refused
    refused(campaign, r"fifo\.csv: not a regular file", tmp_path / "fifo.csv")
    big = tmp_path / "big.csv"
    big.write_text(HEADER + "y1\n" + "1\n" * 50_000)
    refused(campaign, r"big\.csv: \d+ bytes, more than the file may take", big)
    text = io.StringIO("y1\n1\n")
    text.name = "t.csv"
    refused(read_record, r"t\.csv: the file object is not opened in binary mode", text,
            Limits(max_bytes=100))  # fmt: skip


CSV_REFUSALS = {
    "not utf-8": (b"u,y\n1,2\n\xff\xfe,3\n", r"line 3: not UTF-8 text \(byte 8"),
    "empty": (b"", r"the file is empty; expected a header row of column names"),
    "only comments": (b"# campaign: c1\n\n# x\n", r"no row of column names after the '#' header"),
    "field twice": (b"# dt: 1\n# dt: 2\nu\n1\n", r"line 2: a second 'dt' field \(the first is on line 1\)"),
    "csv error": (b"u" * (2**17 + 10) + b",y\n1,2\n",
                  r"line 1: cannot read the header row as CSV \(field larger than field limit"),
    "too many columns": (b"a,b,c,d\n1,2,3,4\n", r"line 1: 4 columns, more than the 3 a record holds"),
    "unnamed column": (b"u,,y\n1,2,3\n", r"line 1, column 2: a column without a name"),
    "column twice": (b"u,y,u\n1,2,3\n", r"line 1, column 3: .*every column once; 'u' is also column 1"),
    "no header row": (b"1.0,2.0\n3.0,4.0\n", r"line 1: the first row must name the columns"),
    "too many rows": (b"u\n" + b"1\n" * 6, r"6 samples, more than the 5 expected"),
    "values": (b"u,y\n1,2\n\n3\n", r"line 4: 1 values, but the header row names 2 columns"),
    "not a number": (b"u,y\n1,2\n3,oops\n",
                     r"line 3, column 2: cannot read it as a \.csv file \(the samples are not "
                     r"numbers: could not convert string 'oops'\)"),
    "overflow": (b"u,y\n1,2\n3,-1e999\n", r"line 3, column 2: '-1e999' overflows float64"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(CSV_REFUSALS))
def test_csv_refusals_name_the_line(tmp_path, case):
    data, pattern = CSV_REFUSALS[case]
    path = tmp_path / "r.csv"
    path.write_bytes(data)
    limits = Limits(max_bytes=1 << 20, max_elements=5, max_arrays=3)
    refused(read_record, r"^.*r\.csv: " + pattern, path, limits, fields=("dt", "campaign"))


def test_csv_refusals_of_each_user(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("u,y\n")
    refused(estimate, r"r\.csv: no data rows below the header row", path)
    path.write_text("# campaign: c1\n# dt: 1\ny1\n1\n")  # checked before the rows are read
    refused(campaign, r"r\.csv: no 'sequence' field in the header", path)
    path.write_text(HEADER + "y1,y2,y3\n1,2,3\n")
    refused(campaign, r"r\.csv: 3 channels, more than 2", path)
    path.write_text(HEADER.replace("sequence: 1", "sequence: 1.5") + "y1\n1\n")
    refused(campaign, r"header field 'sequence' must be a whole number, got '1\.5'", path)
    path.write_text(HEADER.replace("0.5", "soon") + "y1\n1\n")
    refused(campaign, r"header field 'dt' must be a number of seconds, got 'soon'", path)


def test_npz_refusals(tmp_path):
    lim = Limits(max_bytes=1 << 16, max_elements=8, max_arrays=3, max_text=10,
                 what="a record of 8 samples")  # fmt: skip
    read = lambda path: read_record(path, lim)  # noqa: E731
    with open(tmp_path / "bare.npz", "wb") as f:
        np.save(f, np.ones(3))
    refused(read, r"bare\.npz: a \.npy file \(one unnamed array\), not a \.npz archive",
            tmp_path / "bare.npz")  # fmt: skip
    (tmp_path / "text.npz").write_text("u,y\n1,2\n")
    refused(read, r"cannot read it as a \.npz file \(not a zip archive", tmp_path / "text.npz")
    (tmp_path / "bad.npz").write_bytes(b"PK\x03\x04" + SECRET.encode() * 3)
    refused(read, r"bad\.npz: cannot read it as a \.npz file \(BadZipFile", tmp_path / "bad.npz")
    ones = npy_bytes(np.ones(2))
    path = zip_of(tmp_path / "many.npz", a=ones, b=ones, c=ones, d=ones)
    refused(read, r"many\.npz: 4 arrays, more than the 3 a record of 8 samples holds", path)
    with zipfile.ZipFile(tmp_path / "twice.npz", "w") as z:
        z.writestr("u.npy", ones)
        with pytest.warns(UserWarning, match="Duplicate name"):
            z.writestr("u.npy", ones)
    refused(read, r"twice\.npz: array 'u' is in the archive twice", tmp_path / "twice.npz")
    path = tmp_path / "total.npz"
    np.savez_compressed(path, a=np.zeros(6000), b=np.zeros(6000))  # 96 kB in a few hundred bytes
    refused(read_record, r"total\.npz: the arrays declare more than 65536 bytes", path,
            lim._replace(max_elements=None))  # fmt: skip
    path = zip_of(tmp_path / "notnpy.npz", u=SECRET.encode() * 4)
    refused(read, r"notnpy\.npz: member 'u' is not a \.npy array \(no \.npy header\)", path)
    v3 = bytearray(ones)
    v3[6] = 3
    refused(
        read, r"array 'u' is in \.npy format \(3, 0\)", zip_of(tmp_path / "v3.npz", u=bytes(v3))
    )
    head = (
        b"\x93NUMPY\x01\x00"
        + struct.pack("<H", 48)
        + (b"{'secret': '%s'}" % SECRET.encode()).ljust(47)
        + b"\n"
    )
    refused(
        read, r"array 'u': its \.npy header cannot be read", zip_of(tmp_path / "hd.npz", u=head)
    )
    np.savez(tmp_path / "evil.npz", u=np.array([object()], dtype=object))
    refused(read, r"array 'u' holds Python objects \(it would need pickle", tmp_path / "evil.npz")
    # a shape whose product overflows int64: Python integers, refused by size
    lie = npy_bytes(header={"descr": "<f8", "fortran_order": False, "shape": (2**40, 2**40)})
    refused(read, r"array 'u' declares shape \(1099511627776, 1099511627776\) of float64 "
            r"\(9671406556917033397649408 bytes\) but holds 0 bytes",
            zip_of(tmp_path / "lie.npz", u=lie))  # fmt: skip
    np.savez(tmp_path / "long.npz", u=np.ones(9))
    refused(read, r"array 'u' declares shape \(9,\), more than a record of 8 samples",
            tmp_path / "long.npz")  # fmt: skip
    np.savez(tmp_path / "id.npz", campaign=np.array("c" * 11))
    refused(read, r"array 'campaign' declares 11 characters, more than the 10 a field may take",
            tmp_path / "id.npz")  # fmt: skip


def _save(path, data):
    if path.suffix == ".npz":
        np.savez(path, **data)
    else:
        scipy.io.savemat(path, data)
    return path


@pytest.mark.parametrize("fmt", ["npz", "mat"])
def test_npz_and_mat_refusals_of_the_campaign(tmp_path, fmt):
    head = {"campaign": "c1", "sequence": 1, "dt": 0.5}
    path = tmp_path / f"r.{fmt}"
    refused(campaign, r"variable 'y1' must be one channel, a column or a row vector",
            _save(path, {"y1": np.ones((2, 2)), **head}))  # fmt: skip
    refused(campaign, r"variable 'y1' is not a real numeric array \(<U1\)",
            _save(path, {"y1": np.array(["a", "b"]), **head}))  # fmt: skip
    refused(
        campaign,
        r"3 channels, more than 2",
        _save(path, {"y1": np.ones(4), "y2": np.ones(4), "y3": np.ones(4), **head}),
    )
    refused(campaign, r"header field 'sequence' must be one number or a string",
            _save(path, {"y1": np.ones(4), **head, "sequence": np.ones(2)}))  # fmt: skip
    refused(campaign, r"no 'sequence' field in the header \(a variable 'sequence'\)",
            _save(path, {"y1": np.ones(4), "campaign": "c1", "dt": 0.5}))  # fmt: skip


@pytest.mark.skipif(np.finfo(np.longdouble).max <= np.finfo(np.float64).max,
                    reason="long double is float64 here")  # fmt: skip
def test_an_array_beyond_float64_is_refused_not_made_inf(tmp_path):
    big = np.full(4, np.longdouble(10) ** 400)
    np.savez(tmp_path / "ld.npz", u=np.ones(4), y=big)
    refused(
        estimate, r"ld\.npz: variable 'y' overflows float64 at index \(0,\)", tmp_path / "ld.npz"
    )
    np.savez(tmp_path / "ld.npz", y1=big, campaign="c1", sequence=1, dt=0.5)
    refused(campaign, r"ld\.npz: variable 'y1' overflows float64", tmp_path / "ld.npz")


def _mat(tmp_path, name, data, **kw):
    scipy.io.savemat(tmp_path / name, data, **kw)
    return bytearray((tmp_path / name).read_bytes())


def test_mat_refusals(tmp_path):
    lim = Limits(max_bytes=1 << 16, max_elements=8, max_arrays=3, max_text=10,
                 what="a record of 8 samples")  # fmt: skip
    read = lambda path: read_record(path, lim)  # noqa: E731

    def planted(name, data):
        (tmp_path / name).write_bytes(bytes(data))
        return tmp_path / name

    ok = _mat(tmp_path, "ok.mat", {"u": np.ones(4)}, do_compression=False)
    bad = bytearray(ok)
    struct.pack_into("<I", bad, 132, 2**31)
    refused(read, r"an element at byte 128 declares 2147483648 bytes, beyond the end",
            planted("size.mat", bad))  # fmt: skip
    bad = bytearray(ok)
    struct.pack_into("<ii", bad, 160, 1, 10**6)  # the dimensions
    refused(read_record, r"a variable at byte 128 declares dimensions \(1, 1000000\) \(1000000 "
            r"elements\) but its element holds", planted("dims.mat", bad),
            lim._replace(max_elements=None))  # fmt: skip
    # parts that scipy's reader trusts (each of these, found by fuzzing, crashed the process)
    col = _mat(tmp_path, "col.mat", {"u": np.ones((4, 1))}, do_compression=False)
    for where, value, pattern in (
        (144, 0x806, r"the variable at byte 128 has no imaginary part inside its element"),
        (176, 42, r"the real part of the variable at byte 128 has data of an unknown type \(42\)"),
        (156, 94, r"the variable at byte 128 has no valid dimensions element"),
        (180, 3200, r"part 4 of the variable at byte 128 declares 3200 bytes, beyond its element"),
    ):
        bad = bytearray(col)
        struct.pack_into("<I", bad, where, value)
        refused(read, pattern, planted("part.mat", bad))
    big = _mat(tmp_path, "big.mat", {"u": np.ones((9, 1))}, do_compression=False)
    refused(read, r"variable 'u' declares shape \(9, 1\), more than a record of 8 samples",
            planted("big.mat", big))  # fmt: skip
    bomb = _mat(tmp_path, "bomb.mat", {"u": np.zeros((10**5, 1))}, do_compression=True)
    refused(read, r"variable 'u' declares shape \(100000, 1\), more than a record of 8 samples",
            planted("bomb.mat", bomb))  # fmt: skip
    unbounded = lim._replace(max_elements=None)
    refused(read_record, r"a compressed element at byte 128 declares 800048 bytes \(more than 65536\)",
            tmp_path / "bomb.mat", unbounded)  # fmt: skip
    two = _mat(tmp_path, "two.mat", {"u": np.zeros((5000, 1)), "y": np.zeros((5000, 1))},
               do_compression=True)  # fmt: skip
    refused(read_record, r"two\.mat: the variables declare more than 65536 bytes",
            planted("two.mat", two), unbounded)  # fmt: skip
    corrupt = bytearray(bomb)
    corrupt[136:150] = b"\xff" * 14
    refused(read, r"a compressed element at byte 128 is corrupt", planted("corrupt.mat", corrupt))
    text = _mat(tmp_path, "id.mat", {"campaign": "c" * 11, "u": np.ones(2)})
    refused(read, r"variable 'campaign' declares shape \(1, 11\), more than the 10 characters",
            planted("id.mat", text))  # fmt: skip
    many = _mat(tmp_path, "many.mat", {k: np.ones(2) for k in "abcd"})
    refused(read, r"many\.mat: 4 variables, more than the 3 a record of 8 samples holds",
            planted("many.mat", many))  # fmt: skip
    refused(
        read,
        r"garbage\.mat: cannot read it as a \.mat file \(",
        planted("garbage.mat", b"this is not a MATLAB file at all, " + SECRET.encode() * 8),
    )
    v73 = b"MATLAB 7.3 MAT-file".ljust(116) + b"\x00" * 8 + b"\x00\x02IM" + b"\x00" * 512
    refused(read, r"v73\.mat: cannot read it as a \.mat file \(a MATLAB v7\.3 file\); save it "
            r"from MATLAB with save\(\.\.\., '-v7'\)", planted("v73.mat", v73))  # fmt: skip


# ----------------------------------------------------------------------------- nothing echoed


def test_long_values_are_cut(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text(f"# campaign: {'x' * 4990}{SECRET}\n# sequence: 1\n# dt: 0.5\ny1\n1\n2\n3\n4\n")
    rec = campaign(path)
    msg = refused(validate_record, r"a record of campaign 'x{20,}\.\.\. \(5009 characters\), not of "
                  r"this campaign 'c1'", "r.csv", rec, campaign="c1", sequence=1, dt=0.5,
                  channels=("y1",), allowed=(), n_samples=4)  # fmt: skip
    assert len(msg) < 200
    name = "z" * 5000
    path.write_text(f"{HEADER}y1,{name}\n1,2\n2,2\n3,3\n4,4\n")
    msg = refused(validate_record, r"\(unknown 'z{20,}\.\.\. \(5000 characters\)\)", "r.csv",
                  campaign(path), campaign="c1", sequence=1, dt=0.5, channels=("y1",),
                  allowed=(), n_samples=4)  # fmt: skip
    assert len(msg) < 250
    np.savez(tmp_path / "long.npz", **{name: np.ones(3)})
    msg = refused(load_io_data, r"default 'u' is not in the file; .* 'z{20,}\.\.\. \(5000",
                  tmp_path / "long.npz")  # fmt: skip
    assert len(msg) < 400


def test_a_secret_in_a_file_is_never_in_a_message(tmp_path):
    path = tmp_path / "r.csv"
    cases = [  # each refused by both readers; the secret where a message might quote it
        (f"# note: {SECRET}\nu,y\n1,2\n3,{'9' * 40}{SECRET}\n", r"column 2: .* string of 59 char"),
        (f"u,y\n1,2\n3,x{SECRET}xxxxx\n", r"column 2: .* string of 25 characters"),
        (f"u,y,{'w' * 40}{SECRET}\n1,2,oops\n", r"column 3: .* string 'oops'"),
        (f"u,y\n1,2\n3,4,{SECRET}\n", r"3 values, but the header row names 2 columns"),
        (f"u,y{SECRET}\n\x00\x01,\x1b[2J{SECRET}\n", r"column 1: .* string '\\x00\\x01'"),
        (f"u,y\n1,2\n3,{SECRET}{'9' * 999}\n", r"column 2: .* string of 1018 characters"),
    ]
    for text, pattern in cases:
        for head, read in (("", estimate), (HEADER, lambda p: campaign(p, 8, 3))):
            path.write_text(head + text)
            msg = refused(read, pattern, path)
            assert "\x1b" not in msg and "\x00" not in msg, msg


def test_a_symlink_to_a_system_file_is_refused_without_quoting_it(tmp_path):
    system = tmp_path / "etc"
    system.mkdir()
    passwd = system / "passwd"  # what /etc/passwd looks like, with a planted secret
    lines = ["root:x:0:0:root:/root:/bin/bash",
             f"daemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin:{SECRET}",
             f"admin:{SECRET}:1000:1000:Admin:/home/admin:/bin/bash"]  # fmt: skip
    passwd.write_text("\n".join(lines) + "\n")
    for ext in ("csv", "npz", "mat"):
        link = tmp_path / f"rec-0001.{ext}"
        link.symlink_to(passwd)
        for read in (campaign, estimate):
            with pytest.raises(RecordError) as info:
                read(link)
            msg = str(info.value)
            assert msg.startswith(str(link)), msg
            assert SECRET not in msg and not any(ln in msg for ln in lines), msg
            assert not any(part in msg for part in ("root:x", "/bin/bash", "nologin")), msg
