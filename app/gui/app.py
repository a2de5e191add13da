"""Starting the application: the QApplication, the window, and the scripted modes
(``--demo``, ``--screenshot FILE --after S``, ``--self-check``) used for docs and packaging.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path
from app.gui import qt
from PySide6 import QtCore, QtGui, QtWidgets
from app.gui.window_geometry import _size, fit_to_screen, screenshot_later


DEMO_URL = "sim://?seed=1&rate=200&tour=1&speed={speed}&rest=2.5"


DEMO_SOLVE_AFTER = 12  # the demo solves once this many rests are in, and again as more come


def application(argv: list[str] | None = None) -> QtWidgets.QApplication:
    """The QApplication (created once), with the names QSettings and the desktop use."""
    app = QtWidgets.QApplication.instance()
    if app is None:
        QtCore.QCoreApplication.setOrganizationName("AccelCal")
        QtCore.QCoreApplication.setApplicationName("AccelCal")
        app = QtWidgets.QApplication(argv if argv is not None else sys.argv[:1])
        app.setStyle("Fusion")  # follows the system's light or dark palette, looks the same everywhere
        icon = Path(__file__).resolve().parents[2] / "packaging" / "icons" / "accelcal.png"
        if icon.exists():
            app.setWindowIcon(QtGui.QIcon(str(icon)))
    return app


class DemoDriver(QtCore.QObject):
    """The whole flow on the simulated board, as a technician would do it, for ``--demo``:
    collect on the tour and solve once enough rests are in (the result then stays current by
    itself); stop collecting when the target accuracy is reached ("Enough, you can stop");
    verify on a few new orientations; export into a temporary folder. It never switches a tab."""

    VERIFY_DIRECTIONS = ((0.5, 0.5, 0.7), (-0.6, 0.3, -0.7), (0.3, -0.8, 0.5), (-0.5, -0.5, -0.7))

    def __init__(self, window, speed: float = 3.0, export_dir: str | None = None):
        super().__init__(window)
        self.window = window
        self.stage = "collect"
        self.export_dir = export_dir
        self._next = 0
        self.turner = QtCore.QTimer(self)
        self.turner.setInterval(int(1000 * 4.0 / max(speed, 0.1)))  # a rest plus the turn to it, in wall time
        self.turner.timeout.connect(self._turn)
        c = window.controller
        c.posesChanged.connect(self.on_poses)
        c.resultChanged.connect(self.on_result)
        c.verificationChanged.connect(self.on_verification)

    @QtCore.Slot()
    def on_poses(self) -> None:
        c = self.window.controller
        if self.stage != "collect" or c.session is None:
            return
        if c.session.result is None and c.session.enabled_count >= DEMO_SOLVE_AFTER and not c.solving:
            self.window._solve_methods(self.window.solve_panel.methods(), user=False)

    @QtCore.Slot()
    def on_result(self) -> None:
        from app.model.session import CURRENT_PASSED

        c = self.window.controller
        if self.stage == "collect" and c.enough.reached and c.state == CURRENT_PASSED and c.connected:
            self.stage = "verify"
            self.window.set_tour(False)  # enough: stop collecting
            self.window.messages.show_message(
                "info", f"Demo: enough after {len(c.poses)} rests, the tour stops. Verifying on "
                        f"{len(self.VERIFY_DIRECTIONS)} new orientations (Verify tab).")
            self.window.start_verification()
            if c.verifying:
                self.turner.start()
                self._turn()

    @QtCore.Slot()
    def _turn(self) -> None:
        import numpy as np

        d = self.VERIFY_DIRECTIONS[self._next % len(self.VERIFY_DIRECTIONS)]
        self._next += 1
        self.window.controller.point_board(np.asarray(d, float))

    @QtCore.Slot()
    def on_verification(self) -> None:
        c = self.window.controller
        if self.stage != "verify" or c.verifying:
            return
        self.turner.stop()
        if c.session is not None and c.session.verification is not None:
            self.stage = "export"
            folder = self.export_dir or tempfile.mkdtemp(prefix="accelcal-demo-")
            panel = self.window.export_panel
            before = panel.folder.text()
            panel.folder.setText(folder)
            panel.export_selected(remember=False)  # the demo's folder never becomes a real board's default
            panel.folder.setText(before)
            self.stage = "done"


def run_gui(args) -> int:
    """``accelcal gui`` with its options; returns the exit status."""
    if args.self_check:
        return self_check()
    app = application()
    if getattr(args, "jig", None):
        from app.gui.jig_window import run_jig

        return run_jig(app, args)
    from app.model.backend import Backend
    from app.model.logfile import start_logging

    start_logging()
    from app.gui.main_window import default_window

    from app.gui import theme
    from app.gui.settings import Settings

    settings = Settings()
    theme.apply(args.palette or settings.dark(), app)  # before the window: its colours follow the palette
    backend = Backend(history_root=getattr(args, "store", None), part=getattr(args, "part", None))
    gl_mode = "never" if args.no_gl else ("always" if args.screenshot or args.sphere_3d else "auto")
    # pyqtgraph loads in the background once the window is live (a screenshot waits for nothing)
    window = default_window(backend, settings, allow_gl=not args.no_gl, gl_mode=gl_mode,
                            plots_later=not args.screenshot)
    if args.palette:
        window.palette_actions[args.palette].setChecked(True)  # this run only: not remembered
    fit_to_screen(window, _size(args.size) if args.size else None)
    import gc

    gc.freeze()  # the modules and the window live as long as the process: no full collection rescans them
    from app.gui.first_paint import after_first_paint, install_from_env

    starts_device = bool(args.demo or args.url or args.session or args.screenshot)
    # ACCELCAL_FIRST_PAINT=1: print the times to the first paint, the first live sample, interactive,
    # the plots built (and the longest pause until then)
    install_from_env(window, window.plot if starts_device else None, lambda: window.plot.frames_drawn > 0,
                     plots_ready=None if args.screenshot else window.plotsBuilt)
    window.show()
    if getattr(args, "tab", None):
        names = [window.tabs.tabText(i).lower() for i in range(window.tabs.count())]
        window.tabs.setCurrentIndex(names.index(args.tab))
    if args.screenshot:
        window.ask_on_close = False  # a scripted run: closing must not wait for a dialog
    def start() -> None:  # after the first paint: opening a device imports the device layer and scipy
        if args.demo or args.screenshot and not (args.url or args.session):
            speed = 3.0 if args.speed is None else max(args.speed, 0.1)
            url = DEMO_URL.format(speed=f"{speed:g}")
            if getattr(args, "thermal", None):  # a board whose temperature changes (calib_engine.sim.thermal)
                url += f"&thermal={args.thermal}"
                window.act_thermal.setChecked(True)  # as a technician starting a warm-up would choose
                window.controller.set_thermal_chosen(True)
            window.connect_device(url, {"units": "g"})  # the board names itself
            DemoDriver(window, speed)
        elif args.url:
            window.connect_device(args.url, window.device_panel.options())
        elif args.session:
            window.replay_session(args.session, 10.0 if args.speed is None else args.speed)
        else:
            QtCore.QTimer.singleShot(300, window.offer_recovery)

    def start_and_preload() -> None:
        start()
        # pyqtgraph in the background; before it, the first rest measures the part's noise
        # (scipy.special), so the GUI thread never stalls on that import either
        window.load_plots(first=("calib_engine.noise.profile",) if starts_device else ())

    after_first_paint(window, start_and_preload)
    if args.screenshot:
        screenshot_later(app, window, args.screenshot, args.after)
    return int(app.exec())


def self_check(seconds: float = 2.0) -> int:
    """Build the window offscreen, stream the simulated board for ``seconds``, print one line.

    Exit 0 when samples arrived, frames were drawn and the window closed cleanly (what the
    packaging smoke test asks of an installed wheel or a frozen app), 1 otherwise.
    """
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    app = application()
    from app.model.backend import Backend
    from app.gui.main_window import default_window
    from app.gui.settings import Settings

    with tempfile.TemporaryDirectory(prefix="accelcal-selfcheck-") as tmp:
        settings = Settings(QtCore.QSettings(os.path.join(tmp, "settings.ini"), QtCore.QSettings.IniFormat))
        window = default_window(Backend(sessions_dir=Path(tmp) / "sessions"), settings)
        window.resize(1280, 800)
        window.show()
        window.ask_on_close = False  # a check, not a session: closing must not wait for a dialog
        ok = window.connect_device("sim://?seed=1&rate=500&tour=1&speed=5&rest=1.5", {"units": "g"})
        t0 = time.monotonic()  # stream for `seconds` after connecting (opening imports can be slow)
        while ok and time.monotonic() - t0 < seconds:
            app.processEvents(QtCore.QEventLoop.AllEvents, 50)
            time.sleep(0.005)
        c = window.controller
        samples = c.connection.acquisition.stats.samples if c.connection else 0
        frames = window.plot.frames_drawn
        poses = len(c.poses)
        gl = window.coverage.view_description
        window.close()
        app.processEvents()
        passed = ok and samples > 0 and frames > 0 and not c.connected
    print(f"accelcal gui self-check: {'ok' if passed else 'FAILED'} "
          f"({samples} samples, {frames} frames, {poses} rests in {seconds:g} s; coverage view: {gl})")
    return 0 if passed else 1
