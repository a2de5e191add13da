"""Fisher information and the Cramer-Rao bound of the 9-parameter calibration.

Model: ybar_k = b + S^-1 g_k + e_k, e_k ~ N(0, Sigma_k), g_k an unknown unit vector (the pose's
gravity direction, 2 nuisance parameters each). Eliminating g_k (Schur complement) leaves, per
pose, the information carried by the one direction orthogonal to the tangent plane of the
ellipsoid: ``J_k^T J_k / sigma_k^2`` with J_k = d r_k / d theta and sigma_k^2 the propagated
residual variance (see residuals.py). So J^T W J evaluated at the true parameters *is* the
Fisher information, and a GNLS estimator whose weights converge to 1/sigma_k^2 attains the bound.
The diagonal model (6 parameters, cross-axis terms not in the model) has the same per-pose
information restricted to its own parameters: the Jacobian's columns [sx, sy, sz, bx, by, bz].
"""

from __future__ import annotations

import numpy as np

from calib_engine.fit.models import free_index, theta_to_sb
from calib_engine.fit.residuals import evaluate, jacobian, variances_at


def information_matrix(theta: np.ndarray, means: np.ndarray, mean_covs: np.ndarray,
                       model: str = "symmetric") -> np.ndarray:
    """Fisher information (9, 9), or (6, 6) for model "diagonal", from poses with these means
    and mean covariances.

    ``theta`` is the 9-vector (for "diagonal" its cross-axis terms are zero, as the model holds
    them). ``means`` may be the noise-free readings at the true theta (for a bound) or measured
    means (for the estimate's own information); only the directions they imply matter.
    """
    ev = evaluate(np.asarray(theta, dtype=float), np.asarray(means, dtype=float))
    jac = jacobian(ev, free_index(model))
    var = variances_at(ev, np.asarray(mean_covs, dtype=float))
    return (jac / var[:, None]).T @ jac


def crlb(theta: np.ndarray, means: np.ndarray, mean_covs: np.ndarray, model: str = "symmetric") -> np.ndarray:
    """Cramer-Rao bound: the smallest covariance any unbiased estimator of the model's
    parameters (9, or 6 for "diagonal") can have.

    Raises numpy.linalg.LinAlgError when the poses cannot identify all of them.
    """
    info = information_matrix(theta, means, mean_covs, model)
    n = len(info)
    if np.linalg.matrix_rank(info, tol=1e-12 * np.abs(info).max()) < n:
        raise np.linalg.LinAlgError(f"Fisher information is singular: the poses do not identify all {n} parameters")
    return np.linalg.inv(info)


def ideal_means(theta: np.ndarray, directions: np.ndarray, gravity: float = 1.0) -> np.ndarray:
    """The noise-free raw means ybar_k = b + S^-1 (gravity * g_k) a sensor with theta reads."""
    s, b = theta_to_sb(theta)
    d = np.asarray(directions, dtype=float)
    d = d / np.linalg.norm(d, axis=1)[:, None]
    return np.linalg.solve(s, (gravity * d).T).T + b
