"""The thermal view of a result: bias and sensitivity drift against temperature with the fit's
band, the heating/cooling hysteresis, and the drift per degree in words.

Shown only for a calibration with thermal terms; for any other it hides itself and says why
nothing is drawn. Pure view over ``calib_engine.thermal.drift_curves``: the curves and their
one-sigma bands come from the terms' own covariance, never recomputed here.
"""

from __future__ import annotations

import numpy as np
from PySide6 import QtCore, QtWidgets

from calib_engine.calibration.thermal import AXES
from calib_engine.thermal.drift_curves import DriftCurves, drift_curves

from app.gui import theme
from app.gui.plot_library import pyqtgraph
from app.gui.solve_panel import bias_scale, bias_unit

AXIS_COLOURS = {"x": "#D55E00", "y": "#009E73", "z": "#0072B2"}


def drift_lines(cal) -> list[str]:
    """One line per axis: bias drift per degC (mg or counts) and sensitivity drift (ppm/degC),
    each with its sigma, at the reference temperature's slope (the first-order terms)."""
    th = cal.thermal
    to_mg, unit = bias_scale(cal), bias_unit(cal)
    sig = th.sigma()
    lines = []
    for j, ax in enumerate(AXES):
        b1 = th.bias_poly[0, j] if th.orders[j] >= 1 else 0.0
        s_b1 = sig.get(f"b1{ax}")
        text = f"{ax}: bias {b1 * to_mg:+.3f}" + (f" ± {s_b1 * to_mg:.3f}" if s_b1 is not None else "") + f" {unit}/°C"
        if th.orders[j] > 1:
            text += f" (order {th.orders[j]})"
        if th.scale_drift is not None and th.scale_drift[j] == 0 and sig.get(f"k{ax}") == 0:
            text += ", no sensitivity drift term (the rests do not support one)"  # held at 0, not estimated
        elif th.scale_drift is not None:
            s_k = sig.get(f"k{ax}")
            text += f", sensitivity {th.scale_drift[j] * 1e6:+.1f}" + (f" ± {s_k * 1e6:.1f}" if s_k is not None else "") + " ppm/°C"
        else:
            text += ", sensitivity drift unknown (not separable from the bias drift)"
        lines.append(text)
    if th.hysteresis is not None:
        h = np.asarray(th.hysteresis) * to_mg
        lines.append("hysteresis (heating vs cooling): " + ", ".join(f"{ax} {v:.2f}" for ax, v in zip(AXES, h)) + f" {unit}")
    return lines


class ThermalPlot(QtWidgets.QWidget):
    """Bias drift (mg) and sensitivity drift (ppm) against temperature, one curve per axis."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self._lay = QtWidgets.QVBoxLayout(self)
        self._lay.setContentsMargins(0, 0, 0, 0)
        self.summary = QtWidgets.QLabel()
        self.summary.setWordWrap(True)
        self._lay.addWidget(self.summary)
        self.bias_plot = None  # made with the first thermal result (the tab is hidden until then)
        self.scale_plot = None
        self.curves: DriftCurves | None = None
        self.show_calibration(None)

    def _build_plots(self) -> None:
        if self.bias_plot is not None:
            return
        pg = pyqtgraph()
        self.bias_plot = pg.PlotWidget()
        self.scale_plot = pg.PlotWidget()
        for p, label in ((self.bias_plot, "bias drift"), (self.scale_plot, "sensitivity drift (ppm)")):
            p.setLabel("bottom", "temperature (°C)")
            p.setLabel("left", label)
            p.addLegend(offset=(5, 5))
            p.setMinimumHeight(120)
            self._lay.addWidget(p, 1)
        theme.restyle_plots(self)

    def show_calibration(self, cal) -> None:
        """Draw ``cal``'s thermal terms; hide the plots (and say why) when it has none."""
        th = None if cal is None else getattr(cal, "thermal", None)
        self.curves = None if th is None else drift_curves(th)
        if th is None:
            if self.bias_plot is not None:
                for p in (self.bias_plot, self.scale_plot):
                    p.clear()
                    p.setVisible(False)
            self.summary.setText("No thermal terms: the calibration holds at one temperature."
                                 if cal is not None else "")
            return
        self._build_plots()
        pg = pyqtgraph()
        self.bias_plot.clear()
        self.scale_plot.clear()
        self.bias_plot.setVisible(True)
        self.scale_plot.setVisible(th.scale_drift is not None)
        c = self.curves
        to_mg, unit = bias_scale(cal), bias_unit(cal)
        self.bias_plot.setLabel("left", f"bias drift ({unit})")
        for j, ax in enumerate(AXES):
            colour = AXIS_COLOURS[ax]
            _band(self.bias_plot, c.temps, c.bias[:, j] * to_mg, c.bias_sigma[:, j] * to_mg, colour)
            if c.hysteresis is not None:
                half = 0.5 * float(c.hysteresis[j]) * to_mg
                for sign in (-1, 1):
                    self.bias_plot.plot(c.temps, c.bias[:, j] * to_mg + sign * half,
                                        pen=pg.mkPen(colour, width=1, style=QtCore.Qt.PenStyle.DashLine))
            self.bias_plot.plot(c.temps, c.bias[:, j] * to_mg, pen=pg.mkPen(colour, width=2), name=ax)
            if c.scale is not None:
                _band(self.scale_plot, c.temps, c.scale[:, j] * 1e6, c.scale_sigma[:, j] * 1e6, colour)
                self.scale_plot.plot(c.temps, c.scale[:, j] * 1e6, pen=pg.mkPen(colour, width=2), name=ax)
        for p in (self.bias_plot, self.scale_plot):
            p.setXRange(th.t_min, th.t_max, padding=0.03)
        self.summary.setText(
            f"Calibrated from {th.t_min:.1f} to {th.t_max:.1f} °C (reference {th.t_ref:.1f} °C; outside it the "
            "temperature is clamped). Drift per °C:\n" + "\n".join(drift_lines(cal)))


def _band(plot, x: np.ndarray, y: np.ndarray, sigma: np.ndarray, colour: str) -> None:
    """A translucent +- sigma band around y (nothing where the sigma is unknown)."""
    if not np.all(np.isfinite(sigma)):
        return
    lo = plot.plot(x, y - sigma, pen=None)
    hi = plot.plot(x, y + sigma, pen=None)
    pg = pyqtgraph()
    fill = pg.FillBetweenItem(lo, hi, brush=pg.mkBrush(colour + "40"))
    plot.addItem(fill)
