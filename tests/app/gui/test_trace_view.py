"""The live trace (QPainter): the curves in their colours, the spans, and pan and zoom only
while the caller allows the mouse (the live plot: only while paused)."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6 import QtCore, QtGui
from PySide6.QtTest import QTest

from app.gui.trace_view import TraceView

pytestmark = pytest.mark.gui


@pytest.fixture
def trace(qtbot):
    view = TraceView(("a", "b"), ("#D55E00", "#0072B2"))
    qtbot.addWidget(view)
    view.resize(600, 300)
    view.set_range((-10.0, 0.0), (-2.0, 2.0))
    return view


def _pixels_of(image: QtGui.QImage, colour: str, rect: QtCore.QRectF) -> int:
    target = QtGui.QColor(colour)
    count = 0
    for x in range(int(rect.left()) + 1, int(rect.right()) - 1, 2):
        for y in range(int(rect.top()) + 1, int(rect.bottom()) - 1):
            c = image.pixelColor(x, y)
            if abs(c.red() - target.red()) + abs(c.green() - target.green()) + abs(c.blue() - target.blue()) < 40:
                count += 1
    return count


def test_each_curve_is_painted_in_its_colour_where_its_values_are(trace):
    x = np.linspace(-12.0, 0.0, 3000)
    trace.set_data(0, x, np.full_like(x, 1.0))  # an upper line
    trace.set_data(1, x, np.full_like(x, -1.0))  # a lower one
    image = trace.grab().toImage()
    rect = trace.plot_rect()
    upper = QtCore.QRectF(rect.left(), rect.top() + 0.2 * rect.height(), rect.width(), 0.1 * rect.height())
    lower = QtCore.QRectF(rect.left(), rect.top() + 0.7 * rect.height(), rect.width(), 0.1 * rect.height())
    assert _pixels_of(image, "#D55E00", upper) > 100 and _pixels_of(image, "#D55E00", lower) == 0
    assert _pixels_of(image, "#0072B2", lower) > 100 and _pixels_of(image, "#0072B2", upper) == 0


def test_a_span_is_shaded_over_its_interval_only(trace):
    trace.set_spans([((-6.0, -4.0), (0, 158, 115, 255))])
    image = trace.grab().toImage()
    rect = trace.plot_rect()
    inside = QtCore.QRectF(rect.left() + 0.45 * rect.width(), rect.top() + 10, 0.1 * rect.width(), 20)
    outside = QtCore.QRectF(rect.left() + 0.1 * rect.width(), rect.top() + 10, 0.1 * rect.width(), 20)
    assert _pixels_of(image, "#009E73", inside) > 50 and _pixels_of(image, "#009E73", outside) == 0


def test_the_mouse_moves_nothing_until_it_is_enabled_then_a_drag_pans(trace):
    trace.show()
    before = trace.view_range()
    QTest.mousePress(trace, QtCore.Qt.LeftButton, QtCore.Qt.NoModifier, QtCore.QPoint(300, 150))
    QTest.mouseMove(trace, QtCore.QPoint(400, 150))
    QTest.mouseRelease(trace, QtCore.Qt.LeftButton, QtCore.Qt.NoModifier, QtCore.QPoint(400, 150))
    assert trace.view_range() == before
    trace.set_mouse_enabled(True)
    QTest.mousePress(trace, QtCore.Qt.LeftButton, QtCore.Qt.NoModifier, QtCore.QPoint(300, 150))
    QTest.mouseMove(trace, QtCore.QPoint(400, 150))
    QTest.mouseRelease(trace, QtCore.Qt.LeftButton, QtCore.Qt.NoModifier, QtCore.QPoint(400, 150))
    (x0, x1), y = trace.view_range()
    assert x0 < -10.0 and x1 < 0.0 and x1 - x0 == pytest.approx(10.0)  # dragged right: earlier times come in
    assert y == before[1]


def test_a_zoom_keeps_the_time_under_the_cursor_where_it_was(trace):
    rect = trace.plot_rect()
    at = QtCore.QPointF(rect.left() + 0.25 * rect.width(), rect.center().y())  # t = -7.5 s
    trace.zoom(0.5, at)
    (x0, x1), (y0, y1) = trace.view_range()
    assert x1 - x0 == pytest.approx(5.0) and y1 - y0 == pytest.approx(2.0)
    assert x0 + 0.25 * (x1 - x0) == pytest.approx(-7.5)


def test_shift_zooms_time_only_and_ctrl_values_only(trace):
    at = trace.plot_rect().center()
    trace.zoom(0.5, at, QtCore.Qt.ShiftModifier)
    (x0, x1), (y0, y1) = trace.view_range()
    assert x1 - x0 == pytest.approx(5.0) and (y0, y1) == (-2.0, 2.0)
    trace.zoom(0.5, at, QtCore.Qt.ControlModifier)
    (x0, x1), (y0, y1) = trace.view_range()
    assert x1 - x0 == pytest.approx(5.0) and y1 - y0 == pytest.approx(2.0)
