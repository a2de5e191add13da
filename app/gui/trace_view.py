"""The live trace: curves against time drawn with QPainter, with a grid, tick labels, a legend,
shaded spans (the rests) and, while frozen, pan and zoom with the mouse.

Why not a pyqtgraph PlotWidget: importing pyqtgraph costs about 0.7 s of the window's start-up
(it touches every class of QtCore, QtGui and QtWidgets, which makes PySide6 build all their
enums), and the live signal is what a technician must see first (issue 24: live at once). This
view needs only PySide6 and numpy, so the window shows the board's samples before pyqtgraph has
loaded; the other plots arrive with it (``app.gui.deferred_views``).

Drawing follows the same measured rules as the pyqtgraph plots (PRACTICES.md): a fixed range
(no autorange per frame), pens made once, each curve cut to the peaks of each pixel column
(``trace_geometry.peak_envelope``) and handed to Qt as one polyline written in place.
"""

from __future__ import annotations

import numpy as np
import shiboken6
from PySide6 import QtCore, QtGui, QtWidgets

from app.gui.trace_geometry import nice_ticks, peak_envelope, tick_label

_ZOOM_PER_STEP = 0.85  # one wheel notch shrinks the range shown to this fraction


def _polyline(xs: np.ndarray, ys: np.ndarray) -> QtGui.QPolygonF:
    """A QPolygonF of the points, written through its buffer (no QPointF per point)."""
    poly = QtGui.QPolygonF()
    poly.resize(len(xs))
    if len(xs):
        buf = np.frombuffer(shiboken6.VoidPtr(poly.data(), len(xs) * 16, True), dtype=np.float64)
        buf[0::2] = xs
        buf[1::2] = ys
    return poly


class TraceView(QtWidgets.QWidget):
    """Curves ``(x, y)`` over a range set by the caller; spans shaded behind them."""

    def __init__(self, names: tuple[str, ...], colours: tuple[str, ...], parent: QtWidgets.QWidget | None = None):
        super().__init__(parent)
        self.names = tuple(names)
        self._pens = [QtGui.QPen(QtGui.QColor(c), 1) for c in colours]
        for pen in self._pens:
            pen.setCosmetic(True)
        self._data: list[tuple[np.ndarray, np.ndarray]] = [(np.zeros(0), np.zeros(0)) for _ in names]
        self._x = (-10.0, 0.0)
        self._y = (-1.0, 1.0)
        self._spans: list[tuple[tuple[float, float], QtGui.QColor]] = []
        self.x_label = ""
        self.y_label = ""
        self.mouse_enabled = False
        self._drag: QtCore.QPointF | None = None
        self.setMinimumSize(200, 120)
        self.setFocusPolicy(QtCore.Qt.ClickFocus)

    # -- what is shown ------------------------------------------------------------------------
    def set_data(self, i: int, x: np.ndarray, y: np.ndarray) -> None:
        self._data[i] = (np.asarray(x, float), np.asarray(y, float))
        self.update()

    def data(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Curve ``i`` as last handed in (all of it, not only the part in view)."""
        return self._data[i]

    def set_range(self, x: tuple[float, float] | None = None, y: tuple[float, float] | None = None) -> None:
        if x is not None:
            self._x = (float(x[0]), float(x[1]))
        if y is not None:
            self._y = (float(y[0]), float(y[1]))
        self.update()

    def view_range(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return self._x, self._y

    def set_spans(self, spans: list[tuple[tuple[float, float], tuple[int, int, int, int]]]) -> None:
        """Shaded x intervals behind the curves: ``((x_start, x_end), (r, g, b, alpha))`` each."""
        self._spans = [((float(a), float(b)), QtGui.QColor(*rgba)) for (a, b), rgba in spans]
        self.update()

    def spans(self) -> list[tuple[float, float]]:
        """The shaded x intervals, in the order handed in."""
        return [interval for interval, _colour in self._spans]

    def set_labels(self, x_label: str, y_label: str) -> None:
        self.x_label, self.y_label = x_label, y_label
        self.update()

    def set_mouse_enabled(self, on: bool) -> None:
        """Pan (drag) and zoom (wheel; Shift: time only, Ctrl: values only) with the mouse."""
        self.mouse_enabled = bool(on)
        self._drag = None

    # -- geometry -----------------------------------------------------------------------------
    def plot_rect(self) -> QtCore.QRectF:
        """Where the data goes inside the widget (room for the tick labels and axis titles)."""
        fm = self.fontMetrics()
        left = fm.horizontalAdvance("-0.000") + fm.height() + 10
        bottom = 2 * fm.height() + 8
        return QtCore.QRectF(left, 6, max(self.width() - left - 8, 1), max(self.height() - bottom - 6, 1))

    def _to_px(self, rect: QtCore.QRectF, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        (x0, x1), (y0, y1) = self._x, self._y
        px = rect.left() + (x - x0) * (rect.width() / (x1 - x0))
        py = rect.top() + (y1 - y) * (rect.height() / (y1 - y0))
        return px, py

    # -- painting -----------------------------------------------------------------------------
    def paintEvent(self, ev: QtGui.QPaintEvent) -> None:  # noqa: N802 (Qt override)
        p = QtGui.QPainter(self)
        rect = self.plot_rect()
        (x0, x1), (y0, y1) = self._x, self._y
        if not (x1 > x0 and y1 > y0):
            p.end()
            return
        p.fillRect(self.rect(), self.palette().color(QtGui.QPalette.Base))  # as the other plots
        fg = self.palette().color(QtGui.QPalette.WindowText)
        grid = QtGui.QColor(fg)
        grid.setAlpha(64)
        for (a, b), colour in self._spans:
            (pa, pb), _ = self._to_px(rect, np.array([max(a, x0), min(b, x1)]), np.zeros(2))
            if pb > pa:
                p.fillRect(QtCore.QRectF(pa, rect.top(), pb - pa, rect.height()), colour)
        self._draw_axes(p, rect, fg, grid)
        p.save()
        p.setClipRect(rect)
        columns = max(int(rect.width()), 1)
        for (x, y), pen in zip(self._data, self._pens):
            xs, ys = peak_envelope(x, y, x0, x1, columns)
            if len(xs) >= 2:
                p.setPen(pen)
                p.drawPolyline(_polyline(*self._to_px(rect, xs, ys)))
        p.restore()
        self._draw_legend(p, rect, fg)
        p.end()

    def _draw_axes(self, p: QtGui.QPainter, rect: QtCore.QRectF, fg: QtGui.QColor, grid: QtGui.QColor) -> None:
        fm = self.fontMetrics()
        (x0, x1), (y0, y1) = self._x, self._y
        xt, xstep = nice_ticks(x0, x1, max(2, int(rect.width() / (fm.horizontalAdvance("-00.00") * 1.6))))
        yt, ystep = nice_ticks(y0, y1, max(3, int(rect.height() / (fm.height() * 1.4))))
        pxs, _ = self._to_px(rect, xt, np.zeros(len(xt)))
        _, pys = self._to_px(rect, np.zeros(len(yt)), yt)
        p.setPen(QtGui.QPen(grid, 0))
        for px in pxs:
            p.drawLine(QtCore.QPointF(px, rect.top()), QtCore.QPointF(px, rect.bottom()))
        for py in pys:
            p.drawLine(QtCore.QPointF(rect.left(), py), QtCore.QPointF(rect.right(), py))
        p.setPen(QtGui.QPen(fg, 0))
        p.drawRect(rect)
        h = fm.height()
        for px, v in zip(pxs, xt):
            text = tick_label(v, xstep)
            w = fm.horizontalAdvance(text)
            p.drawText(QtCore.QPointF(px - w / 2, rect.bottom() + h + 1), text)
        for py, v in zip(pys, yt):
            text = tick_label(v, ystep)
            w = fm.horizontalAdvance(text)
            p.drawText(QtCore.QPointF(rect.left() - w - 4, py + fm.ascent() / 2 - 1), text)
        if self.x_label:
            w = fm.horizontalAdvance(self.x_label)
            p.drawText(QtCore.QPointF(rect.center().x() - w / 2, rect.bottom() + 2 * h + 3), self.x_label)
        if self.y_label:
            p.save()
            p.translate(h - 2, rect.center().y() + fm.horizontalAdvance(self.y_label) / 2)
            p.rotate(-90)
            p.drawText(QtCore.QPointF(0, 0), self.y_label)
            p.restore()

    def _draw_legend(self, p: QtGui.QPainter, rect: QtCore.QRectF, fg: QtGui.QColor) -> None:
        fm = self.fontMetrics()
        x = rect.left() + 10
        y = rect.top() + fm.height() + 2
        for name, pen in zip(self.names, self._pens):
            p.setPen(QtGui.QPen(pen.color(), 2))
            p.drawLine(QtCore.QPointF(x, y - fm.ascent() / 2 + 1), QtCore.QPointF(x + 16, y - fm.ascent() / 2 + 1))
            p.setPen(QtGui.QPen(fg, 0))
            p.drawText(QtCore.QPointF(x + 20, y), name)
            x += 20 + fm.horizontalAdvance(name) + 14

    # -- the mouse, while frozen ---------------------------------------------------------------
    def mousePressEvent(self, ev: QtGui.QMouseEvent) -> None:  # noqa: N802 (Qt override)
        if self.mouse_enabled and ev.button() == QtCore.Qt.LeftButton:
            self._drag = ev.position()
            ev.accept()
            return
        super().mousePressEvent(ev)

    def mouseMoveEvent(self, ev: QtGui.QMouseEvent) -> None:  # noqa: N802 (Qt override)
        if self._drag is None:
            super().mouseMoveEvent(ev)
            return
        rect = self.plot_rect()
        d = ev.position() - self._drag
        self._drag = ev.position()
        (x0, x1), (y0, y1) = self._x, self._y
        dx = -d.x() * (x1 - x0) / rect.width()
        dy = d.y() * (y1 - y0) / rect.height()
        self.set_range((x0 + dx, x1 + dx), (y0 + dy, y1 + dy))

    def mouseReleaseEvent(self, ev: QtGui.QMouseEvent) -> None:  # noqa: N802 (Qt override)
        self._drag = None
        super().mouseReleaseEvent(ev)

    def wheelEvent(self, ev: QtGui.QWheelEvent) -> None:  # noqa: N802 (Qt override)
        if not self.mouse_enabled:
            super().wheelEvent(ev)
            return
        steps = ev.angleDelta().y() / 120.0
        self.zoom(_ZOOM_PER_STEP ** steps, ev.position(), ev.modifiers())
        ev.accept()

    def zoom(self, factor: float, at: QtCore.QPointF, modifiers=QtCore.Qt.NoModifier) -> None:
        """Shrink (factor < 1) or grow the range shown about the data point under ``at``."""
        rect = self.plot_rect()
        (x0, x1), (y0, y1) = self._x, self._y
        fx = min(max((at.x() - rect.left()) / rect.width(), 0.0), 1.0)
        fy = min(max((rect.bottom() - at.y()) / rect.height(), 0.0), 1.0)
        xc, yc = x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)
        x = None if modifiers & QtCore.Qt.ControlModifier else (xc - (xc - x0) * factor, xc + (x1 - xc) * factor)
        y = None if modifiers & QtCore.Qt.ShiftModifier else (yc - (yc - y0) * factor, yc + (y1 - yc) * factor)
        self.set_range(x, y)
