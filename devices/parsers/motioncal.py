"""The ``motioncal`` line parser: MotionCal's ``Raw:`` lines of nine integers (``MotionCalParser``)."""

from __future__ import annotations

import numpy as np

from devices.parsers.common import NOT_A_NUMBER, NOT_RAW, WRONG_COLUMNS, Parsed
from devices.parsers.line_parser import LineParser, mark_bad, select_columns

class MotionCalParser(LineParser):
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
        got, bad = select_columns(arr, [0, 1, 2], None, None, 1.0)
        return got, mark_bad(reasons, bad, rows_at, len(lines))
