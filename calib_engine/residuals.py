"""The calibration residual, its analytic Jacobian and its propagated variance.

For pose k with mean ybar_k: ``r_k = |S (ybar_k - b)| - g``. Treating the unknown gravity
direction of each pose as a nuisance parameter and eliminating it leaves exactly this one
scalar equation per pose, whose noise is ``sigma_k^2 = u_k^T S Sigma_k S^T u_k`` with
``u_k = S (ybar_k - b) / |S (ybar_k - b)|`` and Sigma_k the covariance of ybar_k.

The evaluation is split in two (``evaluate``, then ``jacobian`` of what it returned) so a solver
pays for the Jacobian only at the points it accepts, and never evaluates one point twice.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .models import matrix_of

# (u v^T).flatten() @ _PICK = [uxvx, uyvy, uzvz, uxvy + uyvx, uxvz + uzvx, uyvz + uzvy]
_ONES = np.ones(3)
_PICK = np.zeros((9, 6))
for _col, _cells in enumerate(((0,), (4,), (8,), (1, 3), (2, 6), (5, 7))):
    _PICK[list(_cells), _col] = 1.0


class Evaluation(NamedTuple):
    """What one residual evaluation leaves for the Jacobian and the weights at the same point."""

    r: np.ndarray  # (K,) residuals |S v_k| - gravity
    v: np.ndarray  # (K, 3) ybar_k - b
    u: np.ndarray  # (K, 3) unit vectors S v_k / |S v_k|
    s: np.ndarray  # (3, 3) S
    n: np.ndarray  # (K, 3) S u_k = d r_k / d ybar_k: the bias columns of the Jacobian (negated) and the noise's lever


def evaluate(theta: np.ndarray, means: np.ndarray, gravity: float = 1.0) -> Evaluation:
    """Residuals of theta on pose means (K, 3), with the intermediate vectors kept."""
    s = matrix_of(theta)
    v = means - theta[6:9]
    w = v @ s  # S is symmetric: v @ S.T == v @ S
    norm = np.sqrt((w * w) @ _ONES)
    u = w / norm[:, None]
    return Evaluation(norm - gravity, v, u, s, u @ s)


def jacobian(ev: Evaluation, free: np.ndarray | None = None, with_residuals: bool = False) -> np.ndarray:
    """d r / d theta (K, 9) at an evaluated point, or only the columns ``free``.

    d r_k / d S_ij = u_i v_j, so the six matrix columns are the outer products u_k v_k^T
    (flattened) times a constant 9x6 selection (sxy collects u_x v_y + u_y v_x, ...);
    d r_k / d b = -n_k. ``with_residuals`` appends r as a last column: then one product
    [J r]^T W [J r] holds J^T W J, J^T W r and r^T W r (what a solver step needs).
    """
    u = ev.u
    k = len(u)
    jac = np.empty((k, 10 if with_residuals else 9))
    np.matmul((u[:, :, None] * ev.v[:, None, :]).reshape(k, 9), _PICK, out=jac[:, :6])
    np.negative(ev.n, out=jac[:, 6:9])
    if with_residuals:
        jac[:, 9] = ev.r
    if free is None or len(free) == 9:
        return jac
    return jac[:, np.append(free, 9) if with_residuals else free]


def residuals(theta: np.ndarray, means: np.ndarray, gravity: float = 1.0) -> np.ndarray:
    """r_k = |S (ybar_k - b)| - gravity for every pose mean (K, 3)."""
    return evaluate(np.asarray(theta, float), np.asarray(means, float), gravity).r


def residuals_and_jacobian(
    theta: np.ndarray, means: np.ndarray, gravity: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Residuals (K,), their Jacobian d r / d theta (K, 9) and the unit vectors u_k (K, 3)."""
    ev = evaluate(np.asarray(theta, float), np.asarray(means, float), gravity)
    return ev.r, jacobian(ev), ev.u


def variances_at(ev: Evaluation, mean_covs: np.ndarray) -> np.ndarray:
    """sigma_k^2 = u_k^T S Sigma_k S^T u_k at an evaluated point."""
    return np.einsum("ki,kij,kj->k", ev.n, mean_covs, ev.n)


def residual_variances(theta: np.ndarray, means: np.ndarray, mean_covs: np.ndarray) -> np.ndarray:
    """sigma_k^2 = u_k^T S Sigma_k S^T u_k: the variance each pose's noise gives its residual."""
    return variances_at(evaluate(np.asarray(theta, float), np.asarray(means, float)), np.asarray(mean_covs, float))
