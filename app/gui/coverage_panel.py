"""Coverage and guidance: the sphere (3D where OpenGL works, else the 2D map alone), the
coverage score, "poses: N / target", the next pose to hold and the accuracy reached so far.

The 3D view is only offered after :func:`app.gui.qt.opengl_context_problem` returned None (a
context, checked before the first paint without importing PyOpenGL), and a 3D view that fails to
build (PyOpenGL missing) turns the button off with the reason: neither a missing driver nor
PyOpenGL ever crashes the window; the 2D map then shows the same data.
"""

from __future__ import annotations

import numpy as np
from PySide6 import QtCore, QtWidgets

from calib_engine import guidance
from app.gui import theme
from app.gui.qt import opengl_context_problem, software_opengl
from app.gui.temperature_axis import TemperatureAxis


def map_legend() -> str:
    """The sphere's and the map's markers in words, in the colours they are drawn with."""
    from app.gui import sphere_colours as sc

    def hexa(rgba) -> str:
        r, g, b, _a = sc.to_qcolor_tuple(rgba)
        return f"#{r:02x}{g:02x}{b:02x}"

    items = (("●", sc.REST_MARKER, "rest"), ("★", sc.GUIDE, "next pose"), ("○", sc.CURSOR, "board now"),
             ("■", sc.ONE, "covered once"), ("■", sc.MANY, "covered twice"))
    return " &nbsp; ".join(f"<span style='color:{hexa(c)}'>{m}</span> {t}" for m, c, t in items)


class CoveragePanel(QtWidgets.QWidget):
    """Sphere / map views plus the coverage, guidance and predicted-accuracy text."""

    directionPicked = QtCore.Signal(object)
    turnRequested = QtCore.Signal(float, float)
    tourToggled = QtCore.Signal(bool)

    def __init__(self, geometry, parent: QtWidgets.QWidget | None = None, allow_gl: bool = True,
                 gl_mode: str = "auto", views_later: bool = False):
        """``gl_mode``: "auto" (3D where OpenGL is hardware-accelerated), "always" (3D wherever
        OpenGL works at all, e.g. for screenshots under Xvfb) or "never" (``allow_gl=False``).
        ``views_later``: the map and the sphere wait for ``build_views`` (or its steps)."""
        super().__init__(parent)
        self.geometry = geometry
        self.sphere = None
        self.map = None  # the views come with pyqtgraph (build_views): the window is live before it
        self._gl_allowed = allow_gl and gl_mode != "never"
        self._gl_mode = gl_mode
        self.gl_problem: str | None = None if self._gl_allowed else "3D view turned off"
        self._probed = False
        self.view_button = QtWidgets.QToolButton(text="3D sphere")
        self.view_button.setCheckable(True)
        self.view_button.setEnabled(False)
        self.view_button.toggled.connect(self.set_3d)

        self.headline = theme.emphasise(QtWidgets.QLabel("poses: 0 / 20 · coverage 0 %"), 1.25)
        self.coverage_bar = QtWidgets.QProgressBar()
        self.coverage_bar.setRange(0, 100)
        self.coverage_bar.setFormat("coverage %p %")
        self.coverage_bar.setTextVisible(True)
        self.coverage_bar.setMaximumHeight(16)
        self.guide = QtWidgets.QLabel("Connect a board to start.")
        self.guide.setWordWrap(True)
        self.guide.setTextFormat(QtCore.Qt.PlainText)
        self.guide.setObjectName("guidance")
        self.guide.setStyleSheet("#guidance { background: rgba(230,159,0,0.16); border: 1px solid rgba(230,159,0,0.6);"
                                 " border-radius: 4px; padding: 6px; }")
        self.guide.setMinimumHeight(48)
        self.still = QtWidgets.QLabel("")
        self.thermal_axis = TemperatureAxis()  # a thermal session's bands (hidden for a static one)
        self._guide_base = ""  # the next-pose advice, before the temperature axis's line
        self.thermal_line = ""
        self.predicted = QtWidgets.QLabel("")
        self.predicted.setWordWrap(True)
        self.predicted.setTextFormat(QtCore.Qt.RichText)
        self.tour_box = QtWidgets.QCheckBox("Automatic tour (T)")
        self.tour_box.setToolTip("Simulated board: follow a built-in tour of well-spread rests")
        self.tour_box.setEnabled(False)
        self.tour_box.toggled.connect(self.tourToggled)
        self.hint = QtWidgets.QLabel("")
        theme.mark_hint(self.hint)
        self.hint.setWordWrap(True)

        self.info = QtWidgets.QVBoxLayout()
        self.info.setSpacing(4)
        head = QtWidgets.QHBoxLayout()
        head.addWidget(self.headline, 1)
        head.addWidget(self.view_button)
        self.info.addLayout(head)
        self.info.addWidget(self.coverage_bar)
        self.small_map_slot = QtWidgets.QVBoxLayout()
        self.info.addLayout(self.small_map_slot, 2)
        self.info.addWidget(self.guide)
        self.info.addWidget(self.still)
        accuracy = QtWidgets.QLabel("<b>Accuracy if you stopped now</b> (1σ, Cramér-Rao)")
        accuracy.setWordWrap(True)  # a narrow window wraps it rather than setting the window's width
        self.info.addWidget(accuracy)
        self.info.addWidget(self.predicted)
        self.info.addStretch(1)
        self.info.addWidget(self.tour_box)
        self.info.addWidget(self.hint)
        self.main_slot = QtWidgets.QVBoxLayout()
        self.legend = QtWidgets.QLabel(map_legend())
        self.legend.setWordWrap(True)
        self.legend.setToolTip("The sphere and the map: each rest's gravity direction, the next pose to hold, "
                               "where the board points now, and the area the rests cover")
        left = QtWidgets.QVBoxLayout()
        left.addLayout(self.main_slot, 1)
        left.addWidget(self.thermal_axis)  # orientation x temperature: the sphere, then its bands
        left.addWidget(self.legend)  # under the big view, where the column has room for it
        lay = QtWidgets.QHBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        lay.addLayout(left, 3)
        lay.addLayout(self.info, 2)
        self.loading = QtWidgets.QLabel("The coverage sphere opens in a moment…")
        self.loading.setAlignment(QtCore.Qt.AlignCenter)
        theme.mark_hint(self.loading)
        self.loading.setMinimumSize(250, 200)
        self.main_slot.addWidget(self.loading)
        self._last = {}
        self._update_hint()
        if not views_later:
            self.build_views()

    def build_views(self) -> None:
        """The 2D map, and the 3D sphere where OpenGL is fit for it (once): what the panel was
        told meanwhile is drawn on them at once."""
        for step in self.view_steps():
            step()

    def view_steps(self) -> list:
        """``build_views`` as steps of about a tenth of a second each (the window runs one per
        turn of its event loop, so it keeps answering): the OpenGL context is probed (without
        pyqtgraph.opengl, imported when the sphere is built; a failure there turns the 3D button
        off with the reason), the map is made, then the sphere if it is wanted."""
        if self.map is not None:
            return []

        def make_map() -> None:
            from app.gui.sphere_map import SphereMap

            if self.map is not None:
                return
            soft = software_opengl() if self.gl_problem is None else None
            self.view_button.setEnabled(self.gl_problem is None)
            self.view_button.setToolTip(
                f"2D map only: {self.gl_problem}" if self.gl_problem else
                (f"OpenGL is software-rendered here ({soft}): the 3D sphere slows the live plot" if soft else
                 "Show the coverage on a 3D sphere"))
            self.map = SphereMap(self.geometry)
            self.map.directionPicked.connect(self.directionPicked)
            self.main_slot.removeWidget(self.loading)
            self.loading.deleteLater()
            self.map.setMinimumSize(250, 200)
            self.main_slot.addWidget(self.map)
            self._catch_up(self.map)
            self._update_hint()

        def maybe_3d() -> None:
            if self.wants_3d():
                self.view_button.setChecked(True)

        return [self.probe_gl, make_map, maybe_3d]

    def probe_gl(self) -> None:
        """Ask once whether an OpenGL context works here (about 60-90 ms: the driver loads)."""
        if self._gl_allowed and self.gl_problem is None and not self._probed:
            self._probed = True
            self.gl_problem = opengl_context_problem()

    def wants_3d(self) -> bool:
        """The sphere is shown from the start: OpenGL works and is not a software rasteriser (or
        the 3D view was asked for anyway). Probes OpenGL if that was not done yet."""
        self.probe_gl()
        return self.gl_problem is None and (self._gl_mode == "always" or software_opengl() is None)

    def _catch_up(self, view) -> None:
        """Draw on ``view`` what the panel was last told (rests, counts, guide, cursor)."""
        for key, value in self._last.items():
            getattr(view, key)(value)

    @QtCore.Slot(bool)
    def set_3d(self, on: bool) -> None:
        """Show the 3D sphere (built on first use) with the 2D map beside it, or the map alone."""
        if self.map is None:
            return  # build_views turns the sphere on if it is wanted
        if on and self.sphere is None:
            if self.gl_problem is not None:
                self.view_button.setChecked(False)
                return
            try:
                from app.gui.sphere_gl import SphereView

                self.sphere = SphereView(self.geometry)
                self.sphere.turnRequested.connect(self.turnRequested)
                self.sphere.setMinimumSize(300, 240)
                self.main_slot.addWidget(self.sphere)
            except Exception as e:  # never crash for want of a 3D view
                self.sphere = None
                self.gl_problem = f"3D view failed: {e}"
                self.view_button.setChecked(False)
                self.view_button.setEnabled(False)
                return
        if self.sphere is not None:
            self.sphere.setVisible(on)
            if on:
                self._catch_up(self.sphere)  # what it missed while hidden
        if on:
            self.main_slot.removeWidget(self.map)
            self.small_map_slot.addWidget(self.map)
            self.map.setMinimumSize(120, 110)
        else:
            self.small_map_slot.removeWidget(self.map)
            self.main_slot.addWidget(self.map)
            self.map.setMinimumSize(250, 200)
        self._update_hint()

    def _update_hint(self) -> None:
        self.hint.setText("arrow keys or Shift+drag on the sphere turn the simulated board" if self.uses_gl else
                          "arrow keys or a click on the map turn the simulated board")

    @property
    def uses_gl(self) -> bool:
        return self.sphere is not None and self.view_button.isChecked()

    @property
    def view_description(self) -> str:
        """'3D sphere (OpenGL)' or '2D map (why)', for logs and the benchmark."""
        if self.uses_gl:
            return "3D sphere (OpenGL)"
        return f"2D map ({self.gl_problem or self.view_button.toolTip()})"

    def views(self):
        return [v for v in (self.sphere, self.map) if v is not None and v.isVisibleTo(self)]

    def _remember(self, key: str, value) -> None:
        self._last[key] = value

    def show_coverage(self, summary, rest_directions: np.ndarray) -> None:
        self.headline.setText(f"poses: {summary.n_poses} / {summary.target} · coverage {round(100 * summary.score)} %")
        self.coverage_bar.setValue(int(round(100 * summary.score)))
        self._remember("set_counts", summary.counts)
        self._remember("set_rests", rest_directions)
        for v in self.views():
            v.set_counts(summary.counts)
            v.set_rests(rest_directions)

    def show_guidance(self, suggestion, predicted, enough=None, hold_s: float | None = None) -> None:
        """The next pose (★ on the sphere and in words) or, once the target accuracy is reached,
        "Enough, you can stop" — one piece of advice, never a raw vector. ``hold_s``: how long
        the part's noise asks each pose to be held ("hold 1.5 s"), once measured."""
        self._remember("set_guide", None if suggestion is None else suggestion.direction)
        for v in self.views():
            v.set_guide(None if suggestion is None else suggestion.direction)
        if enough is not None and enough.reached:
            more = "" if suggestion is None else f" More rests still help a little: ★ {suggestion.description}."
            self.set_guide_text(f"✔ {enough.text}{more}")
        else:
            self.set_guide_text("Next pose: —" if suggestion is None
                                else f"Next pose: ★ {guidance.with_hold(suggestion.text, hold_s)}")
        if not predicted:
            self.predicted.setText("<i>no rests yet</i>")
            return
        rows, reasons = [], []
        bad = theme.colour("bad")
        for name in ("scale", "cross-axis", "bias"):
            g = predicted.get(name)
            if g is None:
                continue
            if g.identifiable:
                val = g.worst
                txt = f"±{val:.{3 if g.unit == '%' else 2}f} {g.unit}"  # one precision per unit, as the gates
                rows.append(f"<tr><td>{name}</td><td align='right'><b>{txt}</b></td></tr>")
            else:
                rows.append(f"<tr><td>{name}</td><td style='color:{bad}'><b>unknown</b></td></tr>")
                if g.reason and g.reason not in reasons:  # one reason often explains every group
                    reasons.append(g.reason)
        # why a group is unknown is said once, in the steps line ("Keep going: ..."); here on hover,
        # so a short screen never squeezes the next-pose advice out of sight
        self.predicted.setToolTip("\n".join(reasons))
        self.predicted.setText("<table cellspacing='2'>" + "".join(rows) + "</table>")

    def set_guide_text(self, text: str) -> None:
        """The guidance box: ``text`` (the next pose), then the temperature axis's step when the
        session is a thermal one (one box of advice, orientation first)."""
        self._guide_base = text
        self.guide.setText(text + (f"\nTemperature: {self.thermal_line}" if self.thermal_line else ""))
        self._fit_guide()

    def _fit_guide(self) -> None:
        """The guidance box keeps the height its words need at its width (never clipped: the
        splitter then takes the room from the live plot, which can spare it)."""
        w = self.guide.width()
        if w > 0:
            self.guide.setMinimumHeight(max(48, self.guide.heightForWidth(w)))

    def resizeEvent(self, ev) -> None:  # noqa: N802 (Qt override)
        super().resizeEvent(ev)
        QtCore.QTimer.singleShot(0, self._fit_guide)  # once the layout has given the box its width

    def show_thermal(self, tc, current: float | None) -> None:
        """The temperature axis of a thermal session (:class:`app.model.thermal_session.ThermalCoverage`)
        at the board's temperature ``current``: its bands, and its next step in the guidance box."""
        self.thermal_axis.show_thermal(tc, current)
        line = tc.short_step_text(current) if tc.shown else ""
        if line != self.thermal_line:
            self.thermal_line = line
            self.guide.setToolTip(tc.step_text(current) if tc.shown else "")
            self.set_guide_text(self._guide_base)

    def show_cursor(self, direction: np.ndarray | None) -> None:
        self._remember("set_cursor", direction)
        for v in self.views():
            v.set_cursor(direction)

    def show_still(self, seconds: float | None, connected: bool = True) -> None:
        """"holding still: N s" or "moving" while a device streams; nothing when none is connected."""
        if not connected:
            self.still.setText("")
            return
        self.still.setText("moving" if seconds is None else f"holding still: {seconds:.1f} s")

    def set_sim(self, is_sim: bool, tour: bool | None = None) -> None:
        self.tour_box.setEnabled(is_sim)
        if tour is not None:
            self.tour_box.blockSignals(True)
            self.tour_box.setChecked(tour)
            self.tour_box.blockSignals(False)
        self.hint.setVisible(is_sim)
