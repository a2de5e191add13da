"""The AccelCal main window: one board, one session, one flow — Connect, Collect, Solve, Verify, Export.

Layout (fits 1280x800 and 1366x768 with the status bar): the device bar (port, board id) on top,
the steps under it, then a message line of fixed height (messages never move the layout; the
status bar's "Messages" button opens all of them); on the left the live plot over the coverage
sphere with guidance; on the right the Calibration, Poses, Verify and Export tabs, which never
switch by themselves. The window is a view over a :class:`SessionController` and its
:class:`app.model.session.Session`; it holds no engine state of its own.
"""

from __future__ import annotations

import time

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from app.gui import theme
from app.gui.board_connection import BoardConnection
from app.gui.controller import SessionController
from app.gui.coverage_panel import CoveragePanel
from app.gui.device_panel import DevicePanel
from app.gui.export_panel import ExportPanel
from app.gui.live_feedback import LiveFeedback
from app.gui.live_plot import LivePlot
from app.gui.menus import MenusAndActions
from app.gui.messages import MessageBar, MessageHandling, MessageSlot
from app.gui.poses_table import PosesTable
from app.gui.result_flow import ResultFlow
from app.gui.scroll_when_short import ScrollWhenShort
from app.gui.session_dialogs import SessionDialogs
from app.gui.settings import Settings
from app.gui.solve_panel import SolvePanel
from app.gui.steps_bar import StepsBar
from app.gui.thermal_plot import ThermalPlot
from app.gui.verify_panel import VerifyPanel
from app.model.coverage import CoverageGeometry

MIN_SIZE = (960, 600)  # usable down to this; opens at the screen's available size up to 1440x900


class MainWindow(MenusAndActions, BoardConnection, LiveFeedback, ResultFlow, SessionDialogs, MessageHandling,
                 QtWidgets.QMainWindow):
    """The application window over a controller (tests pass their own backend and settings).

    This class builds the views, the tabs and the status bar and wires them to the controller;
    what each part does lives in its mixin: :mod:`app.gui.menus`, :mod:`app.gui.board_connection`,
    :mod:`app.gui.live_feedback`, :mod:`app.gui.result_flow`, :mod:`app.gui.session_dialogs`,
    :mod:`app.gui.messages`."""

    plotsBuilt = QtCore.Signal()  # the coverage views and the result's plots exist (build_plots)

    def __init__(self, controller: SessionController, settings: Settings | None = None,
                 allow_gl: bool = True, parent: QtWidgets.QWidget | None = None, gl_mode: str = "auto",
                 plots_later: bool = False):
        """``plots_later``: the pyqtgraph views (coverage, the result's plots) are built by
        ``load_plots`` once pyqtgraph has loaded in the background, not here (``accelcal gui``:
        the live signal is on screen first)."""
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
        self.coverage = CoveragePanel(CoverageGeometry(), allow_gl=allow_gl, gl_mode=gl_mode, views_later=True)
        self.solve_panel = SolvePanel(plots_later=True)
        self.poses_table = PosesTable()
        self.export_panel = ExportPanel(backend.export_formats(), self.settings)
        self.verify_panel = VerifyPanel()
        self.thermal_plot = ThermalPlot()

        right = QtWidgets.QTabWidget()
        # at the window's minimum height the calibration's tables scroll instead of being clipped
        right.addTab(ScrollWhenShort(self.solve_panel), "Calibration")
        right.addTab(self.poses_table, "Poses")
        right.addTab(self.verify_panel, "Verify")
        right.addTab(self.export_panel, "Export")
        # the result's drift against temperature: a tab only while the result has thermal terms
        right.addTab(self.thermal_plot, "Thermal")
        right.setTabVisible(right.indexOf(self.thermal_plot), False)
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

        self._build_actions()
        self._wire()
        theme.restyle_plots(self)
        self._restore_device_settings(self.settings.last_url() or self.device_panel.url())
        self.coverage.show_coverage(controller.coverage, np.zeros((0, 3)))
        self.coverage.show_guidance(None, None)
        self.coverage.set_guide_text("Connect a board (Ctrl+K), or pick the simulated board to try the whole flow.")
        self._fps_t0 = time.monotonic()
        self._fps_frames = 0
        self.fps = 0.0
        self.plots_built = False
        self._plot_loader = None
        if not plots_later:
            self.build_plots()

    # -- the plots that need pyqtgraph -----------------------------------------------------------
    def build_plots(self) -> None:
        """The coverage views and the result's plots, at once (pyqtgraph is imported if needed)."""
        for step in self._plot_steps():
            step()

    def load_plots(self, first: tuple[str, ...] = ()) -> None:
        """Load pyqtgraph without stalling the window (:class:`app.gui.plot_library.PlotLibraryLoader`,
        which imports ``first`` before it), then build the plots one per turn of the event loop;
        ``plotsBuilt`` says when they exist."""
        if self.plots_built or self._plot_loader is not None:
            return
        from app.gui.plot_library import PlotLibraryLoader

        # pyqtgraph.opengl too when the sphere will be shown at once (asked once the Qt classes exist)
        self._plot_loader = PlotLibraryLoader(lambda: ("pyqtgraph.opengl",) if self.coverage.wants_3d() else (),
                                              self, first=first)
        self._plot_loader.loaded.connect(self._build_plots_stepwise)
        self._plot_loader.failed.connect(lambda _why: self._build_plots_stepwise())  # each view says why there
        self._plot_loader.start()

    def _plot_steps(self) -> list:
        def done() -> None:
            if not self.plots_built:
                theme.restyle_plots(self)
                self.plots_built = True
                self.plotsBuilt.emit()

        return [*self.coverage.view_steps(), *self.solve_panel.plot_steps(), done]

    @QtCore.Slot()
    def _build_plots_stepwise(self) -> None:
        steps = self._plot_steps()

        def next_step() -> None:
            steps.pop(0)()
            if steps:
                QtCore.QTimer.singleShot(0, self, next_step)

        next_step()

    def showEvent(self, ev: QtGui.QShowEvent) -> None:  # noqa: N802 (Qt override)
        super().showEvent(ev)
        if not getattr(self, "_split_set", False):  # once, at the real height: coverage gets the larger share
            self._split_set = True
            h = max(self._left_split.height(), 400)
            self._left_split.setSizes([int(0.38 * h), h - int(0.38 * h)])

    # -- wiring: the controller's signals and the views' requests to the window's slots ----------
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
        self.export_panel.before_export = self._before_export
        self.export_panel.historyRequested.connect(self.save_history)
        self.export_panel.boardRequested.connect(self.send_to_board)
        from app.gui.prior_offer import connect_prior_offer

        connect_prior_offer(self)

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
                   gl_mode: str = "auto", plots_later: bool = False) -> MainWindow:
    """The window over the real engine and devices (what ``accelcal gui`` shows)."""
    from app.model.backend import Backend

    controller = SessionController(backend or Backend())
    return MainWindow(controller, settings, allow_gl=allow_gl, gl_mode=gl_mode, plots_later=plots_later)


__all__ = ["MIN_SIZE", "MainWindow", "default_window"]
