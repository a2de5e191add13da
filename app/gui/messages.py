"""The main window's message line, and the banners that go when what they describe is gone.

:class:`MessageBar` is the dismissable message above the views, in a :class:`MessageSlot` of fixed
height (messages never move the layout); every message is kept for the log the status bar's
"Messages" button opens. :class:`MessageHandling` is the window's side of it: a banner about the
current result goes when that result is gone or replaced; the log dialog.
"""

from __future__ import annotations

from PySide6 import QtCore, QtWidgets

from app.gui import theme
from app.model.session import CURRENT_FAILED, CURRENT_PASSED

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


class MessageHandling:
    """Mixed into :class:`app.gui.main_window.MainWindow`: banners about the result, and the log
    (uses the window's ``controller`` and ``messages``)."""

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


__all__ = ["MESSAGE_HEIGHT", "MessageBar", "MessageHandling", "MessageSlot"]
