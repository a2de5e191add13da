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
The layout (delimiter and column count) is the one most lines fit: it is settled once
``probe_lines`` lines of numbers agree on it, so a boot banner ("Initializing I2C
devices...", "MPU6050 connection successful") or a cut first line never decides it; those lines
are counted and skipped. The lines that settle it also give the time unit (when not named:
fractional = s, integer steps < 100 = ms, else us) and the units (|a| ~ 1: g, ~ 9.8: m/s^2,
> 50: counts) unless given. When ``RECONFIGURE_AFTER`` lines in a row do not fit, the layout is
probed again from them (the units, once settled, stay).

Every decision is made line by line, so the samples never depend on how the bytes were cut
into reads.
"""

from __future__ import annotations

import re
from collections import Counter

import numpy as np

from devices.parsers.common import (
    BANNER,
    MISSING_AXIS,
    NOT_A_NUMBER,
    NOT_FINITE,
    NOT_RAW,
    PARTIAL_AT_LOSS,
    RECONFIGURE_AFTER,
    TIME_SCALE,
    WRONG_COLUMNS,
    FrameParser,
    LineSplitter,
    Parsed,
    canonical_column,
    guess_time_unit,
    guess_units,
    is_banner,
)

_DELIMS = {",": b",", ";": b";", "tab": b"\t", "\t": b"\t", "space": None, " ": None, "whitespace": None}
# Candidate layouts in order of preference when as many lines fit each: (delimiter, decimal comma).
_CANDIDATES = ((b",", False), (b";", False), (b";", True), (b"\t", False), (None, False))

HEADER = "header"  # a line that names the columns (again): fits, gives no sample
HELD = "held"  # a line a parser keeps until its layout is settled
_FITS = (None, HEADER, NOT_FINITE)  # the line has the layout (NOT_FINITE: but a value is NaN/inf)
MAX_PENDING = 64  # lines held while no layout is found; older ones are counted and dropped


def _is_number(tok: bytes) -> bool:
    try:
        float(tok)
        return True
    except ValueError:
        return False


def _split(line: bytes, delim: bytes | None, decimal_comma: bool) -> list[bytes]:
    if decimal_comma:
        line = line.replace(b",", b".")
    return line.split(delim) if delim is not None else line.split()


def numeric_layouts(line: bytes, delimiters=None, ncols: int | None = None) -> list[tuple]:
    """The layouts ``(delimiter, decimal_comma, ncols)`` under which ``line`` is all numbers
    (at least 3 of them, or exactly ``ncols``)."""
    out = []
    for delim, dec in _CANDIDATES:
        if delimiters is not None and delim not in delimiters:
            continue
        toks = _split(line, delim, dec)
        n = len(toks)
        if (n == ncols if ncols else n >= 3) and all(_is_number(t) for t in toks):
            out.append((delim, dec, n))
    return out


def _misfit(line: bytes, reason: str) -> str:
    return BANNER if is_banner(line) else reason



def _without_comments(lines: list[bytes]) -> list[bytes]:
    """``lines`` less the comment lines (``#`` or ``//`` first, after any indentation)."""
    return [ln for ln in lines if not ln.lstrip().startswith((b"#", b"//"))]

class _LineParser(FrameParser):
    """Line splitting, and the per-line bookkeeping that makes text parsing chunk-independent.

    Subclasses give ``_parse(lines) -> (Parsed, reasons)`` (``reasons`` per line: None for a
    sample, HEADER, NOT_FINITE or a reject reason; or None for "all lines gave a sample"),
    and, when they settle a layout from the first lines, ``_probe(line)``, ``_held()``,
    ``_settle()`` and ``_reprobe()``. Rejects of lines that do not fit are counted once the
    next line fits (or at the end): ``RECONFIGURE_AFTER`` of them in a row make the parser
    probe again from those lines instead (:meth:`lines_until_stuck` hands them back).
    """

    def __init__(self, units=None, lsb_per_g=None):
        super().__init__(units, lsb_per_g)
        self._splitter = LineSplitter()
        self._run: list[tuple[bytes, str]] = []
        self.reconfigurations = 0

    # -- bytes ----------------------------------------------------------------------------
    def feed(self, data: bytes) -> Parsed:
        out = self.take_lines(self._splitter.split(data, self.rejects))
        self.samples += len(out)
        return out

    def finish(self) -> Parsed:
        tail = self._splitter.take_tail()
        out = Parsed.join([self.take_lines([tail] if tail else []), self.end()])
        self.samples += len(out)
        return out

    def discard_partial(self) -> None:
        tail = self._splitter.discard()
        if tail.strip():
            self.rejects.add(PARTIAL_AT_LOSS, tail[:60])

    # -- lines ----------------------------------------------------------------------------
    def take_lines(self, lines: list[bytes]) -> Parsed:
        """Parse complete lines, probing the layout again whenever it stops fitting."""
        parts = []
        while True:
            got, stuck = self.lines_until_stuck(lines)
            parts.append(got)
            if stuck is None:
                return Parsed.join(parts)
            run, lines = stuck
            self.reconfigurations += 1
            self._reprobe()
            parts.append(self.prime(run))

    def end(self) -> Parsed:
        """End of stream: settle with what is held and count the lines still pending."""
        out = self._settle()
        self._flush_run()
        return out

    def prime(self, lines: list[bytes]) -> Parsed:
        """Lines seen before this layout was chosen: parsed and counted, never a reason to
        probe again (each probe consumes new lines, so it always ends)."""
        parts = []
        lines = _without_comments(lines)
        i = 0
        while i < len(lines) and not self.configured:
            reason = self._probe(lines[i])
            if reason not in _FITS and reason != HELD:
                self.rejects.add(reason, lines[i])
            i += 1
            if self.configured:
                parts.append(self._held())
        if i < len(lines):
            got, reasons = self._parse(lines[i:])
            self._count(lines[i:], reasons)
            parts.append(got)
        return Parsed.join(parts)

    def lines_until_stuck(self, lines: list[bytes]) -> tuple[Parsed, tuple[list[bytes], list[bytes]] | None]:
        """Parse ``lines``; when ``RECONFIGURE_AFTER`` lines in a row do not fit, stop and return
        (the samples so far, (those lines, the lines not yet looked at)), else (samples, None)."""
        parts = []
        lines = _without_comments(lines)
        i = 0
        while i < len(lines) and not self.configured:
            line = lines[i]
            i += 1
            reason = self._probe(line)
            if reason == HELD:
                pass
            elif self._track(line, reason):
                return Parsed.join(parts), (self._take_run(), lines[i:])
            if self.configured:
                parts.append(self._held())
        if i >= len(lines):
            return Parsed.join(parts), None
        block = lines[i:]
        got, reasons = self._parse(block)
        if reasons is None:
            self._flush_run()
            parts.append(got)
            return Parsed.join(parts), None
        for k, (line, reason) in enumerate(zip(block, reasons)):
            if self._track(line, reason):
                start = k + 1 - len(self._run)  # the run may have begun in an earlier call
                if start > 0:
                    parts.append(self._parse(block[:start])[0])
                return Parsed.join(parts), (self._take_run(), block[k + 1 :])
        parts.append(got)
        return Parsed.join(parts), None

    def _track(self, line: bytes, reason: str | None) -> bool:
        """Count a fitting line (and the misfits before it); hold a misfit. True when stuck."""
        if reason in _FITS:
            self._flush_run()
            if reason == NOT_FINITE:
                self.rejects.add(NOT_FINITE, line)
            return False
        self._run.append((line, reason))
        return len(self._run) >= RECONFIGURE_AFTER

    def _flush_run(self) -> None:
        for line, reason in self._run:
            self.rejects.add(reason, line)
        self._run = []

    def _take_run(self) -> list[bytes]:
        run = [line for line, _ in self._run]
        self._run = []
        return run

    def _count(self, lines: list[bytes], reasons) -> None:
        if reasons is None:
            return
        for line, reason in zip(lines, reasons):
            if reason not in (None, HEADER):
                self.rejects.add(reason, line)

    # -- layout (parsers that probe override these) ----------------------------------------
    def _parse(self, lines: list[bytes]) -> tuple[Parsed, list | None]:
        raise NotImplementedError

    def _probe(self, line: bytes) -> str | None:
        return HELD

    def _held(self) -> Parsed:
        return Parsed.empty()

    def _settle(self) -> Parsed:
        return Parsed.empty()

    def _reprobe(self) -> None:
        pass


def _select(arr: np.ndarray, acc_idx, t_idx, temp_idx, time_scale) -> tuple[Parsed, np.ndarray | None]:
    """Pick columns out of a float matrix; rows with NaN/inf are dropped (their indices returned)."""
    acc = arr[:, acc_idx]
    good = np.isfinite(acc).all(axis=1)
    dev = None
    if t_idx is not None:
        dev = arr[:, t_idx] * time_scale
        good &= np.isfinite(dev)
    bad = None
    if not good.all():
        bad = np.flatnonzero(~good)
        acc = acc[good]
        dev = dev[good] if dev is not None else None
        arr = arr[good]
    temp = arr[:, temp_idx] if temp_idx is not None else np.full(len(acc), np.nan)
    return Parsed(np.ascontiguousarray(acc), np.ascontiguousarray(temp), dev), bad


def _mark_bad(reasons, bad, rows_at, n_lines):
    """Reasons with NOT_FINITE at the lines of the dropped rows ``bad``."""
    if bad is None:
        return reasons
    if reasons is None:
        reasons = [None] * n_lines
    for r in bad.tolist():
        reasons[rows_at[r] if rows_at is not None else r] = NOT_FINITE
    return reasons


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
        self._pending: list[tuple[bytes, list[tuple]]] = []
        self._votes: Counter = Counter()
        self._configured = False
        self.columns: list[str | None] = []
        self.header: list[bytes] | None = None
        self.time_unit: str | None = None
        self.delimiter: bytes | None = b","
        self.decimal_comma = False
        self.ncols = 0

    @property
    def configured(self) -> bool:
        return self._configured

    # -- the layout, from the lines most of which fit it ----------------------------------
    def _probe(self, line: bytes) -> str:
        delims = None if self._delim_opt is None else (_DELIMS[self._delim_opt],)
        fits = numeric_layouts(line, delims, len(self._columns_opt) if self._columns_opt else None)
        self._pending.append((line, fits))
        self._votes.update(fits)
        if len(self._pending) > MAX_PENDING:
            old, old_fits = self._pending.pop(0)
            self._votes.subtract(old_fits)
            self.rejects.add(_misfit(old, WRONG_COLUMNS), old)
        if fits and max(self._votes[f] for f in fits) >= self._probe_lines:
            self._configure(max(fits, key=lambda f: self._votes[f]))
        return HELD

    def _best_layout(self) -> tuple | None:
        order = {c: i for i, c in enumerate(_CANDIDATES)}
        best = [(-v, order[(d, c)], (d, c, n)) for (d, c, n), v in self._votes.items() if v > 0]
        return min(best)[2] if best else None

    def _held(self) -> Parsed:
        lines = [ln for ln, _ in self._pending]
        self._pending, self._votes = [], Counter()
        got, reasons = self._parse(lines)
        self._count(lines, reasons)
        return got

    def _settle(self) -> Parsed:
        if self._configured or not self._pending:
            return Parsed.empty()
        layout = self._best_layout()
        if layout is None:
            for line, _ in self._pending:
                self.rejects.add(_misfit(line, WRONG_COLUMNS), line)
            self._pending, self._votes = [], Counter()
            return Parsed.empty()
        self._configure(layout)
        return self._held()

    def _reprobe(self) -> None:
        self._configured = False

    def _configure(self, layout: tuple) -> None:
        """Settle header, columns and time unit (and units, the first time) for ``layout``,
        from the held lines."""
        delim, dec, ncols = layout
        old = (self.delimiter, self.decimal_comma, self.ncols)
        self.delimiter, self.decimal_comma = delim, dec
        lines = [ln for ln, _ in self._pending]
        data = [ln for ln, fits in self._pending if layout in fits]
        first = next(i for i, (_, fits) in enumerate(self._pending) if layout in fits)
        header = None
        for ln in reversed(lines[:first]):
            toks = [t.strip() for t in _split(ln, delim, dec)]
            if len(toks) == ncols and not any(_is_number(t) for t in toks) and any(
                    canonical_column(t.decode("utf-8", "replace"))[0] for t in toks):
                header = toks
                break
        if header is None and old == (delim, dec, ncols) and self.columns:
            self._configured = True  # the same layout again (after lines that did not fit)
            return
        self.header = header
        unit_hint = None
        if self._columns_opt is not None:
            names = list(self._columns_opt)
        elif header is not None:
            names = [t.decode("utf-8", "replace") for t in header]
        else:
            names = {3: ["ax", "ay", "az"], 4: ["t", "ax", "ay", "az"], 5: ["t", "ax", "ay", "az", "temp"],
                     6: ["ax", "ay", "az", "_", "_", "_"]}.get(ncols, ["t", "ax", "ay", "az"] + ["_"] * max(0, ncols - 4))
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
        canon.extend([None] * (ncols - len(canon)))
        self.columns = canon
        self.ncols = ncols
        self._acc_idx = [canon.index(a) for a in ("ax", "ay", "az")] if {"ax", "ay", "az"} <= set(canon) else None
        self._t_idx = canon.index("t") if "t" in canon else None
        self._temp_idx = canon.index("temp") if "temp" in canon else None
        probe = np.array([[float(t) for t in _split(ln, delim, dec)] for ln in data])
        if self._t_idx is not None:
            if self._time_unit_opt:
                time_unit = self._time_unit_opt
            elif time_unit is None:
                time_unit = guess_time_unit(probe[:, self._t_idx])
        self.time_unit = time_unit
        self._time_scale = TIME_SCALE.get(time_unit or "s", 1.0)
        if self.units is None:
            if unit_hint:
                self.units = unit_hint
            elif self._acc_idx is not None:
                self.units = guess_units(probe[:, self._acc_idx])
            else:
                self.units = "g"
        self._configured = True

    # -- parsing --------------------------------------------------------------------------
    def _is_header(self, toks: list[bytes]) -> bool:
        return self.header is not None and [t.strip() for t in toks] == self.header

    def _parse(self, lines: list[bytes]) -> tuple[Parsed, list | None]:
        """Samples of the lines that split into ncols numbers, and each line's reason."""
        if not lines:
            return Parsed.empty(), None
        if self._acc_idx is None:
            return Parsed.empty(), [MISSING_AXIS] * len(lines)
        d, ncols = self.delimiter, self.ncols
        arr = reasons = rows_at = None
        if d is not None and not self.decimal_comma and all(ln.count(d) == ncols - 1 for ln in lines):
            joined = d.join(lines)
            if b"\x00" not in joined:  # numpy reads "1\x00" as 1, float() does not
                try:
                    arr = np.array(joined.split(d)).astype(np.float64).reshape(-1, ncols)
                except ValueError:
                    pass  # some token is not a number: sort them out line by line
        if arr is None:
            rows, reasons, rows_at = [], [], []
            for i, ln in enumerate(lines):
                toks = _split(ln, d, self.decimal_comma)
                if len(toks) != ncols:
                    reasons.append(_misfit(ln, WRONG_COLUMNS))
                    continue
                try:
                    rows.append([float(t) for t in toks])
                    reasons.append(None)
                    rows_at.append(i)
                except ValueError:
                    # the board printing its header again (e.g. after a reset) is not an error
                    reasons.append(HEADER if self._is_header(toks) else _misfit(ln, NOT_A_NUMBER))
            arr = np.array(rows, dtype=float).reshape(-1, ncols)
        got, bad = _select(arr, self._acc_idx, self._t_idx, self._temp_idx, self._time_scale)
        return got, _mark_bad(reasons, bad, rows_at, len(lines))


_PLOTTER_SPLIT = re.compile(rb"[,\s]+")


class PlotterParser(_LineParser):
    """Arduino Serial Plotter lines: ``label:value`` pairs separated by commas, spaces or tabs.

    Labels map like csv headers (``ax``/``x``/``AccX``..., ``t``/``millis``, ``temp``); a line
    without all three axes is rejected. The first ``probe_lines`` good lines settle the units
    (unless given) and whether the stream is timed (when most of them carry a time); a later
    line without its time keeps its sample, with no device time (NaN).
    """

    name = "plotter"

    def __init__(self, units: str | None = None, lsb_per_g: float | None = None, time_unit: str | None = None, probe_lines: int = 5):
        super().__init__(units, lsb_per_g)
        self._labels: dict[bytes, tuple[str | None, str | None]] = {}
        self._time_unit_opt = time_unit
        self._probe_lines = max(1, int(probe_lines))
        self._pending: list[tuple] = []
        self._configured = False
        self._has_t = False
        self._time_scale = 1.0

    @property
    def configured(self) -> bool:
        return self._configured

    def _label(self, name: bytes) -> tuple[str | None, str | None]:
        got = self._labels.get(name)
        if got is None:
            got = canonical_column(name.decode("utf-8", "replace"))
            self._labels[name] = got
        return got

    def _row(self, ln: bytes) -> tuple | str:
        """(acc, t, temp, time-unit hint, units hint) of one line, or the reason it is rejected."""
        vals: dict[str, float] = {}
        t_hint = unit_hint = None
        for tok in _PLOTTER_SPLIT.split(ln.strip()):
            if not tok:
                continue
            name, sep, value = tok.partition(b":")
            if not sep:
                return _misfit(ln, NOT_A_NUMBER) if b":" not in ln else NOT_A_NUMBER
            canon, hint = self._label(name)
            if canon is None:
                continue
            try:
                vals[canon] = float(value)
            except ValueError:
                return NOT_A_NUMBER
            if canon == "t":
                t_hint = t_hint or hint
            elif hint:
                unit_hint = unit_hint or hint
        if not ("ax" in vals and "ay" in vals and "az" in vals):
            return MISSING_AXIS
        return ([vals["ax"], vals["ay"], vals["az"]], vals.get("t", np.nan), vals.get("temp", np.nan), t_hint, unit_hint)

    def _probe(self, line: bytes) -> str | None:
        row = self._row(line)
        if isinstance(row, str):
            return row
        self._pending.append(row)
        if len(self._pending) >= self._probe_lines:
            self._configure()
        return None

    def _configure(self) -> None:
        rows = self._pending
        ts = np.array([r[1] for r in rows], dtype=float)
        self._has_t = bool(len(ts)) and 2 * int(np.isfinite(ts).sum()) > len(ts)
        t_hint = next((r[3] for r in rows if r[3]), None)
        unit = self._time_unit_opt or t_hint or (guess_time_unit(ts) if self._has_t else "s")
        self._time_scale = TIME_SCALE[unit]
        if self.units is None:
            hint = next((r[4] for r in rows if r[4]), None)
            self.units = hint or (guess_units(np.array([r[0] for r in rows])) if rows else "g")
        self._configured = True

    def _held(self) -> Parsed:
        rows, self._pending = self._pending, []
        got, bad = self._to_parsed(rows)
        if bad is not None:
            self.rejects.add(NOT_FINITE, b"", len(bad))
        return got

    def _settle(self) -> Parsed:
        if self._configured or not self._pending:
            return Parsed.empty()
        self._configure()
        return self._held()

    def _to_parsed(self, rows: list[tuple]) -> tuple[Parsed, np.ndarray | None]:
        if not rows:
            return Parsed.empty(), None
        acc = np.array([r[0] for r in rows], dtype=float)
        temp = np.array([r[2] for r in rows], dtype=float)
        good = np.isfinite(acc).all(axis=1)
        bad = None if good.all() else np.flatnonzero(~good)
        dev = np.array([r[1] for r in rows], dtype=float)[good] * self._time_scale if self._has_t else None
        return Parsed(acc[good], temp[good], dev), bad

    def _parse(self, lines: list[bytes]) -> tuple[Parsed, list | None]:
        rows, reasons, rows_at = [], [], []
        for i, ln in enumerate(lines):
            row = self._row(ln)
            if isinstance(row, str):
                reasons.append(row)
            else:
                reasons.append(None)
                rows.append(row)
                rows_at.append(i)
        got, bad = self._to_parsed(rows)
        return got, _mark_bad(reasons, bad, rows_at, len(lines))


class MotionCalParser(_LineParser):
    """MotionCal's ``Raw:ax,ay,az,gx,gy,gz,mx,my,mz`` lines (9 integers; accelerometer counts at
    ``lsb_per_g`` = 8192 unless told otherwise). Other lines (``Uni:``, ``Cal1:``, text) are
    counted as rejected and skipped."""

    name = "motioncal"

    def __init__(self, lsb_per_g: float | None = 8192.0, units: str | None = "counts"):
        super().__init__(units or "counts", 8192.0 if lsb_per_g is None else lsb_per_g)

    def _parse(self, lines: list[bytes]) -> tuple[Parsed, list | None]:
        good: list[bytes] = []
        reasons: list | None = []
        rows_at: list[int] | None = []
        for i, ln in enumerate(lines):
            s = ln.strip()
            if not s.startswith(b"Raw:"):
                reasons.append(NOT_RAW)
            elif s.count(b",") != 8:
                reasons.append(WRONG_COLUMNS)
            else:
                reasons.append(None)
                good.append(s[4:])
                rows_at.append(i)
        arr = None
        joined = b",".join(good)
        if good and b"\x00" not in joined:
            try:
                arr = np.array(joined.split(b",")).astype(np.float64).reshape(-1, 9)
            except ValueError:
                pass
        if arr is None:
            rows, at = [], []
            for body, i in zip(good, rows_at):
                try:
                    rows.append([float(t) for t in body.split(b",")])
                    at.append(i)
                except ValueError:
                    reasons[i] = NOT_A_NUMBER
            arr, rows_at = np.array(rows, dtype=float).reshape(-1, 9), at
        if len(rows_at) == len(lines):
            reasons = rows_at = None  # every line gave a sample
        got, bad = _select(arr, [0, 1, 2], None, None, 1.0)
        return got, _mark_bad(reasons, bad, rows_at, len(lines))
