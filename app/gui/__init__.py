"""The AccelCal desktop application (PySide6 + pyqtgraph).

Only ``accelcal gui`` imports this package, lazily: the command line and the engine stay
importable without Qt. Views here are thin: the numbers come from ``calib_engine`` and the
samples from ``devices``; the GUI thread only pulls, maps numbers to pixels and dispatches work.
"""
