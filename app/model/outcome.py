"""One solver's outcome, and the call that turns any failure into text for the user (no Qt).

The window's worker threads (app.gui.solve_worker) and the jig run solves through
``solve_outcome``, so a calibration error comes back as the engine's reason and advice, and an
engine bug as a sentence pointing to the log, never as a traceback.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from app.model.logfile import LOGGER, log_path
from calib_engine.support.errors import CalibrationError


@dataclass
class SolveOutcome:
    """One solver's result, or why there is none.

    ``residuals`` are |a| - g per pose of ``pose_index`` (indices into the full pose list, the
    enabled ones only), in the calibration's output units; ``history`` the cost per iteration.
    """

    method: str
    calibration: object | None = None
    error: str | None = None
    advice: str = ""
    history: list[float] = field(default_factory=list)
    residuals: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pose_index: list[int] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.calibration is not None


def solve_outcome(method: str, solve_fn, *args, **kwargs) -> SolveOutcome:
    """Run ``solve_fn(method, *args, **kwargs) -> SolveOutcome``, turning any failure into text."""
    t0 = time.perf_counter()
    try:
        out = solve_fn(method, *args, **kwargs)
    except CalibrationError as e:
        out = SolveOutcome(method=method, error=e.reason, advice=e.advice)
    except Exception as e:  # an engine bug must reach the user as a sentence, and the log in full
        logging.getLogger(LOGGER).exception("solve with %s failed", method)
        out = SolveOutcome(method=method, error=f"{type(e).__name__}: {e}",
                           advice=f"this is a bug in AccelCal; the details are in {log_path()}")
    out.seconds = time.perf_counter() - t0
    return out
