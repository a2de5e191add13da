"""The calibration residual, its analytic Jacobian and its propagated variance.

For pose k with mean ybar_k: ``r_k = |S (ybar_k - b)| - g``. Treating the unknown gravity
direction of each pose as a nuisance parameter and eliminating it leaves exactly this one
scalar equation per pose, whose noise is ``sigma_k^2 = u_k^T S Sigma_k S^T u_k`` with
``u_k = S (ybar_k - b) / |S (ybar_k - b)|`` and Sigma_k the covariance of ybar_k.

The evaluation is split in two (``evaluate``, then ``jacobian`` or ``normal_equations`` of what
it returned) so a solver pays for the Jacobian only at the points it accepts, and never
evaluates one point twice.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from calib_engine.fit.models import matrix_of

# (u v^T).flatten() @ _PICK = [uxvx, uyvy, uzvz, uxvy + uyvx, uxvz + uzvx, uyvz + uzvy]
_ONES = np.ones(3)
_PICK = np.zeros((9, 6))
for _col, _cells in enumerate(((0,), (4,), (8,), (1, 3), (2, 6), (5, 7))):
    _PICK[list(_cells), _col] = 1.0
_MINUS_PICK = -_PICK


class Evaluation(NamedTuple):
    """What one residual evaluation leaves for the Jacobian and the weights at the same point."""

    r: np.ndarray  # (K,) residuals |S v_k| - gravity
    v: np.ndarray  # (K, 3) ybar_k - b
    sv: np.ndarray  # (K, 3) S v_k
    norm: np.ndarray  # (K,) |S v_k|
    s: np.ndarray  # (3, 3) S

    @property
    def u(self) -> np.ndarray:
        """(K, 3) unit vectors u_k = S v_k / |S v_k| (formed on demand: a solver never needs them)."""
        return self.sv / self.norm[:, None]


def evaluate(theta: np.ndarray, means: np.ndarray, gravity: float = 1.0) -> Evaluation:
    """Residuals of theta on pose means (K, 3), with the intermediate vectors kept."""
    s = matrix_of(theta)
    v = means - theta[6:9]
    sv = v @ s  # S is symmetric: v @ S.T == v @ S
    norm = np.sqrt((sv * sv) @ _ONES)
    return Evaluation(norm - gravity, v, sv, norm, s)


def jacobian(ev: Evaluation, free: np.ndarray | None = None) -> np.ndarray:
    """d r / d theta (K, 9) at an evaluated point, or only the columns ``free``.

    d r_k / d S_ij = u_i v_j, so the six matrix columns are the outer products u_k v_k^T
    (flattened) times a constant 9x6 selection (sxy collects u_x v_y + u_y v_x, ...).
    """
    u, v = ev.u, ev.v
    k = len(u)
    outer = (u[:, :, None] * v[:, None, :]).reshape(k, 9)
    jac = np.empty((k, 9))
    np.matmul(outer, _PICK, out=jac[:, :6])
    np.matmul(u, -ev.s, out=jac[:, 6:9])  # d|S v|/db = -u^T S
    return jac if free is None or len(free) == 9 else jac[:, free]


def normal_equations(
    ev: Evaluation, free: np.ndarray, mean_covs: np.ndarray | None = None, weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """[J -r]^T W [J -r] at an evaluated point (J's columns ``free``), and the weights w used.

    W = diag(w): w_k = 1/sigma_k^2 from ``mean_covs`` (gnls's weights at this very point), else
    the given ``weights``, else the identity (w is then None). The product's leading block is
    J^T W J, its last column the normal equations' right-hand side -J^T W r, its corner the
    cost r^T W r: all a solver step needs, from one product.
    Every row of J shares the factor 1/|S v_k| of u_k, and so does n_k = S u_k in sigma_k^2:
    the rows are built from S v_k without it and it enters once, in the weights
    (w_k / |S v_k|^2). The rows' sign is flipped too ([-J r] gives the same product).
    """
    sv, norm = ev.sv, ev.norm
    k = len(sv)
    a = np.empty((k, 10))
    np.matmul((sv[:, :, None] * ev.v[:, None, :]).reshape(k, 9), _MINUS_PICK, out=a[:, :6])
    lever = np.matmul(sv, ev.s, out=a[:, 6:9])  # |S v_k| n_k = -|S v_k| d r_k / d b
    np.multiply(ev.r, norm, out=a[:, 9])
    if len(free) < 9:
        a = a[:, np.append(free, 9)]
    norm2 = norm * norm
    if mean_covs is not None:
        scaled_var = np.einsum("ki,kij,kj->k", lever, mean_covs, lever)  # |S v_k|^2 sigma_k^2
        return (a.T / scaled_var) @ a, norm2 / scaled_var
    if weights is None:
        return (a.T / norm2) @ a, None
    return (a.T * (weights / norm2)) @ a, weights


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
    n = ev.u @ ev.s  # n_k = S^T u_k, as rows
    return np.einsum("ki,kij,kj->k", n, mean_covs, n)


def residual_variances(theta: np.ndarray, means: np.ndarray, mean_covs: np.ndarray) -> np.ndarray:
    """sigma_k^2 = u_k^T S Sigma_k S^T u_k: the variance each pose's noise gives its residual."""
    return variances_at(evaluate(np.asarray(theta, float), np.asarray(means, float)), np.asarray(mean_covs, float))
