"""The GUI's log file: where tracebacks go, since ``accelcal-gui`` has no console on Windows.

Workers log unexpected errors with ``logging`` (full traceback); the user sees a sentence in
the window that points here. ``$ACCELCAL_LOG`` overrides the location.
"""

from __future__ import annotations

import logging
import logging.handlers
from pathlib import Path

from calib_engine.support.paths import user_path

LOGGER = "accelcal"


def log_path() -> Path:
    return user_path("state", "accelcal-gui.log", "ACCELCAL_LOG")


def start_logging() -> Path | None:
    """Send the ``accelcal`` logger to a rotating file (1 MB x 3); None when it cannot be opened."""
    path = log_path()
    logger = logging.getLogger(LOGGER)
    if any(isinstance(h, logging.handlers.RotatingFileHandler) for h in logger.handlers):
        return path
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handler = logging.handlers.RotatingFileHandler(path, maxBytes=1 << 20, backupCount=3, encoding="utf-8")
    except OSError:
        return None
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    return path
