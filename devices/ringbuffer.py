"""A mirrored numpy ring buffer of samples with independent reader cursors.

Every row is stored twice, at ``i % C`` and ``i % C + C`` in a ``(2C, k)`` array, so the last
``n <= C`` rows are always one contiguous slice: reading is a view plus one copy, with no
concatenation (friture's ``ringbuffer.py`` idiom; ~10 us per push+read against ~500 us for a
deque turned into an array). One writer (the device thread) pushes; any number of readers each
keep their own position (``Cursor``) and pull what is new since their last pull. A reader that
falls more than ``C`` rows behind loses the oldest rows; the loss is counted on its cursor.
All access goes through one lock; readers get copies, never views into the live buffer.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np


@dataclass
class Cursor:
    """A reader's position in the stream (total rows seen) and the rows it missed by lagging."""

    position: int = 0
    lost: int = 0


class RingBuffer:
    """``capacity`` rows of ``width`` float64 columns; ``head`` counts every row ever pushed."""

    def __init__(self, capacity: int, width: int):
        if capacity < 1 or width < 1:
            raise ValueError("capacity and width must be positive")
        self.capacity = int(capacity)
        self.width = int(width)
        self._buf = np.full((2 * self.capacity, self.width), np.nan)
        self._head = 0
        self._lock = threading.Lock()

    @property
    def head(self) -> int:
        """Total number of rows pushed since creation."""
        with self._lock:
            return self._head

    def push(self, rows: np.ndarray) -> None:
        """Append ``rows`` (m, width); when m exceeds the capacity only the newest rows are kept."""
        rows = np.asarray(rows, dtype=float).reshape(-1, self.width)
        m = len(rows)
        if m == 0:
            return
        cap = self.capacity
        with self._lock:
            head = self._head
            if m > cap:
                head += m - cap
                rows = rows[-cap:]
            start = head % cap
            n = len(rows)
            first = min(n, cap - start)
            self._buf[start : start + first] = rows[:first]
            self._buf[start + cap : start + cap + first] = rows[:first]
            if first < n:
                rest = n - first
                self._buf[:rest] = rows[first:]
                self._buf[cap : cap + rest] = rows[first:]
            self._head = head + n

    def _slice(self, begin: int, end: int) -> np.ndarray:
        start = begin % self.capacity
        return self._buf[start : start + (end - begin)].copy()

    def read_new(self, cursor: Cursor, max_rows: int | None = None) -> np.ndarray:
        """Copy of the rows pushed since ``cursor`` last read (oldest first); advances it.

        Rows already overwritten are skipped and added to ``cursor.lost``. ``max_rows`` caps one
        read (the rest stays for the next call).
        """
        with self._lock:
            head = self._head
            begin = cursor.position
            oldest = head - min(head, self.capacity)
            if begin < oldest:
                cursor.lost += oldest - begin
                begin = oldest
            end = head if max_rows is None else min(head, begin + max_rows)
            out = self._slice(begin, end)
            cursor.position = end
            return out

    def latest(self, n: int) -> np.ndarray:
        """Copy of the newest ``min(n, available)`` rows, oldest first."""
        with self._lock:
            head = self._head
            n = max(0, min(int(n), head, self.capacity))
            return self._slice(head - n, head)

    def cursor_at_head(self) -> Cursor:
        """A cursor that will see only rows pushed from now on."""
        with self._lock:
            return Cursor(position=self._head)
