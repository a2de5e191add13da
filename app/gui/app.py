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
    """Solves as rests come in (as a technician would press Ctrl+R), for ``--demo``."""

    def __init__(self, window, every: int = 3):
        super().__init__(window)
        self.window = window
        self.every = every
        self._solved_at = 0
        window.controller.posesChanged.connect(self.on_poses)

    @QtCore.Slot()
    def on_poses(self) -> None:
        c = self.window.controller
        n = sum(p.enabled for p in c.poses)
        if n >= DEMO_SOLVE_AFTER and n - self._solved_at >= self.every and not c.solving:
            self._solved_at = n
            self.window.solve()


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
        return w, h
    except ValueError:
        return 1280, 800


def save_screenshot(window, path: str) -> bool:
    """Grab the whole window (GL views included) into a PNG."""
    QtWidgets.QApplication.processEvents()
    img = window.grab()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return img.save(str(path), "PNG")


def run_gui(args) -> int:
    """``accelcal gui`` with its options; returns the exit status."""
    if args.self_check:
        return self_check()
    app = application()
    from .backend import Backend
    from .logfile import start_logging

    start_logging()
    from .main_window import default_window

    backend = Backend()
    gl_mode = "never" if args.no_gl else ("always" if args.screenshot or args.sphere_3d else "auto")
    window = default_window(backend, allow_gl=not args.no_gl, gl_mode=gl_mode)
    w, h = _size(args.size)
    window.resize(w, h)
    window.show()
    if args.demo or args.screenshot and not (args.url or args.session):
        speed = 3.0 if args.speed is None else max(args.speed, 0.1)
        window.connect_device(DEMO_URL.format(speed=f"{speed:g}"), {"units": "g"})
        DemoDriver(window)
    elif args.url:
        window.connect_device(args.url, window.device_panel.options())
    elif args.session:
        window.replay_session(args.session, 10.0 if args.speed is None else args.speed)
    else:
        QtCore.QTimer.singleShot(300, window.offer_recovery)
    if args.screenshot:
        def shoot() -> None:
            ok = False
            try:
                ok = save_screenshot(window, args.screenshot)
                print(f"screenshot {'saved to' if ok else 'FAILED:'} {args.screenshot}")
            except Exception as e:  # an exception in a timer slot would leave the app running
                print(f"screenshot FAILED: {args.screenshot}: {e}", file=sys.stderr)
            finally:
                try:
                    window.close()
                finally:
                    app.exit(0 if ok else 1)

        QtCore.QTimer.singleShot(int(args.after * 1000), shoot)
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
        ok = window.connect_device("sim://?seed=1&rate=500&tour=1&speed=5&rest=1.5", {"units": "g"})
        t0 = time.monotonic()  # after the connect, which imports the simulator (and scipy.signal)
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
