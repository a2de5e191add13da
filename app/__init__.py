"""AccelCal application: the command line (Qt-free) and the PySide6 GUI (imported lazily)."""
