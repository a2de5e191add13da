"""MATLAB files: the numbers of a binary ``.mat`` recording as a table of named columns.

Why: published calibration data (hassan2020's ``CalibrationOfLowCostTriaxialInertialSensors*.mat``,
``MobileAccData30orientationRawSample01.mat``) and lab exports come as MAT files. They hold either
one numeric matrix (samples or pose means, one per row; a 3 x N matrix is read as N x 3) or named
variables (``t``/``time``, ``ax``/``ay``/``az``, ``acc`` as N x 3, ``temp`` ...). Both become the
same table a text file gives, so the session reader chooses columns, units and time exactly as it
would for a CSV copy of the same numbers. MAT v5 and v4 are read by ``scipy.io.loadmat`` (imported
only for such files); MAT v7.3 is HDF5, which scipy does not read: it gets a message saying how to
save the file so it can be read (h5py is not worth a dependency for it).

MATLAB does not verify the adler32 checksum that ends each compressed variable of a v5 file, and
some writers get it wrong; scipy does (``zlib.error``). Such a file is read as MATLAB reads it: each
compressed variable is inflated as raw deflate (no checksum), the file rebuilt uncompressed in
memory and handed to scipy, and the note says which variables' checksums did not verify. A
deflate stream that is itself broken (an invalid code, or cut short) is an InputError naming the
variable, as far as its name could be inflated.

A file named ``.mat`` that is text (imu_tk's ``xsens_acc.mat``) is not a MAT file: the caller
only comes here for files that start like one.
"""

from __future__ import annotations

import io
import re
import struct
import zlib
from pathlib import Path

import numpy as np

from calib_engine.support.errors import InputError
from calib_engine.sessions.preamble import rate_of

_V5_MAGIC = re.compile(rb"^MATLAB 5\.0 MAT-file")
_V73_MAGIC = re.compile(rb"^MATLAB 7\.3 MAT-file")
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
_AXES = "xyz"
_MI_COMPRESSED = 15
_MI_MATRIX = 14
_MI_INT8 = 1


def mat_kind(head: bytes) -> str | None:
    """"v5", "v7.3", "v4" or None (not a MAT file) from a file's first bytes (at least 128)."""
    if _V73_MAGIC.match(head) or head[512:520] == _HDF5_MAGIC or head.startswith(_HDF5_MAGIC):
        return "v7.3"
    if _V5_MAGIC.match(head) and head[126:128] in (b"IM", b"MI"):
        return "v5"
    if len(head) >= 20 and b"\x00" in head[:20]:
        # MAT v4: a 20-byte header of int32 (type code, rows, cols, imaginary flag, name length)
        for order in ("<", ">"):
            mopt, rows, cols, imag, namelen = np.frombuffer(head[:20], dtype=f"{order}i4")
            if 0 <= mopt < 5000 and mopt % 10 == 0 and rows >= 0 and cols >= 0 and imag in (0, 1) and 0 < namelen < 64:
                return "v4"
    return None


def _columns_of(name: str, value: np.ndarray, n: int | None) -> list[tuple[str, np.ndarray]]:
    """One variable as named columns of length n: a vector is one column, an N x 3 matrix is
    name_x, name_y, name_z, an N x k matrix name_1 .. name_k."""
    v = np.asarray(value)
    if v.ndim == 2 and 1 in v.shape:
        v = v.reshape(-1)
    if v.ndim == 1:
        return [(name, v)] if n is None or len(v) == n else []
    if v.ndim != 2:
        return []
    if n is not None and v.shape[0] != n and v.shape[1] == n:
        v = v.T
    if n is not None and v.shape[0] != n:
        return []
    labels = [f"{name}_{a}" for a in _AXES] if v.shape[1] == 3 else [f"{name}_{j + 1}" for j in range(v.shape[1])]
    return [(lab, v[:, j]) for j, lab in enumerate(labels)]


def read_mat(path: Path, kind: str) -> tuple[list[str] | None, np.ndarray, str, float | None]:
    """(column names or None, values (n, k) float64, a note on what was read, the sample rate a
    scalar variable such as ``fs`` states) of a MAT file."""
    if kind == "v7.3":
        raise InputError(f"{path}: a MATLAB v7.3 (HDF5) file, which this reader does not open: in MATLAB, "
                         "save it as MAT v7 (save(name, vars..., '-v7')) or export it as CSV (writematrix)")  # fmt: skip
    import scipy.io

    unverified: list[str] = []
    try:
        contents = scipy.io.loadmat(str(path), squeeze_me=False)
    except zlib.error:
        if kind != "v5":
            raise InputError(f"{path}: not a MATLAB {kind} file that can be read (bad compressed data)") from None
        rebuilt, unverified = _inflate_ignoring_checksums(path)
        try:
            contents = scipy.io.loadmat(io.BytesIO(rebuilt), squeeze_me=False)
        except (ValueError, TypeError, OSError, NotImplementedError, zlib.error) as e:
            raise InputError(f"{path}: not a MATLAB {kind} file that can be read ({e})") from None
    except (ValueError, TypeError, OSError, NotImplementedError) as e:
        raise InputError(f"{path}: not a MATLAB {kind} file that can be read ({e})") from None
    checks = (f"; the zlib checksum of {', '.join(repr(v) for v in unverified)} does not verify: read as MATLAB "
              "reads it, ignoring the checksum") if unverified else ""  # fmt: skip
    variables = {k: v for k, v in contents.items() if not k.startswith("__")}
    numeric = {k: v for k, v in variables.items()
               if isinstance(v, np.ndarray) and v.dtype.kind in "fiub" and v.size > 0}  # fmt: skip
    if not numeric:
        found = ", ".join(f"{k} ({type(v).__name__})" for k, v in variables.items()) or "none"
        raise InputError(f"{path}: no numeric variable in this MAT file (variables: {found})")
    scalars = {k: v for k, v in numeric.items() if v.size == 1}
    rate = next((r for k, v in scalars.items() if (r := rate_of([k, repr(float(v.reshape(-1)[0]))], "")) is not None),
                None)  # fmt: skip
    numeric = {k: v for k, v in numeric.items() if v.size > 1}
    matrices = {k: v for k, v in numeric.items() if v.ndim == 2 and min(v.shape) >= 3}
    if len(numeric) == 1 and len(matrices) == 1:
        name, m = next(iter(matrices.items()))
        if m.shape[0] < m.shape[1] and m.shape[0] <= 16:
            m = m.T  # MATLAB keeps a recording as rows of channels: 3 x N is N samples
        return (None, np.ascontiguousarray(m, dtype=float),
                f"MAT {kind} variable {name!r} ({m.shape[0]} x {m.shape[1]}){checks}", rate)  # fmt: skip
    if not numeric:
        raise InputError(f"{path}: no vector or matrix in this MAT file, only scalars ({', '.join(scalars)})")
    lengths = [max(v.shape) for v in numeric.values()]
    n = max(set(lengths), key=lengths.count)  # the common length of the recording's variables
    names: list[str] = []
    cols: list[np.ndarray] = []
    for name, value in numeric.items():
        for label, col in _columns_of(name, value, n):
            names.append(label)
            cols.append(np.asarray(col, dtype=float))
    if len(cols) < 3:
        listing = ", ".join(f"{k} {'x'.join(map(str, v.shape))}" for k, v in numeric.items())
        raise InputError(f"{path}: cannot make a table of samples from the variables of this MAT file ({listing}): "
                         "save one N x 3 (or more) matrix, or vectors of one length (t, ax, ay, az)")  # fmt: skip
    used = sorted({label.rsplit("_", 1)[0] if label not in numeric else label for label in names})
    return names, np.column_stack(cols), f"MAT {kind} variables {', '.join(used)} ({n} rows){checks}", rate


def _matrix_name(element: bytes, order: str) -> str | None:
    """The variable name of an (uncompressed, possibly partial) miMATRIX element, if it is there:
    tag, array flags, dimensions, then the name (miINT8, or a small data element)."""
    try:
        mdtype, _ = struct.unpack(order + "II", element[:8])
        if mdtype != _MI_MATRIX:
            return None
        pos = 8
        for _ in range(2):  # array flags, dimensions
            t, nbytes = struct.unpack(order + "II", element[pos : pos + 8])
            if t >> 16:
                pos += 8
            else:
                pos += 8 + nbytes + (-nbytes % 8)
        t, nbytes = struct.unpack(order + "II", element[pos : pos + 8])
        if t >> 16:  # small data element: size in the upper half, data in the next 4 bytes
            nbytes, t = t >> 16, t & 0xFFFF
            raw = element[pos + 4 : pos + 4 + nbytes]
        else:
            raw = element[pos + 8 : pos + 8 + nbytes]
        if t != _MI_INT8 or len(raw) != nbytes:
            return None
        return raw.decode("latin-1")
    except struct.error:
        return None


def _inflate(data: bytes) -> tuple[bytes, bool, str | None]:
    """Inflate one miCOMPRESSED element's zlib stream as raw deflate, so the adler32 trailer is
    not checked: (what inflated, whether the trailer matched it, the error when the deflate
    stream itself is broken or cut short; then what inflated is the start, for the name)."""
    d = zlib.decompressobj(-zlib.MAX_WBITS)
    try:
        out = d.decompress(data[2:]) + d.flush()  # skip the 2-byte zlib header
    except zlib.error as e:
        return _inflated_prefix(data), False, str(e)
    if not d.eof:
        return out, False, "the compressed data end before the stream does"
    trailer = d.unused_data[:4]
    return out, len(trailer) == 4 and struct.unpack(">I", trailer)[0] == zlib.adler32(out), None


def _inflated_prefix(data: bytes, limit: int = 4096) -> bytes:
    """What a broken deflate stream inflates to before its error, fed in small pieces (the
    variable's name is in its first bytes)."""
    d = zlib.decompressobj(-zlib.MAX_WBITS)
    out = bytearray()
    try:
        for i in range(2, min(len(data), limit), 16):
            out += d.decompress(data[i : i + 16])
    except zlib.error:
        pass
    return bytes(out)


def _inflate_ignoring_checksums(path: Path) -> tuple[bytes, list[str]]:
    """The MAT v5 file at ``path`` rebuilt with every compressed variable inflated (checksums not
    checked), and the names of the variables whose checksum did not verify. An InputError names
    the variable whose deflate stream is broken."""
    buf = path.read_bytes()
    order = "<" if buf[126:128] == b"IM" else ">"
    out = bytearray(buf[:128])
    unverified: list[str] = []
    pos, index = 128, 0
    while pos + 8 <= len(buf):
        mdtype, nbytes = struct.unpack(order + "II", buf[pos : pos + 8])
        body = buf[pos + 8 : pos + 8 + nbytes]
        index += 1
        if mdtype != _MI_COMPRESSED:
            out += buf[pos : pos + 8 + nbytes + (-nbytes % 8)]
            pos += 8 + nbytes + (-nbytes % 8)
            continue
        element, verified, error = _inflate(body)
        name = _matrix_name(element, order)
        what = f"variable {name!r}" if name is not None else f"variable {index} (at byte {pos}, name unreadable)"
        if error is not None or len(body) < nbytes:
            reason = error or "the file ends inside it"
            raise InputError(f"{path}: the compressed data of {what} are corrupt ({reason}); MATLAB cannot read "
                             "it either: export the recording again")  # fmt: skip
        if not verified:
            unverified.append(name if name is not None else f"variable {index}")
        out += element
        pos += 8 + nbytes
    return bytes(out), unverified
