"""The coverage sphere in 3D (pyqtgraph.opengl), in the sensor's own frame.

The board model (its X, Y, Z axes) stays still; gravity moves around it. Triangles of a sphere
mesh are coloured by the count of their equal-area region; accepted rests are dots on the
surface, the live gravity direction is a red needle, the suggested next pose an orange star.
Left-drag orbits the camera; Shift+drag (or the arrow keys, handled by the window) turns the
simulated board. Only built after :func:`app.gui.qt.opengl_problem` said OpenGL works.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph.opengl as gl
from PySide6 import QtCore, QtGui, QtWidgets

from . import sphere_colours as sc
from .sphere_map import cursor_still

MESH_ROWS = 40  # coverage.face_regions asks for rows >= 40, cols >= 80 for clean region edges
MESH_COLS = 80


class SphereView(gl.GLViewWidget):
    """3D coverage sphere; ``turnRequested(dx_deg, dy_deg)`` on Shift+drag."""

    turnRequested = QtCore.Signal(float, float)

    def __init__(self, geometry, parent: QtWidgets.QWidget | None = None):
        super().__init__(parent)
        self.geometry = geometry
        self.setBackgroundColor(self.palette().color(QtGui.QPalette.Base))  # light or dark theme
        self.setCameraPosition(distance=3.1, elevation=24, azimuth=40)
        self.setMinimumSize(200, 200)
        md = gl.MeshData.sphere(rows=MESH_ROWS, cols=MESH_COLS, radius=1.0)
        verts, faces = md.vertexes(), md.faces()
        centres = verts[faces].mean(axis=1)
        self._face_region = np.asarray(geometry.region_of(centres), int)
        self._md = md
        self._counts: np.ndarray | None = None
        self._rests = np.zeros((0, 3))
        md.setFaceColors(np.tile(sc.EMPTY, (len(faces), 1)).astype(np.float32))
        self.mesh = gl.GLMeshItem(meshdata=md, smooth=False, drawEdges=False, glOptions="opaque")
        self.addItem(self.mesh)
        # all region borders as one line item (one draw call, not one per region)
        segments = []
        for curve in geometry.outline_curves:
            c = 1.003 * np.asarray(curve, float)
            segments.append(np.repeat(c, 2, axis=0)[1:-1])
        borders = gl.GLLinePlotItem(pos=np.vstack(segments), color=(0.42, 0.45, 0.50, 1.0), width=1,
                                    antialias=False, mode="lines")
        borders.setGLOptions("opaque")  # depth-tested: borders on the far side stay hidden
        self.addItem(borders)
        for axis, colour, name in ((0, (0.84, 0.37, 0.0, 1), "X"), (1, (0.0, 0.62, 0.45, 1), "Y"),
                                   (2, (0.0, 0.45, 0.70, 1), "Z")):
            tip = np.zeros(3)
            tip[axis] = 1.45
            axis_line = gl.GLLinePlotItem(pos=np.array([np.zeros(3), tip]), color=colour, width=3, antialias=True)
            axis_line.setGLOptions("opaque")
            self.addItem(axis_line)
            font = QtGui.QFont()
            font.setBold(True)
            # 'translucent', not the default 'additive': added to a light background it vanishes
            self.addItem(gl.GLTextItem(pos=tip * 1.08, text=f"+{name}", color=QtGui.QColor.fromRgbF(*colour),
                                       font=font, glOptions="translucent"))
        self.rests = gl.GLScatterPlotItem(pos=np.zeros((0, 3)), size=9, color=sc.REST_MARKER, pxMode=True)
        self.rests.setGLOptions("translucent")
        self.addItem(self.rests)
        self.cursor_line = gl.GLLinePlotItem(pos=np.zeros((2, 3)), color=sc.CURSOR, width=4, antialias=True)
        self.cursor_dot = gl.GLScatterPlotItem(pos=np.zeros((0, 3)), size=16, color=sc.CURSOR, pxMode=True)
        self.guide = gl.GLScatterPlotItem(pos=np.zeros((0, 3)), size=20, color=sc.GUIDE, pxMode=True)
        for item in (self.cursor_line, self.cursor_dot, self.guide):
            item.setGLOptions("translucent")
            self.addItem(item)
        self._drag_from: QtCore.QPointF | None = None
        self._cursor: np.ndarray | None = None

    def set_counts(self, counts: np.ndarray) -> None:
        counts = np.minimum(np.asarray(counts, int), 2)  # the colour says empty, once, or twice and more
        if self._counts is not None and np.array_equal(counts, self._counts):
            return  # no region changed colour: no upload of the mesh's colours
        self._counts = counts.copy()
        colours = sc.count_colours(counts)[self._face_region].astype(np.float32)
        self._md.setFaceColors(colours)
        self.mesh.meshDataChanged()

    def set_rests(self, directions: np.ndarray) -> None:
        """The rests as dots; the same rests again upload and redraw nothing."""
        d = np.asarray(directions, float).reshape(-1, 3)
        if d.shape == self._rests.shape and np.array_equal(d, self._rests):
            return
        self._rests = d.copy()
        self.rests.setData(pos=1.03 * d)

    def set_cursor(self, direction: np.ndarray | None) -> None:
        """Move the live needle; a move below 0.3 degrees is not redrawn (a rest costs no GL frames)."""
        if cursor_still(self._cursor, direction):
            return
        self._cursor = None if direction is None else np.asarray(direction, float).copy()
        if direction is None:
            self.cursor_line.setData(pos=np.zeros((2, 3)))
            self.cursor_dot.setData(pos=np.zeros((0, 3)))
            return
        d = np.asarray(direction, float)
        self.cursor_line.setData(pos=np.array([np.zeros(3), 1.25 * d]))
        self.cursor_dot.setData(pos=(1.03 * d).reshape(1, 3))

    def set_guide(self, direction: np.ndarray | None) -> None:
        pos = np.zeros((0, 3)) if direction is None else (1.05 * np.asarray(direction, float)).reshape(1, 3)
        self.guide.setData(pos=pos)

    # Shift+drag turns the board instead of orbiting the camera.
    def mousePressEvent(self, ev: QtGui.QMouseEvent) -> None:  # noqa: N802 (Qt override)
        if ev.modifiers() & QtCore.Qt.ShiftModifier:
            self._drag_from = ev.position()
            ev.accept()
            return
        super().mousePressEvent(ev)

    def mouseMoveEvent(self, ev: QtGui.QMouseEvent) -> None:  # noqa: N802
        if self._drag_from is not None:
            delta = ev.position() - self._drag_from
            self._drag_from = ev.position()
            self.turnRequested.emit(0.5 * delta.x(), 0.5 * delta.y())
            ev.accept()
            return
        super().mouseMoveEvent(ev)

    def mouseReleaseEvent(self, ev: QtGui.QMouseEvent) -> None:  # noqa: N802
        if self._drag_from is not None:
            self._drag_from = None
            ev.accept()
            return
        super().mouseReleaseEvent(ev)
