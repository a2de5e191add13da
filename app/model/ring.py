"""A thread-safe mirrored ring buffer of the latest samples, for the live plot (no Qt).

Every row is written twice, at ``i`` and ``i + capacity``, so the newest ``k`` rows are always one
contiguous slice: reading them is a view, never a concatenation across the wrap (friture's
``ringbuffer.py`` idiom; about 12 us per push + view against 0.5 ms for a deque converted to
an array). The writer (the acquisition thread) pushes blocks; the GUI timer copies the rows it
needs under the lock and plots outside it. ``total`` counts every row ever pushed, so a reader
can tell "nothing new since the last frame" in O(1) and count rows it never saw.
"""

from __future__ import annotations

import threading

import numpy as np


class SampleRing:
    """The last ``capacity`` rows of ``width`` floats (by default t, ax, ay, az)."""

    def __init__(self, capacity: int, width: int = 4):
        if capacity < 1:
            raise ValueError(f"capacity must be at least 1, got {capacity}")
        self.capacity = int(capacity)
        self.width = int(width)
        self._buf = np.zeros((2 * self.capacity, self.width))
        self._head = 0  # where the next row goes, in [0, capacity)
        self._count = 0  # rows held, <= capacity
        self._total = 0  # rows ever pushed
        self._lock = threading.Lock()

    @property
    def total(self) -> int:
        """Rows ever pushed (a cheap 'is there anything new' check for the reader)."""
        return self._total

    def __len__(self) -> int:
        return self._count

    def push(self, rows: np.ndarray) -> None:
        """Append rows (n, width); only the newest ``capacity`` of a huge block are kept."""
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != self.width:
            raise ValueError(f"rows must have shape (n, {self.width}), got {rows.shape}")
        n = len(rows)
        if n == 0:
            return
        with self._lock:
            self._total += n
            if n > self.capacity:
                rows = rows[-self.capacity :]
            m = len(rows)
            first = min(m, self.capacity - self._head)
            h, c = self._head, self.capacity
            self._buf[h : h + first] = rows[:first]
            self._buf[h + c : h + c + first] = rows[:first]
            rest = m - first
            if rest:
                self._buf[:rest] = rows[first:]
                self._buf[c : c + rest] = rows[first:]
            self._head = (h + m) % c
            self._count = min(c, self._count + m)

    def latest(self, k: int | None = None) -> tuple[np.ndarray, int]:
        """A copy of the newest ``k`` rows (all held rows by default) and ``total`` at that moment."""
        with self._lock:
            k = self._count if k is None else max(0, min(int(k), self._count))
            end = self._head + self.capacity
            return self._buf[end - k : end].copy(), self._total
