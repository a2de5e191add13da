"""The acquisition thread (no Qt): a failing session file never stops the live view."""

import time

import numpy as np

from app.model.acquisition import Acquisition
from app.model.ring import SampleRing


class ListStream:
    """Hands out ``batches`` one per read, then reports it has finished."""

    def __init__(self, batches):
        self.batches = list(batches)

    def start(self):
        pass

    def stop(self):
        pass

    @property
    def finished(self):
        return not self.batches

    def read_new(self):
        if not self.batches:
            return np.empty(0), np.empty((0, 3)), np.empty(0)
        t = self.batches.pop(0)
        return t, np.tile([0.0, 0.0, 1.0], (len(t), 1)), np.full(len(t), np.nan)


class DiskFullWriter:
    def __init__(self):
        self.closed = 0

    def write(self, t, acc, temp=None):
        raise OSError(28, "No space left on device")

    def close(self):
        self.closed += 1


def test_a_session_write_error_warns_once_and_streaming_goes_on():
    batches = [np.arange(i * 10, i * 10 + 10) / 100.0 for i in range(5)]
    ring, writer = SampleRing(1000), DiskFullWriter()
    acq = Acquisition(ListStream(batches), ring, writer=writer)
    acq.start()
    deadline = time.monotonic() + 5
    while acq.running and time.monotonic() < deadline:
        time.sleep(0.01)
    acq.stop()
    assert ring.total == 50 and acq.stats.samples == 50 and acq.stats.written == 0
    messages = acq.drain_messages()
    warnings = [text for level, text in messages if level == "warning"]
    assert warnings == ["not recording any more: [Errno 28] No space left on device"]
    assert ("ended", "end of the recording") in messages
    assert writer.closed == 1


class RecordingStream(ListStream):
    """Hands out a recording's samples in batches of the given sizes (cycled), as a device would."""

    def __init__(self, rec, sizes):
        super().__init__([])
        self.rec, self.sizes, self.i, self.k = rec, sizes, 0, 0

    @property
    def finished(self):
        return self.i >= len(self.rec)

    def read_new(self):
        n = self.sizes[self.k % len(self.sizes)]
        i, self.i, self.k = self.i, self.i + n, self.k + 1
        r = self.rec
        return r.t[i:i + n], r.acc[i:i + n], np.full(len(r.t[i:i + n]), np.nan)


def test_the_window_finds_the_rests_live_rests_finds_in_the_same_stream():
    from calib_engine.detection.online import OnlineDetector
    from calib_engine.live_rests import LiveRests
    from calib_engine.sim.simulate import mpu6050, simulate_recording

    rec, _ = simulate_recording(mpu6050(), rate_hz=100, seed=2, n_poses=12)
    sizes = [7, 130, 1, 250]
    acq = Acquisition(RecordingStream(rec, sizes), SampleRing(len(rec)),
                      detector_factory=lambda rate: OnlineDetector(None, rate_hz=rate))
    acq.start()
    deadline = time.monotonic() + 60
    while acq.running and time.monotonic() < deadline:
        time.sleep(0.01)
    acq.stop()
    live = LiveRests()
    stream = RecordingStream(rec, sizes)
    while not stream.finished:
        t, acc, _ = stream.read_new()
        live.feed(t, acc)
    found = acq.drain_poses()
    assert acq.rate_hz == live.rate_hz and acq.detector is not None
    assert len(found) >= 8 and [(p.t_start, p.t_end) for p in found] == [(p.t_start, p.t_end) for p in live.poses]
    assert acq.stats.poses == len(found)


class LosingStream(ListStream):
    """ListStream whose second read comes with the port's loss (the batch read then came before it)."""

    def __init__(self, batches):
        super().__init__(batches)
        self.reads = 0

    def events(self):
        return [("lost", "port lost")] if self.reads == 1 else []

    def read_new(self):
        self.reads += 1
        return super().read_new()


class ListWriter:
    def __init__(self):
        self.t = []

    def write(self, t, acc, temp=None):
        self.t += list(t)

    def close(self):
        pass


def test_samples_held_while_the_port_was_lost_are_plotted_and_counted_once_and_recorded_on_resume():
    batches = [np.arange(i * 10, i * 10 + 10) / 100.0 for i in range(4)]
    ring, writer = SampleRing(1000), ListWriter()
    acq = Acquisition(LosingStream(batches), ring, writer=writer)
    acq._pull_once()  # batch 0
    acq._pull_once()  # the loss, with batch 1 read before it: what comes next waits for its board
    acq._pull_once()  # batch 2 is held: plotted, not recorded
    assert acq.holding and ring.total == 30 and len(writer.t) == 20
    acq.resume()  # the same board is back
    acq._pull_once()  # batch 2 recorded from the hold, batch 3 as it comes
    assert not acq.holding
    assert ring.total == 40 and acq.stats.samples == 40  # each sample plotted and counted once
    assert writer.t == list(np.concatenate(batches))
