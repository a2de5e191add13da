"""Coverage and guidance: the sphere (3D where OpenGL works, else the 2D map alone), the
coverage score, "poses: N / target", the next pose to hold and the accuracy reached so far.

The 3D view is only built after :func:`app.gui.qt.opengl_problem` returned None, so a missing
driver or PyOpenGL never crashes the window; the 2D map then shows the same data.
"""

from __future__ import annotations

import numpy as np
from PySide6 import QtCore, QtWidgets

from .qt import opengl_problem
from .sphere_map import SphereMap


class CoveragePanel(QtWidgets.QWidget):
    """Sphere / map views plus the coverage, guidance and predicted-accuracy text."""

    directionPicked = QtCore.Signal(object)
    turnRequested = QtCore.Signal(float, float)
    tourToggled = QtCore.Signal(bool)

    def __init__(self, geometry, parent: QtWidgets.QWidget | None = None, allow_gl: bool = True):
        super().__init__(parent)
        self.geometry = geometry
        self.sphere = None
        self.gl_problem = opengl_problem() if allow_gl else "3D view turned off"
        if self.gl_problem is None:
            try:
                from .sphere_gl import SphereView

                self.sphere = SphereView(geometry)
                self.sphere.turnRequested.connect(self.turnRequested)
            except Exception as e:  # never crash for want of a 3D view
                self.sphere = None
                self.gl_problem = f"3D view failed: {e}"
        self.map = SphereMap(geometry)
        self.map.directionPicked.connect(self.directionPicked)

        self.headline = QtWidgets.QLabel("poses: 0 / 20 · coverage 0 %")
        f = self.headline.font()
        f.setPointSizeF(f.pointSizeF() * 1.25)
        f.setBold(True)
        self.headline.setFont(f)
        self.coverage_bar = QtWidgets.QProgressBar()
        self.coverage_bar.setRange(0, 100)
        self.coverage_bar.setFormat("coverage %p %")
        self.coverage_bar.setTextVisible(True)
        self.coverage_bar.setMaximumHeight(16)
        self.guide = QtWidgets.QLabel("Connect a board to start.")
        self.guide.setWordWrap(True)
        self.guide.setObjectName("guidance")
        self.guide.setStyleSheet("#guidance { background: rgba(230,159,0,0.16); border: 1px solid rgba(230,159,0,0.6);"
                                 " border-radius: 4px; padding: 6px; }")
        self.guide.setMinimumHeight(48)
        self.still = QtWidgets.QLabel("")
        self.predicted = QtWidgets.QLabel("")
        self.predicted.setWordWrap(True)
        self.predicted.setTextFormat(QtCore.Qt.RichText)
        self.tour_box = QtWidgets.QCheckBox("Automatic tour (T)")
        self.tour_box.setToolTip("Simulated board: follow a built-in tour of well-spread rests")
        self.tour_box.setEnabled(False)
        self.tour_box.toggled.connect(self.tourToggled)
        hint = "arrow keys or Shift+drag on the sphere turn the simulated board" if self.sphere is not None else \
            "arrow keys or a click on the map turn the simulated board"
        self.hint = QtWidgets.QLabel(hint)
        self.hint.setStyleSheet("color: palette(mid);")
        self.hint.setWordWrap(True)

        info = QtWidgets.QVBoxLayout()
        info.setSpacing(4)
        info.addWidget(self.headline)
        info.addWidget(self.coverage_bar)
        if self.sphere is not None:
            self.map.setMinimumHeight(120)
            info.addWidget(self.map, 2)
        info.addWidget(QtWidgets.QLabel("<b>Next pose</b>"))
        info.addWidget(self.guide)
        info.addWidget(self.still)
        info.addWidget(QtWidgets.QLabel("<b>Accuracy if you stopped now</b> (1σ, Cramér-Rao)"))
        info.addWidget(self.predicted)
        info.addStretch(1)
        info.addWidget(self.tour_box)
        info.addWidget(self.hint)
        lay = QtWidgets.QHBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        main_view = self.sphere if self.sphere is not None else self.map
        main_view.setMinimumSize(300, 240)
        lay.addWidget(main_view, 3)
        lay.addLayout(info, 2)
        if self.gl_problem:
            self.map.setToolTip(f"2D map shown because {self.gl_problem}")

    @property
    def uses_gl(self) -> bool:
        return self.sphere is not None

    def views(self):
        return [v for v in (self.sphere, self.map) if v is not None]

    def show_coverage(self, summary, rest_directions: np.ndarray) -> None:
        self.headline.setText(f"poses: {summary.n_poses} / {summary.target} · coverage {round(100 * summary.score)} %")
        self.coverage_bar.setValue(int(round(100 * summary.score)))
        for v in self.views():
            v.set_counts(summary.counts)
            v.set_rests(rest_directions)

    def show_guidance(self, suggestion, predicted) -> None:
        for v in self.views():
            v.set_guide(None if suggestion is None else suggestion.direction)
        self.guide.setText("—" if suggestion is None else f"★ {suggestion.text}")
        if not predicted:
            self.predicted.setText("<i>no rests yet</i>")
            return
        rows = []
        for name in ("scale", "cross-axis", "bias"):
            g = predicted.get(name)
            if g is None:
                continue
            if g.identifiable:
                val = g.worst
                txt = f"±{val:.2g} {g.unit}" if val < 0.1 else f"±{val:.3g} {g.unit}"
                rows.append(f"<tr><td>{name}</td><td align='right'><b>{txt}</b></td></tr>")
            else:
                rows.append(f"<tr><td>{name}</td><td style='color:#B00020'>unknown — {g.reason}</td></tr>")
        self.predicted.setText("<table cellspacing='2'>" + "".join(rows) + "</table>")

    def show_cursor(self, direction: np.ndarray | None) -> None:
        for v in self.views():
            v.set_cursor(direction)

    def show_still(self, seconds: float | None) -> None:
        self.still.setText("moving" if seconds is None else f"holding still: {seconds:.1f} s")

    def set_sim(self, is_sim: bool, tour: bool | None = None) -> None:
        self.tour_box.setEnabled(is_sim)
        if tour is not None:
            self.tour_box.blockSignals(True)
            self.tour_box.setChecked(tour)
            self.tour_box.blockSignals(False)
        self.hint.setVisible(is_sim)
