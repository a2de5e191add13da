"""MATLAB files: the numbers of a binary ``.mat`` recording as a table of named columns.

Why: published calibration data (hassan2020's ``CalibrationOfLowCostTriaxialInertialSensors*.mat``,
``MobileAccData30orientationRawSample01.mat``) and lab exports come as MAT files. They hold either
one numeric matrix (samples or pose means, one per row; a 3 x N matrix is read as N x 3) or named
variables (``t``/``time``, ``ax``/``ay``/``az``, ``acc`` as N x 3, ``temp`` ...). Both become the
same table a text file gives, so the session reader chooses columns, units and time exactly as it
would for a CSV copy of the same numbers. MAT v5 and v4 are read by ``scipy.io.loadmat`` (imported
only for such files); MAT v7.3 is HDF5, which scipy does not read: it gets a message saying how to
save the file so it can be read (h5py is not worth a dependency for it).

A file named ``.mat`` that is text (imu_tk's ``xsens_acc.mat``) is not a MAT file: the caller
only comes here for files that start like one.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .errors import InputError
from .session_preamble import rate_of

_V5_MAGIC = re.compile(rb"^MATLAB 5\.0 MAT-file")
_V73_MAGIC = re.compile(rb"^MATLAB 7\.3 MAT-file")
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
_AXES = "xyz"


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

    try:
        contents = scipy.io.loadmat(str(path), squeeze_me=False)
    except (ValueError, TypeError, OSError, NotImplementedError) as e:
        raise InputError(f"{path}: not a MATLAB {kind} file that can be read ({e})") from None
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
                f"MAT {kind} variable {name!r} ({m.shape[0]} x {m.shape[1]})", rate)  # fmt: skip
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
    return names, np.column_stack(cols), f"MAT {kind} variables {', '.join(used)} ({n} rows)", rate
