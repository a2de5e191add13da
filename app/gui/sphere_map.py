"""The coverage map in 2D: the sphere of gravity directions in an equal-area projection.

Used alone where OpenGL is not available (and beside the 3D sphere otherwise, as the
overview). Each equal-area region is a polygon whose fill says how many accepted rests fell in
it; rests are dots, the live gravity direction a ring, the suggested next pose a star. The
projection and the region outlines come from ``calib_engine.coverage`` through
:class:`app.model.coverage.CoverageModel`; this module only draws. Clicking or dragging on
the map asks to turn the simulated board towards that direction (``directionPicked``).
"""

from __future__ import annotations

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from app.gui import sphere_colours as sc
from app.gui.plot_library import pyqtgraph

pg = pyqtgraph()  # set up for this application before any plot is made

# A live direction that moved less than this since it was last drawn is not redrawn: a board at
# rest then costs no repaint of the map (or of the 3D sphere) at all.
CURSOR_STILL_COS = float(np.cos(np.radians(0.3)))


def cursor_still(previous: np.ndarray | None, direction: np.ndarray | None) -> bool:
    """True when nothing needs redrawing: both absent, or ``direction`` within 0.3 degrees of ``previous``."""
    if direction is None or previous is None:
        return direction is None and previous is None
    return float(np.dot(direction, previous)) > CURSOR_STILL_COS


class SphereMap(pg.PlotWidget):
    """Equal-area map of region coverage, rests, the live cursor and the guidance marker."""

    directionPicked = QtCore.Signal(object)  # np.ndarray (3,) unit vector, sensor frame

    def __init__(self, geometry, parent: QtWidgets.QWidget | None = None):
        super().__init__(parent)
        self.geometry = geometry
        self.setBackground(None)
        pi = self.getPlotItem()
        pi.hideAxis("left")
        pi.hideAxis("bottom")
        pi.setMenuEnabled(False)
        pi.hideButtons()
        pi.setMouseEnabled(x=False, y=False)
        vb = pi.getViewBox()
        vb.setAspectLocked(True)
        self._polys: list[QtWidgets.QGraphicsPolygonItem] = []
        self._brushes: dict[tuple, QtGui.QBrush] = {}  # one brush per fill colour, made once
        pen = QtGui.QPen(QtGui.QColor(120, 125, 135))
        pen.setCosmetic(True)
        pen.setWidthF(0.8)
        for outline in geometry.outlines:
            poly = QtGui.QPolygonF([QtCore.QPointF(float(x), float(y)) for x, y in outline])
            item = QtWidgets.QGraphicsPolygonItem(poly)
            item.setPen(pen)
            item.setBrush(self._brush(sc.EMPTY))
            item.setZValue(-5)
            vb.addItem(item)
            self._polys.append(item)
        for text, (lx, ly) in geometry.labels:
            label = pg.TextItem(text, color=(70, 70, 80), anchor=(0.5, 0.5))
            label.setPos(lx, ly)
            vb.addItem(label)
        self.rests = pg.ScatterPlotItem(size=7, pen=pg.mkPen("w", width=1),
                                        brush=pg.mkBrush(*sc.to_qcolor_tuple(sc.REST_MARKER)))
        self.cursor = pg.ScatterPlotItem(size=16, symbol="o", pen=pg.mkPen(sc.to_qcolor_tuple(sc.CURSOR), width=2.5),
                                         brush=pg.mkBrush(None))
        self.guide = pg.ScatterPlotItem(size=20, symbol="star", pen=pg.mkPen("k", width=1),
                                        brush=pg.mkBrush(*sc.to_qcolor_tuple(sc.GUIDE)))
        for item in (self.rests, self.guide, self.cursor):
            vb.addItem(item)
        x0, x1, y0, y1 = geometry.extent
        vb.setRange(xRange=(x0, x1), yRange=(y0, y1), padding=0.02)
        self._counts = np.zeros(len(self._polys), int)
        self._colours = np.tile(sc.EMPTY, (len(self._polys), 1))
        self.last_touched = np.zeros(0, int)  # regions whose fill the last set_counts changed
        self._rests = np.zeros((0, 3))
        self._cursor: np.ndarray | None = None
        self._dragging = False

    def _brush(self, rgba) -> QtGui.QBrush:
        key = sc.to_qcolor_tuple(rgba)
        brush = self._brushes.get(key)
        if brush is None:
            brush = self._brushes[key] = pg.mkBrush(*key)
        return brush

    def set_counts(self, counts: np.ndarray) -> None:
        """Fill each region by how many accepted rests it holds.

        Only the regions whose fill colour changed get a new brush (a new rest touches one or
        two of them), so the cost of a rest does not grow with the rests already in."""
        counts = np.asarray(counts, int)
        if counts.shape == self._counts.shape and np.array_equal(counts, self._counts):
            self.last_touched = np.zeros(0, int)
            return
        self._counts = counts.copy()
        colours = sc.count_colours(counts)
        changed = np.flatnonzero(np.any(colours != self._colours, axis=1))
        for i in changed:
            self._polys[i].setBrush(self._brush(colours[i]))
        self._colours = colours
        self.last_touched = changed

    def set_rests(self, directions: np.ndarray) -> None:
        """The rests as dots; the same rests again redraw nothing."""
        d = np.asarray(directions, float).reshape(-1, 3)
        if d.shape == self._rests.shape and np.array_equal(d, self._rests):
            return
        self._rests = d.copy()
        xy = self.geometry.project(d) if len(d) else np.zeros((0, 2))
        self.rests.setData(pos=xy)

    def set_cursor(self, direction: np.ndarray | None) -> None:
        """Move the live ring; a move below 0.3 degrees is not redrawn (a rest costs no repaints)."""
        if cursor_still(self._cursor, direction):
            return
        self._cursor = None if direction is None else np.asarray(direction, float).copy()
        if direction is None:
            self.cursor.setData(pos=np.zeros((0, 2)))
            return
        self.cursor.setData(pos=self.geometry.project(np.asarray(direction, float).reshape(1, 3)))

    def set_guide(self, direction: np.ndarray | None) -> None:
        if direction is None:
            self.guide.setData(pos=np.zeros((0, 2)))
            return
        self.guide.setData(pos=self.geometry.project(np.asarray(direction, float).reshape(1, 3)))

    # -- clicking turns the simulated board ---------------------------------------------------
    def _pick(self, ev: QtGui.QMouseEvent) -> None:
        vb = self.getPlotItem().getViewBox()
        p = vb.mapSceneToView(self.mapToScene(ev.position().toPoint()))
        d = self.geometry.unproject(np.array([p.x(), p.y()]))
        if d is not None:
            self.directionPicked.emit(d)

    def mousePressEvent(self, ev: QtGui.QMouseEvent) -> None:  # noqa: N802 (Qt override)
        if ev.button() == QtCore.Qt.LeftButton:
            self._dragging = True
            self._pick(ev)
            ev.accept()
            return
        super().mousePressEvent(ev)

    def mouseMoveEvent(self, ev: QtGui.QMouseEvent) -> None:  # noqa: N802
        if self._dragging:
            self._pick(ev)
            ev.accept()
            return
        super().mouseMoveEvent(ev)

    def mouseReleaseEvent(self, ev: QtGui.QMouseEvent) -> None:  # noqa: N802
        self._dragging = False
        super().mouseReleaseEvent(ev)
