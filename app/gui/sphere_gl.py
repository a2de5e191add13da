"""The coverage sphere in 3D (pyqtgraph.opengl), in the sensor's own frame.

The board model (its X, Y, Z axes) stays still; gravity moves around it. The sphere's mesh is
built along the equal-area regions' own boundaries (:func:`region_mesh`), so each region is
filled up to its edge with no staircase; accepted rests are dots on the surface, the live
gravity direction is a red needle, the suggested next pose an orange star. Left-drag orbits the
camera; Shift+drag (or the arrow keys, handled by the window) turns the simulated board. Only
built after :func:`app.gui.qt.opengl_context_problem` said an OpenGL context works (importing
this module imports pyqtgraph.opengl; the coverage panel turns its 3D button off if that fails).

The scene is a ``QOpenGLWindow`` in a window container, not a ``QOpenGLWidget``: a GL widget
makes Qt compose the *whole* top-level window through OpenGL on every frame, which on a software
renderer (llvmpipe) at 1920x1080 held the window to 1-8 fps even while the sphere stood still
(measured: a plot updating at 30 Hz beside a still sphere, 7.8 fps as a widget, 30 fps as a
window). As a native child window the sphere repaints only itself, only when it changed.
"""

from __future__ import annotations

import numpy as np

from app.gui.plot_library import pyqtgraph

pyqtgraph()  # set up for this application before any view is made
import pyqtgraph.opengl as gl  # noqa: E402
from pyqtgraph.opengl.GLViewWidget import GLViewMixin  # noqa: E402
from PySide6 import QtCore, QtGui, QtOpenGL, QtWidgets

from app.gui import sphere_colours as sc
from app.gui.sphere_map import cursor_still

MESH_STEP_DEG = 3.0  # rows and columns of the region-aligned mesh at most this far apart
AXIS_LABEL_AT = 1.42  # the +X/+Y/+Z labels' distance from the centre (the camera keeps them in view)


def region_mesh(zones=None, step_deg: float = MESH_STEP_DEG) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices (V, 3), faces (F, 3), region of each face (F,)) of a unit sphere whose rows lie on
    the zones' latitude limits and whose columns divide every zone's sectors evenly, so that no
    triangle straddles two regions (a UV sphere's triangles do: its region edges are jagged).

    ``zones``: ``calib_engine.coverage.ZONES`` (first region, sectors, lat_lo, lat_hi)."""
    if zones is None:
        from calib_engine.coverage import ZONES as zones
    step = np.radians(step_deg)
    verts, faces, regions = [], [], []
    n = 0
    for first, sectors, lo, hi in zones:
        per = max(1, int(np.ceil(2 * np.pi / step / sectors)))  # columns per sector
        cols = per * sectors
        rows = max(1, int(np.ceil((hi - lo) / step)))
        lat = np.linspace(lo, hi, rows + 1)
        lon = np.linspace(0.0, 2 * np.pi, cols + 1)
        la, lo_ = np.meshgrid(lat, lon, indexing="ij")
        c = np.cos(la)
        verts.append(np.stack([c * np.cos(lo_), c * np.sin(lo_), np.sin(la)], axis=-1).reshape(-1, 3))
        r, k = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
        a = n + r * (cols + 1) + k
        b, cc, d = a + 1, a + cols + 1, a + cols + 2
        faces.append(np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, cc], -1).reshape(-1, 3)]))
        reg = (first + k // per).reshape(-1)
        regions.append(np.concatenate([reg, reg]))
        n += (rows + 1) * (cols + 1)
    return np.vstack(verts), np.vstack(faces).astype(np.int32), np.concatenate(regions)


def camera_distance(radius: float, fov_deg: float, width: int, height: int) -> float:
    """How far the camera must stand for a ball of ``radius`` to fit the view: pyqtgraph's field of
    view is horizontal, so a view taller than wide fits by its width, a wide one by its height."""
    aspect = max(width, 1) / max(height, 1)
    half_h = np.arctan(np.tan(np.radians(fov_deg) / 2) / aspect)  # vertical half-angle
    half = min(np.radians(fov_deg) / 2, half_h)
    return float(radius / np.sin(half))


class SphereScene(GLViewMixin, QtOpenGL.QOpenGLWindow):
    """The 3D coverage scene (a native GL window); ``turnRequested(dx_deg, dy_deg)`` on Shift+drag."""

    turnRequested = QtCore.Signal(float, float)

    def __init__(self, geometry, background: QtGui.QColor | None = None):
        super().__init__()
        self.geometry = geometry
        if background is not None:
            self.setBackgroundColor(background)
        self.setCameraPosition(distance=3.1, elevation=24, azimuth=40)
        verts, faces, self._face_region = region_mesh()
        md = gl.MeshData(vertexes=verts, faces=faces)
        self._md = md
        self._counts: np.ndarray | None = None
        self._rests = np.zeros((0, 3))
        md.setFaceColors(np.tile(sc.EMPTY, (len(faces), 1)).astype(np.float32))
        self.mesh = gl.GLMeshItem(meshdata=md, smooth=False, drawEdges=False, glOptions="opaque")
        self.addItem(self.mesh)
        # all region borders as one line item (one draw call, not one per region)
        segments = []
        for curve in geometry.outline_curves:
            c = 1.004 * np.asarray(curve, float)
            segments.append(np.repeat(c, 2, axis=0)[1:-1])
        borders = gl.GLLinePlotItem(pos=np.vstack(segments), color=(0.42, 0.45, 0.50, 1.0), width=1,
                                    antialias=False, mode="lines")
        borders.setGLOptions("opaque")  # depth-tested: borders on the far side stay hidden
        self.addItem(borders)
        self.labels = []
        for axis, colour, name in ((0, (0.84, 0.37, 0.0, 1), "X"), (1, (0.0, 0.62, 0.45, 1), "Y"),
                                   (2, (0.0, 0.45, 0.70, 1), "Z")):
            tip = np.zeros(3)
            tip[axis] = 1.3
            axis_line = gl.GLLinePlotItem(pos=np.array([np.zeros(3), tip]), color=colour, width=3, antialias=True)
            axis_line.setGLOptions("opaque")
            self.addItem(axis_line)
            font = QtGui.QFont()
            font.setBold(True)
            label_at = np.zeros(3)
            label_at[axis] = AXIS_LABEL_AT
            # 'translucent', not the default 'additive': added to a light background it vanishes
            label = gl.GLTextItem(pos=label_at, text=f"+{name}", color=QtGui.QColor.fromRgbF(*colour),
                                  font=font, glOptions="translucent")
            self.labels.append(label)
            self.addItem(label)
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

    def devicePixelRatioF(self) -> float:  # noqa: N802 (the mixin asks a widget's name for it)
        return float(self.devicePixelRatio())

    def rect(self) -> QtCore.QRect:  # the text items ask their view for a widget's rect
        return QtCore.QRect(0, 0, self.width(), self.height())

    def resizeEvent(self, ev: QtGui.QResizeEvent) -> None:  # noqa: N802 (Qt override)
        super().resizeEvent(ev)
        self.fit_camera(self.width(), self.height())
        self.update()

    def fit_camera(self, width: int, height: int) -> None:
        """Keep the whole sphere and its axis labels in view, whatever the view's shape (the
        labels' text is drawn beside their anchor: room is left for it around the tips)."""
        self.opts["distance"] = camera_distance(AXIS_LABEL_AT + 0.1, self.opts["fov"], width, height)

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

    # The arrow keys turn the (simulated) board, as they do anywhere in the window: focus in a
    # native GL window does not reach the window's shortcuts, so the scene asks for the turn itself.
    KEY_TURNS = {QtCore.Qt.Key_Left: (-15.0, 0.0), QtCore.Qt.Key_Right: (15.0, 0.0),
                 QtCore.Qt.Key_Up: (0.0, -15.0), QtCore.Qt.Key_Down: (0.0, 15.0)}

    def keyPressEvent(self, ev: QtGui.QKeyEvent) -> None:  # noqa: N802 (Qt override)
        turn = self.KEY_TURNS.get(ev.key())
        if turn is not None:
            self.turnRequested.emit(*turn)
            ev.accept()
            return
        super().keyPressEvent(ev)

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


class SphereView(QtWidgets.QWidget):
    """The 3D sphere as a widget of the window: a container around its :class:`SphereScene`.

    It forwards what the coverage panel sets (counts, rests, cursor, guide) and the scene's
    ``turnRequested``; :meth:`grabFramebuffer` is the scene's image (screenshots paint it in,
    since a native child window is not part of a widget grab)."""

    turnRequested = QtCore.Signal(float, float)

    def __init__(self, geometry, parent: QtWidgets.QWidget | None = None):
        super().__init__(parent)
        self.scene = SphereScene(geometry, self.palette().color(QtGui.QPalette.Base))  # light or dark theme
        self.scene.turnRequested.connect(self.turnRequested)
        self.container = QtWidgets.QWidget.createWindowContainer(self.scene, self)
        self.container.setFocusPolicy(QtCore.Qt.FocusPolicy.ClickFocus)
        lay = QtWidgets.QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.container)
        self.setMinimumSize(200, 200)

    def set_counts(self, counts: np.ndarray) -> None:
        self.scene.set_counts(counts)

    def set_rests(self, directions: np.ndarray) -> None:
        self.scene.set_rests(directions)

    def set_cursor(self, direction: np.ndarray | None) -> None:
        self.scene.set_cursor(direction)

    def set_guide(self, direction: np.ndarray | None) -> None:
        self.scene.set_guide(direction)

    def set_background(self, colour: QtGui.QColor) -> None:
        """The sphere's background (the palette's base colour: light or dark)."""
        self.scene.setBackgroundColor(colour)

    def background(self) -> QtGui.QColor:
        return QtGui.QColor.fromRgbF(*self.scene.opts["bgcolor"])

    def grabFramebuffer(self) -> QtGui.QImage:  # noqa: N802 (the GL widget's name, kept)
        return self.scene.grabFramebuffer()
