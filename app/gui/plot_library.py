"""pyqtgraph for the window's plots: imported once, set up for this application, and loaded in
the background while the window is already live.

Why in the background: ``import pyqtgraph`` costs about 0.7 s (PySide6 6.12, Python 3.11,
``accelcal bench startup``); half of it is PySide6 building the classes and enums of QtCore,
QtGui and QtWidgets, which pyqtgraph touches one by one at import, and half is pyqtgraph's own
modules. The window shows the live signal without it (``app.gui.trace_view``) and builds its
other plots when it has arrived (``MainWindow.build_plots``). :class:`PlotLibraryLoader` splits
the import so that the window keeps answering meanwhile:

1. On a worker thread: the modules the session needs first (the noise profile).
2. On the GUI thread, a few milliseconds per turn of the event loop: every class of the Qt
   modules pyqtgraph uses is touched, so PySide6 builds each of them there, once. Two threads
   never build the same class (PySide6 builds a class on first use, and nothing says that is
   safe to race).
3. On the worker thread: the import itself, then only Python modules and subclasses of classes
   that exist (pyqtgraph makes no QObject at import).
4. Back on the GUI thread: ``loaded`` is emitted.

Whatever needs pyqtgraph before that just imports it (:func:`pyqtgraph`), so the order of events
never changes what is drawn, only when.
"""

from __future__ import annotations

import functools
import gc
import importlib
import sys
import threading
import time

from PySide6 import QtCore, QtGui, QtWidgets

from app.gui import qt  # noqa: F401 (selects PySide6 for pyqtgraph before it is imported)

# the Qt modules pyqtgraph (and pyqtgraph.opengl) reach at import
QT_MODULES = ("PySide6.QtCore", "PySide6.QtGui", "PySide6.QtWidgets", "PySide6.QtOpenGL",
              "PySide6.QtOpenGLWidgets", "PySide6.QtSvg", "PySide6.QtTest")
SLICE_S = 0.008  # GUI-thread time per turn of the event loop while the classes are built

_configured = False


def pyqtgraph():
    """The pyqtgraph module, set up for this application the first time (no antialiasing on the
    live paths, text in the palette's colour)."""
    global _configured
    import pyqtgraph as pg

    if not _configured:
        _configured = True
        pg.setConfigOptions(antialias=False, foreground=_foreground())
    return pg


def follow_palette() -> None:
    """A new palette: plots made from now on take its text colour (those already made are
    restyled by ``theme.restyle_plots``). Nothing to do before pyqtgraph is loaded."""
    if _configured:
        sys.modules["pyqtgraph"].setConfigOptions(foreground=_foreground())


def _foreground() -> QtGui.QColor:
    return QtWidgets.QApplication.palette().color(QtGui.QPalette.WindowText)


class _Imports:
    """What the worker thread shares with the loader: plain events, never a Qt object (a loader
    whose window closed may be deleted while the worker runs; the worker never touches it)."""

    def __init__(self, first: tuple[str, ...], then: tuple[str, ...]):
        self.first, self.then = first, then
        self.first_done = threading.Event()
        self.classes_built = threading.Event()
        self.cancelled = threading.Event()
        self.done = threading.Event()
        self.error = ""

    def run(self) -> None:
        for name in self.first:
            try:
                importlib.import_module(name)
            except Exception:  # noqa: BLE001 (the session's own import reports it where it matters)
                pass
        self.first_done.set()
        while not self.classes_built.wait(0.5):
            if self.cancelled.is_set():
                return
        try:
            for name in self.then:
                importlib.import_module(name)
        except Exception as e:  # noqa: BLE001 (reported on the GUI thread; the real import raises it again)
            self.error = f"{type(e).__name__}: {e}"
        self.done.set()


class PlotLibraryLoader(QtCore.QObject):
    """Loads pyqtgraph (and the modules ``extra()`` names, e.g. pyqtgraph.opengl: asked on the GUI
    thread once the Qt classes are built) without stalling the GUI thread; ``loaded`` is emitted on the GUI thread once they are importable at no cost, ``failed``
    with the reason when an import failed (the caller then imports again where it matters, and
    reports that error there).

    ``first``: modules the session needs soon (the noise profile its first rest measures), imported
    by the same worker before anything else: the Qt classes are built only after them, so the
    first rest never waits for its import. One worker only: every thread that runs Python takes
    turns with the GUI thread for the interpreter, so each more one lengthens the window's
    pauses. For the same reason the interpreter hands over every millisecond while the worker
    runs (``sys.setswitchinterval``; 5 ms otherwise), so the GUI thread waits at most that long
    each time it asks for it back. The GUI thread follows the worker on a timer (``POLL_MS``):
    the worker never emits a signal, so a loader deleted with its window is never reached.
    """

    loaded = QtCore.Signal()
    failed = QtCore.Signal(str)

    SWITCH_INTERVAL_S = 0.001
    POLL_MS = 20

    def __init__(self, extra=lambda: (), parent: QtCore.QObject | None = None, first: tuple[str, ...] = ()):
        super().__init__(parent)
        self._extra = extra
        self._imports = _Imports(tuple(first), ("pyqtgraph",))
        self._names: list[tuple[object, str]] = []
        self._started = False
        self._building = False
        self._poll = QtCore.QTimer(self)
        self._poll.setInterval(self.POLL_MS)
        self._poll.timeout.connect(self._follow)

    def start(self) -> None:
        """Begin (once); returns at once."""
        if self._started:
            return
        self._started = True  # (already loaded, every step below takes no time)
        for name in QT_MODULES:
            try:
                module = importlib.import_module(name)
            except ImportError:
                continue  # an optional module pyqtgraph does without
            self._names.extend((module, attr) for attr in dir(module) if attr[:1] == "Q")
        self._switch_interval = sys.getswitchinterval()
        # a loader deleted mid-way (its window closed) stops the worker and hands back the interpreter
        self.destroyed.connect(functools.partial(_cancel, self._imports, self._switch_interval))
        sys.setswitchinterval(self.SWITCH_INTERVAL_S)
        threading.Thread(target=self._imports.run, name="accelcal-imports", daemon=True).start()
        self._poll.start()

    @QtCore.Slot()
    def _follow(self) -> None:
        imports = self._imports
        if imports.first_done.is_set() and not self._building:
            self._building = True
            self._build_classes()
        if imports.done.is_set():
            self._poll.stop()
            self._finish(imports.error)

    @QtCore.Slot()
    def _build_classes(self) -> None:
        end = time.perf_counter() + SLICE_S
        while self._names and time.perf_counter() < end:
            module, attr = self._names.pop()
            getattr(module, attr, None)
        if self._names:
            QtCore.QTimer.singleShot(0, self, self._build_classes)
            return
        self._imports.then = ("pyqtgraph", *self._extra())  # read by the worker only after the event
        self._imports.classes_built.set()

    def _finish(self, error: str) -> None:
        sys.setswitchinterval(self._switch_interval)
        # what the imports made lives as long as the process: moved out of the collector's sight,
        # so its full collections (30-60 ms each, measured here) stop pausing the live window
        gc.freeze()
        if error:
            self.failed.emit(error)
            return
        pyqtgraph()  # the set-up, on the GUI thread
        self.loaded.emit()


def _cancel(imports: _Imports, switch_interval: float, *_args) -> None:
    if not imports.done.is_set():
        imports.cancelled.set()
        sys.setswitchinterval(switch_interval)
