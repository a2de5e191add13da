"""Export: write the calibration in any of the engine's formats, remembering the folder, and
add it to the device's history.

Files are named ``<device>-<date>.<suffix>`` in the chosen folder (or picked one by one with
"Save as…"); every write goes through ``calib_engine.exporters.export`` (atomic). What a format
drops or converts (its warnings) is shown, not hidden.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from PySide6 import QtCore, QtWidgets

DEFAULT_CHECKED = ("json", "header")


def default_stem(cal) -> str:
    """``<device>-<YYYYmmdd-HHMMSS>`` from the calibration's device id (or 'accel')."""
    dev = ""
    if cal is not None and isinstance(cal.device, dict):
        dev = str(cal.device.get("id") or cal.device.get("name") or "")
    safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in dev).strip("_") or "accel"
    return f"{safe}-{time.strftime('%Y%m%d-%H%M%S')}"


class ExportPanel(QtWidgets.QWidget):
    """Format checkboxes, a folder, Export / Save as… / Save to history."""

    exported = QtCore.Signal(str)  # a sentence for the message bar
    historyRequested = QtCore.Signal()

    def __init__(self, formats: dict, settings, parent: QtWidgets.QWidget | None = None):
        super().__init__(parent)
        self.formats = formats
        self.settings = settings
        self.calibration = None
        self.last_results: list = []
        self.boxes: dict[str, QtWidgets.QCheckBox] = {}
        grid = QtWidgets.QGridLayout()
        for r, (name, fmt) in enumerate(formats.items()):
            box = QtWidgets.QCheckBox(f"{name} ({fmt.suffix})")
            box.setChecked(name in DEFAULT_CHECKED)
            box.setToolTip(fmt.description)
            desc = QtWidgets.QLabel(fmt.description)
            desc.setWordWrap(True)
            desc.setStyleSheet("color: palette(mid);")
            grid.addWidget(box, r, 0)
            grid.addWidget(desc, r, 1)
            self.boxes[name] = box
        self.folder = QtWidgets.QLineEdit(settings.folder("export", str(Path.home())))
        browse = QtWidgets.QToolButton(text="…")
        browse.setToolTip("Choose the export folder")
        browse.clicked.connect(self._browse)
        self.export_button = QtWidgets.QPushButton("Export selected")
        self.export_button.setToolTip("Write the selected formats into the folder (Ctrl+E)")
        self.export_button.clicked.connect(self.export_selected)
        self.save_as_button = QtWidgets.QPushButton("Save as…")
        self.save_as_button.clicked.connect(self.export_dialog)
        self.history_button = QtWidgets.QPushButton("Save to device history")
        self.history_button.setToolTip("Keep this calibration in the device's history (Ctrl+H)")
        self.history_button.clicked.connect(self.historyRequested)
        self.result = QtWidgets.QLabel("solve first: nothing to export yet")
        self.result.setWordWrap(True)
        self.result.setTextInteractionFlags(QtCore.Qt.TextSelectableByMouse)
        folder_row = QtWidgets.QHBoxLayout()
        folder_row.addWidget(QtWidgets.QLabel("folder"))
        folder_row.addWidget(self.folder, 1)
        folder_row.addWidget(browse)
        buttons = QtWidgets.QHBoxLayout()
        buttons.addWidget(self.export_button)
        buttons.addWidget(self.save_as_button)
        buttons.addStretch(1)
        buttons.addWidget(self.history_button)
        lay = QtWidgets.QVBoxLayout(self)
        lay.addWidget(QtWidgets.QLabel("<b>Export the calibration</b>"))
        lay.addLayout(grid)
        lay.addLayout(folder_row)
        lay.addLayout(buttons)
        lay.addWidget(self.result)
        lay.addStretch(1)
        self.set_calibration(None)

    def set_calibration(self, cal) -> None:
        self.calibration = cal
        for w in (self.export_button, self.save_as_button, self.history_button):
            w.setEnabled(cal is not None)
        if cal is None:
            self.result.setText("solve first: nothing to export yet")
        elif not self.last_results:
            verdict = "passed" if cal.passed else "FAILED its quality gates"
            self.result.setText(f"ready: {cal.solver.get('name', '?')} calibration, {verdict}")

    @QtCore.Slot()
    def _browse(self) -> None:
        folder = QtWidgets.QFileDialog.getExistingDirectory(self, "Export folder", self.folder.text())
        if folder:
            self.folder.setText(folder)

    def selected(self) -> list[str]:
        return [n for n, b in self.boxes.items() if b.isChecked()]

    def export_to(self, fmt: str, path: str | os.PathLike):
        """Write one format to ``path``; returns the engine's ExportResult (raises on failure)."""
        from calib_engine.exporters import export

        if self.calibration is None:
            raise ValueError("there is no calibration to export yet: solve first")
        res = export(self.calibration, fmt, path)
        self.settings.set_folder("export", str(Path(path).parent))
        return res

    @QtCore.Slot()
    def export_selected(self) -> list:
        """Write every checked format into the folder; failures are reported per format."""
        if self.calibration is None:
            return []
        folder = Path(self.folder.text()).expanduser()
        stem = default_stem(self.calibration)
        done, lines = [], []
        for name in self.selected():
            path = folder / f"{stem}{self.formats[name].suffix}"
            try:
                res = self.export_to(name, path)
            except Exception as e:  # a format that cannot carry this calibration says why
                lines.append(f"✘ {name}: {e}")
                continue
            done.append(res)
            warn = f" ({'; '.join(res.warnings)})" if res.warnings else ""
            lines.append(f"✔ {name}: {res.path}{warn}")
        self.last_results = done
        self.result.setText("\n".join(lines) or "tick at least one format")
        if done:
            self.exported.emit(f"Exported {len(done)} file(s) to {folder}")
        return done

    @QtCore.Slot()
    def export_dialog(self) -> None:
        if self.calibration is None:
            return
        filters = ";;".join(f"{n} (*{f.suffix})" for n, f in self.formats.items())
        start = str(Path(self.folder.text()) / (default_stem(self.calibration) + ".json"))
        path, chosen = QtWidgets.QFileDialog.getSaveFileName(self, "Export the calibration", start, filters)
        if not path:
            return
        name = chosen.split(" ")[0] if chosen else "json"
        try:
            res = self.export_to(name, path)
        except Exception as e:
            self.result.setText(f"✘ {name}: {e}")
            return
        self.folder.setText(str(Path(path).parent))
        self.result.setText(f"✔ {name}: {res.path}")
        self.exported.emit(f"Exported {name} to {res.path}")
