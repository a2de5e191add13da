"""The desktop session without its widgets (Qt-free): the board session and its verdicts, the
jig of several boards, the backend that calls the engine and the device layer, the acquisition
thread, device-error advice, the session store and log file.

Testable with no display. May import: ``calib_engine``, ``devices``; never PySide6 or pyqtgraph.
"""
