"""The live plot: ax, ay, az and |a| over the last seconds, rests shaded as they are found.

Built for 1 kHz and more (PRACTICES.md, measured): width-1 pens made once, a fixed Y range
(autorange only on request), peak downsampling to the pixel columns in view, and x = t - now so
the view range never changes while running. One ``set_data`` per curve per frame; the caller
skips the frame when the ring has nothing new. Paused, the plot freezes on the last frame and
holds the whole ring, so the user can scroll and zoom back in time with the mouse.

It draws with :class:`app.gui.trace_view.TraceView` (QPainter), not pyqtgraph: the live signal is
on screen before pyqtgraph has loaded (issue 24).
"""

from __future__ import annotations

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from app.gui import theme
from app.gui.trace_view import TraceView
from app.model.acquisition import LatestSamples

# Colour-blind-safe (Okabe-Ito) curve colours: ax, ay, az, |a|.
CURVE_COLOURS = ("#D55E00", "#009E73", "#0072B2", "#7F7F7F")
CURVE_NAMES = ("ax", "ay", "az", "|a|")
REST_BRUSH = (0, 158, 115, 45)
STILL_BRUSH = (230, 159, 0, 45)


class LivePlot(QtWidgets.QWidget):
    """Scrolling plot of the newest ``window_s`` seconds of a stream (:class:`LatestSamples`)."""


    def __init__(self, parent: QtWidgets.QWidget | None = None, window_s: float = 10.0):
        super().__init__(parent)
        self.window_s = float(window_s)
        self.rate_hz = 200.0
        self.paused = False
        self.frames_drawn = 0
        self.last_drawn_t = float("nan")  # device time of the newest sample drawn
        self._last_total = -1
        self._y_range = (-1.6, 1.6)
        self._units = "g"

        self.plot = TraceView(CURVE_NAMES, CURVE_COLOURS)
        self.plot.set_labels("time (s)", "acceleration (g)")
        self._rest_key: tuple = ()
        self._rest_times = np.zeros((0, 2))
        self._apply_ranges()

        self.pause_button = QtWidgets.QToolButton(text="Pause")
        self.pause_button.setCheckable(True)
        self.pause_button.setToolTip("Freeze the plot to scroll back in time (Space)")
        self.pause_button.toggled.connect(self.set_paused)
        self.fit_button = QtWidgets.QToolButton(text="Fit Y")
        self.fit_button.setToolTip("Fit the vertical range to the data shown")
        self.fit_button.clicked.connect(self.fit_y)
        self.window_box = QtWidgets.QComboBox()
        for s in (2, 5, 10, 30, 60):
            self.window_box.addItem(f"{s} s", s)
        self.window_box.setCurrentIndex(2)
        self.window_box.setToolTip("Length of the time window shown")
        self.window_box.currentIndexChanged.connect(lambda _i: self.set_window(self.window_box.currentData()))
        self.info = QtWidgets.QLabel("")
        theme.mark_hint(self.info)
        self.temperature = QtWidgets.QLabel("temperature —")
        self.temperature.setToolTip("The board's temperature now (mean of the newest second) and its trend over "
                                    "the last half minute; — when the board sends no temperature")

        bar = QtWidgets.QHBoxLayout()
        bar.setContentsMargins(0, 0, 0, 0)
        title = QtWidgets.QLabel("<b>Live signal</b>")
        bar.addWidget(title)
        bar.addSpacing(8)
        bar.addWidget(self.info, 1)
        bar.addWidget(self.temperature)
        bar.addSpacing(6)
        bar.addWidget(self.window_box)
        bar.addWidget(self.fit_button)
        bar.addWidget(self.pause_button)
        lay = QtWidgets.QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        lay.setSpacing(2)
        lay.addLayout(bar)
        lay.addWidget(self.plot, 1)

    # -- configuration -----------------------------------------------------------------------
    def set_units(self, units: str, one_g: float) -> None:
        """Label and fixed Y range for samples in ``units`` where 1 g reads ``one_g``."""
        self._units = units
        label = {"g": "g", "m/s^2": "m/s²", "counts": "counts"}.get(units, units)
        self.plot.set_labels("time (s)", f"acceleration ({label})")
        self._y_range = (-1.6 * one_g, 1.6 * one_g)
        self._apply_ranges()

    def set_window(self, seconds: float) -> None:
        self.window_s = float(seconds)
        self._apply_ranges()
        self._last_total = -1

    def _apply_ranges(self) -> None:
        self.plot.set_range(None if self.paused else (-self.window_s, 0.0), self._y_range)
        self.plot.set_mouse_enabled(self.paused)

    def show_temperature(self, text: str) -> None:
        """The board's temperature in words ("24.3 °C (rising 0.8 °C/min)", or "—")."""
        self.temperature.setText(f"temperature {text}")

    @QtCore.Slot()
    def fit_y(self) -> None:
        """Autorange Y once, over what is drawn (continuous autorange costs ~25 % per frame)."""
        ys = [y for _x, y in (self.plot.data(i) for i in range(len(CURVE_NAMES))) if len(y)]
        if not ys:
            return
        lo = min(float(np.nanmin(y)) for y in ys)
        hi = max(float(np.nanmax(y)) for y in ys)
        pad = 0.05 * max(hi - lo, 1e-6)
        self._y_range = (lo - pad, hi + pad)
        self.plot.set_range(y=self._y_range)

    @QtCore.Slot(bool)
    def set_paused(self, paused: bool) -> None:
        if paused == self.paused:
            return
        self.paused = bool(paused)
        if self.pause_button.isChecked() != self.paused:
            self.pause_button.setChecked(self.paused)
        self.pause_button.setText("Resume" if self.paused else "Pause")
        self._apply_ranges()
        self._last_total = -1

    # -- drawing -----------------------------------------------------------------------------
    def refresh(self, view: LatestSamples, rests: list[tuple[float, float]], still_since: float | None = None,
                force: bool = False) -> bool:
        """Draw the newest samples; returns False (and draws nothing) when there is nothing new.

        ``rests`` are (t_start, t_end) of detected rests, ``still_since`` the start of the rest
        being measured now (None when moving). Paused, the first call after pausing draws the
        whole of the stream's ring once and later calls do nothing.
        """
        total = view.total
        if not force and total == self._last_total:
            return False
        if self.paused and self._last_total >= 0 and not force:
            return False
        if self.paused:
            t, acc = view.latest()
        else:
            k = int(self.window_s * max(self.rate_hz, 1.0) * 1.25) + 16
            t, acc = view.latest(k)
        self._last_total = total
        if len(t) == 0:
            for i in range(len(CURVE_NAMES)):
                self.plot.set_data(i, np.zeros(0), np.zeros(0))
            self.plot.set_spans([])
            return True
        now = t[-1]
        self.last_drawn_t = float(now)
        x = t - now
        norm = np.sqrt(np.einsum("ij,ij->i", acc, acc))
        for i in range(3):
            self.plot.set_data(i, x, acc[:, i])
        self.plot.set_data(3, x, norm)
        self._draw_rests(rests, now, x[0], still_since)
        self.frames_drawn += 1
        return True

    def _rest_array(self, rests) -> np.ndarray:
        """(n, 2) start/end times of ``rests``, converted again only when they changed (a
        comparison in C), so a frame does not loop in Python over every rest of a long session."""
        key = tuple(rests)
        if key != self._rest_key:
            self._rest_key = key
            self._rest_times = np.asarray(key, float).reshape(-1, 2)
        return self._rest_times

    def _draw_rests(self, rests, now: float, x_min: float, still_since: float | None) -> None:
        times = self._rest_array(rests)
        shown = times[times[:, 1] - now >= x_min] - now
        spans = [((float(a), float(b)), REST_BRUSH) for a, b in shown]
        if still_since is not None and still_since <= now:
            spans.append(((still_since - now, 0.0), STILL_BRUSH))
        self.plot.set_spans(spans)

    def keyPressEvent(self, ev: QtGui.QKeyEvent) -> None:  # noqa: N802 (Qt override)
        if ev.key() == QtCore.Qt.Key_Space:
            self.set_paused(not self.paused)
            return
        super().keyPressEvent(ev)
