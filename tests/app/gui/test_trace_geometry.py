"""What the live trace draws, before any painting: round ticks and the peaks of each column."""

from __future__ import annotations

import numpy as np

from app.gui.trace_geometry import nice_ticks, peak_envelope, tick_label


def test_ticks_are_round_steps_inside_the_range():
    ticks, step = nice_ticks(-1.6, 1.6, 7)
    assert step == 0.5
    np.testing.assert_allclose(ticks, [-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5])
    ticks, step = nice_ticks(-10.0, 0.0, 6)
    assert step == 2.0 and ticks[0] == -10.0 and ticks[-1] == 0.0


def test_an_empty_or_unusable_range_has_no_ticks():
    for lo, hi in ((1.0, 1.0), (2.0, 1.0), (float("nan"), 1.0), (0.0, float("inf"))):
        ticks, step = nice_ticks(lo, hi)
        assert len(ticks) == 0 and step == 0.0


def test_tick_labels_carry_the_decimals_their_step_needs_and_no_negative_zero():
    assert [tick_label(v, s) for v, s in ((-0.5, 0.5), (10.0, 2.0), (0.05, 0.05), (-0.0, 0.2), (16384.0, 5000.0))] \
        == ["-0.5", "10", "0.05", "0", "16384"]


def test_a_one_sample_spike_survives_the_cut_to_pixel_columns():
    x = np.linspace(-10.0, 0.0, 10_001)
    y = np.zeros_like(x)
    y[4321] = 3.0
    xs, ys = peak_envelope(x, y, -10.0, 0.0, 500)
    assert len(xs) == 2 * 500
    assert ys.max() == 3.0


def test_each_column_keeps_its_low_and_high_in_the_order_they_came():
    x = np.arange(8, dtype=float)  # two columns of four samples
    y = np.array([0.0, 5.0, 1.0, -2.0, 3.0, -4.0, 2.0, 1.0])
    xs, ys = peak_envelope(x, y, 0.0, 8.0, 2)
    assert ys.tolist()[:2] == [5.0, -2.0]  # the high came first in the first column
    assert ys.tolist()[2:] == [3.0, -4.0]  # and in the second
    np.testing.assert_allclose(xs, [2.0, 2.0, 6.0, 6.0])  # drawn at the columns' centres


def test_few_samples_are_drawn_as_they_are_with_one_neighbour_past_each_edge():
    x = np.arange(-20.0, 1.0)
    y = x * 2.0
    xs, ys = peak_envelope(x, y, -10.0, 0.0, 700)
    assert xs[0] == -11.0 and xs[-1] == 0.0  # the line reaches the left edge from outside
    np.testing.assert_array_equal(ys, xs * 2.0)


def test_samples_that_are_not_finite_are_left_out():
    x = np.arange(10.0)
    y = np.arange(10.0)
    y[3] = np.nan
    xs, ys = peak_envelope(x, y, 0.0, 9.0, 100)
    assert 3.0 not in xs and np.all(np.isfinite(ys)) and len(xs) == 9
