"""Time from process start to the window's first painted frame, its first live sample on screen
and an interactive window, for ``accelcal gui``.

``ACCELCAL_FIRST_PAINT=1 accelcal gui --demo`` prints to stderr, as each happens:

- "first paint: 0.93 s after process start": the window painted for the first time;
- "first live sample: 1.10 s after process start": the live plot painted a frame that holds
  samples of the connected board (only when a board, replay or demo is started);
- "interactive: 1.02 s after process start": from then on the event loop answered within
  ``INTERACTIVE_GAP_S`` (what a click or a key press would wait at most) for at least
  ``INTERACTIVE_HOLD_S``, and that stretch reached past the first live sample (a window that
  paints and then stalls while a device opens is not interactive yet).

- "plots built: 2.40 s after process start" and "longest pause: 0.21 s": for a window whose
  plots come later (``accelcal gui``), when they were built, and the longest the event loop
  was away from the first paint until then (what building them cost a user, once).

``ACCELCAL_FIRST_PAINT=exit`` also quits once all of them are known (``accelcal bench startup``
runs it in a loop). The process start comes from ``/proc/self/stat`` where there is one (so the
interpreter's own start-up and every import are counted), else from when this module was
imported.
"""

from __future__ import annotations

import os
import sys
import time

from PySide6 import QtCore, QtWidgets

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


INTERACTIVE_GAP_S = 0.1  # the longest the event loop may be away and still count as answering
INTERACTIVE_HOLD_S = 1.0  # for this long without a longer gap
_HEARTBEAT_MS = 10


def _print(what: str, seconds: float) -> None:
    when = "" if what == "longest pause" else " after process start"  # a duration, not a moment
    print(f"{what}: {seconds:.2f} s{when}", file=sys.stderr, flush=True)


class StartupProbe(QtCore.QObject):
    """First paint, first live sample on screen and interactive window (see the module doc).

    ``live_plot`` is the plot widget whose paint counts as "on screen" once ``has_samples()``
    is true (None: no device is started, only the first paint and interactive are reported).
    ``report(what, seconds)`` receives "first paint", "first live sample" and "interactive"; with
    ``plots_ready`` (a signal: the window's plots were built) also "plots built" and then
    "longest pause" (a duration, not a time after the start).
    """

    def __init__(self, window, live_plot=None, has_samples=None, report=None, quit_after: bool = False,
                 plots_ready=None):
        super().__init__(window)
        self.window = window
        self.times: dict[str, float] = {}
        self.longest_pause = 0.0  # seconds, from the first paint until the plots were built
        self._plots_later = plots_ready is not None
        if plots_ready is not None:
            plots_ready.connect(self._plots_built)
        self._plot = live_plot
        self._has_samples = has_samples
        self._report = report or _print
        self._quit = quit_after
        self._since: float | None = None  # start of the current stretch of answered heartbeats
        self._last_beat = 0.0
        self._beat = QtCore.QTimer(self)
        self._beat.setInterval(_HEARTBEAT_MS)
        self._beat.timeout.connect(self._heartbeat)
        QtCore.QCoreApplication.instance().installEventFilter(self)

    def _mark(self, what: str) -> None:
        if what not in self.times:
            self.times[what] = process_age_s()
            self._report(what, self.times[what])

    def _wanted(self) -> tuple[str, ...]:
        return (("first paint", "interactive") + (("first live sample",) if self._plot is not None else ())
                + (("plots built",) if self._plots_later else ()))

    @QtCore.Slot()
    def _plots_built(self) -> None:
        if "plots built" not in self.times:
            self._heartbeat()  # the pause that building them made ends here
            self._mark("plots built")
            self._report("longest pause", self.longest_pause)
            self._check_done()

    def eventFilter(self, obj, ev) -> bool:  # noqa: N802 (Qt override)
        if ev.type() != QtCore.QEvent.Paint or not hasattr(obj, "window") or obj.window() is not self.window:
            return False
        if "first paint" not in self.times:
            self._mark("first paint")
            self._since = self._last_beat = time.monotonic()
            self._beat.start()
        if (self._plot is not None and "first live sample" not in self.times and self._has_samples()
                and isinstance(obj, QtWidgets.QWidget) and (obj is self._plot or self._plot.isAncestorOf(obj))):
            self._mark("first live sample")
        return False

    @QtCore.Slot()
    def _heartbeat(self) -> None:
        now = time.monotonic()
        if "first paint" in self.times and "plots built" not in self.times:
            self.longest_pause = max(self.longest_pause, now - self._last_beat)
        if now - self._last_beat > INTERACTIVE_GAP_S:
            self._since = now  # the loop was away too long: a new stretch begins here
        self._last_beat = now
        live_at = self.times.get("first live sample")
        if self._plot is not None and live_at is None:
            return
        if now - self._since >= INTERACTIVE_HOLD_S and "interactive" not in self.times:
            age = process_age_s()
            self.times["interactive"] = age - (now - self._since)
            self._report("interactive", self.times["interactive"])
        self._check_done()

    def _check_done(self) -> None:
        if all(w in self.times for w in self._wanted()):
            self._beat.stop()
            QtCore.QCoreApplication.instance().removeEventFilter(self)
            if self._quit:
                self.window.ask_on_close = False
                QtCore.QTimer.singleShot(0, self.window.close)
                QtCore.QTimer.singleShot(0, QtCore.QCoreApplication.quit)


def install_from_env(window, live_plot=None, has_samples=None, plots_ready=None) -> StartupProbe | None:
    """A probe on ``window`` when ``ACCELCAL_FIRST_PAINT`` is set (``exit``: quit once its times are
    known); ``live_plot``, ``has_samples`` and ``plots_ready`` as in ``StartupProbe``."""
    mode = os.environ.get("ACCELCAL_FIRST_PAINT", "")
    if mode in ("", "0"):
        return None
    return StartupProbe(window, live_plot, has_samples, quit_after=mode == "exit", plots_ready=plots_ready)
