"""The ``plotter`` line parser: Arduino Serial Plotter ``label:value`` lines (``PlotterParser``)."""

from __future__ import annotations

import re

import numpy as np

from devices.parsers.common import (
    MISSING_AXIS,
    NOT_A_NUMBER,
    NOT_FINITE,
    TIME_SCALE,
    Parsed,
    canonical_column,
    guess_time_unit,
    guess_units,
)
from devices.parsers.line_parser import LineParser, mark_bad, misfit

_PLOTTER_SPLIT = re.compile(rb"[,\s]+")


class PlotterParser(LineParser):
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
                return misfit(ln, NOT_A_NUMBER) if b":" not in ln else NOT_A_NUMBER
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
        return got, mark_bad(reasons, bad, rows_at, len(lines))
