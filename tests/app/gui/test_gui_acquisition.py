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
