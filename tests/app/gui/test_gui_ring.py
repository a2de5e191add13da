"""The plot's ring buffer (no Qt): the newest rows, in order, whatever the wrap."""

import numpy as np
import pytest

from app.model.ring import SampleRing


def rows(a, b):
    return np.column_stack([np.arange(a, b, dtype=float)] * 4)


def test_latest_rows_come_back_in_order_across_the_wrap():
    ring = SampleRing(10)
    for a in range(0, 37, 3):
        ring.push(rows(a, a + 3))
    got, total = ring.latest()
    assert total == 39 and len(got) == 10
    np.testing.assert_array_equal(got[:, 0], np.arange(29, 39))


def test_a_block_larger_than_the_ring_keeps_its_newest_rows():
    ring = SampleRing(5)
    ring.push(rows(0, 12))
    got, total = ring.latest(3)
    assert total == 12
    np.testing.assert_array_equal(got[:, 0], [9, 10, 11])


def test_rows_of_the_wrong_width_are_refused():
    with pytest.raises(ValueError, match="shape"):
        SampleRing(5).push(np.zeros((2, 3)))
