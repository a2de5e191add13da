"""How region counts and markers are coloured, shared by the 3D sphere and the 2D map."""

from __future__ import annotations

import numpy as np

# RGBA in 0..1: empty region, one rest, two or more rests (covered well).
EMPTY = np.array([0.80, 0.82, 0.86, 1.0])
ONE = np.array([0.55, 0.80, 0.62, 1.0])
MANY = np.array([0.10, 0.58, 0.36, 1.0])
REST_MARKER = (0.05, 0.25, 0.65, 1.0)
CURSOR = (0.90, 0.20, 0.10, 1.0)
GUIDE = (0.95, 0.60, 0.00, 1.0)


def count_colours(counts: np.ndarray) -> np.ndarray:
    """RGBA (R, 4) floats for regions holding ``counts`` accepted rests each."""
    counts = np.asarray(counts)
    out = np.empty((len(counts), 4))
    out[:] = EMPTY
    out[counts == 1] = ONE
    out[counts >= 2] = MANY
    return out


def to_qcolor_tuple(rgba) -> tuple[int, int, int, int]:
    """0..1 RGBA -> 0..255 ints (what pyqtgraph brushes take)."""
    return tuple(int(round(255 * float(c))) for c in rgba)  # type: ignore[return-value]
