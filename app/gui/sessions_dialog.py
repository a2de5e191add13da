"""File > Session files: every recorded session on disk, with its size and date, to open the
folder or remove the ones no longer needed (they otherwise pile up, one per connection).

A session being recorded now cannot be removed; an interrupted one (a crash) says so, and
removing it also forgets its recovery offer. Removal asks first and names how much it frees.
"""

from __future__ import annotations

import time
from pathlib import Path

from PySide6 import QtCore, QtGui, QtWidgets

from app.model import session_store

COLUMNS = ("file", "board", "size", "modified", "state")


def human_size(n: int) -> str:
    """Bytes in words: 512 B, 3.4 kB, 12.0 MB."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"


class SessionFilesDialog(QtWidgets.QDialog):
    """The sessions folder as a table: Open folder, Remove selected, Close."""

    def __init__(self, folder, parent: QtWidgets.QWidget | None = None):
        super().__init__(parent)
        self.folder = Path(folder)
        self.setWindowTitle("Session files")
        self.table = QtWidgets.QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.verticalHeader().setVisible(False)
        self.table.setSelectionBehavior(QtWidgets.QAbstractItemView.SelectRows)
        self.table.setEditTriggers(QtWidgets.QAbstractItemView.NoEditTriggers)
        hh = self.table.horizontalHeader()
        hh.setSectionResizeMode(QtWidgets.QHeaderView.ResizeToContents)
        hh.setSectionResizeMode(0, QtWidgets.QHeaderView.Stretch)
        self.summary = QtWidgets.QLabel("")
        self.summary.setWordWrap(True)
        self.open_button = QtWidgets.QPushButton("Open folder")
        self.open_button.clicked.connect(self.open_folder)
        self.remove_button = QtWidgets.QPushButton("Remove selected…")
        self.remove_button.clicked.connect(lambda: self.remove_selected())
        close = QtWidgets.QPushButton("Close")
        close.clicked.connect(self.accept)
        buttons = QtWidgets.QHBoxLayout()
        buttons.addWidget(self.open_button)
        buttons.addWidget(self.remove_button)
        buttons.addStretch(1)
        buttons.addWidget(close)
        lay = QtWidgets.QVBoxLayout(self)
        lay.addWidget(QtWidgets.QLabel(f"Sessions in {self.folder}"))
        lay.addWidget(self.table, 1)
        lay.addWidget(self.summary)
        lay.addLayout(buttons)
        self.resize(820, 420)
        self.reload()

    def reload(self) -> None:
        self.files = session_store.session_files(self.folder)
        self.table.setRowCount(len(self.files))
        for r, f in enumerate(self.files):
            cells = (f["path"].name, f["board"], human_size(f["size"]),
                     time.strftime("%Y-%m-%d %H:%M", time.localtime(f["modified"])), f["state"])
            for c, text in enumerate(cells):
                item = QtWidgets.QTableWidgetItem(text)
                if c == 2:
                    item.setTextAlignment(QtCore.Qt.AlignRight | QtCore.Qt.AlignVCenter)
                item.setToolTip(str(f["path"]))
                self.table.setItem(r, c, item)
        total = sum(f["size"] for f in self.files)
        self.summary.setText(f"{len(self.files)} session files, {human_size(total)}" if self.files else
                             "no session files yet")
        self.remove_button.setEnabled(bool(self.files))

    def selected(self) -> list[Path]:
        rows = sorted({i.row() for i in self.table.selectedIndexes()})
        return [self.files[r]["path"] for r in rows]

    @QtCore.Slot()
    def open_folder(self) -> bool:
        self.folder.mkdir(parents=True, exist_ok=True)
        return QtGui.QDesktopServices.openUrl(QtCore.QUrl.fromLocalFile(str(self.folder)))

    def remove_selected(self, confirm: bool = True) -> list[Path]:
        """Remove the selected files (after a question when ``confirm``); returns those removed."""
        paths = self.selected()
        if not paths:
            self.summary.setText("select the session files to remove")
            return []
        size = sum(f["size"] for f in self.files if f["path"] in paths)
        if confirm:
            answer = QtWidgets.QMessageBox.question(
                self, "Remove session files?",
                f"Remove {len(paths)} session file(s), {human_size(size)}? Their rests cannot be replayed or "
                "recovered afterwards (exported calibrations are not affected).")
            if answer != QtWidgets.QMessageBox.Yes:
                return []
        removed, kept = session_store.remove_session_files(paths)
        self.reload()
        text = f"removed {len(removed)} file(s)"
        if kept:
            text += "; kept: " + "; ".join(kept)
        self.summary.setText(text + f". {self.summary.text()}")
        return removed


__all__ = ["SessionFilesDialog", "human_size"]
