"""The solve panel: pick gn / lm / gnls (or compare all three), see parameters +- sigma in the
chosen gauge, the residual of each pose, the cost per iteration and the quality gates.

Pure view: :meth:`SolvePanel.show_outcomes` takes :class:`SolveOutcome` objects; solving itself
happens in the controller's worker. Numbers the data cannot determine never appear: a failed
solve shows the engine's reason and advice instead.
"""

from __future__ import annotations


import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from calib_engine.fit.models import PARAM_NAMES, UPPER_PARAM_NAMES

from app.model.session import refusal_text, vectors_in_words

from app.gui import theme
from app.gui.plot_library import pyqtgraph
from app.model.outcome import SolveOutcome

GATE_WORDS = {"poses": "rests", "scale_error": "scale error", "cross_axis": "cross-axis", "bias": "bias",
              "rms_residual": "RMS residual", "sigma_scale": "scale uncertainty (1σ)",
              "sigma_bias": "bias uncertainty (1σ)", "chi2_dof": "fit vs noise (χ²/dof)", "clipping": "clipping"}

SOLVERS = (("gnls", "GNLS (weighted, default)"), ("lm", "Levenberg-Marquardt"), ("gn", "Gauss-Newton"))
COMPARE = "compare"
GAUGES = (("symmetric", "symmetric S"), ("upper-triangular", "upper-triangular T·K (imu_tk)"))
BARS_UP_TO = 60  # residuals of more rests than this are drawn as points
SOLVER_COLOURS = {"gnls": "#0072B2", "lm": "#D55E00", "gn": "#009E73"}


# rows in words, with the unit the gates use too (% for scale and cross-axis, mg for bias)
ROW_WORDS = {"sx": "scale error x", "sy": "scale error y", "sz": "scale error z", "sxy": "cross-axis xy",
             "sxz": "cross-axis xz", "syz": "cross-axis yz", "kx": "scale error x", "ky": "scale error y",
             "kz": "scale error z", "txy": "misalignment xy", "txz": "misalignment xz", "tyz": "misalignment yz",
             "bx": "bias x", "by": "bias y", "bz": "bias z"}


def format_value_sigma(value: float, sigma: float | None, bias: bool, scale: float = 1.0) -> str:
    """'+0.213 ± 0.012' (%) for scale terms given as a fraction, '+12.31 ± 0.40' (mg) for biases
    (``scale``: the factor to mg): one convention and one precision per kind of row."""
    if bias:
        v = value * scale
        s = "" if sigma is None or not np.isfinite(sigma) else f" ± {sigma * scale:.2f}"
        return f"{v:+.2f}{s}"
    s = "" if sigma is None or not np.isfinite(sigma) else f" ± {100 * sigma:.3f}"
    return f"{100 * value:+.3f}{s}"


def format_gate(check: dict) -> str:
    """A gate's value and limit with its unit, one precision per unit (% to 3 decimals, mg to 2)."""
    from calib_engine.quality import GATE_DISPLAY

    factor, unit = GATE_DISPLAY.get(check.get("name"), (1.0, check.get("unit", "")))
    v, lim = float(check.get("value", float("nan"))) * factor, float(check.get("limit", float("nan"))) * factor
    if check.get("name") == "poses":
        return f"{v:.0f} (at least {lim:.0f})"
    digits = {"%": 3, "mg": 2}.get(unit, 2)
    u = f" {unit}" if unit else ""
    return f"{v:.{digits}f}{u} (limit {lim:g}{u})"


def relative_params(cal, gauge: str) -> tuple[dict, dict] | None:
    """Scale and cross-axis terms as fractions of the nominal scale (scale as its error from 1),
    with their sigmas; None for counts of unknown LSB/g, where no nominal scale is known."""
    if cal.input_units == "counts" and not cal.lsb_per_g:
        return None
    nominal = cal_one_g(cal) * bias_scale(cal) / 1000.0  # output units per input unit, nominally
    p, s = cal.params(gauge), cal.sigma(gauge)
    rel, rel_s = {}, {}
    for name, v in p.items():
        if name.startswith("b"):
            continue
        per = 1.0 if name.startswith("t") else nominal  # imu_tk's T is unit-diagonal: already relative
        rel[name] = v / per - (1.0 if name[0] in "sk" and len(name) == 2 else 0.0)
        if name in s:
            rel_s[name] = s[name] / per
    return rel, rel_s


def _result_plot(title: str, bottom: str, grid_x: bool = True):
    """A small plot of the result (its widget and plot item): titled, gridded, no menu or buttons."""
    widget = pyqtgraph().PlotWidget()
    widget.setBackground(None)
    item = widget.getPlotItem()
    item.setTitle(title, size="9pt")
    item.setLabel("bottom", bottom)
    item.showGrid(x=grid_x, y=True, alpha=0.25)
    item.setMenuEnabled(False)
    item.hideButtons()
    widget.setMinimumHeight(110)
    return widget, item


class SolvePanel(QtWidgets.QWidget):
    """Controls and results of the fit. Emits ``solveRequested(methods)`` and ``gaugeChanged``."""

    solveRequested = QtCore.Signal(list)
    gaugeChanged = QtCore.Signal(str)
    priorToggled = QtCore.Signal(bool)

    def __init__(self, parent: QtWidgets.QWidget | None = None, plots_later: bool = False):
        """``plots_later``: the two plots wait for ``build_plots`` (or the first result)."""
        super().__init__(parent)
        self.outcomes: list[SolveOutcome] = []
        self.next_pose: str | None = None  # the Next pose box's advice: refusals point to it, never contradict it
        self.solver_box = QtWidgets.QComboBox()
        for key, label in SOLVERS:
            self.solver_box.addItem(label, key)
        self.solver_box.addItem("Compare all three", COMPARE)
        self.solver_box.setToolTip("GNLS weights each rest by its own noise and reaches the Cramer-Rao bound")
        self.gauge_box = QtWidgets.QComboBox()
        for key, label in GAUGES:
            self.gauge_box.addItem(label, key)
        self.gauge_box.currentIndexChanged.connect(self._gauge_changed)
        self.solve_button = QtWidgets.QPushButton("Solve")
        self.solve_button.setToolTip("Fit the calibration to the poses used (Ctrl+R)")
        self.solve_button.clicked.connect(self._request)
        # offered only for a board whose id has a calibration in the record store (offer_prior)
        self.prior_box = QtWidgets.QCheckBox("Use its stored calibration as prior")
        self.prior_box.setToolTip("A MAP fit: what the rests cannot show (a mounted board that only tilts) comes "
                                  "from the board's calibration in force in the record store; the table says per "
                                  "parameter whether the data or the prior determine it")
        self.prior_box.setVisible(False)
        self.prior_box.toggled.connect(self.priorToggled)
        self.status = QtWidgets.QLabel("collect poses, then solve")
        self.status.setTextFormat(QtCore.Qt.PlainText)  # errors quote limits like "> 5": never markup
        self.status.setWordWrap(True)

        self.params = QtWidgets.QTableWidget(9, 1)
        self.params.setEditTriggers(QtWidgets.QAbstractItemView.NoEditTriggers)
        self.params.horizontalHeader().setSectionResizeMode(QtWidgets.QHeaderView.Stretch)
        self.params.verticalHeader().setSectionResizeMode(QtWidgets.QHeaderView.ResizeToContents)
        self.params.setMinimumHeight(120)
        self.params.setHorizontalHeaderLabels(["(not solved yet)"])

        # the two plots come with pyqtgraph (build_plots): the window is live before it has loaded
        self.residual_plot = None
        self.convergence_plot = None
        self.plots = QtWidgets.QHBoxLayout()

        self.gates = QtWidgets.QListWidget()
        self.gates.setWordWrap(True)
        self.gates.setMinimumHeight(90)
        self.verdict = theme.emphasise(QtWidgets.QLabel(""))
        self.verdict.setAlignment(QtCore.Qt.AlignCenter)

        top = QtWidgets.QHBoxLayout()
        top.addWidget(QtWidgets.QLabel("<b>Solve</b>"))
        top.addWidget(self.solver_box, 1)
        top.addWidget(self.solve_button)
        gauge = QtWidgets.QHBoxLayout()
        gauge.addWidget(QtWidgets.QLabel("gauge"))
        gauge.addWidget(self.gauge_box, 1)
        lay = QtWidgets.QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        lay.addLayout(top)
        lay.addLayout(gauge)
        lay.addWidget(self.prior_box)
        lay.addWidget(self.status)
        lay.addWidget(self.params, 3)
        lay.addLayout(self.plots, 2)
        lay.addWidget(self.verdict)
        lay.addWidget(self.gates, 2)
        self._show_param_names()
        if not plots_later:
            self.build_plots()

    # -- requests ------------------------------------------------------------------------------
    def methods(self) -> list[str]:
        key = self.solver_box.currentData()
        return [k for k, _ in SOLVERS] if key == COMPARE else [key]

    def set_method(self, key: str) -> None:
        self.solver_box.setCurrentIndex(max(0, self.solver_box.findData(key)))

    def gauge(self) -> str:
        return self.gauge_box.currentData()

    @QtCore.Slot()
    def _request(self) -> None:
        self.solveRequested.emit(self.methods())

    @QtCore.Slot(int)
    def _gauge_changed(self, _i: int) -> None:
        self._show_param_names()
        if self.outcomes:
            self.show_outcomes(self.outcomes)
        self.gaugeChanged.emit(self.gauge())

    def offer_prior(self, what: str | None) -> None:
        """Offer the board's stored calibration as prior (``what``: which record), or withdraw the offer."""
        if not what:
            self.prior_box.setChecked(False)
            self.prior_box.setVisible(False)
            return
        self.prior_box.setChecked(False)  # another board, or another record: asked again
        self.prior_box.setText(f"Use its stored calibration as prior ({what})")
        self.prior_box.setVisible(True)

    def set_busy(self, busy: bool, text: str = "") -> None:
        self.solve_button.setEnabled(not busy)
        if text:
            self.status.setText(text)

    # -- results -------------------------------------------------------------------------------
    def _param_names(self) -> tuple[str, ...]:
        return PARAM_NAMES if self.gauge() == "symmetric" else UPPER_PARAM_NAMES

    def _show_param_names(self, unit: str = "mg", relative: bool = True) -> None:
        names = self._param_names()
        self.params.setVerticalHeaderLabels(
            [f"{ROW_WORDS[n]} ({n}, {unit if n.startswith('b') else ('%' if relative else 'raw')})" for n in names])

    def build_plots(self) -> None:
        """The residual and convergence plots (pyqtgraph), once; what was solved before is drawn
        on them. Called when pyqtgraph has loaded, or by the first result that needs them."""
        for step in self.plot_steps():
            step()

    def plot_steps(self) -> list:
        """``build_plots`` as steps (the window runs one per turn of its event loop): the residual
        plot, the convergence plot, then the result so far drawn on both."""
        if self.residual_plot is not None and self.convergence_plot is not None:
            return []

        def residual() -> None:
            if self.residual_plot is not None:
                return
            self.residual_plot, rp = _result_plot("residual per pose", "pose", grid_x=False)
            rp.setLabel("left", "|a| − g", units="")
            rp.getAxis("left").enableAutoSIPrefix(False)
            self.plots.insertWidget(0, self.residual_plot)

        def convergence() -> None:
            if self.convergence_plot is not None:
                return
            # each solver minimises its own cost (gnls weighted, lm/gn unweighted): compared as the
            # fraction of its own starting cost, so the curves show convergence, not magnitudes
            self.convergence_plot, cp = _result_plot("cost per iteration, relative to its start", "iteration")
            cp.setLogMode(y=True)
            cp.addLegend(offset=(-4, 4), labelTextSize="8pt")
            self.plots.addWidget(self.convergence_plot)

        def draw() -> None:
            if self.outcomes:
                self._draw_residuals(self.outcomes)
                self._draw_convergence(self.outcomes)

        return [residual, convergence, draw]

    def _ensure_plots(self) -> None:
        """Both plots exist (made now if pyqtgraph's loader has not made them yet)."""
        for step in self.plot_steps()[:2]:
            step()

    def clear(self) -> None:
        """Nothing solved (a new session): no numbers, plots, gates or verdict of another board."""
        self.outcomes = []
        self.params.clearContents()
        self.params.setColumnCount(1)
        self.params.setHorizontalHeaderLabels(["(not solved yet)"])
        self._show_param_names()
        for plot in (self.residual_plot, self.convergence_plot):
            if plot is not None:
                plot.getPlotItem().clear()
        self.gates.clear()
        self.verdict.setText("")
        self.verdict.setStyleSheet("")
        self.status.setText("collect poses, then solve")
        self.set_busy(False)

    def set_out_of_date(self, n_poses: int, resolving: bool) -> None:
        """The rests changed since the solve: the old numbers are not this session's result."""
        self.clear()
        self.verdict.setText("OUT OF DATE — solving again…" if resolving else "OUT OF DATE: Solve (Ctrl+R)")
        self.verdict.setStyleSheet(f"color: {theme.colour('warn')};")
        self.status.setText(f"the rests changed since the last solve ({n_poses} now)")

    def show_outcomes(self, outcomes: list[SolveOutcome]) -> None:
        """Show one or several solvers' outcomes side by side."""
        self.outcomes = list(outcomes)
        gauge = self.gauge()
        names = self._param_names()
        first = next((o for o in outcomes if o.ok), None)
        prior = first.calibration.prior if first is not None and first.calibration.prior else None
        self.params.setColumnCount(len(outcomes) + (1 if prior else 0))
        self.params.setHorizontalHeaderLabels([o.method for o in outcomes] + (["data / prior"] if prior else []))
        rel_first = relative_params(first.calibration, gauge) if first else ()
        self._show_param_names(bias_unit(first.calibration) if first else "mg", rel_first is not None)
        for c, o in enumerate(outcomes):
            if o.ok:
                cal = o.calibration
                p = cal.params(gauge)
                s = cal.sigma(gauge)
                mg = bias_scale(cal)
                rel = relative_params(cal, gauge)
                for r, name in enumerate(names):
                    if name.startswith("b") or rel is None:
                        text = format_value_sigma(p[name], s.get(name), name.startswith("b"), mg) if name.startswith(
                            "b") else f"{p[name]:.6g}" + (f" ± {s[name]:.2g}" if name in s else "")
                    else:
                        text = format_value_sigma(rel[0][name], rel[1].get(name), False)
                    self._set_cell(r, c, text)
            else:
                for r in range(9):
                    self._set_cell(r, c, "—")
        if prior:
            self._show_data_share(prior, len(outcomes), len(names))
        self._draw_residuals(outcomes)
        self._draw_convergence(outcomes)
        self._show_gates(outcomes)

    def _show_data_share(self, prior: dict, column: int, rows: int) -> None:
        """Per parameter, whether the data or the prior determine it and the data's share (the rows
        of either gauge are in the same order as the prior's names: scales, cross-axis, biases)."""
        names = prior.get("names", [])
        share, by = prior.get("data_share", {}), prior.get("determined_by", {})
        for r in range(rows):
            name = PARAM_NAMES[r]
            if name in share:
                self._set_cell(r, column, f"{by.get(name, '?')} {100 * float(share[name]):.0f} %")
                why = [n for n in prior.get("notes", []) if name in n.split(" from the prior")[0].replace(",", " ").split()]
                if why:
                    self.params.item(r, column).setToolTip(why[0])
            else:
                self._set_cell(r, column, "—" if name not in names else "")

    def _set_cell(self, r: int, c: int, text: str) -> None:
        item = QtWidgets.QTableWidgetItem(text)
        item.setTextAlignment(QtCore.Qt.AlignRight | QtCore.Qt.AlignVCenter)
        item.setFont(QtGui.QFontDatabase.systemFont(QtGui.QFontDatabase.FixedFont))
        self.params.setItem(r, c, item)

    def _draw_residuals(self, outcomes: list[SolveOutcome]) -> None:
        self._ensure_plots()
        pg = pyqtgraph()
        rp = self.residual_plot.getPlotItem()
        rp.clear()
        good = [o for o in outcomes if o.ok and len(o.residuals)]
        if not good:
            return
        width = 0.8 / len(good)
        for j, o in enumerate(good):
            mg = 1000.0 / cal_one_g(o.calibration)
            # bar k belongs to pose pose_index[k] of the list (numbered from 1 as in the poses table)
            index = o.calibration.quality.get("pose_index") or o.pose_index or range(len(o.residuals))
            x = np.asarray(index, float)[: len(o.residuals)] + 1 + (j - (len(good) - 1) / 2) * width
            y = np.asarray(o.residuals) * mg
            colour = SOLVER_COLOURS.get(o.method, "#777")
            if len(x) > BARS_UP_TO:  # bars a pixel wide say nothing: points stay readable at 100+ rests
                rp.plot(x, y, pen=None, symbol="o", symbolSize=4, symbolBrush=colour, symbolPen=None, name=o.method)
            else:
                rp.addItem(pg.BarGraphItem(x=x, height=y, width=width, brush=colour, pen=pg.mkPen(None)))
        rp.setLabel("left", "|a| − g (mg)")

    def _draw_convergence(self, outcomes: list[SolveOutcome]) -> None:
        self._ensure_plots()
        pg = pyqtgraph()
        cp = self.convergence_plot.getPlotItem()
        cp.clear()
        for o in outcomes:
            h = np.asarray([v for v in o.history if v is not None and np.isfinite(v) and v > 0], float)
            if len(h):
                h = h / h[0]
                cp.plot(np.arange(len(h)), h, pen=pg.mkPen(SOLVER_COLOURS.get(o.method, "#777"), width=1.5),
                        symbol="o", symbolSize=5, symbolBrush=SOLVER_COLOURS.get(o.method, "#777"), name=o.method)

    def _show_gates(self, outcomes: list[SolveOutcome]) -> None:
        self.gates.clear()
        first = next((o for o in outcomes if o.ok), None)
        failed = [o for o in outcomes if not o.ok]
        offered = self.prior_box.isVisibleTo(self) and not self.prior_box.isChecked()
        for o in failed:
            text = f"✘ {o.method}: " + refusal_text(o.error, self.next_pose)
            if offered and "direction" in (o.error or ""):  # a mounted board: what is known can fill in
                text += " — or, if the board cannot be turned further, tick \"Use its stored calibration as prior\""
            item = QtWidgets.QListWidgetItem(text)
            item.setForeground(QtGui.QColor(theme.colour("bad")))
            self.gates.addItem(item)
        if first is None:
            self.verdict.setText("NO CALIBRATION")
            self.verdict.setStyleSheet(f"color: {theme.colour('bad')};")
            self.status.setText(vectors_in_words(failed[0].error) if failed else "")  # directions in words
            return
        q = first.calibration.quality
        for check in q.get("checks", []):
            ok = bool(check.get("pass"))
            name = check.get("name", "?")
            if ok:
                shown = format_gate(check)
                text = f"✔ {GATE_WORDS.get(name, name)}: {shown}"
            else:
                text = f"✘ {GATE_WORDS.get(name, name)}: {vectors_in_words(check.get('reason', ''))}"
                advice = check.get("advice")
                if advice and "rest" in advice and self.next_pose:
                    advice = f"add rests; next pose: {self.next_pose}"  # the one source of pose advice
                if advice:
                    text += f" — {advice}"
            item = QtWidgets.QListWidgetItem(text)
            item.setForeground(QtGui.QColor(theme.colour("good" if ok else "bad")))
            self.gates.addItem(item)
        passed = bool(q.get("pass"))
        self.verdict.setText(f"{first.method.upper()}: GATES PASSED" if passed else f"{first.method.upper()}: GATES FAILED")
        self.verdict.setStyleSheet(f"color: {theme.colour('good' if passed else 'bad')};")
        times = ", ".join(f"{o.method} {1000 * o.seconds:.0f} ms" for o in outcomes)
        rms = q.get("rms_residual")
        rms_txt = "" if rms is None else f"RMS residual {1000 * rms / cal_one_g(first.calibration):.2f} mg; "
        self.status.setText(f"{rms_txt}{times}")


def bias_scale(cal) -> float:
    """Factor from the bias's input units to mg (1 for counts of unknown LSB/g: shown in counts)."""
    if cal.input_units == "g":
        return 1000.0
    if cal.input_units == "m/s^2":
        g = float(cal.gravity) if cal.output_units == "m/s^2" else 9.80665
        return 1000.0 / g
    return 1000.0 / float(cal.lsb_per_g) if cal.lsb_per_g else 1.0


def bias_unit(cal) -> str:
    return "counts" if cal.input_units == "counts" and not cal.lsb_per_g else "mg"


def cal_one_g(cal) -> float:
    """One g in the calibration's output units (1 for g, local gravity for m/s^2)."""
    return float(cal.gravity) if cal.output_units == "m/s^2" else 1.0
