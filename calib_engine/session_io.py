"""Session files: read recordings into a ``Recording``, write them as samples arrive.

Reading (``read_session``) understands the DESIGN.md session format and the common text
layouts of real recordings (the files in ../shared/realdata):

- UTF-8 text (a BOM is ignored), LF, CRLF or CR line endings;
- optional leading ``# key: value`` metadata lines (device, url, units, lsb_per_g, rate_hz,
  gravity, started, ...); other leading ``#`` lines are comments, except that the last one is
  taken as the header when it names as many columns as the data have (``# time tx ty tz ...``);
- an optional header row (recognised by a field that is not a number);
- fields separated by commas, semicolons (then a decimal comma is accepted), tabs or runs of
  whitespace, recognised from the first data lines unless ``delimiter`` is given.

What happens to bad rows (decided here, relied on by ``record`` and ``calibrate``):

- the last line of a file that does not end with a newline, when it has the wrong number of
  fields or a field that is not a number, is the remnant of a crash: it is skipped with a
  ``SessionWarning``; in a file accelcal wrote (``# format: accelcal.session``), whose lines
  always end with a newline, an unterminated last line is always skipped, because its last
  number may have been cut short. Zero bytes at the end of a file (an unclean shutdown) are
  dropped the same way;
- any other bad row (wrong field count, a field that is not a number, not UTF-8, a NaN or
  infinite t, ax, ay or az; a NaN temperature means "not measured" and is kept) is an
  ``InputError`` naming the file, the line and what is wrong, unless ``skip_bad_rows=True``,
  which skips such rows, warns with their count and records the first line numbers in
  ``metadata["read.skipped_lines"]``;
- blank lines and ``#`` comment lines between the data rows are ignored;
- a time column that goes backwards is an error naming the line (ignore the column with
  ``time_column=False`` and give ``rate_hz``; on the command line ``--time-column none --rate R``);
  so is one that repeats its value in more than 1 % of the steps (a clock coarser than the
  sample interval, e.g. whole seconds: detection could not know the rate); rarer repeats are
  kept with a ``SessionWarning``;
- a file with no time column that looks like a table of pose means (at most 500 rows whose
  consecutive rows point in clearly different directions, or columns named ``*mean*``) is an
  error pointing to ``read_pose_means`` / ``accelcal calibrate --means`` rather than asking for
  a sample rate.

Messages name the command-line option only (``--skip-bad-rows``; the keyword argument is the
same name in snake_case): the technician reads them from ``accelcal`` or the window.

The common all-numeric case is parsed in 1 MiB chunks of whole lines by numpy's strict C parser
(``np.loadtxt``; quotes around fields and trailing delimiters removed first when it refuses the
chunk as it is), with the exact per-line parser only for chunks that fail it, so errors still
name their line and both paths always agree (tests/test_session_fast_exact.py). Long files (a
body of 32 MiB or more, one delimiter character) are offered first, 2 MiB at a time, to
pyarrow's multi-threaded CSV parser (``csv_fast``) where the optional pyarrow is installed
(``accelcal[fast-csv]``), which hands back every block it is not sure of (tests/test_csv_fast.py). The file is streamed: with ``extra_columns=False`` only time,
acceleration and temperature are kept, about 32 bytes a sample. ``accelcal bench session_io``
prints the speeds.

The reader adds a few notes to ``Recording.metadata`` under the reserved ``read.`` prefix
(``read.columns``, ``read.units_source``, ``read.time_source``, ``read.delimiter``,
``read.header``, ``read.skipped_lines``); the writers never write keys with that prefix.

Writing: ``SessionWriter`` appends formatted batches while recording (a background thread
hands them to the OS and fsyncs at least every ``flush_interval_s``, so a crash leaves a
valid prefix); ``write_session`` writes a whole ``Recording`` atomically. Numbers are written
with Python's shortest round-trip repr unless ``precision`` is given, so reading back gives
the same floats.
"""

from __future__ import annotations

import atexit
import configparser
import hashlib
import io
import math
import os
import re
import threading
import warnings
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator, Mapping, Sequence

import numpy as np

from . import csv_fast
from .atomic import write_text_atomic
from .column_choice import choose_accelerometer, time_columns
from .mat_reader import mat_kind, read_mat
from .errors import InputError
from .recording import STANDARD_GRAVITY, Recording
from .session_preamble import find_preamble

FORMAT_NAME = "accelcal.session"
READ_PREFIX = "read."  # metadata keys the reader adds; never written back
DEFAULT_COLUMNS = ("t", "ax", "ay", "az")

_CHUNK_BYTES = 1 << 20  # 1 MiB per numpy parse: as fast as 2 MiB, and half the buffers of a long read
_DECIMAL_COMMA = bytes.maketrans(b",", b".")
_SNIFF_LINES = 8  # data lines looked at to recognise the delimiter
_PREAMBLE_LINES = 40  # leading content lines looked at to find a preamble above the header
_MAX_LISTED = 5  # bad lines quoted in a message
_MAX_REPEATED_TIME = 0.01  # more zero time steps than this fraction: the time column is too coarse


class SessionWarning(UserWarning):
    """Something in a session file was skipped or assumed; the message says what and where."""


ColumnRef = str | int

# ----------------------------------------------------------------------------------------------
# units and column names


_UNIT_ALIASES = {
    "g": "g",
    "gs": "g",
    "gee": "g",
    "m/s^2": "m/s^2",
    "m/s2": "m/s^2",
    "m/s**2": "m/s^2",
    "m/s/s": "m/s^2",
    "ms^-2": "m/s^2",
    "ms-2": "m/s^2",
    "m*s^-2": "m/s^2",
    "mps2": "m/s^2",
    "mss": "m/s^2",
    "m/sec^2": "m/s^2",
    "m/sec2": "m/s^2",
    "counts": "counts",
    "count": "counts",
    "lsb": "counts",
    "raw": "counts",
    "adc": "counts",
    "a.u.": "counts",
    "au": "counts",
    "digits": "counts",
}


def normalize_units(text: str) -> str:
    """Map a unit spelling ("G", "m/s2", "mps2", "LSB", "raw", ...) to "g", "m/s^2" or "counts"."""
    key = str(text).strip().lower().replace(" ", "")
    if key in _UNIT_ALIASES:
        return _UNIT_ALIASES[key]
    raise InputError(
        f"unknown units {text!r}: use g, m/s^2 or counts (raw ADC counts; give --lsb-per-g when known)"
    )


_TIME_SCALES = {
    "": 1.0, "s": 1.0, "sec": 1.0, "secs": 1.0, "seconds": 1.0,
    "ms": 1e-3, "msec": 1e-3, "millis": 1e-3,
    "us": 1e-6, "usec": 1e-6, "micros": 1e-6, "\u00b5s": 1e-6,
    "ns": 1e-9, "nsec": 1e-9, "nanos": 1e-9,
}  # fmt: skip
_TIME_BASES = (
    "timestamp|elapsedtime|unixtime|epochtime|hosttime|sensortime|systime|seconds|second"
    "|elapsed|epoch|stamp|time|secs|sec|ts|t"
)
_RE_TIME = re.compile(rf"^(?:{_TIME_BASES})(?P<scale>seconds|millis|micros|nanos|msec|usec|nsec|sec|ms|us|ns|s)?$")
_INDEX_KEYS = frozenset(
    "n i idx index sample samples nsample nsamples samplen sampleno samplenr samplenum samplenumber"
    " sampleindex sampleidx seq seqno sequence counter cnt frame frameno framenumber packet packetno"
    " row rownumber".split()
)
_TEMP_KEYS = frozenset(
    "temp temperature tempc temperaturec tempdegc temperaturedegc imutemp imutemperature dietemp"
    " sensortemp degc celsius".split()
)
_ACC_PRE = (
    "accelerometer|acceleration|linearacceleration|linacc|imuaccel|imuacc|rawaccel|rawacc"
    "|accelraw|accraw|accel|acc"
)
_ACC_PRE_SET = frozenset(_ACC_PRE.split("|"))
_RE_ACC_AXIS_LAST = re.compile(
    rf"^(?P<pre>{_ACC_PRE}|a|raw|t|)(?P<ax>[xyz])(?P<suf>raw|mean|avg|counts|mps2|ms2|g|)$"
)
_RE_ACC_AXIS_FIRST = re.compile(rf"^(?P<ax>[xyz])(?P<pre>{_ACC_PRE}|mean|avg|a)$")


def _name_key(name: str) -> tuple[str, str | None]:
    """A column name reduced to lowercase letters and digits, and any bracketed unit in it.

    "acc_x [m/s^2]" -> ("accx", "m/s^2"), "x_mean (g)" -> ("xmean", "g"), "t[s]" -> ("t", "s").
    """
    s = name.strip().strip("\"'").lower()
    unit = None
    m = re.search(r"[\[(]([^\])]*)[\])]", s)
    if m:
        unit = m.group(1).strip()
        s = s[: m.start()] + s[m.end() :]
    return re.sub(r"[^a-z0-9]", "", s), unit


def _time_scale_of(name: str) -> float | None:
    """Seconds per unit when ``name`` names a time column ("t", "time_ms", "time (us)"), else None."""
    key, unit = _name_key(name)
    m = _RE_TIME.match(key)
    if not m:
        return None
    scale = _TIME_SCALES.get(m.group("scale") or "", 1.0)
    if unit is not None:
        u = unit.lower().replace(" ", "")
        if u in _TIME_SCALES and u:
            scale = _TIME_SCALES[u]
    return scale


def _acc_triplets(names: Sequence[str], prefer_means: bool = False) -> list[tuple[int, tuple[int, int, int], str]]:
    """Groups of three columns named like one accelerometer's x, y, z, best first.

    Each entry is (rank, (ix, iy, iz), description); rank 0 is an explicit accelerometer name
    (acc_x, accel_x, ...), then ax.., raw_x.., tx.. (as in imu_tk-style logs), plain x..; with
    ``prefer_means`` names like x_mean come first (pose-mean tables).
    """
    groups: dict[tuple, dict[str, int]] = {}
    dup: set[tuple] = set()
    for i, name in enumerate(names):
        key, _ = _name_key(name)
        for form, rx in (("last", _RE_ACC_AXIS_LAST), ("first", _RE_ACC_AXIS_FIRST)):
            m = rx.match(key)
            if not m:
                continue
            gk = (form, m.group("pre"), m.groupdict().get("suf") or "")
            axes = groups.setdefault(gk, {})
            if m.group("ax") in axes:
                dup.add(gk)
            axes[m.group("ax")] = i
    out: list[tuple[int, tuple[int, int, int], str]] = []
    for gk, axes in groups.items():
        if gk in dup or set(axes) != {"x", "y", "z"}:
            continue
        _, pre, suf = gk
        is_mean = pre in ("mean", "avg") or suf in ("mean", "avg")
        if prefer_means and is_mean:
            rank = -1
        elif is_mean:
            rank = 5
        elif pre in _ACC_PRE_SET:
            rank = 0
        else:
            rank = {"a": 1, "raw": 2, "t": 3, "": 4}[pre]
        idx = (axes["x"], axes["y"], axes["z"])
        out.append((rank, idx, ", ".join(names[j] for j in idx)))
    out.sort(key=lambda g: (g[0], g[1]))
    unique, seen = [], set()
    for g in out:  # "x_mean" matches as both axis-first and axis-last: one group
        if g[1] not in seen:
            seen.add(g[1])
            unique.append(g)
    return unique


# ----------------------------------------------------------------------------------------------
# the file layout: metadata, header, delimiter


@dataclass
class _Layout:
    meta: dict[str, str]
    meta_lines: dict[str, int]
    names: list[str] | None  # header names, or None when the file has no header
    header_line: int | None
    ncols: int
    delimiter: str | None  # None: runs of whitespace
    decimal_comma: bool
    numeric: list[bool]  # per column: does the first data row hold a number there
    body_start: int  # byte offset of the first data line
    body_line: int  # its 1-based line number
    first_data: list[str]
    skip_hint: int | None = None  # --skip-rows that would start at the table, when not guessed
    preamble: str | None = None  # what was skipped as a preamble above the table
    mat: str | None = None  # a binary MATLAB file: which variables were read


def _split(line: str, delimiter: str | None) -> list[str]:
    """Fields of one (stripped) line; a trailing delimiter does not make an empty last field."""
    if delimiter is None:
        return [f.strip("\"'") for f in line.split()]
    parts = [p.strip().strip("\"'") for p in line.split(delimiter)]
    if len(parts) > 1 and parts[-1] == "":
        parts.pop()
    return parts


def _to_float(text: str, decimal_comma: bool) -> float:
    return float(text.replace(",", ".") if decimal_comma else text)


def _is_number(text: str, decimal_comma: bool = False) -> bool:
    try:
        _to_float(text, decimal_comma)
        return True
    except ValueError:
        return False


def _delimiter_name(d: str | None) -> str:
    return {None: "whitespace", ",": "comma", ";": "semicolon", "\t": "tab"}.get(d, repr(d))


def _sniff_delimiter(lines: list[str]) -> str | None:
    """The first of ; , tab found in every sample line, else None (runs of whitespace).

    Semicolons come first because a semicolon file may use decimal commas. A bad row among
    the sample lines does not change the choice; the body parser reports it by line.
    """
    for cand in (";", ",", "\t"):
        if all(cand in s for s in lines):
            return cand
    return None


_META_RE = re.compile(r"^#\s*([A-Za-z_][A-Za-z0-9_.\-/ ]*?)\s*:\s?(.*)$")


def _decode_line(raw: bytes, path: Path, line_no: int) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(
            f"{path}: line {line_no}: not UTF-8 text (byte {e.start + 1} is 0x{raw[e.start]:02x})"
        ) from None


def _scan_layout(buf: bytes, path: Path, delimiter: str | None, skip_rows: int) -> _Layout:
    """Read the leading lines: metadata, comments, header, and the first data lines."""
    pos = 0
    line_no = 0
    n = len(buf)

    def next_line() -> tuple[int, int, bytes] | None:
        nonlocal pos, line_no
        if pos >= n:
            return None
        end = buf.find(b"\n", pos)
        end = n if end < 0 else end
        start = pos
        pos = end + 1
        line_no += 1
        return line_no, start, buf[start:end]

    for _ in range(skip_rows):
        if next_line() is None:
            break

    meta: dict[str, str] = {}
    meta_lines: dict[str, int] = {}
    last_comment: tuple[int, str] | None = None
    first: tuple[int, int, str] | None = None
    while (item := next_line()) is not None:
        ln, start, raw = item
        s = _decode_line(raw, path, ln).strip()
        if not s:
            continue
        if s.startswith("#"):
            m = _META_RE.match(s)
            if m:
                meta[m.group(1).strip()] = m.group(2).strip()
                meta_lines[m.group(1).strip()] = ln
                last_comment = None
            else:
                last_comment = (ln, s[1:].strip())
            continue
        first = (ln, start, s)
        break
    if first is None:
        raise InputError(f"{path}: no sample rows (only {line_no} line(s) of metadata, comments or blanks)")

    # The first content lines decide the preamble, the delimiter and whether there is a header.
    sample: list[tuple[int, int, str]] = [first]
    while len(sample) < _PREAMBLE_LINES and (item := next_line()) is not None:
        ln, start, raw = item
        try:
            s = raw.decode("utf-8").strip()
        except UnicodeDecodeError:
            break  # the body parser reports it with its line number
        if s and not s.startswith("#"):
            sample.append((ln, start, s))
    if delimiter is None:
        later = [s for _, _, s in sample[len(sample) // 2 :]]
        pre_delim = _sniff_delimiter(later[:_SNIFF_LINES])
    else:
        pre_delim = None if delimiter in (" ", "whitespace", "space") else delimiter
    pre = find_preamble([s for _, _, s in sample], lambda s: _split(s, pre_delim), _is_number)
    skip_hint = sample[pre.table_start][0] - 1 if pre.table_start > pre.lines else None
    preamble_note = None
    if not skip_rows and pre.lines:
        skipped = sample[: pre.lines]
        if pre.rate is not None and "rate_hz" not in meta:
            meta["rate_hz"] = repr(pre.rate)
            meta_lines["rate_hz"] = skipped[pre.rate_index][0]
        preamble_note = (f"line{'s' if len(skipped) > 1 else ''} {skipped[0][0]}"
                         + (f"-{skipped[-1][0]}" if len(skipped) > 1 else "") + " skipped as a preamble: "
                         + "; ".join(_quote(s, 30) for _, _, s in skipped[:3]) + ("; ..." if len(skipped) > 3 else ""))
        if pre.rate is not None:
            preamble_note += f" (rate {pre.rate:g} Hz from line {skipped[pre.rate_index][0]})"
        sample = sample[pre.lines :]
    sample = sample[: _SNIFF_LINES + 1]

    if delimiter is None:
        # Sniff on rows after a textual first row (the header) when there are any.
        data_like = [s for _, _, s in sample[1:]] or [sample[0][2]]
        delim = _sniff_delimiter(data_like[:_SNIFF_LINES])
        if delim is None and len(sample) > 1:  # e.g. a header and one cut-short data line
            delim = _sniff_delimiter([sample[0][2]])
    else:
        delim = None if delimiter in (" ", "whitespace", "space") else delimiter
        if delim is not None and delim not in ("\t", ",", ";") and len(delim) != 1:
            raise InputError(f"--delimiter must be one character (or 'whitespace'), got {delimiter!r}")

    first_fields = _split(sample[0][2], delim)
    text_at = [j for j, f in enumerate(first_fields) if not _is_number(f, delim == ";")]
    # A header has a text field where the next row has a number (a text column stays text).
    is_header = bool(text_at)
    if text_at and len(sample) > 1:
        nxt = _split(sample[1][2], delim)
        if len(nxt) == len(first_fields):
            is_header = any(_is_number(nxt[j], delim == ";") for j in text_at)
    names: list[str] | None = None
    header_line: int | None = None
    if is_header:
        if len(sample) < 2:
            raise InputError(f"{path}: line {sample[0][0]}: a header row but no sample rows after it")
        names = first_fields
        header_line = sample[0][0]
    rows = sample[1:] if is_header else sample
    counts = [len(_split(s, delim)) for _, _, s in rows]
    # The number of columns: the header's when some sample line agrees (or there is only one,
    # maybe cut short), else the most common field count; one bad early row does not decide it.
    if names is not None and (len(names) in counts or len(rows) == 1):
        ncols = len(names)
    else:
        ncols = max(counts, key=lambda c: (counts.count(c), -counts.index(c)))
    data = next((r for r, c in zip(rows, counts) if c == ncols), rows[0])
    data_fields = _split(data[2], delim)
    decimal_comma = delim == ";" and any("," in f for f in data_fields)
    if names is None and last_comment is not None:
        cand = _split(last_comment[1], delim)
        if len(cand) == ncols and not all(_is_number(f) for f in cand):
            names, header_line = cand, last_comment[0]
    hint = _skip_hint_text(skip_hint)
    if names is not None and len(names) != ncols:
        raise InputError(
            f"{path}: line {header_line}: the header names {len(names)} columns but line {data[0]} has "
            f"{ncols} {_delimiter_name(delim)}-separated fields{hint}"
        )
    if len(data_fields) != ncols:
        data_fields = (data_fields + [""] * ncols)[:ncols]  # the only data line is cut short
    if names is not None:
        names = _unique_names(names)
    if ncols < 3:
        raise InputError(
            f"{path}: line {data[0]}: {ncols} {_delimiter_name(delim)}-separated field(s); a session needs at "
            "least 3 (ax, ay, az)" + (hint or ("" if delimiter else "; pass --delimiter if the file uses another one"))
        )
    numeric = [_is_number(f, decimal_comma) or f == "" for f in data_fields]
    return _Layout(meta, meta_lines, names, header_line, ncols, delim, decimal_comma, numeric,
                   rows[0][1], rows[0][0], data_fields, skip_hint, preamble_note)  # fmt: skip


def _skip_hint_text(skip_hint: int | None) -> str:
    """The way out when lines above the table were not recognised as a preamble."""
    if not skip_hint:
        return ""
    lines = "line 1 is" if skip_hint == 1 else f"lines 1-{skip_hint} are"
    return f"; if {lines} a preamble above the table, pass --skip-rows {skip_hint}"


def _unique_names(names: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for i, name in enumerate(names):
        base = name or f"col{i}"
        k = seen.get(base, 0)
        seen[base] = k + 1
        out.append(base if k == 0 else f"{base}_{k}")
    return out


# ----------------------------------------------------------------------------------------------
# the body: numbers, fast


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
        keep = np.ones(len(self), dtype=bool)
        keep[idx] = False
        lines = self.lines[keep]
        self.groups = [(cols, arr[keep]) for cols, arr in self.groups]
        self._segments, self._lines = [(len(lines), lines)], lines
        for j, vals in self.text.items():
            self.text[j] = [v for v, k in zip(vals, keep) if k]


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


def _quote(s: str, limit: int = 60) -> str:
    return repr(s if len(s) <= limit else s[:limit] + "...")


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
                blocks: csv_fast.ArrowBlocks | None = None) -> tuple[_Body, bool]:  # fmt: skip
    """Parse the data lines, given as ``chunks`` of whole lines (the last may lack its newline),
    into the groups of columns ``keep``; returns the body and whether the last chunk ended with a
    newline. With ``blocks`` (a long all-numeric file), each chunk is first offered to that
    multi-threaded parser; a chunk it refuses is parsed as below, 1 MiB at a time."""
    all_numeric = all(lay.numeric)
    out = _Rows(keep, rows)
    segments: list[tuple[int, int | np.ndarray]] = []
    text: dict[int, list[str]] = {j: [] for j, num in enumerate(lay.numeric) if not num}
    problems: list[_Problem] = []
    line0 = lay.body_line
    ends_with_newline = True

    def numpy_or_exact(chunk: bytes, newlines: int, nlines: int) -> None:
        vals = None
        if all_numeric:
            vals = _fast_chunk(chunk, lay.ncols, nlines, lay.delimiter, lay.decimal_comma)
        elif (got := _fast_text_chunk(chunk, lay, nlines)) is not None:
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
            for piece in _line_chunks(chunk, (), _CHUNK_BYTES):
                newlines = _count_newlines(piece)
                nlines = newlines + (0 if piece.endswith(b"\n") else 1)
                numpy_or_exact(piece, newlines, nlines)
                line0 += newlines
        chunk = groups = piece = None  # not held while the next chunk is read and parsed
    last_line = line0 - 1 if ends_with_newline else line0
    return _Body(out.done(), segments, text, problems, last_line), ends_with_newline


# ----------------------------------------------------------------------------------------------
# reading


@dataclass
class _Table:
    path: Path
    sha256: str
    layout: _Layout
    body: _Body
    skipped: list[_Problem]


class _Source:
    """A text file read in blocks of whole lines, as the reader sees it: its SHA-256 taken on the
    way (by a helper thread: hashlib releases the GIL, so it costs the parse no time on a second
    core), a UTF-8 BOM dropped, CR and CRLF line ends made LF, zero bytes at the very end counted
    and dropped (an unclean shutdown), any other zero byte an error naming its line."""

    def __init__(self, path: Path, f) -> None:
        self.path, self.f = path, f
        self.size = os.fstat(f.fileno()).st_size
        self.sha = hashlib.sha256()
        self._hasher = None
        self._hashed = None
        if self.size > 4 * _CHUNK_BYTES:  # a thread is worth starting for long files only
            from concurrent.futures import ThreadPoolExecutor

            self._hasher = ThreadPoolExecutor(max_workers=1, thread_name_prefix="accelcal-sha256")
        self.block_bytes = _CHUNK_BYTES  # bytes per read (raised for a file read by csv_fast)
        self.in_place = False  # read blocks into bytearrays (csv_fast takes any buffer)
        self.zeros = 0  # zero bytes held back: trailing so far
        self.offset = 0  # raw bytes read so far
        self.last = b""  # the last byte handed out
        self._first, self._cr, self.eof = True, False, False

    def digest(self) -> str:
        if self._hashed is not None:
            self._hashed.result()
        return self.sha.hexdigest()

    def close(self) -> None:
        if self._hasher is not None:
            self._hasher.shutdown(wait=True)

    def _zero_byte(self, at: int) -> InputError:
        """The error for a zero byte at raw offset ``at`` (its line counted only now)."""
        self.f.seek(0)
        line = self.f.read(at).count(b"\n") + 1
        return InputError(f"{self.path}: line {line}: a zero byte: this is not a text session file")

    def _read_block(self) -> bytes | bytearray:
        """The next ``block_bytes`` and the rest of the line they end in (a CR-only file: at most
        1 MiB more). Blocks of a file read by csv_fast are read into a bytearray, which the line's
        rest extends in place: no copy of the block (bytes are immutable: ``+=`` copies it)."""
        if not self.in_place:
            raw = self.f.read(self.block_bytes)
            return raw + self.f.readline(1 << 20) if raw and not raw.endswith(b"\n") else raw
        buf = bytearray(self.block_bytes)
        n = self.f.readinto(buf)
        if n < len(buf):
            del buf[n:]
        if buf and not buf.endswith(b"\n"):
            buf += self.f.readline(1 << 20)
        return buf

    def blocks(self):
        while True:
            raw = self._read_block()
            if not raw:
                break
            start, self.offset = self.offset, self.offset + len(raw)
            if self._hasher is not None:
                if self._hashed is not None:
                    self._hashed.result()  # one block in flight: memory stays bounded on a busy machine
                self._hashed = self._hasher.submit(self.sha.update, raw)
            else:
                self.sha.update(raw)
            b = raw
            if self._first:
                self._first = False
                if b.startswith(b"\xef\xbb\xbf"):
                    b = b[3:]
            if self._cr:
                b, self._cr = b"\r" + b, False
            if b.endswith(b"\r"):
                b, self._cr = b[:-1], True
            if b"\r" in b:
                b = b.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
            if self.zeros and b.strip(b"\x00"):
                raise self._zero_byte(start - self.zeros)
            stripped = b.rstrip(b"\x00") if b.endswith(b"\x00") else b  # (a bytearray's rstrip always copies)
            if b"\x00" in stripped:
                raise self._zero_byte(start + raw.index(b"\x00"))
            self.zeros += len(b) - len(stripped)
            if stripped:
                self.last = stripped[-1:]
                yield stripped
            raw = b = stripped = None  # hold no block while the next one is read
        if self._cr:
            self._cr = False
            self.last = b"\n"
            yield b"\n"
        self.eof = True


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


_HEAD_BYTES = 1 << 20  # the leading part looked at for the layout (grown when it holds no data row)


def _read_table(path: str | os.PathLike, *, delimiter: str | None, skip_rows: int | None,
                skip_bad_rows: bool, plan=None) -> _Table:  # fmt: skip
    """Read a text (or MAT) table. ``plan(layout)`` may name the groups of columns to keep
    (e.g. [(1, 2, 3), (0,)]) so a long recording holds only those; default: all columns."""
    path = Path(path)
    try:
        f = open(path, "rb")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, not a session file") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None
    try:
        with f:
            kind = mat_kind(f.read(600))
            if kind is not None:
                return _read_mat_table(path, kind)
            f.seek(0)
            src = _Source(path, f)
            try:
                return _read_text_table(path, src, delimiter, skip_rows, skip_bad_rows, plan)
            finally:
                src.close()
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None


def _read_text_table(path: Path, src: _Source, delimiter: str | None, skip_rows: int | None, skip_bad_rows: bool,
                     plan) -> _Table:  # fmt: skip
    blocks = src.blocks()
    parts: list[bytes] = []
    have = 0
    want = _HEAD_BYTES
    while True:
        for b in blocks:
            parts.append(b)
            have += len(b)
            if have >= want:
                break
        buf = b"".join(parts)
        parts = [buf]
        head = buf if src.eof else buf[: buf.rfind(b"\n") + 1]
        try:
            lay = _scan_layout(head, path, delimiter, int(skip_rows or 0))
            break
        except InputError:
            if src.eof:
                raise
            want *= 4  # the data rows start further down: look at more
    keep = plan(lay) if plan is not None else None
    keep = keep or [tuple(range(lay.ncols))]
    body_bytes = len(buf) - lay.body_start
    if src.eof:
        rows = buf.count(b"\n", lay.body_start) + 1
    else:
        per_row = body_bytes / max(1, buf.count(b"\n", lay.body_start))
        rows = int((src.size - lay.body_start) / per_row * 1.02) + 1024
    fast = None
    if all(lay.numeric):
        fast = csv_fast.parser_for(lay.ncols, lay.delimiter, lay.decimal_comma, src.size - lay.body_start)
    size = None
    if fast is not None:
        size = src.block_bytes = csv_fast.BLOCK_BYTES
        src.in_place = True
    body, _ = _parse_body(_line_chunks(buf[lay.body_start :], blocks, size), lay, path, keep, rows, fast)
    del buf, parts, head
    digest = src.digest()
    zeros = src.zeros
    skipped: list[_Problem] = []
    unterminated = src.last != b"\n"
    last_line = body.last_line
    problems = body.problems
    if unterminated and problems and problems[-1].line == last_line:
        body.truncated.append(_Problem(last_line, f"truncated last line skipped ({problems[-1].message})"))
        problems = problems[:-1]
    elif (unterminated and lay.meta.get("format", "").startswith(FORMAT_NAME) and len(body)
          and body.last_row_line() == last_line):  # fmt: skip
        body.truncated.append(_Problem(last_line, "unterminated last line of an accelcal session skipped "
                                                  "(its last number may be cut short)"))  # fmt: skip
        body.drop(np.array([len(body) - 1]))
    if zeros:
        body.truncated.append(_Problem(last_line, f"{zeros} zero byte(s) at the end of the file dropped "
                                                  "(an unclean shutdown)"))  # fmt: skip
    if problems and not skip_bad_rows:
        p = problems[0]
        more = f" (and {len(problems) - 1} more bad row(s))" if len(problems) > 1 else ""
        hint = _skip_hint_text(lay.skip_hint) if lay.skip_hint and p.line <= lay.skip_hint else ""
        raise InputError(f"{path}: line {p.line}: {p.message}{more}{hint}; fix the file or pass --skip-bad-rows "
                         "to skip bad rows")  # fmt: skip
    skipped.extend(problems)
    for p in body.truncated:
        warnings.warn(f"{path}: line {p.line}: {p.message}", SessionWarning, stacklevel=3)
    if problems:
        listed = ", ".join(str(p.line) for p in problems[:_MAX_LISTED])
        warnings.warn(f"{path}: skipped {len(problems)} bad row(s) (lines {listed}"
                      f"{', ...' if len(problems) > _MAX_LISTED else ''}): first: {problems[0].message}",
                      SessionWarning, stacklevel=3)  # fmt: skip
    skipped.extend(body.truncated)
    if len(body) == 0:
        why = f" (line {skipped[0].line}: {skipped[0].message})" if skipped else ""
        raise InputError(f"{path}: no sample rows could be read{why}")
    return _Table(path, digest, lay, body, skipped)


def _read_mat_table(path: Path, kind: str) -> _Table:
    """A MAT file as the table a text copy of its numbers gives (rows numbered from 1)."""
    names, values, note, rate = read_mat(path, kind)
    if "does not verify" in note:
        warnings.warn(f"{path}: {note.split('; ', 1)[1]}", SessionWarning, stacklevel=3)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    n, k = values.shape
    if n == 0:
        raise InputError(f"{path}: no sample rows ({note})")
    if k < 3:
        raise InputError(f"{path}: {note}: {k} column(s); a session needs at least 3 (ax, ay, az)")
    meta: dict[str, str] = {"rate_hz": repr(rate)} if rate is not None else {}
    lay = _Layout(meta, {"rate_hz": 1} if rate is not None else {}, _unique_names(names) if names else None,
                  None, k, None, False, [True] * k, 0, 1, [repr(float(v)) for v in values[0]], mat=note)  # fmt: skip
    body = _Body([(tuple(range(k)), values)], [(n, 1)], {}, [], n)
    return _Table(path, digest, lay, body, [])


def _resolve_column(ref: ColumnRef, lay: _Layout, path: Path, what: str) -> int:
    if isinstance(ref, bool):
        raise InputError(f"{what} column must be a name or an index, got {ref!r}")
    if isinstance(ref, (int, np.integer)):
        i = int(ref)
        if -lay.ncols <= i < lay.ncols:
            return i % lay.ncols
        raise InputError(
            f"{path}: {what} column index {i} is out of range: the file has {lay.ncols} columns (0..{lay.ncols - 1})"
        )
    ref = str(ref).strip()
    if ref.lstrip("-").isdigit():
        return _resolve_column(int(ref), lay, path, what)
    if lay.names is None:
        raise InputError(f"{path}: {what} column {ref!r} asked by name, but the file has no header row; "
                         f"give column indices 0..{lay.ncols - 1} instead (e.g. --columns 1,2,3)")  # fmt: skip
    if ref in lay.names:
        return lay.names.index(ref)
    lowered = [n.lower() for n in lay.names]
    if lowered.count(ref.lower()) == 1:
        return lowered.index(ref.lower())
    keys = [_name_key(n)[0] for n in lay.names]
    k = _name_key(ref)[0]
    if keys.count(k) == 1:
        return keys.index(k)
    raise InputError(f"{path}: no column named {ref!r} for {what}; the columns are {_list_columns(lay)}")


def _list_columns(lay: _Layout) -> str:
    if lay.names is None:
        return f"{lay.ncols} unnamed columns (0..{lay.ncols - 1}); first row: {', '.join(lay.first_data)}"
    return ", ".join(f"{i} {n!r}" for i, n in enumerate(lay.names))


@dataclass
class _Choice:
    time: int | None = None
    time_kind: str = "none"  # "time", "index" or "none"
    time_scale: float = 1.0
    acc: tuple[int, int, int] = (0, 1, 2)
    temp: int | None = None
    notes: list[str] = field(default_factory=list)
    evidence: str | None = None  # why the acceleration columns were taken, when chosen by their numbers


def _parse_columns_option(columns) -> list[ColumnRef]:
    if isinstance(columns, str):
        columns = [c for c in re.split(r"[,\s]+", columns) if c]
    refs = list(columns)
    if len(refs) not in (3, 4):
        raise InputError(f"--columns takes 3 entries (ax,ay,az) or 4 (t,ax,ay,az), got {len(refs)}: {refs!r}")
    return refs


def _choose_columns(lay: _Layout, path: Path, columns, time_column, time_scale: float | None,
                    values: np.ndarray, units: str | None = None, lsb_per_g: float | None = None) -> _Choice:  # fmt: skip
    ch = _Choice()
    names = lay.names
    if time_column is True:
        time_column = None
    if isinstance(time_column, str) and time_column.strip().lower() in ("", "none", "false", "off"):
        time_column = False
    refs = _parse_columns_option(columns) if columns is not None else None
    if refs is not None and len(refs) == 4:
        if time_column is not None and time_column is not False:
            raise InputError("give the time column as the first of 4 --columns entries or as --time-column, "
                             "not both")
        time_column, refs = refs[0], refs[1:]

    # accelerometer columns
    if refs is not None:
        acc = tuple(_resolve_column(r, lay, path, "acceleration") for r in refs)
        ch.notes.append("acceleration from columns=")
    elif names is not None:
        groups = _acc_triplets(names)
        if groups and (len(groups) == 1 or groups[0][0] < groups[1][0]):
            acc = groups[0][1]
        elif groups:
            tied = [g[2] for g in groups if g[0] == groups[0][0]]
            raise InputError(f"{path}: line {lay.header_line}: several column groups look like the accelerometer "
                             f"({'; '.join(tied)}); choose one with --columns")  # fmt: skip
        else:
            rest = [i for i, n in enumerate(names) if lay.numeric[i] and _time_scale_of(n) is None
                    and _name_key(n)[0] not in _INDEX_KEYS and _name_key(n)[0] not in _TEMP_KEYS]  # fmt: skip
            if len(rest) == 3:
                acc = (rest[0], rest[1], rest[2])
                ch.notes.append("the only 3 numeric data columns taken as ax, ay, az")
            else:
                raise InputError(f"{path}: line {lay.header_line}: cannot tell which columns hold the accelerometer "
                                 f"(no names like ax/acc_x/x; {len(rest)} numeric candidates); the columns are "
                                 f"{_list_columns(lay)}; choose them with --columns x,y,z by name or index")  # fmt: skip
    elif lay.ncols == 3:
        acc = (0, 1, 2)
    else:
        acc, time_column = _headerless_columns(lay, path, values, time_column, units, lsb_per_g, ch)
    if refs is not None and names is None and time_column is None and lay.ncols > 3:
        clocks = [j for j in _time_columns_of(lay, values) if j not in acc]
        if clocks:
            time_column = clocks[0]
            ch.notes.append(f"column {clocks[0]} taken as t (it never goes backwards)")
    for i in acc:
        if not lay.numeric[i]:
            raise InputError(f"{path}: line {lay.body_line}: {_col_label(lay, i)} chosen for acceleration holds "
                             f"{lay.first_data[i]!r}, not a number; the columns are {_list_columns(lay)}")  # fmt: skip
    if len(set(acc)) != 3:
        raise InputError(f"{path}: the acceleration columns must be 3 different columns, got {acc}")
    ch.acc = acc  # type: ignore[assignment]

    # time column
    if time_column is False:
        ch.time_kind = "none"
        ch.notes.append("time column ignored (--time-column none)")
    elif time_column is not None:
        ch.time = _resolve_column(time_column, lay, path, "time")
        ch.time_kind = "time"
        if names is not None:
            key = _name_key(names[ch.time])[0]
            if key in _INDEX_KEYS:
                ch.time_kind = "index"
            else:
                ch.time_scale = _time_scale_of(names[ch.time]) or 1.0
    elif names is not None:
        for i, n in enumerate(names):
            if i in acc or not lay.numeric[i]:
                continue
            scale = _time_scale_of(n)
            if scale is not None:
                ch.time, ch.time_kind, ch.time_scale = i, "time", scale
                break
        if ch.time is None:
            for i, n in enumerate(names):
                if i not in acc and lay.numeric[i] and _name_key(n)[0] in _INDEX_KEYS:
                    ch.time, ch.time_kind = i, "index"
                    break
    if ch.time is not None:
        if ch.time in acc:
            raise InputError(f"{path}: {_col_label(lay, ch.time)} cannot be both time and acceleration")
        if not lay.numeric[ch.time]:
            raise InputError(f"{path}: line {lay.body_line}: the time column {_col_label(lay, ch.time)} holds "
                             f"{lay.first_data[ch.time]!r}, not a number")  # fmt: skip
    if time_scale is not None:
        if ch.time_kind != "time":
            raise InputError("--time-scale needs a time column; the file has none (or it was ignored)")
        ch.time_scale = float(time_scale)

    # temperature
    if names is not None:
        for i, n in enumerate(names):
            if i not in acc and i != ch.time and lay.numeric[i] and _name_key(n)[0] in _TEMP_KEYS:
                ch.temp = i
                break
    return ch


def _time_columns_of(lay: _Layout, values: np.ndarray) -> list[int]:
    """Numeric columns that could be the clock, strict ones first (see column_choice.time_columns)."""
    numeric = [j for j in range(lay.ncols) if lay.numeric[j]]
    return [numeric[k] for k in time_columns(values[:, numeric])]


def _headerless_columns(lay: _Layout, path: Path, values: np.ndarray, time_column, units: str | None,
                        lsb_per_g: float | None, ch: _Choice) -> tuple[tuple[int, int, int], ColumnRef | None]:  # fmt: skip
    """The accelerometer triplet (and the clock, unless ``time_column`` is given) of a headerless
    file with more than 3 columns, chosen by what the numbers do (calib_engine.column_choice)."""
    clocks = _time_columns_of(lay, values) if time_column is None else []
    if time_column is None and clocks:
        time_column = clocks[0]
        ch.notes.append(f"column {clocks[0]} taken as t (it never goes backwards)")
    skip = set()
    if time_column is not None and time_column is not False:
        skip.add(_resolve_column(time_column, lay, path, "time"))
    rest = [j for j in range(lay.ncols) if lay.numeric[j] and j not in skip]
    if len(rest) == 3:
        return (rest[0], rest[1], rest[2]), time_column
    if len(rest) < 3:
        raise InputError(f"{path}: no header and only {len(rest)} numeric column(s) besides the time: choose the "
                         f"acceleration columns with --columns x,y,z (0-based indices); {_list_columns(lay)}")  # fmt: skip
    found, why = choose_accelerometer(values, rest, units, lsb_per_g)
    if found is None:
        raise InputError(f"{path}: no header, and {why}: choose the acceleration columns with --columns x,y,z "
                         f"(0-based indices); {_list_columns(lay)}")  # fmt: skip
    ch.notes.append(why)
    ch.evidence = why
    return found, time_column


def _col_label(lay: _Layout, i: int) -> str:
    """How messages name column ``i``: "'acc_x'" with a header, "column 2" without."""
    return repr(lay.names[i]) if lay.names else f"column {i}"


def _meta_float(lay: _Layout, key: str, path: Path) -> float | None:
    if key not in lay.meta or lay.meta[key] == "":
        return None
    m = re.match(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)", lay.meta[key])
    if not m:
        raise InputError(f"{path}: line {lay.meta_lines[key]}: {key} {lay.meta[key]!r} is not a number")
    return float(m.group(1))


def _sidecar(path: Path) -> tuple[dict[str, str], str | None, str]:
    """What the tyrex phone-logger files beside a recording say: (metadata, units, explanation).

    ``record.properties`` with a [Device] section (Manufacturer, Model, OSVersion) is written by
    the Android logger, whose accelerometer values are Android SensorManager readings in m/s^2;
    ``description.txt`` with only a [Time] BootTime is the iOS logger's, whose values are Core
    Motion readings in g (with the opposite sign convention). Anything else is ignored.
    """
    folder = path.parent
    props, desc = folder / "record.properties", folder / "description.txt"
    for f, kind in ((props, "android"), (desc, "ios")):
        if not f.is_file():
            continue
        cp = configparser.ConfigParser()
        try:
            cp.read_string(f.read_text(encoding="utf-8", errors="replace"))
        except (configparser.Error, OSError):
            continue
        if kind == "android" and cp.has_section("Device") and cp.has_option("Device", "OSVersion"):
            dev = " ".join(cp.get("Device", k) for k in ("Manufacturer", "Model") if cp.has_option("Device", k))
            meta = {"device": dev, "os": f"Android API {cp.get('Device', 'OSVersion')}"}
            if cp.has_option("Device", "ID"):
                meta["device_id"] = cp.get("Device", "ID")
            if cp.has_option("Time", "StartTime"):
                try:
                    start = datetime.fromtimestamp(float(cp.get("Time", "StartTime")), tz=timezone.utc)
                    meta["started"] = start.isoformat()
                except ValueError:
                    pass
            return meta, "m/s^2", f"{f.name}: Android device {dev} (Android sensors report m/s^2)"
        if kind == "ios" and cp.has_option("Time", "BootTime") and not cp.has_section("Device"):
            meta = {"os": "iOS", "boot_time": cp.get("Time", "BootTime")}
            return meta, "g", (f"{f.name}: iOS logger (Core Motion reports g, axes of opposite sign to "
                               "Android's)")  # fmt: skip
    return {}, None, ""


_PLAUSIBLE = {"g": (0.5, 2.0), "m/s^2": (4.9, 19.6)}


def _median_norm(acc: np.ndarray) -> float:
    step = max(1, len(acc) // 100_000)
    return float(np.median(np.linalg.norm(acc[::step], axis=1)))


def _guess_units(median: float) -> str:
    if _PLAUSIBLE["g"][0] <= median <= _PLAUSIBLE["g"][1]:
        return "g"
    if _PLAUSIBLE["m/s^2"][0] <= median <= _PLAUSIBLE["m/s^2"][1]:
        return "m/s^2"
    return "counts"


_POSE_TABLE_MAX_ROWS = 500  # a pose-means table holds one row per orientation: tens, not thousands
_POSE_TABLE_MIN_JUMP = 0.1  # median |a_i - a_(i-1)| / median |a| between rows of such a table


def _looks_like_pose_means(lay: _Layout, ch: _Choice, acc: np.ndarray) -> bool:
    """Whether a file without a time column is a table of static-pose means rather than samples.

    Why: such tables (hassan2020's innalabs_*pose_means_g.csv, willward20's *_six_position_data)
    are read by ``read_pose_means`` (``accelcal calibrate --means``); telling their user to give a
    sample rate would mislead. The test: few rows, and either acceleration columns named as means
    (x_mean) or consecutive rows pointing in clearly different directions (samples of a resting or
    slowly turned sensor change by noise from one row to the next; pose means change by the pose).
    """
    n = len(acc)
    if not 2 <= n <= _POSE_TABLE_MAX_ROWS:
        return False
    if lay.names is not None and all("mean" in lay.names[i].lower() for i in ch.acc):
        return True
    scale = _median_norm(acc)
    if not scale > 0:
        return False
    jump = float(np.median(np.linalg.norm(np.diff(acc, axis=0), axis=1))) / scale
    return jump > _POSE_TABLE_MIN_JUMP


def _decide_units(p: Path, lay: _Layout, acc_cols: Sequence[int], meta: Mapping[str, str], median: float,
                  units: str | None, side_units: str | None = None, side_note: str = "") -> tuple[str, str]:
    """The units of the acceleration columns and where they came from: the option, the file's
    ``# units:`` line, the header's brackets, the logger's side files, else g, which is refused
    (naming the units the data look like) when the median |a| does not fit g."""
    header_units = None
    if lay.names is not None:
        bracket = {_name_key(lay.names[i])[1] for i in acc_cols}
        if len(bracket) == 1 and (b := bracket.pop()):
            try:
                header_units = normalize_units(b)
            except InputError:
                header_units = None
    file_units = None
    if meta.get("units"):
        try:
            file_units = normalize_units(meta["units"])
        except InputError as e:
            raise InputError(f"{p}: line {lay.meta_lines.get('units', '?')}: {e}") from None
    if units is not None and str(units).strip().lower() == "auto":
        u = _guess_units(median)
        source = f"guessed from the median |a| = {median:.4g} (--units auto)"
    elif units is not None:
        u = normalize_units(units)
        source = "option"
        stated = file_units or header_units
        if stated and stated != u:
            source += f" (the file says {stated})"
            warnings.warn(f"{p}: --units {u} given, but the file says {stated}; using {u}", SessionWarning,
                          stacklevel=3)  # fmt: skip
    elif file_units:
        u, source = file_units, f"file metadata (line {lay.meta_lines['units']})"
    elif header_units:
        u, source = header_units, f"header (line {lay.header_line})"
    elif side_units:
        u, source = side_units, side_note
    else:
        u, source = "g", "default"
    if source == "default" and u in _PLAUSIBLE:
        lo, hi = _PLAUSIBLE[u]
        if not lo <= median <= hi:
            looks = _guess_units(median)
            raise InputError(f"{p}: no units given and the median |a| is {median:.4g}, which is not g (the default); "
                             f"it looks like {looks}: pass --units {looks}"
                             + (", with --lsb-per-g if known" if looks == "counts" else ""))  # fmt: skip
    elif u in _PLAUSIBLE and not _PLAUSIBLE[u][0] <= median <= _PLAUSIBLE[u][1] and source != "option":
        warnings.warn(f"{p}: units are {u} ({source}) but the median |a| is {median:.4g}", SessionWarning,
                      stacklevel=3)  # fmt: skip
    return u, source


_TIME_BLOCK = 1 << 16  # rows per block when checking a long time column (no full-length temporaries)


def _check_time_steps(t: np.ndarray, scale: float, p: Path, lay: _Layout, ch: _Choice, body: _Body,
                      check_scale: bool) -> None:  # fmt: skip
    """Refuse a time column that goes backwards or repeats too often (naming the line and the way
    out), warn about rare repeats, and ask for --time-scale when the steps cannot be seconds.
    ``t`` is in the column's own units (``scale`` seconds each); checked block by block."""
    n = len(t)
    back_n = same_n = 0
    back_first = -1
    same_first: list[int] = []
    first_tick = last_tick = -1
    for a in range(0, n - 1, _TIME_BLOCK):
        d = np.diff(t[a : min(a + _TIME_BLOCK + 1, n)])
        back = np.flatnonzero(d < 0)
        if len(back) and back_first < 0:
            back_first = a + int(back[0])
        back_n += len(back)
        same = np.flatnonzero(d == 0)
        if len(same_first) < _MAX_LISTED:
            same_first.extend((same[: _MAX_LISTED - len(same_first)] + a).tolist())
        same_n += len(same)
        moving = d > 0
        if moving.any():
            first_tick = a + int(np.argmax(moving)) + 1 if first_tick < 0 else first_tick
            last_tick = a + len(d) - int(np.argmax(moving[::-1]))
    label = _col_label(lay, ch.time) if ch.time is not None else "t"
    raw = body.col(ch.time) if ch.time is not None else t
    if back_n:
        r = back_first + 1
        dt = np.diff(t[:r])
        before = dt[dt > 0]
        est = f"{1.0 / (float(np.median(before)) * scale):.6g}" if len(before) else "HZ"
        raise InputError(
            f"{p}: line {int(body.lines[r])}: time goes backwards ({label} "
            f"{float(raw[r])!r} after {float(raw[r - 1])!r}; {back_n} such step(s)); to "
            f"number the rows at a fixed rate instead, pass --time-column none --rate {est} "
            f"({est} Hz is the median rate before this line)"
        )
    if same_n > _MAX_REPEATED_TIME * (n - 1):
        r = same_first[0] + 1
        if first_tick >= 0 and last_tick > first_tick and t[last_tick] > t[first_tick]:
            rows, span = int(last_tick - first_tick), float(t[last_tick] - t[first_tick]) * scale
        else:
            rows, span = n - 1, float(t[-1] - t[0]) * scale
        est = f"{rows / span:.6g}" if span > 0 else "HZ"
        why = (f"{est} Hz: {rows} rows in {span:g} s of the clock" if span > 0
               else "give the rate the sensor was sampled at")  # fmt: skip
        raise InputError(
            f"{p}: line {int(body.lines[r])}: time does not increase ({label} "
            f"{float(raw[r])!r} again; {same_n} of {n - 1} steps are zero: the time column is "
            f"coarser than the sample interval, e.g. whole seconds); to number the rows at a fixed rate "
            f"instead, pass --time-column none --rate {est} ({why})"
        )
    if same_n:
        listed = ", ".join(str(int(body.lines[i + 1])) for i in same_first)
        warnings.warn(f"{p}: {same_n} repeated time value(s) in {label} (lines {listed}"
                      f"{', ...' if same_n > _MAX_LISTED else ''}); kept", SessionWarning, stacklevel=3)  # fmt: skip
    if ch.time_kind == "time" and check_scale:
        if n <= 1 << 20:
            med = float(np.median(np.diff(t))) * scale
        else:  # a long recording: the median step of 64 blocks spread over it
            starts = np.linspace(0, n - 4097, 64).astype(int)
            med = float(np.median(np.concatenate([np.diff(t[a : a + 4097]) for a in starts]))) * scale
        if med > 10.0:
            raise InputError(f"{p}: time column {label} steps by {med:g} per sample: if it is "
                             "not in seconds, give --time-scale: 0.001 for ms, 1e-6 for us, "
                             "1e-9 for ns")  # fmt: skip


def read_session(
    path: str | os.PathLike,
    *,
    columns: Sequence[ColumnRef] | str | None = None,
    time_column: ColumnRef | bool | None = None,
    units: str | None = None,
    lsb_per_g: float | None = None,
    gravity: float | None = None,
    delimiter: str | None = None,
    rate_hz: float | None = None,
    skip_rows: int | None = None,
    skip_bad_rows: bool = False,
    time_scale: float | None = None,
    extra_columns: bool = True,
    finite_temperature: bool = False,
) -> Recording:
    """Read a session file (DESIGN.md format, or a comma/semicolon/tab/space-separated table).

    - ``columns``: the accelerometer's x, y, z columns by header name or 0-based index, e.g.
      ``("acc_x", "acc_y", "acc_z")`` or ``(1, 2, 3)``; 4 entries put the time column first.
      Default: names like ax/acc_x/accel_x/tx/x (and a unique best group of them); with no
      header, 3 columns are x y z and 4 or more are t x y z (extra columns kept).
    - ``time_column``: name or index; ``False`` (or "none") ignores any time column. Default: a
      column named t/time/timestamp[_ms|_us|_ns]; else a sample index column (n_samples,
      samples, index) giving t = index / rate_hz; else t = row / rate_hz. Times must not go
      backwards (an InputError names the line).
    - ``units``: "g", "m/s^2", "counts" (spellings normalised) or "auto" (guessed from the
      median |a|, the guess is recorded). Default: the file's ``# units:`` line, else units in
      the header brackets, else what the tyrex phone-logger side files say, else g; when the
      default g does not fit the data (median |a| far from 1) this is an InputError saying
      which units the data look like, never a silent guess.
    - ``lsb_per_g``, ``gravity`` (m/s^2), ``rate_hz``: override the file's metadata.
    - ``delimiter``: ",", ";", "\\t" or "whitespace"; default: recognised.
    - ``skip_rows``: leading lines to ignore before anything else (junk preambles).
    - ``skip_bad_rows``: skip malformed rows in the middle instead of raising (see the module doc).
    - ``time_scale``: seconds per unit of the time column, when its name does not say (ms, us, ns).
    - ``extra_columns``: keep the other columns in ``Recording.columns`` (True), or read only the
      time, the three acceleration columns and a temperature (False: a long recording then costs
      about 32 bytes a sample, read in chunks; what calibrating needs).
    - ``finite_temperature``: a temperature that is not a finite number (NaN, inf) is a bad row
      like a non-finite acceleration: refused naming the line, or skipped with
      ``skip_bad_rows`` (what ``apply`` asks, so it never writes one through); a column with no
      finite temperature at all is left out ("not measured", said in ``read.temperature``).
      Default False: a NaN temperature means "not measured" and is kept.

    Returns a Recording with ``sha256`` of the file bytes, ``source`` the path, ``metadata`` the
    ``# key: value`` lines plus the reader's ``read.*`` notes, ``temp`` a temperature column if
    named so, and every other column in ``columns`` (numbers as float arrays, text as str arrays).
    Raises InputError naming the file and the line for anything it cannot read.
    """
    p = Path(path)
    chosen: list[_Choice] = []

    def hints(lay: _Layout) -> tuple[str | None, float | None]:
        stated = units if units is not None and str(units).strip().lower() != "auto" else lay.meta.get("units")
        try:
            stated = normalize_units(stated) if stated else None
        except InputError:
            stated = None
        return stated, (float(lsb_per_g) if lsb_per_g is not None else _meta_float(lay, "lsb_per_g", p))

    def plan(lay: _Layout) -> list[tuple[int, ...]] | None:
        """Choose the columns before the body is read when the layout alone decides them, so only
        those are kept; a headerless file with more than 3 columns needs its numbers first."""
        if lay.names is None and lay.ncols > 3:
            return None
        ch = _choose_columns(lay, p, columns, time_column, time_scale, None, *hints(lay))
        chosen.append(ch)
        used = {*ch.acc, ch.temp} | ({ch.time} if ch.time_kind == "time" else set())
        if extra_columns and set(range(lay.ncols)) - used:
            return None  # other columns to keep as well
        return [tuple(ch.acc)] + [(j,) for j in (ch.time, ch.temp) if j is not None]

    table = _read_table(path, delimiter=delimiter, skip_rows=skip_rows, skip_bad_rows=skip_bad_rows, plan=plan)
    lay, body, p = table.layout, table.body, table.path
    ch = chosen[0] if chosen else _choose_columns(lay, p, columns, time_column, time_scale, body.values, *hints(lay))

    # drop (or refuse) rows whose used values are not finite
    used = [*ch.acc] + ([ch.time] if ch.time is not None else [])  # temp may be NaN: "not measured"
    temp_note, left_out = None, None
    if finite_temperature and ch.temp is not None:
        if np.isfinite(body.col(ch.temp)).any():
            used.append(ch.temp)
        else:
            temp_note = f"{_col_label(lay, ch.temp)} holds no finite temperature (not measured): left out"
            ch.temp, left_out = None, ch.temp
    quick = all(np.isfinite(body.col(j).sum()) for j in used)  # a NaN or inf makes its column sum one
    finite = None if quick else np.isfinite(body.cols(used)).all(axis=1)
    if finite is not None and not finite.all():
        bad = np.flatnonzero(~finite)
        r = int(bad[0])
        j = next(c for c in used if not np.isfinite(body.col(c)[r]))
        msg = f"{_col_label(lay, j)} is {float(body.col(j)[r])!r} (not a finite number)"
        if not skip_bad_rows:
            raise InputError(f"{p}: line {int(body.lines[r])}: {msg}"
                             + (f" (and {len(bad) - 1} more such row(s))" if len(bad) > 1 else "")
                             + "; pass --skip-bad-rows to skip them")  # fmt: skip
        warnings.warn(f"{p}: skipped {len(bad)} row(s) with non-finite values (first: line "
                      f"{int(body.lines[r])}: {msg})", SessionWarning, stacklevel=2)  # fmt: skip
        table.skipped.extend(_Problem(int(body.lines[i]), "non-finite value") for i in bad)
        body.drop(bad)
        if len(body) == 0:
            raise InputError(f"{p}: no sample rows with finite values")
    n = len(body)

    meta = dict(lay.meta)
    notes = {"read.delimiter": _delimiter_name(lay.delimiter),
             "read.header": f"line {lay.header_line}" if lay.header_line else "none"}  # fmt: skip
    if temp_note:
        notes["read.temperature"] = temp_note
    if lay.preamble:
        notes["read.preamble"] = lay.preamble
    if lay.mat:
        notes["read.delimiter"] = "none (MATLAB file)"
        notes["read.mat"] = lay.mat

    # rate and time
    rate = float(rate_hz) if rate_hz is not None else _meta_float(lay, "rate_hz", p)
    if rate is not None and not (rate > 0 and math.isfinite(rate)):
        raise InputError(f"--rate must be a positive number of Hz, got {rate!r}")
    if ch.time_kind == "time":
        t = body.col(ch.time)
        scale = ch.time_scale
        notes["read.time_source"] = f"{_col_label(lay, ch.time)}" + (f" x {scale:g} s" if scale != 1.0 else " (s)")
    else:
        where = (f"{_col_label(lay, ch.time)} is a sample index" if ch.time_kind == "index"
                 else "the file has no time column" if time_column is not False
                 else "--time-column none")  # fmt: skip
        if rate is None:
            if ch.time_kind == "none" and _looks_like_pose_means(lay, ch, body.cols(ch.acc)):
                raise InputError(f"{p}: this looks like a table of pose means ({n} rows), not samples: use "
                                 f"`accelcal calibrate --means {p}` (read_pose_means); if it really holds "
                                 "samples, give the sample rate with --rate HZ")  # fmt: skip
            raise InputError(f"{p}: {where}: give the sample rate with --rate HZ "
                             "or a '# rate_hz:' metadata line")  # fmt: skip
        if ch.time_kind == "index":
            t = body.col(ch.time) / rate
        else:
            t = np.arange(n, dtype=float)
            t /= rate
        scale = 1.0
        notes["read.time_source"] = f"{where}: t = {'index' if ch.time_kind == 'index' else 'row'} / {rate:g} Hz"
    if n > 1:
        _check_time_steps(t, scale, p, lay, ch, body, time_scale is None)
    if ch.time_kind == "time":
        t = t if body.owns(ch.time) else t.copy()
        if scale != 1.0:
            t *= scale

    acc = body.cols(ch.acc)
    temp = (body.col(ch.temp) if body.owns(ch.temp) else body.col(ch.temp).copy()) if ch.temp is not None else None

    # units
    side_meta, side_units, side_note = _sidecar(p)
    for k, v in side_meta.items():
        meta.setdefault(k, v)
    u, source = _decide_units(p, lay, ch.acc, meta, _median_norm(acc), units, side_units, side_note)
    notes["read.units_source"] = source

    lsb = float(lsb_per_g) if lsb_per_g is not None else _meta_float(lay, "lsb_per_g", p)
    grav = float(gravity) if gravity is not None else _meta_float(lay, "gravity", p)
    grav = STANDARD_GRAVITY if grav is None else grav
    if not (grav > 0 and math.isfinite(grav)):
        raise InputError(f"--gravity must be a positive number of m/s^2, got {grav!r}")

    # the other columns
    extras: dict[str, np.ndarray] = {}
    used_set = set(ch.acc) | {ch.time, ch.temp, left_out}
    for j in range(lay.ncols):
        if j in used_set and not (j == ch.time and ch.time_kind == "index"):
            continue
        if not extra_columns:
            break
        name = lay.names[j] if lay.names else f"col{j}"
        extras[name] = np.asarray(body.text[j]) if j in body.text else body.col(j).copy()

    labels = ["t", "ax", "ay", "az"]
    picked = [ch.time if ch.time_kind == "time" else None, *ch.acc]
    desc = ", ".join(f"{lab}={_col_label(lay, j)}" for lab, j in zip(labels, picked) if j is not None)
    if ch.temp is not None:
        desc += f", temp={_col_label(lay, ch.temp)}"
    notes["read.columns"] = desc + ("; " + "; ".join(ch.notes) if ch.notes else "")
    if ch.evidence:
        notes["read.column_evidence"] = ch.evidence
    if table.skipped:
        lines = sorted({q.line for q in table.skipped})
        notes["read.skipped_lines"] = ", ".join(map(str, lines[:20])) + (", ..." if len(lines) > 20 else "")
    meta.update(notes)
    return Recording(t=t, acc=acc, units=u, lsb_per_g=lsb, gravity=grav, temp=temp, columns=extras,
                     metadata=meta, source=str(p), sha256=table.sha256)  # fmt: skip


@dataclass
class PoseTable:
    """A table of static-pose means: ``means`` (K, 3) in ``units``, and where the units came from."""

    means: np.ndarray
    units: str
    units_source: str


def read_pose_table(
    path: str | os.PathLike,
    *,
    columns: Sequence[ColumnRef] | str | None = None,
    delimiter: str | None = None,
    skip_rows: int | None = None,
    units: str | None = None,
) -> PoseTable:
    """Read a table of static-pose mean vectors (one pose per row), with its units.

    Columns are chosen like ``read_session``'s (names such as x_mean/ax/acc_x, or ``columns=``);
    a headerless table must have exactly 3 columns. Units are decided like a sample file's: the
    option, the file's ``# units:`` line or header brackets (``x_mean (g)``), else g, which is
    refused when the means do not look like g ("it looks like counts: pass --units counts").
    Bad rows are an InputError naming the line.
    """
    table = _read_table(path, delimiter=delimiter, skip_rows=skip_rows, skip_bad_rows=False)
    lay, p = table.layout, table.path
    if columns is not None:
        refs = _parse_columns_option(columns)
        if len(refs) != 3:
            raise InputError("--columns for pose means takes 3 entries (x,y,z)")
        idx = tuple(_resolve_column(r, lay, p, "pose mean") for r in refs)
    elif lay.names is not None:
        groups = _acc_triplets(lay.names, prefer_means=True)
        if not groups or (len(groups) > 1 and groups[0][0] == groups[1][0]):
            raise InputError(f"{p}: line {lay.header_line}: cannot tell which columns hold the pose means; the "
                             f"columns are {_list_columns(lay)}; choose them with --columns x,y,z")  # fmt: skip
        idx = groups[0][1]
    elif lay.ncols == 3:
        idx = (0, 1, 2)
    else:
        raise InputError(f"{p}: {lay.ncols} columns and no header: choose the pose-mean columns with --columns x,y,z")
    means = np.ascontiguousarray(table.body.cols(idx))
    bad = np.flatnonzero(~np.isfinite(means).all(axis=1))
    if len(bad):
        raise InputError(f"{p}: line {int(table.body.lines[bad[0]])}: a pose mean that is not a finite number")
    u, source = _decide_units(p, lay, idx, lay.meta, _median_norm(means), units)
    return PoseTable(np.ascontiguousarray(means), u, source)


def read_pose_means(
    path: str | os.PathLike,
    *,
    columns: Sequence[ColumnRef] | str | None = None,
    delimiter: str | None = None,
    skip_rows: int | None = None,
) -> np.ndarray:
    """The (K, 3) means of ``read_pose_table``, in whatever units the file holds (hassan2020's
    innalabs_*pose_means_g.csv: g); the units are not checked."""
    return read_pose_table(path, columns=columns, delimiter=delimiter, skip_rows=skip_rows, units="auto").means


# ----------------------------------------------------------------------------------------------
# writing


def _check_name(name: str, what: str) -> str:
    name = str(name)
    if not name or re.search(r"[\s,;\"#]", name):
        raise ValueError(f"{what} {name!r} must be non-empty without spaces, commas, semicolons, quotes or '#'")
    return name


def _metadata_text(metadata: Mapping[str, object]) -> str:
    out = []
    for key, value in metadata.items():
        key = str(key).strip()
        if key.startswith(READ_PREFIX):
            continue
        if not _META_RE.match(f"# {key}: x") or ":" in key:
            raise ValueError(f"metadata key {key!r}: start with a letter; use letters, digits, _ . - / or spaces")
        text = repr(value) if isinstance(value, float) else str(value)
        if "\n" in text or "\r" in text:
            raise ValueError(f"metadata value for {key!r} must be one line, got {text!r}")
        out.append(f"# {key}: {text}\n")
    return "".join(out)


def _row_format(kinds: Sequence[str], precision: int | None) -> str:
    """One row's %-format: t always repr (exact); numbers repr or %.{precision}g; text %s."""
    parts = []
    for i, kind in enumerate(kinds):
        if kind == "text":
            parts.append("%s")
        elif i == 0 or precision is None:
            parts.append("%r")
        else:
            parts.append(f"%.{int(precision)}g")
    return ",".join(parts) + "\n"


_FORMAT_ROWS = 65536


def _format_rows(cols: list[np.ndarray], row_fmt: str) -> str:
    """Rows as text, one %-operation per block of rows (no per-value Python formatting loop)."""
    n = len(cols[0])
    if all(c.dtype.kind == "f" for c in cols):
        mat = np.column_stack(cols)
        blocks = []
        for a in range(0, n, _FORMAT_ROWS):
            part = mat[a : a + _FORMAT_ROWS]
            blocks.append((row_fmt * len(part)) % tuple(part.ravel().tolist()))
        return "".join(blocks)
    rows = zip(*[c.tolist() for c in cols])
    return "".join(row_fmt % r for r in rows)


class SessionWriter:
    """Write a DESIGN.md session file while samples arrive.

    ``SessionWriter(path, metadata, columns=("t","ax","ay","az"), flush_interval_s=0.2)``: the
    metadata lines (``format: accelcal.session`` and ``started`` are added when missing) and the
    header are written and fsynced at once; each ``write(t, acc, temp=None, extra=None)``
    formats a numpy batch (vectorised, about 2 ms per 1000 rows) and queues it; a background
    thread appends the queue to the file and fsyncs it at least every ``flush_interval_s``, so
    a crash loses at most that much and leaves a valid prefix (a cut last line is skipped by
    ``read_session``). The caller's thread never waits for the disk. ``close()`` (or leaving
    the ``with`` block) writes the rest. An existing file is never overwritten unless
    ``overwrite=True``. Columns after t, ax, ay, az are "temp" (from ``temp=``) and names
    given in ``extra`` (a dict of (n,) arrays), each required in every batch.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        metadata: Mapping[str, object] | None = None,
        columns: Sequence[str] = DEFAULT_COLUMNS,
        flush_interval_s: float = 0.2,
        *,
        precision: int | None = None,
        overwrite: bool = False,
        fsync: bool = True,
    ) -> None:
        self.path = Path(path)
        self.columns = tuple(_check_name(c, "column name") for c in columns)
        if self.columns[:4] != DEFAULT_COLUMNS:
            raise ValueError(f"columns must start with t, ax, ay, az, got {self.columns}")
        if len(set(self.columns)) != len(self.columns):
            raise ValueError(f"column names must be unique, got {self.columns}")
        if not flush_interval_s > 0:
            raise ValueError(f"flush_interval_s must be positive, got {flush_interval_s}")
        self.flush_interval_s = float(flush_interval_s)
        self._fsync = fsync
        self._row_fmt = _row_format(["num"] * len(self.columns), precision)
        meta: dict[str, object] = {"format": FORMAT_NAME}
        meta.update({k: v for k, v in (metadata or {}).items() if not str(k).startswith(READ_PREFIX)})
        meta.setdefault("started", datetime.now(timezone.utc).isoformat(timespec="milliseconds"))
        head = _metadata_text(meta) + ",".join(self.columns) + "\n"

        self.path.parent.mkdir(parents=True, exist_ok=True)
        flags = os.O_WRONLY | os.O_CREAT | os.O_APPEND | (os.O_TRUNC if overwrite else os.O_EXCL)
        try:
            self._fd: int | None = os.open(self.path, flags, 0o644)
        except FileExistsError:
            raise FileExistsError(f"{self.path} exists; a session is never overwritten: choose another file or pass --overwrite") from None
        self.rows = 0
        self._pending: list[str] = []
        self._unwritten = b""  # the part of a failed write that did not reach the file
        self._lock = threading.Lock()  # guards _pending, rows, _error
        self._io_lock = threading.Lock()  # one writer to the fd at a time
        self._error: BaseException | None = None
        self._closed = False
        self._wake = threading.Event()
        self._write_out(head.encode("utf-8"))
        self._thread = threading.Thread(target=self._run, name=f"SessionWriter({self.path.name})", daemon=True)
        self._thread.start()
        atexit.register(self._flush_pending)  # an interpreter exit without close() still writes the queue

    # -- the caller's side

    def write(self, t, acc, temp=None, extra: Mapping[str, object] | None = None) -> None:
        """Queue one batch: t (n,) seconds, acc (n, 3) (or one sample: scalar t, acc (3,))."""
        if self._closed:
            raise ValueError(f"{self.path}: write() after close()")
        self._raise_pending_error()
        t = np.atleast_1d(np.asarray(t, dtype=float))
        acc = np.asarray(acc, dtype=float)
        if acc.ndim == 1:
            acc = acc.reshape(1, -1)
        if acc.ndim != 2 or acc.shape[1] != 3 or t.ndim != 1 or len(t) != len(acc):
            raise ValueError(f"write() needs t (n,) and acc (n, 3), got {t.shape} and {acc.shape}")
        cols = [t, acc[:, 0], acc[:, 1], acc[:, 2]]
        extra = dict(extra or {})
        if temp is not None:
            if "temp" not in self.columns:
                raise ValueError("temp given, but 'temp' is not one of this session's columns")
            extra["temp"] = temp
        unknown = set(extra) - set(self.columns[4:])
        if unknown:
            raise ValueError(f"columns {sorted(unknown)} are not in this session's columns {self.columns}")
        for name in self.columns[4:]:
            if name not in extra:
                raise ValueError(f"this batch has no values for column {name!r}")
            v = np.atleast_1d(np.asarray(extra[name], dtype=float))
            if v.shape != t.shape:
                raise ValueError(f"column {name!r} has shape {v.shape}, expected {t.shape}")
            cols.append(v)
        if len(t) == 0:
            return
        text = _format_rows(cols, self._row_fmt)
        with self._lock:
            if self._closed:
                raise ValueError(f"{self.path}: write() after close()")
            self._pending.append(text)
            self.rows += len(t)

    def flush(self) -> None:
        """Hand everything queued to the OS now (and fsync it)."""
        self._flush_pending()
        self._raise_pending_error()

    def close(self) -> None:
        """Write what is queued, fsync and close. Safe to call twice."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._wake.set()
        self._thread.join()
        atexit.unregister(self._flush_pending)
        try:
            self._flush_pending()
        finally:
            with self._io_lock:
                if self._fd is not None:
                    os.close(self._fd)
                    self._fd = None
        self._raise_pending_error()

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> "SessionWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- the flusher's side

    def _run(self) -> None:
        while not self._closed:
            self._wake.wait(self.flush_interval_s)
            if self._closed:
                break
            self._flush_pending()

    def _flush_pending(self) -> None:
        with self._io_lock:
            with self._lock:
                if not (self._pending or self._unwritten) or self._fd is None:
                    return
                data = self._unwritten + "".join(self._pending).encode("utf-8")
                self._pending.clear()
                self._unwritten = b""
            try:
                self._write_out(data)
            except OSError as e:
                with self._lock:  # keep exactly the bytes that did not reach the file for a retry; report on the next call
                    self._unwritten = data[getattr(e, "written", 0):]
                    self._error = e

    def _write_out(self, data: bytes) -> None:
        """Append ``data``; an OSError carries ``written``, the bytes that did reach the file, so a
        retry (a full disk freed) continues the byte stream: no row is repeated or glued to another."""
        view = memoryview(data)
        while view:
            try:
                n = os.write(self._fd, view)
            except OSError as e:
                e.written = len(data) - len(view)
                raise
            view = view[n:]
        if self._fsync:
            try:
                os.fsync(self._fd)
            except OSError as e:
                e.written = len(data)  # every byte reached the file; only the sync failed: nothing to repeat
                raise

    def _unwritten_rows(self) -> int:
        """Samples queued but not whole in the file (a row cut by the error counts as not written)."""
        return self._unwritten.count(b"\n") + sum(text.count("\n") for text in self._pending)

    def _raise_pending_error(self) -> None:
        with self._lock:
            err, self._error = self._error, None
            lost = self._unwritten_rows()
        if err is not None:
            raise OSError(f"{self.path}: writing the session failed: {err}; {lost} sample(s) of {self.rows} not written "
                          "(the file is readable up to the last whole sample)") from err


def write_session(path: str | os.PathLike, rec: Recording, *, precision: int | None = None) -> Path:
    """Write a whole Recording atomically in the DESIGN.md format; read_session reads it back.

    Metadata: ``format``, then the recording's own metadata (without ``read.*`` notes), with
    ``units``, ``gravity`` and ``lsb_per_g`` taken from the Recording's fields. Columns: t, ax,
    ay, az, temp (when present), then ``rec.columns`` (numbers, or text without delimiters).
    """
    meta: dict[str, object] = {"format": FORMAT_NAME}
    meta.update({k: v for k, v in rec.metadata.items() if not k.startswith(READ_PREFIX)})
    meta["format"] = FORMAT_NAME
    meta["units"] = rec.units
    meta["gravity"] = float(rec.gravity)
    if rec.lsb_per_g is not None:
        meta["lsb_per_g"] = float(rec.lsb_per_g)
    else:
        meta.pop("lsb_per_g", None)
    names = list(DEFAULT_COLUMNS)
    cols: list[np.ndarray] = [np.asarray(rec.t, float), *np.asarray(rec.acc, float).T]
    kinds = ["num"] * 4
    if rec.temp is not None:
        names.append("temp")
        cols.append(np.asarray(rec.temp, float))
        kinds.append("num")
    for name, values in rec.columns.items():
        names.append(re.sub(r"[\s,;\"#]+", "_", str(name)).strip("_") or f"col{len(names)}")
        v = np.asarray(values)
        if len(v) != len(rec.t):
            raise ValueError(f"column {name!r} has {len(v)} values for {len(rec.t)} samples")
        if v.dtype.kind in "fiub":
            cols.append(v.astype(float))
            kinds.append("num")
        else:
            v = v.astype(str)
            if any(re.search(r"[,\n\r\"]", s) or not s.strip() for s in v.tolist()):
                raise ValueError(f"text column {name!r} holds empty values or commas, quotes or newlines")
            cols.append(v)
            kinds.append("text")
    if len(set(names)) != len(names):
        raise ValueError(f"column names must be unique, got {names}")
    text = _metadata_text(meta) + ",".join(names) + "\n" + _format_rows(cols, _row_format(kinds, precision))
    return write_text_atomic(path, text)
