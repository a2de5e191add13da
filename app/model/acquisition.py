"""The acquisition thread: device stream -> session file, rest detector, plot ring (no Qt).

One plain ``threading.Thread`` per connection pulls the device stream's new samples every few
milliseconds, writes them to the autosaved session as they arrive, feeds the online rest
detector and pushes them into the :class:`SampleRing` the plot reads. Poses and status
messages go into queues the GUI timer drains; nothing here touches Qt, so the GUI thread only
ever copies what is ready. Every sample the stream delivers is counted, so "dropped" is a
number (stream losses + plot-ring overwrites the GUI never needed are not drops).

When the device is lost (a ``lost`` message), whatever the port delivers afterwards may be another
board (a swapped cable, a stable symlink): it is *held* (plotted, but neither recorded nor fed to the
rest detector) until the window knows who is there and calls :meth:`Acquisition.resume` (the same
board: the held samples are processed in order) or stops this acquisition (another board).
While :attr:`recording` is off (after an export, during a verification) samples are plotted and
fed to the detector but not written to the session file, so the file holds exactly the rests the
calibration came from and a replay of it gives the same calibration.

The rests are found by :class:`calib_engine.live_rests.LiveRests`, the one live loop (rate probe,
online detector) the command line's live calibrate, ``verify`` and the jig use too, so the window
finds the same rests in the same samples.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass

import numpy as np

from app.model.logfile import LOGGER, log_path
from app.model.ring import SampleRing
from calib_engine.live_rests import LiveRests

POLL_S = 0.005
CURSOR_SAMPLES = 0.25  # seconds of samples averaged for the live gravity cursor


@dataclass
class AcquisitionStats:
    """Counters the status line and the benchmark read."""

    samples: int = 0  # delivered by the stream and processed here
    written: int = 0  # written to the session file
    poses: int = 0
    last_t: float = float("nan")
    lag_s: float = 0.0  # wall-clock delay from a batch's arrival to its processing
    errors: int = 0


class Acquisition:
    """Pull ``stream`` into ``ring``, ``writer`` and ``detector`` on a background thread.

    ``stream``: ``start()``, ``stop()``, ``read_new() -> (t (n,), acc (n, 3), temp (n,))``.
    ``detector``: ``feed(t, acc) -> list[Pose]`` (and optionally ``still_since``), or None; or
    ``detector_factory(rate_hz)`` to build it once a second of samples has shown the device's
    real rate (a serial board's rate is not known before it streams): ``LiveRests``'s probe.
    ``writer``: ``write(t, acc, temp)`` / ``close()``, or None (no session file).
    """

    def __init__(self, stream, ring: SampleRing, detector=None, writer=None,
                 detector_factory=None, stream_started: bool = False):
        self.stream = stream
        self.ring = ring
        self.detector_factory = detector_factory
        self._stream_started = stream_started
        # the rests found live (None: neither a detector nor a factory, nothing is detected)
        self.live: LiveRests | None = None
        if detector is not None or detector_factory is not None:
            self.live = LiveRests(make_detector=detector_factory or (lambda rate: detector))
            if detector is not None:  # a detector given ready-made is fed from the first sample
                self.live.detector = detector
        self.writer = writer
        self.poses: queue.SimpleQueue = queue.SimpleQueue()
        self.messages: queue.SimpleQueue = queue.SimpleQueue()
        self.stats = AcquisitionStats()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._cursor = np.zeros(3)
        self._cursor_n = 0
        self._lock = threading.Lock()
        self.still_since: float | None = None
        self._held: list | None = None  # batches since the device was lost, until resume()
        self._resume = threading.Event()
        self.recording = True  # samples go to the session file (off: plotted and detected only)

    # -- life cycle ----------------------------------------------------------------------------
    def start(self) -> None:
        if not self._stream_started:
            self.stream.start()
        self._thread = threading.Thread(target=self._run, name="accelcal-acquisition", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread, drain what the stream still holds, close the session file."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        try:
            self.stream.stop()
        finally:
            try:
                self._pull_once()  # samples that arrived while stopping are still recorded
            except Exception:
                pass
            if self.writer is not None:
                self.writer.close()

    def _drop_writer(self) -> None:
        """Stop writing the session file after an error (closing it keeps what was written)."""
        writer, self.writer = self.writer, None
        try:
            writer.close()
        except Exception:
            pass

    @property
    def detector(self):
        """The online detector (None until the rate probe has built it, or without a factory)."""
        return None if self.live is None else self.live.detector

    @property
    def rate_hz(self) -> float | None:
        """The device's rate as its first second of timestamps showed it (None before)."""
        return None if self.live is None else self.live.rate_hz

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # -- the loop ------------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                n = self._pull_once()
            except Exception as e:  # report, keep the recording, stop reading
                self.stats.errors += 1
                logging.getLogger(LOGGER).exception("device reading stopped")
                self.messages.put(("error", f"reading stopped: {e} (details in {log_path()})"))
                break
            if n == 0:
                if getattr(self.stream, "finished", False):
                    self.messages.put(("ended", "end of the recording"))
                    break
                self._stop.wait(POLL_S)

    def resume(self) -> None:
        """The board behind the port again is the same board: process what was held, go on."""
        self._resume.set()

    @property
    def holding(self) -> bool:
        """Samples are being held until the board behind the port is known again."""
        return self._held is not None

    def _pull_once(self) -> int:
        if self._resume.is_set():
            self._resume.clear()
            with self._lock:
                held, self._held = self._held or [], None
            for batch in held:
                self._process(*batch, held=True)
        lost = False
        events = getattr(self.stream, "events", None)
        if events is not None:
            for ev in events():
                self.messages.put(ev)
                lost = lost or ev[0] == "lost"
        t, acc, temp = self.stream.read_new()
        n = len(t)
        if n:
            acc = np.asarray(acc, float).reshape(-1, 3)
            t = np.asarray(t, float)
            if self._held is not None:
                self._show(t, acc)
                with self._lock:
                    if self._held is not None:
                        self._held.append((t, acc, temp))
                self.stats.samples += n
            else:
                self._process(t, acc, temp)
        if lost:  # everything read so far came before the loss; what comes next waits for its board
            with self._lock:
                self._held = []
        return n

    def _show(self, t: np.ndarray, acc: np.ndarray) -> None:
        """Into the plot ring and the live cursor."""
        self.ring.push(np.column_stack([t, acc]))
        k = max(1, int(CURSOR_SAMPLES * max(self._rate_guess(t), 1.0)))
        with self._lock:
            self._cursor = acc[-k:].mean(axis=0)
            self._cursor_n = min(k, len(t))

    def _process(self, t: np.ndarray, acc: np.ndarray, temp, held: bool = False) -> None:
        """Record, plot and detect one batch (``held``: plotted and counted when it arrived)."""
        n = len(t)
        arrived = time.monotonic()
        if self.writer is not None and self.recording:
            try:
                self.writer.write(t, acc, temp)
                self.stats.written += n
            except Exception as e:  # a full disk or a pulled USB stick: keep streaming, say it once
                self.stats.errors += 1
                self.messages.put(("warning", f"not recording any more: {e}"))
                self._drop_writer()
        if not held:
            self._show(t, acc)
        for pose in self.live.feed(t, acc) if self.live is not None else ():
            self.stats.poses += 1
            self.poses.put(pose)
        if self.detector is not None:
            self.still_since = _still_since(self.detector, t[-1])
        if not held:
            self.stats.samples += n
        self.stats.last_t = float(t[-1])
        self.stats.lag_s = time.monotonic() - arrived

    @staticmethod
    def _rate_guess(t: np.ndarray) -> float:
        if len(t) < 2:
            return 100.0
        span = t[-1] - t[0]
        return (len(t) - 1) / span if span > 0 else 100.0

    # -- what the GUI reads ----------------------------------------------------------------------
    def cursor(self) -> np.ndarray | None:
        """Mean of the newest quarter-second of samples (raw units), None before any sample."""
        with self._lock:
            return None if self._cursor_n == 0 else self._cursor.copy()

    def drain_poses(self) -> list:
        out = []
        while True:
            try:
                out.append(self.poses.get_nowait())
            except queue.Empty:
                return out

    def drain_messages(self) -> list[tuple[str, str]]:
        out = []
        while True:
            try:
                out.append(self.messages.get_nowait())
            except queue.Empty:
                return out


def _still_since(detector, t_now: float) -> float | None:
    """Start time of the rest being measured now, from whatever the detector exposes."""
    since = getattr(detector, "still_since", None)
    if callable(since):
        since = since()
    if since is not None:
        return float(since)
    dur = getattr(detector, "still_duration", None)
    if callable(dur):
        dur = dur()
    if dur:
        return float(t_now - dur)
    return None
