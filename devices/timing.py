"""Sample timestamps: the device's own clock when it sends one, else host arrival time
corrected for batching.

A serial adapter delivers samples in bursts (USB polls every 1-16 ms, the OS wakes the
reader later still), so stamping every sample of a burst with the burst's arrival time
would make fake steps. Without device timestamps, a burst of n samples arriving at T is
spread back from T at the measured sample period (the long-run rate over the last seconds,
which converges to the board's true rate), and never before the previous sample: the
times stay increasing and follow the host clock on average without drifting.

With device timestamps, t = device time - first device time + host time of the first sample
(seconds since the stream started, like host stamps); a device clock that jumps backwards
(the board was reset) re-anchors at the current host time.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class Timestamper:
    """Assign times (s since the stream start) to each parsed batch."""

    def __init__(self, window_s: float = 3.0):
        self.window_s = window_s
        self._arrivals: deque[tuple[float, int]] = deque()
        self._count = 0
        self._last_t = -np.inf
        self._dev_anchor: tuple[float, float] | None = None  # (device t, host t)
        self._last_dev = -np.inf
        self.resets = 0

    def period(self) -> float | None:
        """Measured seconds per sample over the recent window (None until it is known)."""
        if len(self._arrivals) < 2:
            return None
        (t0, c0), (t1, c1) = self._arrivals[0], self._arrivals[-1]
        if c1 <= c0 or t1 <= t0:
            return None
        return (t1 - t0) / (c1 - c0)

    def reset_host_clock(self) -> None:
        """Forget the rate history (after a reconnect the gap is not a slow sample rate)."""
        self._arrivals.clear()

    def assign(self, n: int, arrival: float, device_t: np.ndarray | None = None) -> np.ndarray:
        if n == 0:
            return np.empty(0)
        if device_t is not None:
            t = self._from_device(np.asarray(device_t, float), arrival)
        else:
            t = self._from_host(n, arrival)
        self._last_t = float(t[-1])
        return t

    def _from_device(self, dev: np.ndarray, arrival: float) -> np.ndarray:
        out = np.empty(len(dev))
        prev = np.concatenate([[self._last_dev], dev[:-1]])
        breaks = np.flatnonzero(dev < prev)  # the device clock went backwards: a board reset
        bounds = sorted({0, *breaks.tolist(), len(dev)})
        for a, b in zip(bounds[:-1], bounds[1:]):
            if self._dev_anchor is None or a in breaks:
                if self._dev_anchor is not None:
                    self.resets += 1
                # the newest sample of the batch arrived at `arrival`
                host0 = max(arrival - (dev[len(dev) - 1] - dev[a] if b == len(dev) else 0.0), self._last_t + 1e-6, 0.0)
                self._dev_anchor = (float(dev[a]), float(host0))
            d0, h0 = self._dev_anchor
            out[a:b] = dev[a:b] - d0 + h0
            self._last_t = float(out[b - 1])
        self._last_dev = float(dev[-1])
        return out

    def _from_host(self, n: int, arrival: float) -> np.ndarray:
        self._count += n
        self._arrivals.append((arrival, self._count))
        while len(self._arrivals) > 2 and arrival - self._arrivals[1][0] > self.window_s:
            self._arrivals.popleft()
        dt = self.period()
        last = self._last_t
        if dt is None:
            if np.isfinite(last):
                dt = (arrival - last) / n
            else:
                return np.full(1, arrival) if n == 1 else np.linspace(arrival - 1e-3 * (n - 1), arrival, n)
        t = arrival - dt * np.arange(n - 1, -1, -1)
        if np.isfinite(last) and t[0] <= last:
            t = last + (arrival - last) * np.arange(1, n + 1) / n if arrival > last else last + 1e-6 * np.arange(1, n + 1)
        return t
