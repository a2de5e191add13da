"""The flow as steps: Connect -> Collect -> Solve -> Verify -> Export, the current one highlighted.

A pure view of :meth:`app.model.session.Session.step`; a line under the steps says what the
current step asks for ("Enough, you can stop" once the target accuracy is reached).
"""

from __future__ import annotations

from PySide6 import QtCore, QtWidgets

from app.model.session import STEPS

from app.gui import theme


class StepsBar(QtWidgets.QWidget):
    """Five step labels and one fixed-height line of what to do now."""

    def __init__(self, parent: QtWidgets.QWidget | None = None):
        super().__init__(parent)
        self.labels = []
        row = QtWidgets.QHBoxLayout()
        row.setContentsMargins(0, 0, 0, 0)
        row.setSpacing(2)
        for i, name in enumerate(STEPS):
            if i:
                arrow = QtWidgets.QLabel("→")
                theme.mark_hint(arrow)
                row.addWidget(arrow)
            lab = QtWidgets.QLabel(f"{i + 1} {name}")
            lab.setAlignment(QtCore.Qt.AlignCenter)
            row.addWidget(lab, 1)
            self.labels.append(lab)
        self.todo = QtWidgets.QLabel("")
        self.todo.setWordWrap(False)
        self.todo.setTextFormat(QtCore.Qt.PlainText)
        lay = QtWidgets.QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.setSpacing(1)
        lay.addLayout(row)
        lay.addWidget(self.todo)
        self.current = 0
        self.set_step(0, "")

    def set_step(self, index: int, todo: str, enough: bool = False, done: set | None = None) -> None:
        """Highlight step ``index``; ``done`` the steps ticked (default: every one before ``index``;
        the window passes those done for the current result, so a skipped Verify is not ticked)."""
        self.current = index
        done = set(range(index)) if done is None else set(done)
        for i, lab in enumerate(self.labels):
            if i in done:
                style = f"color: {theme.colour('good')};"  # done
                lab.setText(f"✔ {STEPS[i]}")
            elif i == index:
                style = ("font-weight: bold; border: 1px solid palette(highlight); border-radius: 3px;"
                         " background: palette(alternate-base);")
                lab.setText(f"{i + 1} {STEPS[i]}")
            else:
                style = f"color: {theme.colour('hint')};"
                lab.setText(f"{i + 1} {STEPS[i]}")
            lab.setStyleSheet(style)
        self.todo.setText(todo)
        self.todo.setToolTip(todo)
        self.todo.setStyleSheet(f"color: {theme.colour('good')}; font-weight: bold;" if enough else "")


__all__ = ["StepsBar"]
