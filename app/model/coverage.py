"""The geometry the coverage views draw, taken from ``calib_engine.coverage`` (no Qt here).

Views need the equal-area map (projection, its inverse for clicks, region outlines, axis
labels) and the region of any direction (for the 3D mesh's faces); all of it is the engine's,
this class only gathers it once and adds the inverse projection used to turn a click on the map
into a direction for the simulated board.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from calib_engine import coverage


class CoverageGeometry:
    """Regions and the 2D equal-area map of ``calib_engine.coverage``, ready to draw."""

    def __init__(self, outline_step_deg: float = 3.0):
        self.n_regions = coverage.N_REGIONS
        self._step_deg = outline_step_deg
        o = coverage.MAP_DISC_OFFSET
        self.extent = (-o - 1.2, o + 1.2, -1.45, 1.2)
        marks = coverage.map_axis_markers()
        # Rim labels just outside each disc (so they never hide a dot), the disc names below.
        labels = []
        for name, (x, y) in marks.items():
            if name in ("+Z", "-Z"):
                continue
            axis, disc = name.split(" ")
            cx = -o if disc == "(N)" else o
            if (disc == "(N)" and axis == "+X") or (disc == "(S)" and axis == "-X"):
                continue  # the two discs touch there: one label for the pair would be ambiguous
            labels.append((axis, (cx + 1.13 * (x - cx), 1.13 * y)))
        labels.append(("+Z up half", (-o, -1.32)))
        labels.append(("−Z up half", (o, -1.32)))
        self.labels = labels

    @cached_property
    def outlines(self):
        """The regions' outlines on the map (computed when a view first draws them)."""
        return coverage.region_outlines(self._step_deg)

    @cached_property
    def outline_curves(self):
        """The regions' outlines on the unit sphere, for the 3D view."""
        return coverage.region_outlines_3d(self._step_deg)

    @staticmethod
    def region_of(directions: np.ndarray) -> np.ndarray:
        return coverage.region_of(directions)

    @staticmethod
    def project(directions: np.ndarray) -> np.ndarray:
        return coverage.project_equal_area(directions)

    @staticmethod
    def unproject(xy: np.ndarray) -> np.ndarray | None:
        """The unit direction at map point ``xy``, or None outside both discs.

        Inverse of the per-hemisphere Lambert projection: in a disc, r^2 = 1 - |z| and
        (u_x, u_y) = (x, y) * sqrt(2 - r^2).
        """
        o = coverage.MAP_DISC_OFFSET
        x, y = float(xy[0]), float(xy[1])
        for cx, sign in ((-o, 1.0), (o, -1.0)):
            dx, dy = x - cx, y
            r2 = dx * dx + dy * dy
            if r2 <= 1.0:
                k = np.sqrt(2.0 - r2)
                d = np.array([dx * k, dy * k, sign * (1.0 - r2)])
                return d / np.linalg.norm(d)
        return None
