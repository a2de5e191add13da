"""The poses table: every accepted rest, its direction and its residual after the last fit.

A pose can be removed from the fit (and restored): the table only says which; the controller
keeps the poses and re-solves. Removed poses stay listed, greyed, so nothing is lost.
"""

from __future__ import annotations

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

COLUMNS = ("#", "time (s)", "length (s)", "N", "gravity direction", "residual", "used")


def describe_direction(d: np.ndarray) -> str:
    """Unit vector as numbers plus the axis closest to 'down', e.g. '+0.02 -0.71 +0.70 (+Z up)'.

    ``d`` is the measured acceleration direction: at rest the sensor reads +1 g on the axis that
    points up, so the dominant component names the axis pointing up.
    """
    d = np.asarray(d, float)
    i = int(np.argmax(np.abs(d)))
    sign = "+" if d[i] > 0 else "-"
    return f"{d[0]:+.2f} {d[1]:+.2f} {d[2]:+.2f}  ({sign}{'XYZ'[i]} up)"


class PosesTable(QtWidgets.QWidget):
    """Table of poses with Remove / Restore; emits ``enabledChanged(row, enabled)``."""

    enabledChanged = QtCore.Signal(int, bool)

    def __init__(self, parent: QtWidgets.QWidget | None = None):
        super().__init__(parent)
        self.table = QtWidgets.QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.verticalHeader().setVisible(False)
        self.table.setSelectionBehavior(QtWidgets.QAbstractItemView.SelectRows)
        self.table.setEditTriggers(QtWidgets.QAbstractItemView.NoEditTriggers)
        self.table.setAlternatingRowColors(True)
        hh = self.table.horizontalHeader()
        hh.setSectionResizeMode(QtWidgets.QHeaderView.ResizeToContents)
        hh.setSectionResizeMode(4, QtWidgets.QHeaderView.Stretch)
        self.remove_button = QtWidgets.QPushButton("Remove")
        self.remove_button.setToolTip("Leave the selected poses out of the fit (Del)")
        self.restore_button = QtWidgets.QPushButton("Restore")
        self.restore_button.setToolTip("Put the selected poses back into the fit")
        self.remove_button.clicked.connect(lambda: self._set_selected(False))
        self.restore_button.clicked.connect(lambda: self._set_selected(True))
        self.summary = QtWidgets.QLabel("no poses yet")
        bar = QtWidgets.QHBoxLayout()
        bar.addWidget(QtWidgets.QLabel("<b>Poses</b>"))
        bar.addWidget(self.summary, 1)
        bar.addWidget(self.remove_button)
        bar.addWidget(self.restore_button)
        lay = QtWidgets.QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        lay.addLayout(bar)
        lay.addWidget(self.table, 1)
        self._shown: list[tuple] = []  # what each row shows, to skip unchanged rows
        QtGui.QShortcut(QtGui.QKeySequence.Delete, self.table, activated=lambda: self._set_selected(False))

    def _set_selected(self, enabled: bool) -> None:
        rows = sorted({i.row() for i in self.table.selectedIndexes()})
        for r in rows:
            self.enabledChanged.emit(r, enabled)

    def set_poses(self, poses, residuals: dict[int, float] | None = None, unit_scale: float = 1.0,
                  residual_unit: str = "mg", directions=None) -> None:
        """Show ``poses`` (calib_engine Pose objects); ``residuals`` by pose index, in input units.

        ``unit_scale`` converts a residual to ``residual_unit`` (e.g. 1000 for g -> mg);
        ``directions`` (one unit vector per pose, as the controller derives them) say where
        gravity pointed (without them: each raw mean normalised, right for g and m/s^2 only).
        """
        residuals = residuals or {}
        grew = len(poses) > self.table.rowCount()
        self.table.setRowCount(len(poses))
        grey = self.palette().color(QtGui.QPalette.Disabled, QtGui.QPalette.Text)
        for r, p in enumerate(poses):
            if directions is not None:
                d = np.asarray(directions[r], float)
            else:
                m = np.asarray(p.mean, float)
                n = np.linalg.norm(m)
                d = m / n if n > 0 else m
            res = residuals.get(r)
            cells = (
                str(r + 1),
                f"{p.t_start:.1f}",
                f"{p.t_end - p.t_start:.1f}",
                str(p.n),
                describe_direction(d),
                "" if res is None or not np.isfinite(res) else f"{res * unit_scale:+.2f} {residual_unit}",
                "yes" if p.enabled else "removed",
            )
            key = (cells, p.enabled)
            if r < len(self._shown) and self._shown[r] == key:
                continue  # unchanged row: a long session re-draws only what changed
            for c, text in enumerate(cells):
                item = self.table.item(r, c)
                if item is None:
                    item = QtWidgets.QTableWidgetItem()
                    self.table.setItem(r, c, item)
                item.setText(text)
                if c in (0, 1, 2, 3, 5):
                    item.setTextAlignment(QtCore.Qt.AlignRight | QtCore.Qt.AlignVCenter)
                item.setForeground(grey if not p.enabled else self.palette().color(QtGui.QPalette.Text))
            if r < len(self._shown):
                self._shown[r] = key
            else:
                self._shown.append(key)
        del self._shown[len(poses):]
        used = sum(1 for p in poses if p.enabled)
        self.summary.setText(f"{used} used, {len(poses) - used} removed" if poses else "no poses yet")
        if grew:  # follow new rests, but never yank the view while the user reads old ones
            self.table.scrollToBottom()
