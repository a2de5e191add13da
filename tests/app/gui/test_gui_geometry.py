"""The window on small screens under a window manager: the frame, title bar included, fits the
screen's available geometry, and at its minimum size the controls wrap or scroll, never clip."""

import pytest
from PySide6 import QtCore

pytestmark = [pytest.mark.gui, pytest.mark.qt_log_ignore("does not support propagateSizeHints")]

PANEL = 28  # a desktop panel at the top of the screen
TITLE = QtCore.QMargins(1, 30, 1, 1)  # a window manager's title bar and borders


@pytest.mark.parametrize("screen", [(1366, 768), (1280, 800), (1920, 1080)])
def test_the_frame_title_bar_included_fits_the_available_geometry(screen):
    from app.gui.window_geometry import fitted_geometry

    avail = QtCore.QRect(0, PANEL, screen[0], screen[1] - PANEL)
    client, least = fitted_geometry(avail, TITLE, QtCore.QSize(960, 600))
    frame = client.marginsAdded(TITLE)
    assert avail.contains(frame) and frame.bottom() == avail.bottom() and frame.top() == avail.top()
    assert least == QtCore.QSize(960, 600)


def test_a_screen_smaller_than_the_minimum_lowers_the_minimum_instead_of_pushing_the_frame_off():
    from app.gui.window_geometry import fitted_geometry

    avail = QtCore.QRect(0, 0, 1024, 600)
    client, least = fitted_geometry(avail, TITLE, QtCore.QSize(960, 600))
    assert least.height() == client.height() == 600 - 31
    assert avail.contains(client.marginsAdded(TITLE))


@pytest.fixture
def window(qtbot, tmp_path):
    from app.model.backend import Backend
    from app.gui.main_window import default_window
    from app.gui.settings import Settings

    settings = Settings(QtCore.QSettings(str(tmp_path / "s.ini"), QtCore.QSettings.IniFormat))
    w = default_window(Backend(sessions_dir=tmp_path / "sessions"), settings, allow_gl=False)
    w.ask_on_close = False
    qtbot.addWidget(w)
    return w


def test_the_window_is_fitted_again_with_the_frame_the_window_manager_reports(qtbot, window, monkeypatch):
    from app.gui import app
    from app.gui import window_geometry

    window.show()
    qtbot.waitExposed(window)
    screen = window.screen().availableGeometry()
    monkeypatch.setattr(window_geometry, "frame_margins", lambda w: QtCore.QMargins(TITLE))  # the WM framed it
    window_geometry.fit_to_screen(window)
    window._refit.fitted_with = None
    window._refit.refit()
    assert window.geometry().marginsAdded(TITLE).bottom() <= screen.bottom()
    assert window.height() == screen.height() - 31


def test_at_its_minimum_size_every_control_wraps_or_scrolls_into_the_window(qtbot, window):
    from app.gui.main_window import MIN_SIZE

    hint = window.minimumSizeHint()
    assert hint.width() <= MIN_SIZE[0] and hint.height() <= MIN_SIZE[1], hint
    window.resize(*MIN_SIZE)
    window.show()
    qtbot.waitExposed(window)
    button = window.device_panel.connect_button
    right = button.mapTo(window, QtCore.QPoint(button.width(), 0)).x()
    assert right <= window.width()  # the device bar wrapped rather than ran off the window's edge
    sb = window.statusBar()
    assert sb.isVisible() and sb.mapTo(window, QtCore.QPoint(0, sb.height())).y() <= window.height()
