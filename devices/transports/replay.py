"""Replay of a recorded session file through the same pipeline as a live board.

The file is read with ``calib_engine.sessions.reader.read_session`` and sent back as text lines
``t,ax,ay,az[,temp]`` (17 significant digits, so values survive exactly), paced by the file's
own timestamps divided by ``speed`` (1 = real time, 10 = ten times faster, ``None``/0/inf = as
fast as the reader takes them). The file's times are the device timestamps downstream, so a
replayed session keeps its sample spacing whatever the speed.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np

from devices.errors import DeviceError
from devices.transports.base import Transport

FAST_CHUNK = 4096


class ReplayTransport(Transport):
    kind = "bytes"

    def __init__(self, path: str | Path, speed: float | None = 1.0, loop: bool = False, **read_options):
        super().__init__()
        self.path = Path(path)
        if speed is not None and (speed < 0 or math.isnan(speed)):
            raise ValueError(f"replay speed must be positive (or 0 for as fast as possible), got {speed}")
        self.speed = None if (speed is None or speed == 0 or math.isinf(speed)) else float(speed)
        self.loop = loop
        self.read_options = read_options
        self.recording = None
        self._pos = 0
        self._open = False
        self._cancel = threading.Event()
        self._header_sent = False

    @property
    def description(self) -> str:
        return f"replay {self.path}" + (f" x{self.speed:g}" if self.speed else " (as fast as possible)")

    @property
    def is_open(self) -> bool:
        return self._open

    def open(self) -> None:
        if self.recording is None:
            try:
                from calib_engine.sessions.reader import read_session
            except ImportError as e:  # pragma: no cover - session_io is part of the engine
                raise DeviceError("session reading is not available", "install the full accelcal engine") from e
            if not self.path.is_file():
                raise DeviceError(f"replay file {self.path} does not exist", "check the path")
            self.recording = read_session(self.path, **self.read_options)
            rec = self.recording
            self._t = np.asarray(rec.t, float)
            self._has_temp = rec.temp is not None and bool(np.isfinite(rec.temp).any())
            cols = [self._t, rec.acc[:, 0], rec.acc[:, 1], rec.acc[:, 2]]
            if self._has_temp:
                cols.append(np.asarray(rec.temp, float))
            self._rows = np.column_stack(cols) if len(self._t) else np.empty((0, len(cols)))
        self._open = True
        self._start = time.monotonic()
        self._t_first = float(self._t[0]) if len(self._t) else 0.0
        self._base = self._pos
        self.finished = self._pos >= len(self._t)

    def _encode(self, i0: int, i1: int) -> bytes:
        fmt = ",".join(["%.17g"] * self._rows.shape[1]) + "\n"
        body = "".join(fmt % tuple(r) for r in self._rows[i0:i1]).encode()
        if not self._header_sent:
            self._header_sent = True
            head = "t,ax,ay,az" + (",temp" if self._has_temp else "") + "\n"
            return head.encode() + body
        return body

    def read(self, timeout: float) -> bytes:
        n = len(self._t)
        if self._pos >= n:
            if self.loop and n:
                self._pos = 0
                self.open()
            else:
                self.finished = True
                return b""
        if self.speed is None:
            i1 = min(n, self._pos + FAST_CHUNK)
        else:
            deadline = time.monotonic() + timeout
            while True:
                elapsed = (time.monotonic() - self._start) * self.speed
                i1 = int(np.searchsorted(self._t, self._t_first + elapsed, side="right"))
                i1 = min(max(i1, self._pos), n)
                if i1 > self._pos:
                    break
                now = time.monotonic()
                if now >= deadline:
                    return b""
                nxt = self._start + (self._t[self._pos] - self._t_first) / self.speed
                if self._cancel.wait(max(0.0005, min(deadline, nxt) - now)):
                    self._cancel.clear()
                    return b""
        out = self._encode(self._pos, i1)
        self._pos = i1
        return out

    def cancel_read(self) -> None:
        self._cancel.set()

    def write(self, data: bytes) -> int:
        return len(data)

    def close(self) -> None:
        self._open = False

    def defaults(self) -> dict:
        rec = self.recording
        out = {"format": "csv"}
        if rec is not None:
            out["units"] = rec.units
            if rec.lsb_per_g:
                out["lsb_per_g"] = rec.lsb_per_g
        return out

    def info(self) -> dict:
        out = {"device": self.description, "replay_of": str(self.path)}
        if self.recording is not None:
            for k in ("device", "url"):
                if k in self.recording.metadata:
                    out[f"original_{k}"] = self.recording.metadata[k]
        return out
