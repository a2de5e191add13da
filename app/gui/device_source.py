"""The window's view of a device stream, over ``devices`` (no Qt).

``open_stream(url, options)`` returns an object with ``start()``, ``stop()``,
``read_new() -> (t, acc, temp)``, ``units``, ``lsb_per_g``, ``nominal_rate_hz`` and
``finished``; ``stream_stats`` and ``sim_control`` read its counters and, for the simulated
board, the handle that turns it. This is the only module that knows the device layer's API.
"""

from __future__ import annotations

import threading
import time
from urllib.parse import parse_qsl, quote, urlsplit

import numpy as np

from calib_engine.simulate import BoardSimulator


def _rotate(v: np.ndarray, axis: np.ndarray, deg: float) -> np.ndarray:
    """Rodrigues rotation of v about the unit ``axis`` by ``deg`` degrees."""
    a = np.radians(deg)
    axis = axis / np.linalg.norm(axis)
    return v * np.cos(a) + np.cross(axis, v) * np.sin(a) + axis * (axis @ v) * (1 - np.cos(a))


class SimControl:
    """Turning the simulated board: by angles (arrow keys, drag), to a direction, or the tour."""

    def __init__(self, board: BoardSimulator, lock: threading.Lock):
        self.board = board
        self.lock = lock
        self._aim: np.ndarray | None = None

    @property
    def tour(self) -> bool:
        return bool(self.board.tour)

    def set_tour(self, on: bool) -> None:
        with self.lock:
            self.board.set_tour(on)
            self._aim = None

    def point(self, direction: np.ndarray) -> None:
        d = np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        with self.lock:
            self.board.set_direction(d)
            self._aim = d

    def turn(self, roll_deg: float, pitch_deg: float) -> None:
        """Roll about the sensor's Y axis and pitch about its X axis, from where it is aimed."""
        with self.lock:
            d = self._aim if self._aim is not None else self.board.true_direction
        d = _rotate(np.asarray(d, float), np.array([0.0, 1.0, 0.0]), roll_deg)
        d = _rotate(d, np.array([1.0, 0.0, 0.0]), pitch_deg)
        self.point(d)


class LocalSimStream:
    """The simulated board in real time (x ``speed``): samples due by the wall clock, on demand."""

    def __init__(self, rate_hz: float = 200.0, seed: int = 1, tour: bool = True, speed: float = 1.0,
                 rest_s=(2.0, 4.0), motion_s=(1.0, 2.0), units: str = "g"):
        self.board = BoardSimulator(rate_hz=rate_hz, seed=seed, tour=tour, units=units, rest_s=rest_s,
                                    motion_s=motion_s)
        self.units = units
        self.lsb_per_g = self.board.errors.lsb_per_g if units == "counts" else None
        self.nominal_rate_hz = float(rate_hz)
        self.speed = float(speed)
        self.finished = False
        self.lock = threading.Lock()
        self.control = SimControl(self.board, self.lock)
        self._t0: float | None = None
        self._sent = 0
        self.rejected = 0
        self.state = "closed"

    def start(self) -> None:
        self._t0 = time.monotonic()
        self.state = "streaming"

    def stop(self) -> None:
        self.state = "closed"

    def read_new(self):
        if self._t0 is None or self.state != "streaming":
            return np.zeros(0), np.zeros((0, 3)), np.zeros(0)
        due = int((time.monotonic() - self._t0) * self.nominal_rate_hz * self.speed)
        n = min(due - self._sent, int(self.nominal_rate_hz * self.speed))  # at most 1 s of data per call
        if n <= 0:
            return np.zeros(0), np.zeros((0, 3)), np.zeros(0)
        with self.lock:
            t, acc, temp = self.board.generate(n)
        self._sent += n
        return t, acc, temp

    def stats(self) -> dict:
        el = time.monotonic() - self._t0 if self._t0 else 0.0
        return {"state": self.state, "rate_hz": self._sent / el if el > 0 else 0.0, "rejected": self.rejected}


def _sim_from_url(url: str) -> LocalSimStream:
    q = dict(parse_qsl(urlsplit(url).query))
    rest = float(q["rest"]) if "rest" in q else None
    return LocalSimStream(
        rate_hz=float(q.get("rate", 200)),
        seed=int(q.get("seed", 1)),
        tour=q.get("tour", "1") not in ("0", "false", "no"),
        speed=float(q.get("speed", 1)),
        rest_s=(rest, rest * 1.3) if rest else (2.0, 4.0),
        motion_s=(0.6, 1.0) if rest and rest < 2 else (1.0, 2.0),
        units=q.get("units", "g"),
    )


def open_stream(url: str, options: dict | None = None):
    """Open a device URL for the window."""
    if url.startswith("sim:"):
        return _sim_from_url(url)
    raise NotImplementedError(f"device layer not available for {url}")


def stream_stats(stream) -> dict:
    return stream.stats()


def sim_control(stream):
    return getattr(stream, "control", None)


def replay_url(path: str, speed: float) -> str:
    return f"replay://{quote(str(path))}?speed={'max' if speed <= 0 else f'{speed:g}'}"
