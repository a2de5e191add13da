"""Starting the application: the QApplication, the window, and the scripted modes
(``--demo``, ``--screenshot FILE --after S``, ``--self-check``) used for docs and packaging.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

from . import qt  # noqa: F401  (selects PySide6 for pyqtgraph before it is imported)
from PySide6 import QtCore, QtGui, QtWidgets  # noqa: E402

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
    import pyqtgraph as pg

    pg.setConfigOptions(antialias=False, foreground=app.palette().color(QtGui.QPalette.WindowText))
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
        from app.session_model import CURRENT_PASSED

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


# the frame a window manager typically draws (title bar and borders), assumed until it has framed
# the window and Qt knows the real one; without a window manager the real one is none
ASSUMED_FRAME = QtCore.QMargins(4, 34, 4, 4)
REFIT_FOR_MS = 3000  # after showing, the window is fitted again once its real frame is known


def fitted_geometry(avail: QtCore.QRect, frame: QtCore.QMargins, minimum: QtCore.QSize,
                    size: tuple[int, int] | None = None) -> tuple[QtCore.QRect, QtCore.QSize]:
    """(client geometry, minimum size) that put the whole window, ``frame`` (title bar, borders)
    included, inside ``avail`` (the screen less its panels): the client area is the available
    size less the frame, at most ``size``; a screen smaller than ``minimum`` lowers the minimum
    to what fits (the layout then wraps and scrolls) instead of pushing the frame off-screen."""
    w = avail.width() - frame.left() - frame.right()
    h = avail.height() - frame.top() - frame.bottom()
    if size is not None:
        w, h = min(size[0], w), min(size[1], h)
    least = QtCore.QSize(min(minimum.width(), w), min(minimum.height(), h))
    return QtCore.QRect(avail.left() + frame.left(), avail.top() + frame.top(), w, h), least


def frame_margins(window) -> QtCore.QMargins:
    """The frame around ``window``'s client area as the window system reports it once the window
    is shown (none without a window manager); before that, :data:`ASSUMED_FRAME`."""
    handle = window.windowHandle()
    if window.isVisible() and handle is not None:
        return handle.frameMargins()
    return QtCore.QMargins(ASSUMED_FRAME)


class _Refit(QtCore.QObject):
    """Fits the window again when its real frame becomes known (the window manager framed it
    after it was shown), for :data:`REFIT_FOR_MS`; a move or resize by the user after that is theirs."""

    def __init__(self, window, size):
        super().__init__(window)
        self.window, self.size = window, size
        self.fitted_with: QtCore.QMargins | None = None
        self.until = None
        window.installEventFilter(self)

    def eventFilter(self, obj, ev) -> bool:  # noqa: N802 (Qt override)
        kind = ev.type()
        if kind == QtCore.QEvent.Type.Show and self.until is None:
            self.until = time.monotonic() + REFIT_FOR_MS / 1000
            QtCore.QTimer.singleShot(0, self.refit)
        elif kind in (QtCore.QEvent.Type.Move, QtCore.QEvent.Type.Resize) and self.until is not None:
            if time.monotonic() < self.until:
                QtCore.QTimer.singleShot(0, self.refit)
            else:
                self.window.removeEventFilter(self)
        return False

    @QtCore.Slot()
    def refit(self) -> None:
        m = frame_margins(self.window)
        if m != self.fitted_with:
            fit_to_screen(self.window, self.size, m)


def fit_to_screen(window, size: tuple[int, int] | None = None, frame: QtCore.QMargins | None = None) -> None:
    """Open with the whole frame, title bar included, inside the screen's available geometry (task
    bars excluded), at ``size`` when it fits; fitted again once the window manager has framed it."""
    screen = window.screen() or QtGui.QGuiApplication.primaryScreen()
    avail = screen.availableGeometry() if screen is not None else QtCore.QRect(0, 0, 1280, 800)
    if not hasattr(window, "_design_minimum"):
        window._design_minimum = window.minimumSize()
    frame = frame_margins(window) if frame is None else frame
    rect, least = fitted_geometry(avail, frame, window._design_minimum, size)
    window.setMinimumSize(least)
    window.setGeometry(rect)
    refit = getattr(window, "_refit", None)
    if refit is None:
        refit = window._refit = _Refit(window, size)
    refit.fitted_with = QtCore.QMargins(frame)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
        return w, h
    except ValueError:
        return 1280, 800


def grab_window(window) -> QtGui.QPixmap:
    """The window as drawn, GL views included: the 3D sphere is a native child window (see
    ``sphere_gl``), which a widget grab leaves blank, so its own framebuffer is painted in."""
    QtWidgets.QApplication.processEvents()
    img = window.grab()
    try:
        from .sphere_gl import SphereView
    except ImportError:  # no OpenGL bindings: there is no sphere to paint in
        return img
    painter = QtGui.QPainter(img)
    try:
        for view in window.findChildren(SphereView):
            if view.isVisible():
                at = view.mapTo(window, QtCore.QPoint(0, 0))
                painter.drawImage(QtCore.QRect(at, view.size()), view.grabFramebuffer())
    finally:
        painter.end()
    return img


def save_screenshot(window, path: str) -> bool:
    """Grab the whole window (GL views included) into a PNG."""
    img = grab_window(window)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return img.save(str(path), "PNG")


def screenshot_later(app: QtWidgets.QApplication, window, path: str, after_s: float) -> None:
    """Save ``window`` as a PNG at ``path`` after ``after_s`` seconds, then close it and end the
    app (exit 0 only when the file was written): ``--screenshot`` of the window and of the jig."""
    def shoot() -> None:
        ok = False
        try:
            ok = save_screenshot(window, path)
            print(f"screenshot {'saved to' if ok else 'FAILED:'} {path}")
        except Exception as e:  # an exception in a timer slot would leave the app running
            print(f"screenshot FAILED: {path}: {e}", file=sys.stderr)
        finally:
            try:
                window.close()
            finally:
                app.exit(0 if ok else 1)

    QtCore.QTimer.singleShot(int(after_s * 1000), shoot)


def run_gui(args) -> int:
    """``accelcal gui`` with its options; returns the exit status."""
    if args.self_check:
        return self_check()
    app = application()
    if getattr(args, "jig", None):
        from .jig_window import run_jig

        return run_jig(app, args)
    from .backend import Backend
    from .logfile import start_logging

    start_logging()
    from .main_window import default_window

    from . import theme
    from .settings import Settings

    settings = Settings()
    theme.apply(args.palette or settings.dark(), app)  # before the window: its colours follow the palette
    backend = Backend(history_root=getattr(args, "store", None))
    gl_mode = "never" if args.no_gl else ("always" if args.screenshot or args.sphere_3d else "auto")
    window = default_window(backend, settings, allow_gl=not args.no_gl, gl_mode=gl_mode)
    if args.palette:
        window.palette_actions[args.palette].setChecked(True)  # this run only: not remembered
    fit_to_screen(window, _size(args.size) if args.size else None)
    from .first_paint import after_first_paint, install_from_env

    install_from_env(window)  # ACCELCAL_FIRST_PAINT=1: print the time to the first painted frame
    window.show()
    if getattr(args, "tab", None):
        names = [window.tabs.tabText(i).lower() for i in range(window.tabs.count())]
        window.tabs.setCurrentIndex(names.index(args.tab))
    if args.screenshot:
        window.ask_on_close = False  # a scripted run: closing must not wait for a dialog
    def start() -> None:  # after the first paint: opening a device imports the device layer and scipy
        if args.demo or args.screenshot and not (args.url or args.session):
            speed = 3.0 if args.speed is None else max(args.speed, 0.1)
            window.connect_device(DEMO_URL.format(speed=f"{speed:g}"), {"units": "g"}, board_id="sim-demo-1")
            DemoDriver(window, speed)
        elif args.url:
            window.connect_device(args.url, window.device_panel.options())
        elif args.session:
            window.replay_session(args.session, 10.0 if args.speed is None else args.speed)
        else:
            QtCore.QTimer.singleShot(300, window.offer_recovery)

    after_first_paint(window, start)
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
    from .backend import Backend
    from .main_window import default_window
    from .settings import Settings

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
