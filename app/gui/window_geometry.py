"""Where the window goes and how it is pictured: the frame (title bar included) fitted inside the
screen's available area, refitted once the window manager reports its real frame, the
``--size`` option, and screenshots of the real window (``--screenshot FILE --after S``).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from PySide6 import QtCore, QtGui, QtWidgets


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
        from app.gui.sphere_gl import SphereView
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
