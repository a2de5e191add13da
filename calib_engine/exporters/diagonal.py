"""What a scale-and-offset-only format keeps of a full calibration, and what it costs.

ArduPilot's and PX4's accelerometer parameters hold ``a = diag(s) (y - o)``: three scales and
three offsets, no cross-axis terms. The closest such model to ``a = S (y - b)`` is the diagonal of
the symmetric gauge S (the gauge without a rotation part) with the same offsets. What is dropped
is S's off-diagonal (sxy, sxz, syz); the worst error this leaves at 1 g, over every orientation,
is ``g * ||I - D S^-1||_2`` (a = S v with |a| = g, so the error (S - D) v = (I - D S^-1) a).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import models
from ..calibration import Calibration


@dataclass
class DiagonalFit:
    scale: np.ndarray  # (3,) multiplied after subtracting the offset
    offset: np.ndarray  # (3,) subtracted from the raw reading
    dropped: dict[str, float]  # the symmetric-gauge cross-axis terms left out
    max_error: float  # worst |a_full - a_diag| at 1 g, in the calibration's output units

    def warning(self, units: str, fmt: str) -> str:
        terms = ", ".join(f"{k}={v:+.6g}" for k, v in self.dropped.items())
        return (
            f"{fmt} has no cross-axis terms: dropped {terms} (symmetric gauge); "
            f"the exported scale+offset model is off by up to {self.max_error:.3g} {units} at 1 g"
        )


def diagonal_fit(cal: Calibration) -> DiagonalFit:
    s = models.to_symmetric(cal.matrix)
    d = np.diag(np.diag(s))
    g = float(cal.gravity) if cal.gravity else 1.0
    err = g * float(np.linalg.norm(np.eye(3) - d @ np.linalg.inv(s), 2))
    dropped = {"sxy": float(s[0, 1]), "sxz": float(s[0, 2]), "syz": float(s[1, 2])}
    return DiagonalFit(scale=np.diag(s).copy(), offset=np.asarray(cal.offset, float).copy(), dropped=dropped, max_error=err)
