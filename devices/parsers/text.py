"""Text line parsers: delimited numbers (``csv``), Arduino Serial Plotter (``plotter``), MotionCal
``Raw:`` lines (``motioncal``).

All accept LF, CR or CRLF line endings (mixed, and split anywhere across chunks), skip empty
lines and ``#`` comments, and count every line they cannot use (``rejects``) instead of raising.

``csv``: comma, tab, space or semicolon separated numbers (a semicolon separator allows decimal
commas: ``0,981;0,012;...``). An optional header names the columns (``t``/``time``,
``ms``/``millis``, ``us``/``micros``, ``ax``/``acc_x``/``x``..., ``temp``; a unit in brackets such
as ``ax [m/s^2]`` sets the units). With no header the columns go by count: 3 = ax,ay,az;
4 = t,ax,ay,az; 5 = t,ax,ay,az,temp; 6 = ax,ay,az + 3 ignored (e.g. gyro); 7 or more =
t,ax,ay,az + ignored. ``columns="ms,ax,ay,az,_,temp"`` overrides (``_`` skips a column).
The first ``probe_lines`` data lines settle the delimiter, the columns, the time unit (when not
named: fractional = s, integer steps < 100 = ms, else us) and the units (|a| ~ 1: g, ~ 9.8:
m/s^2, > 50: counts) unless given.
"""

from __future__ import annotations

import re
from collections import Counter

import numpy as np

from .common import (
    MISSING_AXIS,
    NOT_A_NUMBER,
    NOT_FINITE,
    NOT_RAW,
    PARTIAL_AT_LOSS,
    TIME_SCALE,
    WRONG_COLUMNS,
    FrameParser,
    Parsed,
    canonical_column,
    guess_time_unit,
    guess_units,
    split_lines,
)

_DELIMS = {",": b",", ";": b";", "tab": b"\t", "\t": b"\t", "space": None, " ": None, "whitespace": None}


def _is_number(tok: bytes) -> bool:
    try:
        float(tok)
        return True
    except ValueError:
        return False


def _rows_to_parsed(arr: np.ndarray, acc_idx, t_idx, temp_idx, time_scale, rejects, lines=None) -> Parsed:
    """Pick columns out of a float matrix, dropping (and counting) rows with NaN/inf."""
    acc = arr[:, acc_idx]
    good = np.isfinite(acc).all(axis=1)
    dev = None
    if t_idx is not None:
        dev = arr[:, t_idx] * time_scale
        good &= np.isfinite(dev)
    n_bad = int((~good).sum())
    if n_bad:
        example = b""
        if lines is not None:
            example = lines[int(np.flatnonzero(~good)[0])]
        rejects.add(NOT_FINITE, example, n_bad)
        acc = acc[good]
        dev = dev[good] if dev is not None else None
        arr = arr[good]
    temp = arr[:, temp_idx] if temp_idx is not None else np.full(len(acc), np.nan)
    return Parsed(np.ascontiguousarray(acc), np.ascontiguousarray(temp), dev)


class _LineParser(FrameParser):
    """Shared line buffering and partial-line handling."""

    def __init__(self, units=None, lsb_per_g=None):
        super().__init__(units, lsb_per_g)
        self._buf = bytearray()

    def feed(self, data: bytes) -> Parsed:
        lines = split_lines(self._buf, data, self.rejects)
        out = self._parse_lines(lines) if lines else Parsed.empty()
        self.samples += len(out)
        return out

    def finish(self) -> Parsed:
        tail = bytes(self._buf).strip()
        del self._buf[:]
        out = self._parse_lines([tail], final=True) if tail else self._parse_lines([], final=True)
        self.samples += len(out)
        return out

    def discard_partial(self) -> None:
        if self._buf.strip():
            self.rejects.add(PARTIAL_AT_LOSS, bytes(self._buf[:60]))
        del self._buf[:]

    def _parse_lines(self, lines: list[bytes], final: bool = False) -> Parsed:
        raise NotImplementedError


class CsvParser(_LineParser):
    """Delimited numeric columns, with or without a header (see the module docstring)."""

    name = "csv"

    def __init__(
        self,
        delimiter: str | None = None,
        columns: str | list[str] | None = None,
        time_unit: str | None = None,
        units: str | None = None,
        lsb_per_g: float | None = None,
        probe_lines: int = 5,
    ):
        super().__init__(units, lsb_per_g)
        if delimiter is not None and delimiter not in _DELIMS:
            raise ValueError(f"delimiter must be one of , ; tab space, got {delimiter!r}")
        if time_unit is not None and time_unit not in TIME_SCALE:
            raise ValueError(f"time_unit must be s, ms or us, got {time_unit!r}")
        self._delim_opt = delimiter
        if isinstance(columns, str):
            columns = [c.strip() for c in columns.split(",")]
        self._columns_opt = columns
        self._time_unit_opt = time_unit
        self._probe_lines = max(1, int(probe_lines))
        self._pending: list[bytes] = []
        self._configured = False
        self.columns: list[str | None] = []
        self.header: list[bytes] | None = None
        self.time_unit: str | None = None
        self.delimiter: bytes | None = b","
        self.decimal_comma = False

    @property
    def configured(self) -> bool:
        return self._configured

    # -- configuration from the first lines ------------------------------------------------
    def _split(self, line: bytes) -> list[bytes]:
        if self.decimal_comma:
            line = line.replace(b",", b".")
        return line.split(self.delimiter) if self.delimiter is not None else line.split()

    def _configure(self, lines: list[bytes]) -> list[bytes]:
        """Settle delimiter, header, columns, time unit and units; returns the data lines."""
        if self._delim_opt is not None:
            self.delimiter = _DELIMS[self._delim_opt]
        else:
            votes = Counter(
                b";" if b";" in ln else b"," if b"," in ln else b"\t" if b"\t" in ln else None
                for ln in lines
            )
            self.delimiter = votes.most_common(1)[0][0]
        self.decimal_comma = self.delimiter == b";" and any(b"," in ln for ln in lines)
        counts = Counter(len(self._split(ln)) for ln in lines)
        mode = counts.most_common(1)[0][0]
        data_lines = lines
        for i, ln in enumerate(lines):
            toks = [t.strip() for t in self._split(ln)]
            if len(toks) == mode and not any(_is_number(t) for t in toks):
                self.header = toks
                data_lines = lines[:i] + lines[i + 1 :]
                break
            if len(toks) == mode and all(_is_number(t) for t in toks):
                break  # data came first: there is no header
        ncols = mode
        unit_hint = None
        names: list[str]
        if self._columns_opt is not None:
            names = list(self._columns_opt)
        elif self.header is not None:
            names = [t.decode("utf-8", "replace") for t in self.header]
            ncols = len(names)
        else:
            names = {
                1: ["ax"], 2: ["ax", "ay"], 3: ["ax", "ay", "az"], 4: ["t", "ax", "ay", "az"],
                5: ["t", "ax", "ay", "az", "temp"], 6: ["ax", "ay", "az", "_", "_", "_"],
            }.get(ncols, ["t", "ax", "ay", "az"] + ["_"] * max(0, ncols - 4))
        canon: list[str | None] = []
        time_unit = None
        for n in names:
            c, hint = canonical_column(n)
            if c == "t":
                time_unit = hint
                hint = None
            if c in canon and c is not None:
                c = None  # a second "x" column (e.g. gyro after accel) is not acceleration
            canon.append(c)
            unit_hint = unit_hint or hint
        if not {"ax", "ay", "az"} <= set(canon):
            # No names we know: take the first three columns that are not time as x, y, z.
            free = [i for i, c in enumerate(canon) if c not in ("t", "temp")]
            for i, axis in zip(free, ("ax", "ay", "az")):
                canon[i] = axis
        self.columns = canon
        self.ncols = len(canon) if (self._columns_opt is not None or self.header is not None) else ncols
        if len(canon) < self.ncols:
            canon.extend([None] * (self.ncols - len(canon)))
        self._acc_idx = [canon.index("ax"), canon.index("ay"), canon.index("az")] if {"ax", "ay", "az"} <= set(canon) else None
        self._t_idx = canon.index("t") if "t" in canon else None
        self._temp_idx = canon.index("temp") if "temp" in canon else None
        probe = self._parse_block(data_lines, count=False) if self._acc_idx else None
        if self._t_idx is not None:
            if self._time_unit_opt:
                time_unit = self._time_unit_opt
            elif time_unit is None:
                time_unit = guess_time_unit(probe[:, self._t_idx] if probe is not None and len(probe) else [])
        self.time_unit = time_unit
        self._time_scale = TIME_SCALE.get(time_unit or "s", 1.0)
        if self.units is None:
            if unit_hint:
                self.units = unit_hint
            elif probe is not None and len(probe):
                self.units = guess_units(probe[:, self._acc_idx])
            else:
                self.units = "g"
        self._configured = True
        return data_lines

    # -- parsing --------------------------------------------------------------------------
    def _parse_block(self, lines: list[bytes], count: bool = True) -> np.ndarray:
        """Float matrix (m, ncols) of the lines that split into ncols numbers; counts the rest."""
        if not lines:
            return np.empty((0, self.ncols))
        d = self.delimiter
        ncols = self.ncols
        if d is not None and not self.decimal_comma:
            if all(ln.count(d) == ncols - 1 for ln in lines):
                try:
                    return np.array(d.join(lines).split(d)).astype(np.float64).reshape(-1, ncols)
                except ValueError:
                    pass  # some token is not a number: sort them out line by line
        rows = []
        for ln in lines:
            toks = self._split(ln)
            if len(toks) != ncols:
                if self.header is not None and [t.strip() for t in toks] == self.header:
                    continue  # the board printed its header again (e.g. after a reset)
                if count:
                    self.rejects.add(WRONG_COLUMNS, ln)
                continue
            try:
                rows.append([float(t) for t in toks])
            except ValueError:
                if self.header is not None and [t.strip() for t in toks] == self.header:
                    continue  # the board printed its header again (e.g. after a reset)
                if count:
                    self.rejects.add(NOT_A_NUMBER, ln)
        return np.array(rows, dtype=float).reshape(-1, ncols)

    def _parse_lines(self, lines: list[bytes], final: bool = False) -> Parsed:
        lines = [ln for ln in lines if not ln.lstrip().startswith((b"#", b"//"))]
        if not self._configured:
            self._pending.extend(lines)
            if not self._pending or (len(self._pending) < self._probe_lines + 1 and not final):
                return Parsed.empty()
            lines, self._pending = self._pending, []
            lines = self._configure(lines)
        if self._acc_idx is None:
            self.rejects.add(MISSING_AXIS, lines[0] if lines else b"", max(1, len(lines)))
            return Parsed.empty()
        arr = self._parse_block(lines)
        return _rows_to_parsed(arr, self._acc_idx, self._t_idx, self._temp_idx, self._time_scale, self.rejects, None)


_PLOTTER_SPLIT = re.compile(rb"[,\s]+")


class PlotterParser(_LineParser):
    """Arduino Serial Plotter lines: ``label:value`` pairs separated by commas, spaces or tabs.

    Labels map like csv headers (``ax``/``x``/``AccX``..., ``t``/``millis``, ``temp``); a line
    without all three axes is rejected. Units are guessed from the first lines unless given.
    """

    name = "plotter"

    def __init__(self, units: str | None = None, lsb_per_g: float | None = None, time_unit: str | None = None, probe_lines: int = 5):
        super().__init__(units, lsb_per_g)
        self._labels: dict[bytes, tuple[str | None, str | None]] = {}
        self._time_unit_opt = time_unit
        self._probe_lines = probe_lines
        self._pending: list[tuple[list[float], float, float]] = []
        self._configured = False
        self._time_unit: str | None = None

    @property
    def configured(self) -> bool:
        return self._configured

    def _label(self, name: bytes) -> tuple[str | None, str | None]:
        got = self._labels.get(name)
        if got is None:
            got = canonical_column(name.decode("utf-8", "replace"))
            self._labels[name] = got
        return got

    def _parse_lines(self, lines: list[bytes], final: bool = False) -> Parsed:
        rows = self._pending
        self._pending = []
        for ln in lines:
            if ln.lstrip().startswith((b"#", b"//")):
                continue
            vals: dict[str, float] = {}
            ok = True
            for tok in _PLOTTER_SPLIT.split(ln.strip()):
                if not tok:
                    continue
                name, sep, value = tok.partition(b":")
                if not sep:
                    ok = False
                    break
                canon, hint = self._label(name)
                if canon is None:
                    continue
                try:
                    vals[canon] = float(value)
                except ValueError:
                    ok = False
                    break
                if canon == "t" and self._time_unit is None:
                    self._time_unit = hint
                elif hint and self.units is None:
                    self.units = hint
            if not ok:
                self.rejects.add(NOT_A_NUMBER, ln)
                continue
            if not ("ax" in vals and "ay" in vals and "az" in vals):
                self.rejects.add(MISSING_AXIS, ln)
                continue
            acc = [vals["ax"], vals["ay"], vals["az"]]
            rows.append((acc, vals.get("t", np.nan), vals.get("temp", np.nan)))
        if not self._configured:
            if len(rows) < self._probe_lines and not final:
                self._pending = rows
                return Parsed.empty()
            self._configure(rows)
        if not rows:
            return Parsed.empty()
        acc = np.array([r[0] for r in rows], dtype=float)
        t = np.array([r[1] for r in rows], dtype=float)
        temp = np.array([r[2] for r in rows], dtype=float)
        has_t = self._has_t
        good = np.isfinite(acc).all(axis=1)
        if has_t:
            good &= np.isfinite(t)
        n_bad = int((~good).sum())
        if n_bad:
            self.rejects.add(NOT_FINITE, b"", n_bad)
        dev = t[good] * self._time_scale if has_t else None
        return Parsed(acc[good], temp[good], dev)

    def _configure(self, rows) -> None:
        ts = np.array([r[1] for r in rows], dtype=float)
        self._has_t = bool(len(ts)) and bool(np.isfinite(ts).all())
        unit = self._time_unit_opt or self._time_unit or (guess_time_unit(ts) if self._has_t else "s")
        self._time_scale = TIME_SCALE[unit]
        if self.units is None:
            self.units = guess_units(np.array([r[0] for r in rows])) if rows else "g"
        self._configured = True


class MotionCalParser(_LineParser):
    """MotionCal's ``Raw:ax,ay,az,gx,gy,gz,mx,my,mz`` lines (9 integers; accelerometer counts at
    ``lsb_per_g`` = 8192 unless told otherwise). Other lines (``Uni:``, ``Cal1:``, text) are
    counted as rejected and skipped."""

    name = "motioncal"

    def __init__(self, lsb_per_g: float | None = 8192.0, units: str | None = "counts"):
        super().__init__(units or "counts", 8192.0 if lsb_per_g is None else lsb_per_g)

    def _parse_lines(self, lines: list[bytes], final: bool = False) -> Parsed:
        good: list[bytes] = []
        for ln in lines:
            s = ln.strip()
            if not s.startswith(b"Raw:"):
                self.rejects.add(NOT_RAW, ln)
                continue
            body = s[4:]
            if body.count(b",") != 8:
                self.rejects.add(WRONG_COLUMNS, ln)
                continue
            good.append(body)
        if not good:
            return Parsed.empty()
        try:
            arr = np.array(b",".join(good).split(b",")).astype(np.float64).reshape(-1, 9)
        except ValueError:
            rows = []
            for body in good:
                try:
                    rows.append([float(t) for t in body.split(b",")])
                except ValueError:
                    self.rejects.add(NOT_A_NUMBER, b"Raw:" + body)
            arr = np.array(rows, dtype=float).reshape(-1, 9)
        return _rows_to_parsed(arr, [0, 1, 2], None, None, 1.0, self.rejects)


