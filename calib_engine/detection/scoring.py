"""How consistently a candidate set of rests fits one calibration: the offline sweep's score."""

from __future__ import annotations

import numpy as np
from calib_engine.coverage import MERGE_DEG, distinct_directions, unit_directions


# Scoring solves converge in 2-6 iterations on every real recording; one that has not in 20
# will not (box faces only: the cross-axis terms are undetermined, and 100 iterations of step
# halvings cost 5x the whole detection of an accepted session), so the ellipsoid score stands in.
SCORE_MAX_ITER = 20


# Rests within this angle count as one direction (the one definition, coverage.MERGE_DEG); with
# fewer than 9 distinct ones the solve is not even tried (it cannot determine 9 parameters).
SCORE_DISTINCT_DEG = MERGE_DEG


def consistency(means: np.ndarray) -> tuple[float, str]:
    """How well rest means (K, 3), in any units, fit one 9-parameter calibration.

    A Gauss-Newton solve with |a| = 1 (so residuals are fractions of g whatever the units);
    the score is the residual standard deviation sqrt(sum r^2 / (K - 9)). If the solve cannot
    run (fewer than 9 distinct directions) or converge in SCORE_MAX_ITER iterations, the algebraic ellipsoid fit's residual stands in
    (about twice the norm error, halved). Returns (score, method).
    """
    means = np.asarray(means, float)
    k = len(means)
    if k <= 9:
        return float("nan"), "none"
    from calib_engine.fit.solvers import solve

    centre = 0.5 * (means.max(axis=0) + means.min(axis=0))  # rough: the bias, in any units
    try:
        if distinct_directions(unit_directions(means - centre), SCORE_DISTINCT_DEG, at_most=9) < 9:
            raise ValueError("fewer than 9 distinct directions: the 9 parameters are not determined")
        res = solve(means, None, method="gn", max_iter=SCORE_MAX_ITER)
        if res.converged and np.all(np.isfinite(res.residuals)):
            return float(np.sqrt(np.sum(res.residuals**2) / (k - 9))), "gn"
    except (ValueError, np.linalg.LinAlgError):
        pass
    centre = means.mean(axis=0)
    spread = float(np.sqrt(np.mean(np.sum((means - centre) ** 2, axis=1)))) or 1.0
    y = (means - centre) / spread
    x_, y_, z_ = y.T
    design = np.column_stack([x_ * x_, y_ * y_, z_ * z_, 2 * x_ * y_, 2 * x_ * z_, 2 * y_ * z_, 2 * x_, 2 * y_, 2 * z_])
    coef, *_ = np.linalg.lstsq(design, np.ones(k), rcond=None)
    r = design @ coef - 1.0
    return float(0.5 * np.sqrt(np.sum(r * r) / (k - 9))), "ellipsoid"
