"""The AccelCal main window: one board, one session, one flow — Connect, Collect, Solve, Verify, Export.

Layout (fits 1280x800 and 1366x768 with the status bar): the device bar (port, board id) on top,
the steps under it, then a message line of fixed height (messages never move the layout; the
status bar's "Messages" button opens all of them); on the left the live plot over the coverage
sphere with guidance; on the right the Calibration, Poses, Verify and Export tabs, which never
switch by themselves. The window is a view over a :class:`SessionController` and its
:class:`app.model.session.Session`; it holds no engine state of its own.
"""

from __future__ import annotations

import os
import time

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from app.model.session import (
    CURRENT_FAILED,
    CURRENT_PASSED,
    NOT_CALIBRATED,
    OUT_OF_DATE,
    board_id_problem,
    new_board_id,
    pose_feedback,
    reconnect_decision,
    refusal_text,
)

from app.gui import theme
from app.gui.controller import SessionController
from app.model.coverage import CoverageGeometry
from app.gui.coverage_panel import CoveragePanel
from app.gui.device_panel import DevicePanel
from app.gui.export_panel import ExportPanel
from app.gui.live_plot import LivePlot
from app.gui.poses_table import PosesTable
from app.gui.settings import Settings
from app.gui.solve_panel import SolvePanel, cal_one_g
from app.gui.steps_bar import StepsBar
from app.gui.verify_panel import VERIFY_RESTS, VerifyPanel

TURN_STEP_DEG = 15.0
MIN_SIZE = (960, 600)  # usable down to this; opens at the screen's available size up to 1440x900


MESSAGE_HEIGHT = 40  # two lines: the message area never grows or shrinks
# (background, text and border) per level, for a light and a dark palette
MESSAGE_COLOURS = {
    False: {"error": ("#fde7e9", "#B00020"), "warning": ("#fff4e0", "#8a5300"), "info": ("#e8f1fb", "#0b4f8a")},
    True: {"error": ("#4a1d24", "#FF9AA4"), "warning": ("#45361a", "#F2C46B"), "info": ("#1d3347", "#9CCBFF")},
}


class MessageBar(QtWidgets.QFrame):
    """A dismissable message above the views, in a slot of fixed height: errors are sentences,
    never dialogs of tracebacks, never block the session and stay until dismissed (✕); every
    message is kept in :attr:`history` for the log the status bar opens."""

    def __init__(self, parent: QtWidgets.QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("messageBar")
        self.label = QtWidgets.QLabel("")
        self.label.setWordWrap(True)
        self.label.setTextFormat(QtCore.Qt.PlainText)
        self.label.setTextInteractionFlags(QtCore.Qt.TextSelectableByMouse)
        close = QtWidgets.QToolButton(text="✕")
        close.setAutoRaise(True)
        close.clicked.connect(self.hide)
        lay = QtWidgets.QHBoxLayout(self)
        lay.setContentsMargins(8, 3, 4, 3)
        lay.addWidget(self.label, 1)
        lay.addWidget(close)
        self.hide()
        self.history: list[tuple[str, str]] = []

    def show_message(self, level: str, text: str) -> None:
        self.history.append((level, text))
        self.level = level
        self.restyle()
        self.label.setText(text)
        self.label.setToolTip(text)
        self.show()
        self.logged.emit(level, text)

    def restyle(self) -> None:
        """Colours of the current level for the palette in use (again after a palette switch)."""
        level = getattr(self, "level", "info")
        colours = MESSAGE_COLOURS[theme.is_dark()]
        bg, fg = colours.get(level, colours["info"])
        self.setStyleSheet(f"#messageBar {{ background: {bg}; border: 1px solid {fg}; border-radius: 4px; }}"
                           f" #messageBar QLabel, #messageBar QToolButton {{ color: {fg}; }}")

    logged = QtCore.Signal(str, str)


class MessageSlot(QtWidgets.QWidget):
    """The fixed-height place the message bar lives in: shown or dismissed, nothing below moves."""

    def __init__(self, bar: MessageBar, parent: QtWidgets.QWidget | None = None):
        super().__init__(parent)
        self.setFixedHeight(MESSAGE_HEIGHT)
        lay = QtWidgets.QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(bar)


class ScrollWhenShort(QtWidgets.QScrollArea):
    """Holds ``widget`` at exactly its own height, as a layout would, until that is less than the
    widget's minimum: then it keeps the minimum and scrolls (a small screen never clips it).

    (A plain resizable scroll area sizes a widget with word-wrapped labels by its height for the
    width, its preferred height, and scrolls long before it must.)"""

    def __init__(self, widget: QtWidgets.QWidget, parent: QtWidgets.QWidget | None = None):
        super().__init__(parent)
        self.setWidget(widget)
        self.setWidgetResizable(False)
        self.setFrameShape(QtWidgets.QFrame.NoFrame)
        self.setHorizontalScrollBarPolicy(QtCore.Qt.ScrollBarAlwaysOff)
        widget.installEventFilter(self)  # its minimum changes with what it shows: fit again then

    def eventFilter(self, obj, ev) -> bool:  # noqa: N802 (Qt override)
        if ev.type() == QtCore.QEvent.Type.LayoutRequest:
            QtCore.QTimer.singleShot(0, self._fit)
        return False

    def minimumSizeHint(self) -> QtCore.QSize:  # noqa: N802 (the widget's width; any height scrolls)
        return QtCore.QSize(self.widget().minimumSizeHint().width() + self.verticalScrollBar().sizeHint().width(), 80)

    def resizeEvent(self, ev: QtGui.QResizeEvent) -> None:  # noqa: N802 (Qt override)
        super().resizeEvent(ev)
        self._fit()

    def _fit(self) -> None:
        vp = self.viewport().size()
        need = self.widget().minimumSizeHint().height()
        bar = self.verticalScrollBar().sizeHint().width() if need > vp.height() else 0
        self.widget().resize(max(vp.width() - bar, 1), max(vp.height(), need))


class MainWindow(QtWidgets.QMainWindow):
    """The application window over a controller (tests pass their own backend and settings)."""

    def __init__(self, controller: SessionController, settings: Settings | None = None,
                 allow_gl: bool = True, parent: QtWidgets.QWidget | None = None, gl_mode: str = "auto"):
        super().__init__(parent)
        self.controller = controller
        self.settings = settings or Settings()
        self.setWindowTitle("AccelCal — accelerometer field calibration")
        self.resize(1280, 800)
        self.setMinimumSize(MIN_SIZE[0], MIN_SIZE[1])
        self.ask_on_close = True  # closing with unexported work asks (tests and --screenshot turn it off)
        self.user_solve = False  # the solve running was asked for by the user (its refusal is a message)

        backend = controller.backend
        self.device_panel = DevicePanel(self._discover, recent=self.settings.recent_urls)
        self.steps = StepsBar()
        self.messages = MessageBar()
        self.plot = LivePlot()
        self.coverage = CoveragePanel(CoverageGeometry(), allow_gl=allow_gl, gl_mode=gl_mode)
        self.solve_panel = SolvePanel()
        self.poses_table = PosesTable()
        self.export_panel = ExportPanel(backend.export_formats(), self.settings)
        self.verify_panel = VerifyPanel()

        right = QtWidgets.QTabWidget()
        # at the window's minimum height the calibration's tables scroll instead of being clipped
        right.addTab(ScrollWhenShort(self.solve_panel), "Calibration")
        right.addTab(self.poses_table, "Poses")
        right.addTab(self.verify_panel, "Verify")
        right.addTab(self.export_panel, "Export")
        self.tabs = right
        left = QtWidgets.QSplitter(QtCore.Qt.Vertical)
        left.addWidget(self.plot)
        left.addWidget(self.coverage)
        left.setStretchFactor(0, 3)
        left.setStretchFactor(1, 5)
        self._left_split = left
        left.setChildrenCollapsible(False)
        split = QtWidgets.QSplitter(QtCore.Qt.Horizontal)
        split.addWidget(left)
        split.addWidget(right)
        split.setStretchFactor(0, 3)
        split.setStretchFactor(1, 2)
        split.setSizes([770, 510])
        split.setChildrenCollapsible(False)
        central = QtWidgets.QWidget()
        lay = QtWidgets.QVBoxLayout(central)
        lay.setContentsMargins(4, 2, 4, 0)
        lay.setSpacing(3)
        lay.addWidget(self.device_panel)
        lay.addWidget(self.steps)
        lay.addWidget(MessageSlot(self.messages))
        lay.addWidget(split, 1)
        self.setCentralWidget(central)
        self.status_label = self.device_panel.status
        self.statusBar().addWidget(self.status_label, 1)
        self.frame_label = QtWidgets.QLabel("")
        theme.mark_hint(self.frame_label)
        self.statusBar().addPermanentWidget(self.frame_label)
        self.log_button = QtWidgets.QToolButton(text="Messages (0)")
        self.log_button.setAutoRaise(True)
        self.log_button.setToolTip("Every message of this run")
        self.log_button.clicked.connect(self.show_log)
        self.statusBar().addPermanentWidget(self.log_button)
        self.messages.logged.connect(lambda *_: self.log_button.setText(f"Messages ({len(self.messages.history)})"))
        self._captured: tuple[int, float] | None = None  # (pose number, when) for "pose captured"
        self.controller.decide_session = self._decide_session
        self.controller.ask_board_id = self._ask_board_id
        self._banner: tuple | None = None  # (text, the result it describes) of a banner about a result
        self._lost_text: str | None = None  # the "lost ... waiting" banner shown now
        self._min_rest_s = backend.min_rest_s(backend.detector_config)

        self._build_actions()
        self._wire()
        theme.restyle_plots(self)
        self._restore_device_settings(self.settings.last_url() or self.device_panel.url())
        self.coverage.show_coverage(controller.coverage, np.zeros((0, 3)))
        self.coverage.show_guidance(None, None)
        self.coverage.guide.setText("Connect a board (Ctrl+K), or pick the simulated board to try the whole flow.")
        self._fps_t0 = time.monotonic()
        self._fps_frames = 0
        self.fps = 0.0

    def showEvent(self, ev: QtGui.QShowEvent) -> None:  # noqa: N802 (Qt override)
        super().showEvent(ev)
        if not getattr(self, "_split_set", False):  # once, at the real height: coverage gets the larger share
            self._split_set = True
            h = max(self._left_split.height(), 400)
            self._left_split.setSizes([int(0.38 * h), h - int(0.38 * h)])

    # -- actions, menus, shortcuts ---------------------------------------------------------------
    def _action(self, text: str, slot, shortcut=None, tip: str = "") -> QtGui.QAction:
        act = QtGui.QAction(text, self)
        if shortcut is not None:
            act.setShortcut(QtGui.QKeySequence(shortcut))
        if tip:
            act.setStatusTip(tip)
            act.setToolTip(tip)
        act.triggered.connect(slot)
        self.addAction(act)
        return act

    def _build_actions(self) -> None:
        mb = self.menuBar()
        file_menu = mb.addMenu("&File")
        self.act_open = self._action("&Open session…", self.open_session_dialog, QtGui.QKeySequence.Open,
                                     "Open a recorded session and replay it through the pipeline")
        self.act_recover = self._action("&Recover last session…", self.offer_recovery, None,
                                        "Open a session left by a crash")
        self.act_sessions = self._action("Session &files…", self.show_session_files, None,
                                         "The recorded sessions on disk: their size and date, open the folder, remove")
        self.act_export = self._action("&Export…", self.export_dialog, "Ctrl+E", "Export the calibration")
        self.act_history = self._action("Save to device &history", self.save_history, "Ctrl+H",
                                        "Add the calibration to this device's history")
        self.act_quit = self._action("&Quit", self.close, QtGui.QKeySequence.Quit)
        for a in (self.act_open, self.act_recover, self.act_sessions, None, self.act_export, self.act_history, None, self.act_quit):
            file_menu.addSeparator() if a is None else file_menu.addAction(a)
        dev_menu = mb.addMenu("&Device")
        self.act_connect = self._action("&Connect / disconnect", self.toggle_connection, "Ctrl+K")
        self.act_refresh = self._action("&Refresh device list", self.device_panel.refresh, "F5")
        self.act_pause = self._action("&Pause plot", lambda: self.plot.set_paused(not self.plot.paused), "Space")
        self.act_collect = self._action("Stop collecting", lambda: self.set_collecting(not self.controller.collecting),
                                        "Ctrl+M", "Stop or resume turning new rests into calibration rests")
        self.act_collect.setEnabled(False)
        for a in (self.act_connect, self.act_refresh, self.act_pause, self.act_collect):
            dev_menu.addAction(a)
        cal_menu = mb.addMenu("&Calibration")
        self.act_solve = self._action("&Solve", self.solve, "Ctrl+R", "Solve with the chosen solver")
        self.act_compare = self._action("&Compare gn / lm / gnls", self.compare, "Ctrl+Shift+R")
        for a in (self.act_solve, self.act_compare):
            cal_menu.addAction(a)
        board_menu = mb.addMenu("&Board")
        self.act_tour = self._action("Automatic &tour", lambda: self.set_tour(not self.coverage.tour_box.isChecked()), "T")
        board_menu.addAction(self.act_tour)
        self.turn_actions = []
        for key, (yaw, pitch), name in ((QtCore.Qt.Key_Left, (-1, 0), "left"), (QtCore.Qt.Key_Right, (1, 0), "right"),
                                        (QtCore.Qt.Key_Up, (0, -1), "forward"), (QtCore.Qt.Key_Down, (0, 1), "back")):
            act = self._action(f"Turn {name}", lambda _=False, y=yaw, p=pitch: self.turn(y * TURN_STEP_DEG, p * TURN_STEP_DEG),
                               key)
            act.setEnabled(False)
            board_menu.addAction(act)
            self.turn_actions.append(act)
        view_menu = mb.addMenu("&View")
        group = QtGui.QActionGroup(self)
        self.palette_actions = {}
        for mode, text in (("system", "&System colours"), ("light", "&Light"), ("dark", "&Dark")):
            act = self._action(text, lambda _=False, m=mode: self.set_palette(m), None,
                               f"{text.replace('&', '')} palette")
            act.setCheckable(True)
            group.addAction(act)
            view_menu.addAction(act)
            self.palette_actions[mode] = act
        self.palette_actions[self.settings.dark()].setChecked(True)
        help_menu = mb.addMenu("&Help")
        help_menu.addAction(self._action("&Keyboard shortcuts", self.show_shortcuts, "F1"))
        self.act_about = self._action("&About AccelCal", self.show_about, None, "Version and environment")
        help_menu.addAction(self.act_about)

    def _wire(self) -> None:
        c = self.controller
        c.frame.connect(self.on_frame)
        c.connectionChanged.connect(self.on_connection)
        c.unitsChanged.connect(self.on_units)
        c.statusChanged.connect(self.status_label.setText)
        c.message.connect(self.messages.show_message)
        c.posesChanged.connect(self.on_poses)
        c.guidanceChanged.connect(self.on_guidance)
        c.solveStarted.connect(self.on_solve_started)
        c.solved.connect(self.on_solved)
        c.solveDropped.connect(self.on_solve_dropped)
        c.replayFinished.connect(self.on_replay_finished)
        c.sessionChanged.connect(self.on_session)
        c.resultChanged.connect(self.on_result)
        c.verificationChanged.connect(self.on_verification)
        c.poseCaptured.connect(lambda n: setattr(self, "_captured", (n, time.monotonic())))
        c.deviceLost.connect(self.on_device_lost)
        c.deviceBack.connect(self.on_device_back)
        c.collectingChanged.connect(lambda _on: self._show_collecting())
        self.device_panel.collectToggled.connect(self.set_collecting)
        self.verify_panel.startRequested.connect(self.start_verification)
        self.verify_panel.stopRequested.connect(self.stop_verification)
        dp = self.device_panel
        dp.connectRequested.connect(self.connect_device)
        dp.disconnectRequested.connect(c.disconnect_device)
        dp.deviceChosen.connect(self._restore_device_settings)
        self.poses_table.enabledChanged.connect(c.set_pose_enabled)
        self.solve_panel.solveRequested.connect(self._solve_methods)
        self.solve_panel.gaugeChanged.connect(lambda _g: self.on_result())
        self.coverage.tourToggled.connect(self.set_tour)
        self.coverage.directionPicked.connect(self.point_board)
        self.coverage.turnRequested.connect(self.turn)
        self.export_panel.exported.connect(self._exported)
        self.export_panel.historyRequested.connect(self.save_history)
        self.export_panel.boardRequested.connect(self.send_to_board)

    def _discover(self):
        try:
            return self.controller.backend.discover()
        except Exception as e:
            self.messages.show_message("warning", f"could not list serial/HID devices: {e}")
            return []

    # -- connection ------------------------------------------------------------------------------
    def _restore_device_settings(self, url: str) -> None:
        if not url:
            return
        opts = self.settings.device_options(url)
        if opts:
            self.device_panel.set_options(opts)
        self.device_panel.set_url(url)
        # the board id is not restored: a port is where, not who (another board may be on it now)

    @QtCore.Slot()
    def toggle_connection(self) -> None:
        if self.controller.connected:
            self.controller.disconnect_device()
        else:
            self.connect_device(self.device_panel.url(), self.device_panel.options())

    @QtCore.Slot(str, dict)
    def connect_device(self, url: str, options: dict | None = None, board_id: str | None = None) -> bool:
        """Connect ``url``. The board is the id it reports itself (USB serial number, calibration
        protocol HELLO); a board that reports none is ``board_id``, else the id typed in the box for
        it, else the id asked for (an empty prompt: never the id of the board shown before)."""
        options = dict(options or self.device_panel.options())
        if self.device_panel.url() != url:
            self.device_panel.set_url(url)
        typed = board_id or self.device_panel.board_id()
        if typed and board_id_problem(typed):
            self.messages.show_message("error", board_id_problem(typed))
            return False
        ok = self.controller.connect_device(url, options, board_id=typed or None)
        if ok:
            self.settings.set_device_options(url, options)
            if self.device_panel.device_box.findData(url) < 0:
                self.settings.add_recent_url(url)
            s = self.controller.session
            self.device_panel.show_board_id(s.board_id)
            if typed and s.board_reported and typed != s.board_id:
                self.messages.show_message("info", f"The board reports its own id, {s.board_id}: it names this "
                                                   f"session and its files (the typed {typed} is not used).")
        return ok

    def _ask_board_id(self, port: str) -> str | None:
        """An id for a board that reports none, typed by the technician (None: cancel)."""
        hint = ""
        while True:
            text, ok = QtWidgets.QInputDialog.getText(
                self, "Which board is this?",
                f"{hint}The board on {port} reports no id of its own.\nType its serial number or asset tag "
                "(it names the session, the exported files and the C symbols);\nleave it empty for a dated id.",
                QtWidgets.QLineEdit.Normal, "")
            if not ok:
                return None
            text = text.strip()
            if not text:
                return new_board_id()
            why = board_id_problem(text)
            if why is None:
                return text
            hint = why[0].upper() + why[1:] + ".\n\n"

    def _decide_session(self, session, port: str, board_id: str, reported: bool) -> tuple[str, str]:
        """New session or the same board's: asks "same board?" when only a typed id says so."""
        choice = reconnect_decision(session, port, board_id, reported)
        if choice != "ask":
            return choice, board_id
        box = QtWidgets.QMessageBox(self)
        box.setIcon(QtWidgets.QMessageBox.Question)
        box.setWindowTitle("Same board?")
        box.setText(f"Is this the same board, {session.board_id}, with its {len(session.poses)} rests?")
        box.setInformativeText("Yes continues its session. No starts a new session under a new board id "
                               "(nothing of the old one stays on screen; its session file is kept).")
        box.setStandardButtons(QtWidgets.QMessageBox.Yes | QtWidgets.QMessageBox.No | QtWidgets.QMessageBox.Cancel)
        answer = box.exec()
        if answer == QtWidgets.QMessageBox.Yes:
            return "resume", board_id
        if answer == QtWidgets.QMessageBox.No:
            return "new", None  # another board: it is asked for its own id, never given this one's
        return "cancel", board_id

    @QtCore.Slot(str)
    def on_units(self, units: str) -> None:
        """The stream's first batch showed its units: rescale the plot's axis to them."""
        conn = self.controller.connection
        if conn is not None:
            from app.model.backend import one_g

            self.plot.set_units(conn.units, one_g(conn.units, conn.lsb_per_g))

    @QtCore.Slot(str)
    def on_device_lost(self, text: str) -> None:
        """The port went away: said in words, until it is back."""
        self._lost_text = text
        self.messages.show_message("warning", text)

    @QtCore.Slot(str)
    def on_device_back(self, text: str) -> None:
        """The port is back and who is behind it is settled: the "lost" banner goes, this says what happened."""
        if self._lost_text is not None and self.messages.isVisible() and self.messages.label.text() == self._lost_text:
            self.messages.hide()
        self._lost_text = None
        self.messages.show_message("info", text)
        s = self.controller.session
        if s is not None:
            self.device_panel.show_board_id(s.board_id)

    @QtCore.Slot(bool)
    def set_collecting(self, on: bool) -> None:
        """"Collect more" / "Stop collecting"."""
        self.controller.set_collecting(on)
        self._show_collecting()
        self._show_step()

    def _show_collecting(self) -> None:
        c = self.controller
        self.device_panel.set_collecting(c.connected and not c.connection.is_replay, c.collecting)
        self.act_collect.setEnabled(c.connected)
        self.act_collect.setText("Stop collecting" if c.collecting else "Collect more")

    @QtCore.Slot(bool)
    def on_connection(self, connected: bool) -> None:
        self.device_panel.set_connected(connected)
        self._show_collecting()
        if not connected and self._lost_text is not None:
            if self.messages.isVisible() and self.messages.label.text() == self._lost_text:
                self.messages.hide()  # the connection is closed: no longer waiting for it
            self._lost_text = None
        conn = self.controller.connection
        if connected and conn is not None:
            self.plot.rate_hz = conn.rate_hz
            from app.model.backend import one_g

            self.plot.set_units(conn.units, one_g(conn.units, conn.lsb_per_g))
            board = self.controller.sim_board()
            self.coverage.set_sim(board is not None, None if board is None else board.tour)
            for a in self.turn_actions:
                a.setEnabled(board is not None)
            self.plot.set_paused(False)
            self.on_poses()
            self.coverage.guide.setText("Hold the board still; rests are detected as you go.")
        else:
            self.coverage.set_sim(False)
            for a in self.turn_actions:
                a.setEnabled(False)
            self.coverage.show_cursor(None)
            self.coverage.show_still(None, connected=False)
            if self.controller.verifying:
                self.stop_verification()
        self.on_result()

    # -- per frame ---------------------------------------------------------------------------------
    @QtCore.Slot()
    def on_frame(self) -> None:
        c = self.controller
        conn = c.connection
        still = None if conn is None else conn.acquisition.still_since
        rests = [(p.t_start, p.t_end) for p in c.poses]
        if conn is not None:  # samples per second of the device's own time axis (what x spans)
            self.plot.rate_hz = conn.acquisition.rate_hz or conn.rate_hz
        self.plot.refresh(c.ring, rests, still)
        self.coverage.show_cursor(c.cursor_direction())
        if conn is not None:
            last_t = conn.acquisition.stats.last_t
            held = None if still is None or not np.isfinite(last_t) else max(0.0, last_t - still)
            captured = self._captured[0] if self._captured and time.monotonic() - self._captured[1] < 1.5 else None
            target = None if c.suggestion is None or c.verifying else c.suggestion.direction
            if c.verifying:
                text = "verifying: turn to a new orientation and hold it still" if held is None else \
                    f"verifying: holding still {held:.1f} s (rest needs {self._min_rest_s:.1f} s)"
            else:
                text = pose_feedback(c.cursor_direction(), target, held, self._min_rest_s, captured,
                                     enough=c.enough.reached)
            self.coverage.still.setText(text or ("moving" if held is None else f"holding still: {held:.1f} s"))
            if self.tabs.currentWidget() is self.verify_panel or c.verifying:
                self.verify_panel.show_live(c.corrected_magnitude_mg())
        self._fps_frames += 1
        now = time.monotonic()
        if now - self._fps_t0 >= 1.0:
            self.fps = self._fps_frames / (now - self._fps_t0)
            self._fps_t0, self._fps_frames = now, 0
            self.frame_label.setText(f"{self.fps:.0f} fps")

    @QtCore.Slot()
    def on_poses(self) -> None:
        c = self.controller
        self.poses_table.set_poses(c.poses, c.residuals_by_pose(), *self._residual_units(),
                                   directions=c.directions(enabled_only=False))
        self.coverage.show_coverage(c.coverage, c.directions())

    def _residual_units(self) -> tuple[float, str]:
        cal = self.controller.best_calibration()
        return (1000.0 / cal_one_g(cal), "mg") if cal is not None else (1000.0, "mg")

    @QtCore.Slot()
    def on_guidance(self) -> None:
        c = self.controller
        self.coverage.show_guidance(c.suggestion, c.predicted, c.enough)
        if c.verifying:
            self.coverage.guide.setText("Verifying: turn the board to a new orientation and hold it still; "
                                        "each rest is checked against the calibration (Verify tab).")
        self._show_step()

    def _show_step(self) -> None:
        """The steps bar: where the technician is in the flow, and what that step asks for."""
        c = self.controller
        s = c.session
        if s is None:
            self.steps.set_step(0, "Connect a board (Ctrl+K), or pick the simulated board to try the whole flow.")
            return
        enough = c.enough  # never "enough" beside a result that could not calibrate or failed
        step = s.step(c.connected, enough.reached, c.verifying)
        st = s.state
        paused = c.connected and not s.collecting and not c.verifying
        if step <= 1:
            todo = enough.text if s.poses else "Hold the board still in one orientation after another."
        elif step == 2:
            todo = {OUT_OF_DATE: "Out of date: the rests changed since the solve — solving again…"
                    if c.solving or c.auto_resolve else "Out of date: Solve (Ctrl+R)",
                    NOT_CALIBRATED: "Not calibrated yet: " + enough.text,
                    CURRENT_FAILED: "The calibration failed its gates: collect more rests in new orientations, "
                                    "or Export anyway (marked FAILED)."}.get(
                        st, "Enough, you can stop: Solve (Ctrl+R)" if enough.reached else enough.text)
        elif step == 3:
            n = 0 if s.verification is None else len(s.verification.checks)
            todo = (f"Verifying: {n} of {VERIFY_RESTS} new rests checked (Verify tab)." if c.verifying else
                    f"Solved, gates passed. Verify: check {VERIFY_RESTS} new rests (Verify tab), or Export.")
        elif s.exported_current:
            todo = f"Exported: board {s.board_id} is done. Connect the next board" + \
                (", or Collect more to add rests." if paused else ".")
        else:
            verdict = {None: "not verified, ", True: "verified, ", False: "verification FAILED, "}[s.verified]
            todo = f"Board {s.board_id}: {verdict}Export (Ctrl+E)."
        if paused and not s.exported_current and step in (1, 2):
            todo = "Collection stopped: Collect more (Ctrl+M) to add rests. " + todo
        self.steps.set_step(step, todo, enough=enough.reached and step <= 2,
                            done=s.done_steps(c.connected, enough.reached, c.verifying))

    # -- solving -------------------------------------------------------------------------------------
    @QtCore.Slot()
    def solve(self) -> None:
        """Solve now (the user's Ctrl+R or Solve button: a refusal is then a message)."""
        self._solve_methods(self.solve_panel.methods())

    @QtCore.Slot()
    def compare(self) -> None:
        self.solve_panel.set_method("compare")
        self._solve_methods(self.solve_panel.methods())

    @QtCore.Slot(list)
    def _solve_methods(self, methods: list, user: bool = True) -> None:
        self.user_solve = user
        self.controller.solve(list(methods), self.solve_panel.gauge())

    @QtCore.Slot(list)
    def on_solve_started(self, methods: list) -> None:
        # the tab stays where the user put it: a solve (the demo's too) never switches it
        self.solve_panel.set_busy(True, f"solving with {', '.join(methods)} on {len(self.controller.poses)} poses…")

    @QtCore.Slot()
    def on_solve_dropped(self) -> None:
        if not self.controller.solving:
            self.solve_panel.set_busy(False, "the previous session's solve was dropped")

    @QtCore.Slot(list)
    def on_solved(self, outcomes: list) -> None:
        self.solve_panel.set_busy(False)
        self.on_poses()
        failed = [o for o in outcomes if not o.ok]
        user, self.user_solve = self.user_solve, False
        if not failed and self.messages.isVisible() and self.messages.label.text().startswith("Could not calibrate"):
            self.messages.hide()  # that refusal is no longer true
        if user and failed and len(failed) == len(outcomes):
            self.messages.show_message("warning", refusal_text(failed[0].error, self._next_pose_text()))

    def _next_pose_text(self) -> str | None:
        s = self.controller.suggestion
        return None if s is None else s.description

    @QtCore.Slot()
    def on_session(self) -> None:
        """Another session is shown: every view starts over (nothing of the previous board stays)."""
        self.solve_panel.clear()
        self.verify_panel.show_verification(None)
        self.verify_panel.set_running(False)
        self.on_poses()
        self.on_result()

    @QtCore.Slot()
    def on_result(self) -> None:
        """The result's state: current (passed / failed), out of date, or none; export guarded by it."""
        c = self.controller
        s = c.session
        st = c.state
        self.solve_panel.next_pose = self._next_pose_text()
        if s is None or s.result is None:
            self.solve_panel.clear()
        elif st == OUT_OF_DATE:
            self.solve_panel.set_out_of_date(len(s.poses), c.auto_resolve)
        else:
            self.solve_panel.show_outcomes(s.result.outcomes)
        self._drop_stale_banner()
        self.export_panel.session_file = None if s is None else (lambda s=s: self._source_file(s))
        self.export_panel.verification = None if s is None else s.verification_record
        self.export_panel.set_calibration(self._export_calibration(), None if s is None else s.export_permission)
        self.verify_panel.set_available(st == CURRENT_PASSED and c.connected,
                                        "connect the board to verify" if st == CURRENT_PASSED else
                                        "solve first: verification checks a passed, current calibration")
        self._show_step()

    def _source_file(self, s) -> str | dict | None:
        """Where every rest of ``s`` came from, for the JSON's ``source``: the one finished session
        file (a replay, a recovery), else the files this session recorded, hashed as they stand
        at the export (the one still being written up to its last complete line)."""
        if s.recording is not None and getattr(s.recording, "source", None):
            return str(s.recording.source)
        if len(s.files) == 1 and not self.controller.connected:
            return s.files[0]
        if s.files:
            from app.model.export_files import session_source

            return session_source(list(s.files))
        return None

    def _export_calibration(self):
        cal = self.controller.best_calibration()
        if cal is None:
            return None
        gauge = self.solve_panel.gauge()
        return cal if cal.model == gauge else cal.in_model(gauge)

    # -- verification ----------------------------------------------------------------------------
    @QtCore.Slot()
    def start_verification(self) -> None:
        if self.controller.start_verification():
            self.verify_panel.set_running(True)
            self.coverage.guide.setText("Verifying: turn the board to a new orientation and hold it still.")
        else:
            self.verify_panel.set_available(False, "connect the board and solve first")

    @QtCore.Slot()
    def stop_verification(self) -> None:
        self.controller.stop_verification()
        self.verify_panel.set_running(False)
        self.on_guidance()

    @QtCore.Slot()
    def on_verification(self) -> None:
        s = self.controller.session
        v = None if s is None else s.verification
        self.verify_panel.show_verification(v)
        self._drop_stale_banner()
        if v is not None and self.controller.verifying and (len(v.checks) >= VERIFY_RESTS or not v.passed):
            self.stop_verification()
        self._show_step()

    # -- export, history ---------------------------------------------------------------------------
    @QtCore.Slot()
    def export_dialog(self) -> None:
        self.tabs.setCurrentWidget(self.export_panel)
        self.export_panel.export_dialog()

    def _result_identity(self):
        """What a banner about "the result" refers to: this session's current result (None: none)."""
        s = self.controller.session
        if s is None or s.state not in (CURRENT_PASSED, CURRENT_FAILED):
            return None
        return (s.generation, id(s.result), s.key)

    def _result_banner(self, level: str, text: str) -> None:
        """A message about the current result: it goes when that result is gone or replaced."""
        self.messages.show_message(level, text)
        self._banner = (text, self._result_identity())

    def _drop_stale_banner(self) -> None:
        if self._banner is None:
            return
        text, ident = self._banner
        if ident == self._result_identity():
            return
        self._banner = None
        if self.messages.isVisible() and self.messages.label.text() == text:
            self.messages.hide()

    def _exported(self, text: str) -> None:
        self.controller.mark_exported()
        self._result_banner("info", text)
        self._show_step()

    @QtCore.Slot()
    def save_history(self) -> None:
        cal = self._export_calibration()
        if cal is None:
            self.messages.show_message("warning", "Solve first: there is no current calibration to save.")
            return
        try:
            where = self.controller.backend.save_history(cal)
        except Exception as e:
            self.messages.show_message("error", f"Could not save to the device history: {e}")
            return
        self._result_banner("info", f"Saved to the device history: {where}")

    @QtCore.Slot()
    def send_to_board(self) -> None:
        """Write the current calibration to the connected board, off the GUI thread."""
        cal = self._export_calibration()
        conn = self.controller.connection
        if cal is None or conn is None or conn.is_replay:
            self.messages.show_message("warning", "Connect the board and solve first: "
                                       "only a current calibration goes onto the board it came from.")
            return
        from app.gui.solve_worker import CallJob

        job = self._board_job = CallJob(0, self.controller.backend.send_to_board, conn.stream, cal)
        job.signals.finished.connect(self._board_written)
        self.export_panel.board_button.setEnabled(False)
        self.messages.show_message("info", "Sending the calibration to the board…")
        QtCore.QThreadPool.globalInstance().start(job)

    @QtCore.Slot(int, object)
    def _board_written(self, _job_id: int, result: tuple) -> None:
        self._board_job = None
        text, error = result
        self.export_panel.board_button.setEnabled(self.export_panel.permission(False)[0])
        if error is not None:
            self.messages.show_message("error", f"Not written to the board: {error}")
            return
        s = self.controller.session
        said = text.split()[1] if text.startswith("board ") else None
        if s is not None and said and said != s.board_id:
            text += (f". Note: the board answers to {said}, but this session names it {s.board_id} "
                     f"(exported files use {s.board_id}); check that the right board is connected.")
        self._result_banner("info", text)

    # -- sessions ----------------------------------------------------------------------------------
    @QtCore.Slot()
    def open_session_dialog(self) -> None:
        folder = self.settings.folder("sessions", str(self.controller.backend.sessions_dir))
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open a recorded session", folder,
                                                        "Sessions (*.csv *.txt *.tsv);;All files (*)")
        if path:
            self.settings.set_folder("sessions", os.path.dirname(path))
            speed = self._ask_speed()
            if speed is not None:  # Cancel cancels: nothing is replayed
                self.replay_session(path, speed)

    def _ask_speed(self) -> float | None:
        """The replay speed chosen, or None when the dialog was cancelled."""
        items = ["×1 (real time)", "×10", "as fast as possible"]
        item, ok = QtWidgets.QInputDialog.getItem(self, "Replay speed", "Replay the session at", items, 1, False)
        if not ok:
            return None
        return {0: 1.0, 1: 10.0, 2: 0.0}[items.index(item)]

    def replay_session(self, path: str, speed: float = 10.0) -> bool:
        """Replay ``path`` through the same pipeline (``speed`` 0: as fast as possible)."""
        self.device_panel.set_url(self.controller.backend.replay_url(path, speed))
        return self.controller.replay_session(path, speed)

    @QtCore.Slot()
    def on_replay_finished(self) -> None:
        self.messages.show_message("info", f"Replay finished: {len(self.controller.poses)} rests found. "
                                           "Solve (Ctrl+R) to calibrate from them.")

    @QtCore.Slot()
    def offer_recovery(self) -> bool:
        """Offer to open a session that a crash left open; True when one was opened."""
        from app.model import session_store

        crashed = session_store.crashed_sessions(self.controller.backend.sessions_dir)
        if not crashed:
            if self.sender() is self.act_recover:
                self.messages.show_message("info", "No interrupted session to recover.")
            return False
        path = crashed[0]
        box = QtWidgets.QMessageBox(self)
        box.setIcon(QtWidgets.QMessageBox.Question)
        box.setWindowTitle("Recover the last session?")
        box.setText(f"AccelCal was closed while recording\n{path}\n\nOpen it and find its rests again?")
        box.setStandardButtons(QtWidgets.QMessageBox.Open | QtWidgets.QMessageBox.Discard | QtWidgets.QMessageBox.Cancel)
        answer = box.exec()
        if answer == QtWidgets.QMessageBox.Cancel:
            return False
        session_store.dismiss(path)
        if answer == QtWidgets.QMessageBox.Open:
            self.controller.recover_session(str(path))
            s = self.controller.session
            url = self.controller.backend.url_of_file(str(path))
            if url:
                self._restore_device_settings(url)
            self.device_panel.set_board_id(s.board_id)
            return True
        return False

    # -- the simulated board -------------------------------------------------------------------------
    @QtCore.Slot(bool)
    def set_tour(self, on: bool) -> None:
        if self.controller.set_tour(on):
            self.coverage.set_sim(True, on)

    @QtCore.Slot(float, float)
    def turn(self, yaw_deg: float, pitch_deg: float) -> None:
        if self.controller.turn_board(yaw_deg, pitch_deg):
            self.coverage.set_sim(True, False)

    @QtCore.Slot(object)
    def point_board(self, direction) -> None:
        if self.controller.point_board(direction):
            self.coverage.set_sim(True, False)

    # -- view ----------------------------------------------------------------------------------------
    def set_palette(self, mode: str, remember: bool = True) -> None:
        """Light, dark, or the system's colours; every label, hint and plot follows at once."""
        if remember:
            self.settings.set_dark(mode)
        self.palette_actions[mode].setChecked(True)
        theme.apply(mode)
        theme.restyle_plots(self)
        self.messages.restyle()
        self.on_result()
        self.on_guidance()

    # -- misc ----------------------------------------------------------------------------------------
    @QtCore.Slot()
    def show_shortcuts(self) -> None:
        lines = [
            "Ctrl+K  connect / disconnect", "Ctrl+R  solve", "Ctrl+Shift+R  compare the three solvers",
            "Ctrl+E  export", "Ctrl+H  save to device history", "Ctrl+O  open a recorded session",
            "Space  pause / resume the plot", "T  automatic tour (simulated board)",
            "Arrow keys  turn the simulated board", "Del  remove the selected poses", "F5  refresh devices",
        ]
        QtWidgets.QMessageBox.information(self, "Keyboard shortcuts", "\n".join(lines))

    def about_text(self) -> str:
        """What Help > About says: the version, and what this copy runs on (for a bug report)."""
        import platform

        import numpy
        import pyqtgraph
        import PySide6

        from app.version import version

        return "\n".join([
            f"AccelCal {version()}",
            "Field calibration of MEMS accelerometers (GNLS, Hassan & Bao 2020).",
            "",
            f"Python {platform.python_version()}, PySide6 {PySide6.__version__} (Qt {QtCore.qVersion()}), "
            f"pyqtgraph {pyqtgraph.__version__}, numpy {numpy.__version__}",
            f"coverage view: {self.coverage.view_description}",
            f"sessions: {self.controller.backend.sessions_dir}",
        ])

    @QtCore.Slot()
    def show_about(self) -> None:
        box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Information, "About AccelCal", self.about_text(),
                                    QtWidgets.QMessageBox.Close, self)
        box.setTextInteractionFlags(QtCore.Qt.TextSelectableByMouse)
        box.open()  # never blocks the session
        self._about_box = box

    @QtCore.Slot()
    def show_session_files(self) -> None:
        from app.gui.sessions_dialog import SessionFilesDialog

        dialog = self._sessions_dialog = SessionFilesDialog(self.controller.backend.sessions_dir, self)
        dialog.open()

    @QtCore.Slot()
    def show_log(self) -> None:
        """Every message of this run, newest last (the message line shows only the latest)."""
        box = QtWidgets.QDialog(self)
        box.setWindowTitle("Messages")
        text = QtWidgets.QPlainTextEdit("\n".join(f"[{lvl}] {t}" for lvl, t in self.messages.history) or "no messages")
        text.setReadOnly(True)
        lay = QtWidgets.QVBoxLayout(box)
        lay.addWidget(text)
        buttons = QtWidgets.QDialogButtonBox(QtWidgets.QDialogButtonBox.Close)
        buttons.rejected.connect(box.reject)
        lay.addWidget(buttons)
        box.resize(700, 360)
        box.open()
        self._log_dialog = box

    def unexported_work(self) -> str | None:
        s = self.controller.session
        return None if s is None else s.unexported_work

    def closeEvent(self, ev: QtGui.QCloseEvent) -> None:  # noqa: N802 (Qt override)
        from app.gui.close_guard import confirm_close

        if self.ask_on_close and not confirm_close(self, self.unexported_work()):
            ev.ignore()
            return
        self.controller.shutdown()
        self.settings.sync()
        super().closeEvent(ev)


def default_window(backend=None, settings: Settings | None = None, allow_gl: bool = True,
                   gl_mode: str = "auto") -> MainWindow:
    """The window over the real engine and devices (what ``accelcal gui`` shows)."""
    from app.model.backend import Backend

    controller = SessionController(backend or Backend())
    return MainWindow(controller, settings, allow_gl=allow_gl, gl_mode=gl_mode)


__all__ = ["MainWindow", "MessageBar", "default_window"]
