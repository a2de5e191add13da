"""Solving off the GUI thread: a QRunnable that calls the pure engine and hands back outcomes.

The worker never touches a widget. Its ``finished`` signal lives on a small QObject created in
the GUI thread and must be connected to a ``@Slot`` method of a GUI-thread QObject (a lambda
would run in the worker thread, PRACTICES.md). Errors come back as text, never as tracebacks.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
from PySide6 import QtCore

from calib_engine.errors import CalibrationError

from .logfile import LOGGER, log_path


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


class _Signals(QtCore.QObject):
    finished = QtCore.Signal(int, object)  # job id, list[SolveOutcome]


class SolveJob(QtCore.QRunnable):
    """Solve with each of ``methods`` in turn; emits ``signals.finished(job_id, outcomes)``."""

    def __init__(self, job_id: int, methods: list[str], solve_fn, *args, **kwargs):
        super().__init__()
        self.setAutoDelete(False)  # the controller holds the job until its result arrives
        self.job_id = job_id
        self.methods = list(methods)
        self.solve_fn = solve_fn
        self.args = args
        self.kwargs = kwargs
        self.signals = _Signals()

    def run(self) -> None:  # runs in a QThreadPool thread
        outcomes = [solve_outcome(m, self.solve_fn, *self.args, **self.kwargs) for m in self.methods]
        self.signals.finished.emit(self.job_id, outcomes)


class CallJob(QtCore.QRunnable):
    """Run one engine call off the GUI thread (e.g. re-reading a whole session file).

    Emits ``signals.finished(job_id, (result, None))``, or ``(None, message)`` when it failed.
    """

    def __init__(self, job_id: int, fn, *args, **kwargs):
        super().__init__()
        self.setAutoDelete(False)  # the controller holds the job until its result arrives
        self.job_id = job_id
        self.fn = fn
        self.args = args
        self.kwargs = kwargs
        self.signals = _Signals()

    def run(self) -> None:  # runs in a QThreadPool thread
        try:
            result = (self.fn(*self.args, **self.kwargs), None)
        except Exception as e:  # a bad file is a sentence for the user
            result = (None, str(e))
        self.signals.finished.emit(self.job_id, result)
