"""The close guard both windows use: closing with unexported work asks first (never silently).

One dialog, shared by the single-board window and the jig: it names the work that would be left
unexported (a sentence per board) and defaults to Cancel; session files stay on disk either way.
"""

from __future__ import annotations

from PySide6 import QtWidgets


def confirm_close(parent: QtWidgets.QWidget, work: str | None) -> bool:
    """True when the window may close: nothing unexported (``work`` None), or the user chose Close."""
    if not work:
        return True
    box = QtWidgets.QMessageBox(parent)
    box.setIcon(QtWidgets.QMessageBox.Warning)
    box.setWindowTitle("Close without exporting?")
    box.setText(work)
    box.setInformativeText("The session files stay on disk, but the calibration is not exported.")
    box.setStandardButtons(QtWidgets.QMessageBox.Close | QtWidgets.QMessageBox.Cancel)
    box.setDefaultButton(QtWidgets.QMessageBox.Cancel)
    return box.exec() == QtWidgets.QMessageBox.Close


__all__ = ["confirm_close"]
