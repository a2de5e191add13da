"""Time from process start to the window's first painted frame, for ``accelcal gui``.

``ACCELCAL_FIRST_PAINT=1 accelcal gui --demo`` prints one line to stderr when the window has
painted for the first time: "first paint: 0.93 s after process start". ``ACCELCAL_FIRST_PAINT=exit``
also quits right then (a measurement script runs it in a loop). The process start comes from
``/proc/self/stat`` where there is one (so the interpreter's own start-up and every import are
counted), else from when this module was imported.
"""

from __future__ import annotations

import os
import sys
import time

from PySide6 import QtCore

_IMPORTED = time.monotonic()


def process_age_s() -> float:
    """Seconds since this process started (Linux: its start time in ``/proc``; elsewhere: since import)."""
    try:
        with open("/proc/self/stat", "rb") as f:
            stat = f.read()
        fields = stat[stat.rindex(b")") + 2:].split()
        start_ticks = int(fields[19])  # field 22 of stat(5), counted after the "(comm)" field
        boot_now = time.clock_gettime(time.CLOCK_BOOTTIME)
        return boot_now - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, AttributeError):
        return time.monotonic() - _IMPORTED


class FirstPaintProbe(QtCore.QObject):
    """Event filter on the application: the first Paint event of ``window`` or a child of it."""

    def __init__(self, window, report=None, quit_after: bool = False):
        super().__init__(window)
        self.window = window
        self.seconds: float | None = None
        self._report = report or (lambda s: print(f"first paint: {s:.2f} s after process start",
                                                  file=sys.stderr, flush=True))
        self._quit = quit_after
        QtCore.QCoreApplication.instance().installEventFilter(self)

    def eventFilter(self, obj, ev) -> bool:  # noqa: N802 (Qt override)
        if (self.seconds is None and ev.type() == QtCore.QEvent.Paint and hasattr(obj, "window")
                and obj.window() is self.window):
            self.seconds = process_age_s()
            QtCore.QCoreApplication.instance().removeEventFilter(self)
            self._report(self.seconds)
            if self._quit:
                self.window.ask_on_close = False
                QtCore.QTimer.singleShot(0, self.window.close)
                QtCore.QTimer.singleShot(0, QtCore.QCoreApplication.quit)
        return False


class _AfterPaint(QtCore.QObject):
    """Runs ``fn`` once, on the event loop, after ``window``'s first Paint event (or after
    ``fallback_ms`` if the window never paints, e.g. it opens minimised)."""

    def __init__(self, window, fn, fallback_ms: int):
        super().__init__(window)
        self.window = window
        self._fn = fn
        self._done = False
        QtCore.QCoreApplication.instance().installEventFilter(self)
        QtCore.QTimer.singleShot(fallback_ms, self, self._run)

    def eventFilter(self, obj, ev) -> bool:  # noqa: N802 (Qt override)
        if not self._done and ev.type() == QtCore.QEvent.Paint and hasattr(obj, "window") \
                and obj.window() is self.window:
            QtCore.QTimer.singleShot(0, self, self._run)  # after this paint has been delivered
        return False

    def _run(self) -> None:
        if self._done:
            return
        self._done = True
        QtCore.QCoreApplication.instance().removeEventFilter(self)
        self._fn()


def after_first_paint(window, fn, fallback_ms: int = 1000) -> None:
    """Call ``fn()`` once the window has painted: what it imports (the simulator, scipy.signal,
    the device layer) then no longer delays the first frame the user sees."""
    _AfterPaint(window, fn, fallback_ms)


def install_from_env(window) -> FirstPaintProbe | None:
    """A probe on ``window`` when ``ACCELCAL_FIRST_PAINT`` is set (``exit``: quit after the first paint)."""
    mode = os.environ.get("ACCELCAL_FIRST_PAINT", "")
    if mode in ("", "0"):
        return None
    return FirstPaintProbe(window, quit_after=mode == "exit")
