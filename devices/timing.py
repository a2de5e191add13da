"""Sample timestamps: the device's own clock when it sends one, else host arrival time
corrected for batching.

A serial adapter delivers samples in bursts (USB polls every 1-16 ms, the OS wakes the
reader later still), so stamping every sample of a burst with the burst's arrival time
would make fake steps. Without device timestamps, a burst of n samples arriving at T is
spread back from T at the measured sample period (the long-run rate over the last seconds,
which converges to the board's true rate), and never before the previous sample: the
times stay increasing and follow the host clock on average without drifting.

With device timestamps, t = device time - first device time + host time of the first sample
(seconds since the stream started, like host stamps). A timestamp that jumps (backwards, or
forwards by more than ``JUMP_STEPS`` typical steps) is judged by the sample after it (in the
same batch, or the next one): when that one goes on from the old clock, the jump was one
corrupted timestamp (``glitches``): its sample is placed one step after the previous one and
nothing later moves. When it goes on from the jumped value, the jump was real: backwards, the
board was reset (``resets``) and the new clock is anchored at host time; forwards, samples
were lost and the old anchor still holds. A sample without device time (NaN among timed
ones) is placed one typical step after the previous sample.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from calib_engine.support.median import median

JUMP_STEPS = 8  # a forward step longer than this many typical steps is checked against the next sample


class Timestamper:
    """Assign times (s since the stream start) to each parsed batch."""

    def __init__(self, window_s: float = 3.0):
        self.window_s = window_s
        self._arrivals: deque[tuple[float, int]] = deque()
        self._count = 0
        self._last_t = -np.inf
        self._dev_anchor: tuple[float, float] | None = None  # (device t, host t)
        self._last_dev = np.nan  # the last device time taken as good
        self._step = np.nan  # the typical device step (s)
        self._suspect: float | None = None  # a jumped device time waiting for the next sample
        self._suspect_t = np.nan  # ... and the time it was given
        self._gap = 0  # samples since the last good device time (a step across them is not one step)
        self.resets = 0
        self.glitches = 0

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
        finite = np.isfinite(dev)
        if self._dev_anchor is None and not finite.any():
            return self._from_host(len(dev), arrival)
        if self._suspect is None and finite.all():
            steps = np.diff(dev) if np.isnan(self._last_dev) else np.diff(dev, prepend=self._last_dev)
            if np.all(steps >= 0) and not (np.isfinite(self._step) and np.any(steps > JUMP_STEPS * self._step)):
                if self._dev_anchor is None:
                    self._anchor(dev[0], arrival - (dev[-1] - dev[0]))
                d0, h0 = self._dev_anchor
                self._learn_step(steps[1:] if self._gap and len(steps) == len(dev) else steps)
                self._last_dev = float(dev[-1])
                self._gap = 0
                return dev - d0 + h0
        return self._from_device_slow(dev, finite, arrival)

    def _anchor(self, dev0: float, host0: float) -> None:
        self._dev_anchor = (float(dev0), float(max(host0, self._last_t + 1e-6, 0.0)))

    def _learn_step(self, steps: np.ndarray) -> None:
        pos = steps[steps > 0]
        if len(pos):
            new = median(pos)  # np.median's value; its first call would import numpy.ma (50 ms)
            w = min(1.0, len(pos) / 8)
            self._step = new if np.isnan(self._step) else (1 - w) * self._step + w * new

    def _jumped(self, d: float) -> bool:
        prev = self._last_dev
        if np.isnan(prev):
            return False
        return d < prev or (np.isfinite(self._step) and d - prev > JUMP_STEPS * self._step)

    def _goes_on(self, frm: float, d: float) -> bool:
        """True when ``d`` is a plausible next device time after ``frm``."""
        limit = JUMP_STEPS * self._step if np.isfinite(self._step) else np.inf
        return frm <= d <= frm + 2 * limit

    def _from_device_slow(self, dev: np.ndarray, finite: np.ndarray, arrival: float) -> np.ndarray:
        """Sample by sample: samples without device time, and jumps judged by the next sample."""
        n = len(dev)
        out = np.empty(n)
        last_fin = float(dev[finite][-1]) if finite.any() else np.nan
        step = self._step if np.isfinite(self._step) else (self.period() or 1e-3)
        for i in range(n):
            d = float(dev[i])
            if not finite[i]:
                self._gap += 1
                out[i] = self._last_t + step if np.isfinite(self._last_t) else max(0.0, arrival - (n - 1 - i) * step)
                self._last_t = out[i]
                continue
            if self._dev_anchor is None:
                self._anchor(d, arrival - (last_fin - d))
            if self._suspect is not None:
                s, self._suspect = self._suspect, None
                if self._goes_on(s, d) and not (s < self._last_dev and self._goes_on(self._last_dev, d)):
                    if s < self._last_dev:  # the clock restarted: a board reset
                        self.resets += 1
                        # anchored at host time, after the suspect's own (already given) time
                        self._anchor(s, arrival - (last_fin - s) if last_fin >= s else -np.inf)
                    self._last_dev = s
                elif self._goes_on(self._last_dev, d):
                    self.glitches += 1  # one corrupted timestamp: nothing after it moves
            if self._jumped(d):
                self._gap += 1
                self._suspect, self._suspect_t = d, self._last_t + step
                out[i] = self._suspect_t
                self._last_t = out[i]
                continue
            d0, h0 = self._dev_anchor
            if not np.isnan(self._last_dev) and d > self._last_dev and not self._gap:
                self._learn_step(np.array([d - self._last_dev]))
            self._last_dev = d
            self._gap = 0
            out[i] = d - d0 + h0
            self._last_t = out[i]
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
