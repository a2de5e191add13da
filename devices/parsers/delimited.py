"""The ``csv`` line parser: delimited numeric columns (``CsvParser``), and the layouts under
which a line is all numbers (``numeric_layouts``, which the auto-detector asks too).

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
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from devices.parsers.common import (
    MISSING_AXIS,
    NOT_A_NUMBER,
    TIME_SCALE,
    WRONG_COLUMNS,
    Parsed,
    canonical_column,
    guess_time_unit,
    guess_units,
)
from devices.parsers.line_parser import HEADER, HELD, MAX_PENDING, LineParser, mark_bad, misfit, select_columns

_DELIMS = {",": b",", ";": b";", "tab": b"\t", "\t": b"\t", "space": None, " ": None, "whitespace": None}
# Candidate layouts in order of preference when as many lines fit each: (delimiter, decimal comma).
_CANDIDATES = ((b",", False), (b";", False), (b";", True), (b"\t", False), (None, False))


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


class CsvParser(LineParser):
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
            self.rejects.add(misfit(old, WRONG_COLUMNS), old)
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
                self.rejects.add(misfit(line, WRONG_COLUMNS), line)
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
                    reasons.append(misfit(ln, WRONG_COLUMNS))
                    continue
                try:
                    rows.append([float(t) for t in toks])
                    reasons.append(None)
                    rows_at.append(i)
                except ValueError:
                    # the board printing its header again (e.g. after a reset) is not an error
                    reasons.append(HEADER if self._is_header(toks) else misfit(ln, NOT_A_NUMBER))
            arr = np.array(rows, dtype=float).reshape(-1, ncols)
        got, bad = select_columns(arr, self._acc_idx, self._t_idx, self._temp_idx, self._time_scale)
        return got, mark_bad(reasons, bad, rows_at, len(lines))
