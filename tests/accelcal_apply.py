"""Run the real ``accelcal apply`` command on raw readings: the reference every firmware path is checked against."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np

from calib_engine.calibration.result import Calibration
from calib_engine.sessions.reader import read_session

ROOT = Path(__file__).resolve().parents[1]


def accelcal_apply(cal: Calibration, raw: np.ndarray, work: Path) -> np.ndarray:
    """``accelcal apply`` of ``cal`` to the readings ``raw`` (n x 3, in the calibration's input units)."""
    work.mkdir(parents=True, exist_ok=True)
    cal_path, session, out = work / "cal.json", work / "raw.csv", work / "calibrated.csv"
    cal.save(cal_path)
    rows = "".join(f"{0.001 * k:.3f},{r[0]!r},{r[1]!r},{r[2]!r}\n" for k, r in enumerate(np.asarray(raw).tolist()))
    session.write_text("t,ax,ay,az\n" + rows)
    units = ["--units", cal.input_units] + (["--lsb-per-g", repr(float(cal.lsb_per_g))] if cal.lsb_per_g else [])
    subprocess.run([sys.executable, "-m", "app", "apply", str(cal_path), str(session), "--out", str(out), "--overwrite",
                    *units], check=True, capture_output=True, text=True, cwd=ROOT)
    with warnings.catch_warnings():  # readings at the rails are far from 1 g, which read_session remarks on
        warnings.simplefilter("ignore")
        return read_session(out).acc
