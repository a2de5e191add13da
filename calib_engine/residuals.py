"""The calibration residual, its analytic Jacobian and its propagated variance.

For pose k with mean ybar_k: ``r_k = |S (ybar_k - b)| - g``. Treating the unknown gravity
direction of each pose as a nuisance parameter and eliminating it leaves exactly this one
scalar equation per pose, whose noise is ``sigma_k^2 = u_k^T S Sigma_k S^T u_k`` with
``u_k = S (ybar_k - b) / |S (ybar_k - b)|`` and Sigma_k the covariance of ybar_k.
"""

from __future__ import annotations

import numpy as np

from .models import theta_to_sb


def residuals(theta: np.ndarray, means: np.ndarray, gravity: float = 1.0) -> np.ndarray:
    """r_k = |S (ybar_k - b)| - gravity for every pose mean (K, 3)."""
    s, b = theta_to_sb(theta)
    return np.linalg.norm((means - b) @ s.T, axis=1) - gravity


def residuals_and_jacobian(
    theta: np.ndarray, means: np.ndarray, gravity: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Residuals (K,), their Jacobian d r / d theta (K, 9) and the unit vectors u_k (K, 3)."""
    s, b = theta_to_sb(theta)
    v = means - b  # (K, 3)
    w = v @ s.T
    norm = np.linalg.norm(w, axis=1)
    u = w / norm[:, None]
    jac = np.empty((len(means), 9))
    jac[:, 0] = u[:, 0] * v[:, 0]
    jac[:, 1] = u[:, 1] * v[:, 1]
    jac[:, 2] = u[:, 2] * v[:, 2]
    jac[:, 3] = u[:, 0] * v[:, 1] + u[:, 1] * v[:, 0]
    jac[:, 4] = u[:, 0] * v[:, 2] + u[:, 2] * v[:, 0]
    jac[:, 5] = u[:, 1] * v[:, 2] + u[:, 2] * v[:, 1]
    jac[:, 6:9] = -(u @ s)  # d|S v|/db = -u^T S
    return norm - gravity, jac, u


def residual_variances(theta: np.ndarray, means: np.ndarray, mean_covs: np.ndarray) -> np.ndarray:
    """sigma_k^2 = u_k^T S Sigma_k S^T u_k: the variance each pose's noise gives its residual."""
    s, b = theta_to_sb(theta)
    w = (means - b) @ s.T
    u = w / np.linalg.norm(w, axis=1)[:, None]
    n = u @ s  # n_k = S^T u_k, as rows
    return np.einsum("ki,kij,kj->k", n, mean_covs, n)
