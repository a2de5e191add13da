"""The body of a text table parsed into float columns: numpy's strict C parser on 1 MiB chunks of
whole lines, the exact per-line parser for chunks it refuses (so errors name their line and
both paths agree), the optional pyarrow parser for long bodies; bad rows counted and named.

The chunk size and the per-line-only switch are parameters of ``_parse_body`` (and of
``read_session``), so tests and benchmarks tune them without patching this module.
"""

from __future__ import annotations

import io
import math
import os
import re
import threading
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence
import numpy as np
from calib_engine.sessions import arrow_csv as csv_fast
from calib_engine.sessions.layout import _Layout, _quote, _split, _to_float
from calib_engine.sessions.spill import NeedsMemory, Spill, SpilledArray, is_spilled


_CHUNK_BYTES = 1 << 20  # 1 MiB per numpy parse: as fast as 2 MiB, and half the buffers of a long read


_DECIMAL_COMMA = bytes.maketrans(b",", b".")


@dataclass
class _Problem:
    line: int
    message: str


class _Body:
    """Parsed rows, kept by groups of columns: ``groups`` is a list of (file column indices, array
    (n, len(indices)) float; NaN in text columns), so a long recording keeps only the columns it
    needs, each group contiguous (the accelerometer's three as one (n, 3) array). ``text`` holds
    text columns by index, and each row's 1-based line number is in ``lines`` (built only when a
    message needs it)."""

    def __init__(self, groups: list[tuple[tuple[int, ...], np.ndarray]], segments: list[tuple[int, int | np.ndarray]],
                 text: dict[int, list[str]], problems: list[_Problem], last_line: int) -> None:  # fmt: skip
        self.groups = groups
        self._where = {c: (g, k) for g, (cols, _) in enumerate(groups) for k, c in enumerate(cols)}
        self._segments = segments  # (rows, first line of consecutive lines | explicit line numbers)
        self._lines: np.ndarray | None = None
        self.text = text
        self.problems = problems
        self.truncated: list[_Problem] = []
        self.last_line = last_line  # number of lines in the file

    def __len__(self) -> int:
        return len(self.groups[0][1]) if self.groups else 0

    def col(self, j: int) -> np.ndarray:
        """File column ``j`` as a 1-D view."""
        g, k = self._where[j]
        return self.groups[g][1][:, k]

    def cols(self, js: Sequence[int]) -> np.ndarray:
        """File columns ``js`` as (n, len(js)): the group itself when it is exactly those columns."""
        for cols, arr in self.groups:
            if cols == tuple(js):
                return arr
        return np.column_stack([self.col(j) for j in js]) if js else np.empty((len(self), 0))

    @property
    def values(self) -> np.ndarray:
        """All columns (n, ncols), when all were kept as one group."""
        if len(self.groups) != 1:
            raise ValueError("the body kept only some columns")
        return self.groups[0][1]

    def owns(self, j: int) -> bool:
        """Whether column ``j`` is a group of its own (a contiguous array the reader may hand out)."""
        return len(self.groups[self._where[j][0]][0]) == 1

    @property
    def lines(self) -> np.ndarray:
        if self._lines is None:
            parts = [np.arange(seg, seg + n, dtype=np.int64) if isinstance(seg, int) else seg
                     for n, seg in self._segments]  # fmt: skip
            self._lines = np.concatenate(parts) if parts else np.empty(0, dtype=np.int64)
        return self._lines

    def last_row_line(self) -> int:
        n, seg = self._segments[-1]
        return seg + n - 1 if isinstance(seg, int) else int(seg[-1])

    def drop(self, idx: np.ndarray) -> None:
        if any(is_spilled(arr) for _, arr in self.groups):
            self._drop_last(idx)
            return
        keep = np.ones(len(self), dtype=bool)
        keep[idx] = False
        lines = self.lines[keep]
        self.groups = [(cols, arr[keep]) for cols, arr in self.groups]
        self._segments, self._lines = [(len(lines), lines)], lines
        for j, vals in self.text.items():
            self.text[j] = [v for v, k in zip(vals, keep) if k]

    def _drop_last(self, idx: np.ndarray) -> None:
        """``drop`` of rows kept on disk: only the last rows (an unterminated last line) can go
        without rewriting the files; any other row is NeedsMemory."""
        n, gone = len(self), np.unique(idx)  # sorted
        k = len(gone)
        if not np.array_equal(gone, np.arange(n - k, n)):
            raise NeedsMemory("rows to drop in the middle of a recording kept on disk")
        self.groups = [(cols, arr.truncated(n - k)) for cols, arr in self.groups]
        segments, left = [], n - k
        for rows, seg in self._segments:
            take = min(rows, left)
            if take:
                segments.append((take, seg if isinstance(seg, int) else seg[:take]))
            left -= take
        self._segments, self._lines = segments, None
        for j, vals in self.text.items():
            self.text[j] = vals[: n - k]


class _SpillRows:
    """``_Rows`` that keeps each group of columns in a file of a Spill instead of in memory."""

    def __init__(self, spill: Spill, keep: list[tuple[int, ...]]) -> None:
        self.keep = keep
        self.writers = [spill.writer(len(cols)) for cols in keep]

    def add_columns(self, columns: Sequence[np.ndarray]) -> None:
        for cols, w in zip(self.keep, self.writers):
            w.add(np.column_stack([columns[c] for c in cols]))

    def add(self, vals: np.ndarray) -> None:
        for cols, w in zip(self.keep, self.writers):
            w.add(vals[:, list(cols)])

    def done(self) -> list[tuple[tuple[int, ...], SpilledArray]]:
        return [(cols, w.done()) for cols, w in zip(self.keep, self.writers)]


def _loadtxt_exact(src: bytes, delim: str | None, nlines: int, ncols: int) -> np.ndarray | None:
    """numpy's C loadtxt on whole lines, strict: every line must hold ``ncols`` numbers, so a
    short row and a long row can never cancel out; None when it refuses."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # "input contained no data" too
            vals = np.loadtxt(io.BytesIO(src), delimiter=delim, comments=None, ndmin=2, dtype=float)
    except (ValueError, UserWarning, DeprecationWarning):
        return None
    return vals if vals.shape == (nlines, ncols) else None


def _without_field_quotes(chunk: bytes, delim: str | None) -> bytes | None:
    """The chunk with its double quotes deleted, when every quote touches a field's edge (a
    delimiter, a blank or a line end on one side: ``"1.5","2.5"``), which is what the line parser
    strips; None when a quote sits inside a field (``1"5``: the line parser decides those)."""
    a = np.frombuffer(chunk, np.uint8)
    inner = a > 32  # neither blank nor a line end nor the delimiter
    if delim is not None:
        inner &= a != ord(delim)
    if (inner[:-2] & (a[1:-1] == 34) & inner[2:]).any():
        return None
    return chunk.translate(None, b'"')


def _fast_chunk(chunk: bytes, ncols: int, nlines: int, delim: str | None, decimal_comma: bool) -> np.ndarray | None:
    """Parse an all-numeric chunk of whole lines with numpy, or None when it needs the line parser.

    Only ASCII chunks (any other byte is either not UTF-8, which the line parser reports, or not
    part of a number), and only by numpy's strict loadtxt, which checks the field count of every
    line: first on the chunk as it is, then, for what it refuses, with quotes around fields and
    one trailing delimiter per line removed (what the line parser strips too). Anything else
    (blank or comment lines, bad rows) goes to the exact per-line parser, so both paths always
    reach the same verdict.
    """
    if not chunk.isascii():
        return None
    src = chunk.translate(_DECIMAL_COMMA) if decimal_comma else chunk
    vals = _loadtxt_exact(src, delim, nlines, ncols)
    if vals is not None:
        return vals
    if b'"' in src:
        src = _without_field_quotes(src, delim)
        if src is None:
            return None
    if delim is not None:
        d = delim.encode()
        src = src.replace(d + b"\n", b"\n")
        if src.endswith(d):
            src = src[:-1]
    return _loadtxt_exact(src, delim, nlines, ncols)


def _fast_text_chunk(chunk: bytes, lay: _Layout, nlines: int) -> tuple[np.ndarray, dict[int, list[str]]] | None:
    """A chunk of a file with text columns (e.g. imucal's part labels) by two C loadtxt passes,
    or None for the per-line parser. Only for a real delimiter, which every line must hold exactly
    ``ncols - 1`` times (loadtxt with usecols ignores extra fields), and UTF-8 text."""
    if lay.delimiter is None or lay.decimal_comma or b'"' in chunk or b"'" in chunk:
        return None  # quotes: the line parser strips them from every field, loadtxt does not
    try:
        text = chunk.decode("utf-8")
    except UnicodeDecodeError:
        return None
    d = lay.delimiter.encode()
    if chunk.count(d) != nlines * (lay.ncols - 1):
        return None
    marks = np.flatnonzero(np.frombuffer(chunk, np.uint8) == d[0])
    nl = np.flatnonzero(np.frombuffer(chunk, np.uint8) == 10)
    ends = nl if len(nl) == nlines else np.concatenate((nl, [len(chunk)]))
    if len(ends) != nlines or not (np.diff(np.searchsorted(marks, ends), prepend=0) == lay.ncols - 1).all():
        return None
    num_cols = [j for j in range(lay.ncols) if lay.numeric[j]]
    text_cols = [j for j in range(lay.ncols) if not lay.numeric[j]]
    opts = dict(delimiter=lay.delimiter, comments=None, ndmin=2)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            nums = np.loadtxt(io.StringIO(text), usecols=num_cols, dtype=float, **opts)
            txt = np.loadtxt(io.StringIO(text), usecols=text_cols, dtype=str, **opts)
    except (ValueError, UserWarning, DeprecationWarning):
        return None
    if nums.shape != (nlines, len(num_cols)) or txt.shape != (nlines, len(text_cols)):
        return None
    vals = np.full((nlines, lay.ncols), np.nan)
    vals[:, num_cols] = nums
    return vals, {j: [v.strip() for v in txt[:, k].tolist()] for k, j in enumerate(text_cols)}


def _slow_chunk(
    chunk: bytes, line0: int, lay: _Layout, path: Path
) -> tuple[list[list[float]], list[int], dict[int, list[str]], list[_Problem]]:
    """The per-line parser: exact, names each bad line."""
    rows: list[list[float]] = []
    lines: list[int] = []
    text: dict[int, list[str]] = {j: [] for j, num in enumerate(lay.numeric) if not num}
    problems: list[_Problem] = []
    all_numeric = all(lay.numeric)
    what = "numbers" if all_numeric else "fields"
    parts = chunk.split(b"\n")
    if chunk.endswith(b"\n"):
        parts.pop()
    for k, raw in enumerate(parts):
        ln = line0 + k
        try:
            s = raw.decode("utf-8").strip()
        except UnicodeDecodeError as e:
            problems.append(_Problem(ln, f"not UTF-8 text (byte {e.start + 1} is 0x{raw[e.start]:02x})"))
            continue
        if not s or s.startswith("#"):
            continue
        fields = _split(s, lay.delimiter)
        if len(fields) != lay.ncols:
            problems.append(_Problem(ln, f"expected {lay.ncols} {what}, got {len(fields)} ({_quote(s)})"))
            continue
        row: list[float] = []
        bad = None
        for j, f in enumerate(fields):
            if lay.numeric[j]:
                try:
                    row.append(_to_float(f, lay.decimal_comma))
                except ValueError:
                    bad = j
                    break
            else:
                row.append(math.nan)
        if bad is not None:
            label = f"field {bad + 1}" + (f" ({lay.names[bad]!r})" if lay.names else "")
            problems.append(_Problem(ln, f"{label}: {_quote(fields[bad])} is not a number"))
            continue
        for j in text:
            text[j].append(fields[j])
        rows.append(row)
        lines.append(ln)
    return rows, lines, text, problems


try:  # numpy's switch for the MADV_HUGEPAGE it asks for on large arrays (NUMPY_MADVISE_HUGEPAGE at import)
    from numpy._core.multiarray import _set_madvise_hugepage
except ImportError:  # numpy 1.x
    try:
        from numpy.core.multiarray import _set_madvise_hugepage
    except ImportError:
        _set_madvise_hugepage = None


_HUGEPAGE_LOCK = threading.Lock()


def _empty_small_pages(shape: tuple[int, int]) -> np.ndarray:
    """``np.empty`` without numpy's transparent-huge-page request: the output of a long read is
    written once, front to back, and on a kernel that defragments for such requests (the default
    ``defrag=madvise``) each 2 MB fault can stall: measured here, filling 1.15 GB of output took
    3.2 s of page faults with it and 0.4 s without (a 10 h read: 10.9 s -> 6.3 s wall)."""
    if _set_madvise_hugepage is None:
        return np.empty(shape)
    with _HUGEPAGE_LOCK:
        was = _set_madvise_hugepage(False)
        try:
            return np.empty(shape)
        finally:
            _set_madvise_hugepage(was)


class _Rows:
    """Growing output arrays, one per group of kept columns; memory only for the rows read.

    The first size is an estimate from the file size; beyond it the arrays are grown in place
    (``ndarray.resize``: a large block is remapped, not copied) and cut to the rows at the end.
    """

    def __init__(self, keep: list[tuple[int, ...]], rows: int) -> None:
        self.keep = keep
        self.arrays = [_empty_small_pages((max(rows, 16), len(cols))) for cols in keep]
        self.filled = 0

    def _room(self, m: int) -> None:
        if self.filled + m > len(self.arrays[0]):
            size = max(self.filled + m, int(len(self.arrays[0]) * 1.25) + 1024)
            for arr in self.arrays:
                arr.resize((size, arr.shape[1]), refcheck=False)

    def add_columns(self, columns: Sequence[np.ndarray]) -> None:
        """Rows given as one array per file column (the block parser's row groups)."""
        m = len(columns[0])
        self._room(m)
        for cols, arr in zip(self.keep, self.arrays):
            for k, c in enumerate(cols):
                arr[self.filled : self.filled + m, k] = columns[c]
        self.filled += m

    def add(self, vals: np.ndarray) -> None:
        m = len(vals)
        self._room(m)
        for cols, arr in zip(self.keep, self.arrays):
            if len(cols) == vals.shape[1] and cols == tuple(range(len(cols))):
                arr[self.filled : self.filled + m] = vals
            else:
                for k, c in enumerate(cols):
                    arr[self.filled : self.filled + m, k] = vals[:, c]
        self.filled += m

    def done(self) -> list[tuple[tuple[int, ...], np.ndarray]]:
        for arr in self.arrays:
            arr.resize((self.filled, arr.shape[1]), refcheck=False)
        return list(zip(self.keep, self.arrays))


def _count_newlines(chunk: bytes) -> int:
    a = np.frombuffer(chunk, np.uint8)
    step = _CHUNK_BYTES  # numpy on 1 MiB slices: 3x bytes.count, and a small temporary
    return sum(int(np.count_nonzero(a[i : i + step] == 10)) for i in range(0, len(a), step))


def _parse_body(chunks, lay: _Layout, path: Path, keep: list[tuple[int, ...]], rows: int,
                blocks: csv_fast.ArrowBlocks | None = None, *, chunk_bytes: int | None = None,
                line_by_line: bool = False, spill: Spill | None = None) -> tuple[_Body, bool]:  # fmt: skip
    """Parse the data lines, given as ``chunks`` of whole lines (the last may lack its newline),
    into the groups of columns ``keep``; returns the body and whether the last chunk ended with a
    newline. With ``blocks`` (a long all-numeric file), each chunk is first offered to that
    multi-threaded parser; a chunk it refuses is parsed as below, ``chunk_bytes`` (default
    1 MiB) at a time. ``line_by_line`` sends every chunk to the exact per-line parser (no numpy
    fast path): the reference the fast paths are tested against. With ``spill`` the rows go to
    its files instead of memory (``sessions.spill``: the same values)."""
    chunk_bytes = chunk_bytes or _CHUNK_BYTES
    all_numeric = all(lay.numeric)
    out = _Rows(keep, rows) if spill is None else _SpillRows(spill, keep)
    segments: list[tuple[int, int | np.ndarray]] = []
    text: dict[int, list[str]] = {j: [] for j, num in enumerate(lay.numeric) if not num}
    problems: list[_Problem] = []
    line0 = lay.body_line
    ends_with_newline = True

    def numpy_or_exact(chunk: bytes, newlines: int, nlines: int) -> None:
        vals = None
        if all_numeric and not line_by_line:
            vals = _fast_chunk(chunk, lay.ncols, nlines, lay.delimiter, lay.decimal_comma)
        elif not all_numeric and not line_by_line and (got := _fast_text_chunk(chunk, lay, nlines)) is not None:
            vals, ctext = got
            for j, vals_j in ctext.items():
                text[j].extend(vals_j)
        if vals is not None:
            out.add(vals)
            segments.append((nlines, line0))
        else:
            crows, lines, ctext, cprob = _slow_chunk(chunk, line0, lay, path)
            if crows:
                out.add(np.asarray(crows, dtype=float).reshape(len(crows), lay.ncols))
                segments.append((len(lines), np.asarray(lines, dtype=np.int64)))
            for j, vals_j in ctext.items():
                text[j].extend(vals_j)
            problems.extend(cprob)

    for chunk in chunks:
        if not chunk:
            continue
        newlines = _count_newlines(chunk)
        ends_with_newline = chunk.endswith(b"\n")
        nlines = newlines + (0 if ends_with_newline else 1)
        groups = blocks.parse(chunk, nlines) if blocks is not None else None
        if groups is not None:
            for columns in groups:
                out.add_columns(columns)
            segments.append((nlines, line0))
            line0 += newlines
        elif blocks is None:
            numpy_or_exact(chunk, newlines, nlines)
            line0 += newlines
        else:  # refused by the block parser: its lines 1 MiB at a time, as for any file
            for piece in _line_chunks(chunk, (), chunk_bytes):
                newlines = _count_newlines(piece)
                nlines = newlines + (0 if piece.endswith(b"\n") else 1)
                numpy_or_exact(piece, newlines, nlines)
                line0 += newlines
        chunk = groups = piece = None  # not held while the next chunk is read and parsed
    last_line = line0 - 1 if ends_with_newline else line0
    return _Body(out.done(), segments, text, problems, last_line), ends_with_newline


def _line_chunks(pending: bytes, more, size: int | None = None) -> Iterator[bytes]:
    """Chunks of whole lines of about ``size`` bytes (default ``_CHUNK_BYTES``; the last one may
    lack its newline)."""
    size = size or _CHUNK_BYTES
    while len(pending) >= size and (nl := pending.find(b"\n", size - 1)) >= 0:
        yield pending[: nl + 1]
        pending = pending[nl + 1 :]
    if pending.endswith(b"\n"):
        yield pending
        pending = b""
    for block in more:
        if not pending and block.endswith(b"\n") and len(block) <= 2 * size:
            yield block  # the common case: a block of whole lines, passed on without a copy
            del block  # not held while the next one is read
            continue
        pending = pending + block if pending else block
        while len(pending) >= size:
            nl = pending.find(b"\n", size - 1)
            if nl < 0:
                break
            yield pending[: nl + 1]
            pending = pending[nl + 1 :]
    while len(pending) >= size and (nl := pending.find(b"\n", size - 1)) >= 0:
        yield pending[: nl + 1]
        pending = pending[nl + 1 :]
    if pending:
        yield pending
