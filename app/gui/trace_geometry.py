"""What the live trace draws, before any painting: tick positions and labels, and each curve
cut down to the peaks of each pixel column.

Pure functions over numpy arrays (no Qt), so the view's geometry is tested on its own.
"""

from __future__ import annotations

import math

import numpy as np


def nice_ticks(lo: float, hi: float, max_count: int = 8) -> tuple[np.ndarray, float]:
    """Round tick values inside [lo, hi] (steps of 1, 2 or 5 times a power of ten, at most
    ``max_count`` of them) and the step between them; no ticks for an empty or unusable range."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo or max_count < 1:
        return np.zeros(0), 0.0
    raw = (hi - lo) / max_count
    power = 10.0 ** math.floor(math.log10(raw))
    step = next(m * power for m in (1.0, 2.0, 5.0, 10.0) if m * power >= raw)
    first = math.ceil(lo / step - 1e-9)
    last = math.floor(hi / step + 1e-9)
    ticks = np.arange(first, last + 1) * step
    ticks[np.abs(ticks) < step * 1e-9] = 0.0  # "0", never "-0" or "1e-17"
    return ticks, step


def tick_label(value: float, step: float) -> str:
    """``value`` with as many decimals as a ``nice_ticks`` step (1, 2 or 5 times a power of ten)
    needs: "-0.5", "10", "0.05"."""
    decimals = min(12, max(0, -math.floor(math.log10(step) + 1e-9))) if step > 0 else 0
    text = f"{value:.{decimals}f}"
    return "0" if float(text) == 0 else text


def peak_envelope(x: np.ndarray, y: np.ndarray, x0: float, x1: float, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """The points of (x, y) to draw in [x0, x1] over ``columns`` pixel columns.

    ``x`` is ascending (time). Where there are more than two points a column, each column keeps
    its lowest and its highest sample, in time order, so a spike of one sample still shows (as
    pyqtgraph's "peak" downsampling); otherwise the samples in view are returned as they are,
    with one neighbour each side so the line reaches the edges. Non-finite samples are left out.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if len(x) == 0 or columns < 1 or not x1 > x0:
        return np.zeros(0), np.zeros(0)
    i0 = max(int(np.searchsorted(x, x0, "left")) - 1, 0)
    i1 = min(int(np.searchsorted(x, x1, "right")) + 1, len(x))
    x, y = x[i0:i1], y[i0:i1]
    finite = np.isfinite(y) & np.isfinite(x)
    if not finite.all():
        x, y = x[finite], y[finite]
    if len(x) <= 2 * columns:
        return x, y
    # the columns 0 .. columns-1 in view (x1 itself in the last one); the neighbours outside
    # the view keep a column of their own each side (-1, columns), so the line reaches the edges
    col = np.clip(np.floor((x - x0) * (columns / (x1 - x0))).astype(np.int64), 0, columns - 1)
    col[x < x0] = -1
    col[x > x1] = columns
    starts = np.concatenate(([0], np.flatnonzero(np.diff(col)) + 1))
    lo = np.minimum.reduceat(y, starts)
    hi = np.maximum.reduceat(y, starts)
    # which of the column's extremes came first: the line then runs through them in time order
    seg = np.repeat(np.arange(len(starts)), np.diff(np.append(starts, len(y))))
    first_is_low = _first_index(y == lo[seg], seg) <= _first_index(y == hi[seg], seg)
    xc = x0 + (col[starts] + 0.5) * ((x1 - x0) / columns)
    ys = np.where(first_is_low[:, None], np.stack([lo, hi], 1), np.stack([hi, lo], 1)).ravel()
    return np.repeat(xc, 2), ys


def _first_index(hit: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Per segment, the position of its first True in ``hit`` (segments are ascending runs and
    each holds at least one True: its own extreme)."""
    where = np.flatnonzero(hit)
    owner = seg[where]
    return where[np.flatnonzero(np.diff(owner, prepend=-1))]
