"""What a scale-and-offset-only format keeps of a full calibration, and what it costs.

ArduPilot's and PX4's accelerometer parameters hold ``a = diag(s) (y - o)``: three scales and
three offsets, no cross-axis terms. Two such models can stand in for ``a = S (y - b)``:

* ``symmetric-diagonal``: the diagonal of the symmetric gauge S (the gauge without a rotation
  part) with the same offsets. What is dropped is S's off-diagonal (sxy, sxz, syz); the worst
  error this leaves at 1 g, over every orientation, is ``g * ||I - D S^-1||_2`` (a = S v with
  |a| = g, so the error (S - D) v = (I - D S^-1) a).
* ``direct``: the diagonal model fitted on the calibration's own rests (``solvers.solve`` with
  model "diagonal" on the pose means in the file, unweighted: it minimises the very RMS the
  choice is judged by), which lets the scales and offsets absorb part of what the dropped
  terms did.

``best_diagonal_fit`` computes both and keeps the one whose |a| - g on those rests has the
smaller RMS (what a scale+offset consumer will see at rest), reporting both RMS values.
A calibration fitted with ``--model diagonal`` is already such a model: nothing is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calib_engine.fit import models
from calib_engine.calibration.result import Calibration
from calib_engine.poses import stack
from calib_engine.fit.solvers import solve

SYMMETRIC_DIAGONAL = "symmetric-diagonal"
DIRECT = "direct"
SOURCES = {SYMMETRIC_DIAGONAL: "the diagonal of the symmetric S", DIRECT: "a direct diagonal fit on the rests"}


@dataclass
class DiagonalFit:
    scale: np.ndarray  # (3,) multiplied after subtracting the offset
    offset: np.ndarray  # (3,) subtracted from the raw reading
    dropped: dict[str, float]  # the symmetric-gauge cross-axis terms left out (empty: none were fitted)
    max_error: float  # worst |a_full - a_diag| at 1 g, in the calibration's output units
    source: str = SYMMETRIC_DIAGONAL  # which candidate this is (SOURCES)
    rms_rests: dict[str, float] = field(default_factory=dict)  # RMS of |a| - g on the rests, per candidate
    rests: int = 0  # how many rests rms_rests was measured on

    def warning(self, units: str, fmt: str) -> str:
        if self.dropped:
            terms = ", ".join(f"{k}={v:+.6g}" for k, v in self.dropped.items())
            text = (f"{fmt} has no cross-axis terms: dropped {terms} (symmetric gauge); "
                    f"the exported scale+offset model is off by up to {self.max_error:.3g} {units} at 1 g")
        else:
            text = (f"{fmt} has no cross-axis terms: this calibration is the diagonal model (scales and "
                    "offsets only; its cross-axis terms were not fitted and are unknown)")
        return text + self.choice(units)

    def choice(self, units: str) -> str:
        """'; scales and offsets from ... (RMS of |a| - g on the 14 rests: ...)' or '' without a comparison."""
        if len(self.rms_rests) < 2:
            return ""
        both = ", ".join(f"{SOURCES[k]} {v:.3g} {units}" for k, v in self.rms_rests.items())
        return f"; scales and offsets from {SOURCES[self.source]} (RMS of |a| - g on the {self.rests} rests: {both})"


def diagonal_fit(cal: Calibration) -> DiagonalFit:
    """The diagonal of the symmetric S, with the calibration's offsets (nothing refitted)."""
    s = models.to_symmetric(cal.matrix)
    d = np.diag(np.diag(s))
    g = float(cal.gravity) if cal.gravity else 1.0
    err = g * float(np.linalg.norm(np.eye(3) - d @ np.linalg.inv(s), 2))
    dropped = {} if cal.model == "diagonal" else {"sxy": float(s[0, 1]), "sxz": float(s[0, 2]), "syz": float(s[1, 2])}
    return DiagonalFit(scale=np.diag(s).copy(), offset=np.asarray(cal.offset, float).copy(), dropped=dropped, max_error=err)


def rest_rms(scale: np.ndarray, offset: np.ndarray, means: np.ndarray, gravity: float) -> float:
    """RMS over rests of |diag(scale) (ybar - offset)| - gravity."""
    r = np.linalg.norm((means - offset) * scale, axis=1) - gravity
    return float(np.sqrt(np.mean(r * r)))


def _worst_error(cal: Calibration, scale: np.ndarray, offset: np.ndarray, points: int = 4000) -> float:
    """Largest |a_full - a_diag| over orientations at 1 g (a dense spiral of directions)."""
    g = float(cal.gravity) if cal.gravity else 1.0
    k = np.arange(points) + 0.5
    z = 1 - 2 * k / points
    phi = np.pi * (1 + 5**0.5) * k
    a = g * np.column_stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z])
    raw = models.invert(cal.matrix, cal.offset, a)
    return float(np.max(np.linalg.norm((raw - offset) * scale - a, axis=1)))


def best_diagonal_fit(cal: Calibration) -> DiagonalFit:
    """The better scale+offset model for this calibration: the diagonal of S or a direct diagonal
    fit on its rests, whichever leaves the smaller RMS of |a| - g on those rests.

    Without at least 6 usable rests (or when the direct fit fails) it is the diagonal of S.
    The rests are the file's pose means, in the calibration's input units.
    """
    base = diagonal_fit(cal)
    used = [p for p in cal.poses if p.enabled and np.all(np.isfinite(p.mean))]
    if cal.model == "diagonal" or len(used) < len(models.DIAGONAL_PARAM_NAMES):
        return base
    if not any(base.dropped.values()):  # nothing is dropped: the consumer applies exactly this calibration
        return base
    means, covs = stack(used)
    g = float(cal.gravity) if cal.gravity else 1.0
    init = models.sb_to_theta(np.diag(base.scale), base.offset)
    try:  # unweighted (lm): the fit that minimises exactly the RMS this choice is judged by
        res = solve(means, covs, method="lm", gravity=g, init=init, model="diagonal")
    except (ValueError, np.linalg.LinAlgError):
        return base
    scale, offset = np.diag(res.matrix).copy(), res.offset.copy()
    if not (res.converged and np.all(np.isfinite(scale)) and np.all(np.isfinite(offset))):
        return base
    rms = {SYMMETRIC_DIAGONAL: rest_rms(base.scale, base.offset, means, g), DIRECT: rest_rms(scale, offset, means, g)}
    base.rms_rests, base.rests = rms, len(used)
    if rms[DIRECT] >= rms[SYMMETRIC_DIAGONAL]:
        return base
    return DiagonalFit(scale=scale, offset=offset, dropped=base.dropped, max_error=_worst_error(cal, scale, offset),
                       source=DIRECT, rms_rests=rms, rests=len(used))


def unknown_cross_axis(cal: Calibration, where: str) -> str | None:
    """What a full-matrix format (C header, ROS yaml, imu_tk) must say of a diagonal calibration:
    the cross-axis terms its matrix holds as 0 were never fitted, so they are unknown, not zero;
    None for a calibration that fitted them. ``where`` names the numbers in the format."""
    if not cal.is_diagonal:
        return None
    return (f"diagonal model: only the 3 scales and 3 offsets were fitted; the cross-axis terms ({where}) are "
            "UNKNOWN and written as 0, not measured as 0 (calibrate with 12 or more directions for them)")
