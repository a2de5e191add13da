"""Device timestamps, as sentences: one corrupted timestamp moves nothing else, a real board
reset re-anchors the clock, a sample without device time sits between its neighbours."""

import numpy as np
import pytest

from devices.timing import Timestamper

CLEAN = 3.0 + 0.001 * np.arange(60)  # a 1 kHz board's own clock, seconds


def stamp(dev: np.ndarray, batch: int, ts: Timestamper | None = None) -> tuple[np.ndarray, Timestamper]:
    """Times for ``dev`` delivered in batches of ``batch`` samples, 1 ms of host time apart."""
    ts = ts or Timestamper()
    out = [ts.assign(len(dev[k : k + batch]), 0.5 + 0.001 * (k + batch), dev[k : k + batch])
           for k in range(0, len(dev), batch)]
    return np.concatenate(out), ts


@pytest.mark.parametrize("batch", [1, 7, 60])
@pytest.mark.parametrize("bad", [0.002, 3.0205, 999.0, 3.3], ids=["to-zero", "one-step-back", "far-ahead", "ahead"])
def test_a_single_corrupted_timestamp_does_not_shift_any_later_time(batch, bad):
    dev = CLEAN.copy()
    dev[30] = bad
    got, ts = stamp(dev, batch)
    ref, _ = stamp(CLEAN, batch)
    np.testing.assert_allclose(np.delete(got, 30), np.delete(ref, 30), atol=1e-12)
    assert got[29] < got[30] < got[31]  # the bad one is placed between its neighbours
    assert ts.resets == 0 and ts.glitches == 1


@pytest.mark.parametrize("batch", [1, 5, 80])
def test_a_board_reset_restarts_the_clock_and_is_counted(batch):
    dev = np.concatenate([CLEAN[:40], 0.001 * np.arange(40)])  # the board restarted its millis
    got, ts = stamp(dev, batch)
    assert ts.resets == 1 and np.all(np.diff(got) > 0)
    np.testing.assert_allclose(np.diff(got[41:]), 1e-3, atol=1e-12)


def test_lost_samples_keep_their_gap():
    dev = np.concatenate([CLEAN[:20], CLEAN[40:]])
    got, ts = stamp(dev, 1)
    np.testing.assert_allclose(got[21:] - got[19], dev[21:] - dev[19], atol=1e-12)
    assert ts.resets == 0


def test_a_sample_without_device_time_sits_one_step_after_the_previous():
    dev = CLEAN.copy()
    dev[[10, 11, 40]] = np.nan
    got, _ = stamp(dev, 7)
    ref, _ = stamp(CLEAN, 7)
    np.testing.assert_allclose(got, ref, atol=1e-9)
