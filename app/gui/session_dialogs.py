"""The main window's session dialogs: open and replay a recording, recover a crashed session, the session files.

Cancel always cancels: a replay is started, and a crashed session opened or dismissed, only
when the technician says so.
"""

from __future__ import annotations

import os

from PySide6 import QtCore, QtWidgets


class SessionDialogs:
    """Mixed into :class:`app.gui.main_window.MainWindow` (uses its ``controller``, ``settings``,
    ``device_panel`` and ``messages``)."""

    @QtCore.Slot()
    def open_session_dialog(self) -> None:
        folder = self.settings.folder("sessions", str(self.controller.backend.sessions_dir))
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open a recorded session", folder,
                                                        "Sessions (*.csv *.txt *.tsv);;All files (*)")
        if path:
            self.settings.set_folder("sessions", os.path.dirname(path))
            speed = self._ask_speed()
            if speed is not None:  # Cancel cancels: nothing is replayed
                self.replay_session(path, speed)

    def _ask_speed(self) -> float | None:
        """The replay speed chosen, or None when the dialog was cancelled."""
        items = ["×1 (real time)", "×10", "as fast as possible"]
        item, ok = QtWidgets.QInputDialog.getItem(self, "Replay speed", "Replay the session at", items, 1, False)
        if not ok:
            return None
        return {0: 1.0, 1: 10.0, 2: 0.0}[items.index(item)]

    def replay_session(self, path: str, speed: float = 10.0) -> bool:
        """Replay ``path`` through the same pipeline (``speed`` 0: as fast as possible)."""
        self.device_panel.set_url(self.controller.backend.replay_url(path, speed))
        return self.controller.replay_session(path, speed)

    @QtCore.Slot()
    def on_replay_finished(self) -> None:
        self.messages.show_message("info", f"Replay finished: {len(self.controller.poses)} rests found. "
                                           "Solve (Ctrl+R) to calibrate from them.")

    @QtCore.Slot()
    def offer_recovery(self) -> bool:
        """Offer to open a session that a crash left open; True when one was opened."""
        from app.model import session_store

        crashed = session_store.crashed_sessions(self.controller.backend.sessions_dir)
        if not crashed:
            if self.sender() is self.act_recover:
                self.messages.show_message("info", "No interrupted session to recover.")
            return False
        path = crashed[0]
        box = QtWidgets.QMessageBox(self)
        box.setIcon(QtWidgets.QMessageBox.Question)
        box.setWindowTitle("Recover the last session?")
        box.setText(f"AccelCal was closed while recording\n{path}\n\nOpen it and find its rests again?")
        box.setStandardButtons(QtWidgets.QMessageBox.Open | QtWidgets.QMessageBox.Discard | QtWidgets.QMessageBox.Cancel)
        answer = box.exec()
        if answer == QtWidgets.QMessageBox.Cancel:
            return False
        session_store.dismiss(path)
        if answer == QtWidgets.QMessageBox.Open:
            self.controller.recover_session(str(path))
            s = self.controller.session
            url = self.controller.backend.url_of_file(str(path))
            if url:
                self._restore_device_settings(url)
            self.device_panel.set_board_id(s.board_id)
            return True
        return False

    @QtCore.Slot()
    def show_session_files(self) -> None:
        from app.gui.sessions_dialog import SessionFilesDialog

        dialog = self._sessions_dialog = SessionFilesDialog(self.controller.backend.sessions_dir, self)
        dialog.open()


__all__ = ["SessionDialogs"]
