"""Error models of a triaxial accelerometer and exact conversions between their gauges.

Calibrated value: ``a = S (y - b)`` with y the raw reading, b the bias and S a 3x3 matrix.
Two gauges of the same calibration are in use:

* symmetric S (Frosio 2009, Hassan & Bao 2020), parameter vector in the paper's order
  ``theta = [sx, sy, sz, sxy, sxz, syz, bx, by, bz]``;
* imu_tk's ``a = T K (y - b)``: T upper triangular with a unit diagonal (three misalignment
  terms), K diagonal (scales).

A third, reduced model is fitted on its own: ``diagonal``, ``a = diag(s) (y - b)``, six
parameters [sx, sy, sz, bx, by, bz]. It is what six box faces can determine and what
scale+offset consumers (ArduPilot, PX4) apply; its cross-axis terms are not estimated, so they
are *unknown*, never "zero with a sigma". Internally it is the symmetric model with sxy, sxz,
syz held at zero: the same 9-vector, with only the free entries ``free_index("diagonal")`` moved.

Any S maps raw readings to the same calibrated norms as R S for a rotation R, so what data can
determine is only ``Q = S^T S``. The symmetric S is ``sqrtm(Q)``, the upper factor is the
Cholesky factor of Q; converting through Q is exact and loses nothing.
"""

from __future__ import annotations

import numpy as np

PARAM_NAMES: tuple[str, ...] = ("sx", "sy", "sz", "sxy", "sxz", "syz", "bx", "by", "bz")
UPPER_PARAM_NAMES: tuple[str, ...] = ("kx", "ky", "kz", "txy", "txz", "tyz", "bx", "by", "bz")

CROSS_PARAM_NAMES: tuple[str, ...] = ("sxy", "sxz", "syz")
DIAGONAL_PARAM_NAMES: tuple[str, ...] = ("sx", "sy", "sz", "bx", "by", "bz")
# Models a solver fits (the upper-triangular gauge is the symmetric fit, re-expressed).
FIT_MODELS: tuple[str, ...] = ("symmetric", "diagonal")
# Models a calibration file may name: the gauges of the full fit, and the reduced fit.
FILE_MODELS: tuple[str, ...] = ("symmetric", "upper-triangular", "diagonal")

# theta[_S_INDEX].reshape(3, 3) is S: the symmetric matrix built by indexing, no Python loop
_S_INDEX = np.array([0, 3, 4, 3, 1, 5, 4, 5, 2])
_FREE = {"symmetric": np.arange(9), "diagonal": np.array([0, 1, 2, 6, 7, 8])}


def fit_model(model: str) -> str:
    """The model a solver fits for a file model: ``diagonal`` for itself, else ``symmetric``."""
    if model not in FILE_MODELS:
        raise ValueError(f"unknown model {model!r}: use one of {', '.join(FILE_MODELS)}")
    return "diagonal" if model == "diagonal" else "symmetric"


def free_index(model: str) -> np.ndarray:
    """Positions in the 9-vector theta of the parameters model ``model`` estimates."""
    try:
        return _FREE[model]
    except KeyError:
        raise ValueError(f"unknown fitted model {model!r}: use one of {', '.join(FIT_MODELS)}") from None


def param_names(model: str) -> tuple[str, ...]:
    """Names of the estimated parameters, in the order of ``free_index(model)``."""
    return DIAGONAL_PARAM_NAMES if model == "diagonal" else PARAM_NAMES


def matrix_of(theta: np.ndarray) -> np.ndarray:
    """The symmetric S of the paper's 9-vector (a view-free copy built by one fancy index)."""
    return np.asarray(theta, dtype=float)[_S_INDEX].reshape(3, 3)


def theta_to_sb(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split the paper's 9-vector into the symmetric matrix S and the bias b."""
    theta = np.asarray(theta, dtype=float)
    return theta[_S_INDEX].reshape(3, 3), theta[6:9].copy()


def sb_to_theta(s: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pack a symmetric S (its upper triangle is read) and b into the paper's 9-vector."""
    s = np.asarray(s, dtype=float)
    return np.array([s[0, 0], s[1, 1], s[2, 2], s[0, 1], s[0, 2], s[1, 2], *np.asarray(b, float)])


def gram(s: np.ndarray) -> np.ndarray:
    """Q = S^T S, the gauge-free part of a calibration matrix."""
    s = np.asarray(s, dtype=float)
    return s.T @ s


def symmetric_from_gram(q: np.ndarray) -> np.ndarray:
    """The unique symmetric positive-definite S with S^T S = Q."""
    w, v = np.linalg.eigh(0.5 * (q + q.T))
    if np.any(w <= 0):
        raise ValueError("calibration matrix is singular or not positive definite (Q has eigenvalues <= 0)")
    return (v * np.sqrt(w)) @ v.T


def upper_from_gram(q: np.ndarray) -> np.ndarray:
    """The upper-triangular U with positive diagonal and U^T U = Q (U = T K in imu_tk's gauge)."""
    lower = np.linalg.cholesky(0.5 * (q + q.T))  # Q = L L^T
    return lower.T


def to_symmetric(s: np.ndarray) -> np.ndarray:
    """Any calibration matrix -> the symmetric one giving the same calibrated norms."""
    return symmetric_from_gram(gram(s))


def to_upper(s: np.ndarray) -> np.ndarray:
    """Any calibration matrix -> the upper-triangular one giving the same calibrated norms."""
    return upper_from_gram(gram(s))


def split_tk(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split an upper-triangular U into imu_tk's T (unit-diagonal upper) and K (diagonal): U = T K."""
    u = np.asarray(u, dtype=float)
    k = np.diag(np.diag(u))
    t = u / np.diag(u)[None, :]
    return t, k


def compose_tk(t: np.ndarray, k: np.ndarray) -> np.ndarray:
    """U = T K from imu_tk's misalignment and scale matrices."""
    return np.asarray(t, float) @ np.asarray(k, float)


def upper_to_vector(u: np.ndarray, b: np.ndarray) -> np.ndarray:
    """imu_tk-gauge parameters [kx, ky, kz, txy, txz, tyz, bx, by, bz] of U = T K."""
    t, k = split_tk(u)
    return np.array([k[0, 0], k[1, 1], k[2, 2], t[0, 1], t[0, 2], t[1, 2], *np.asarray(b, float)])


def apply(matrix: np.ndarray, offset: np.ndarray, raw: np.ndarray) -> np.ndarray:
    """Calibrated samples a = matrix @ (raw - offset) for raw of shape (..., 3)."""
    raw = np.asarray(raw, dtype=float)
    return (raw - np.asarray(offset, float)) @ np.asarray(matrix, float).T


def invert(matrix: np.ndarray, offset: np.ndarray, calibrated: np.ndarray) -> np.ndarray:
    """Raw readings that a calibration maps to the given calibrated samples."""
    calibrated = np.asarray(calibrated, dtype=float)
    return np.linalg.solve(np.asarray(matrix, float), calibrated.T).T + np.asarray(offset, float)


def gauge_jacobian(theta: np.ndarray, to: str, eps: float = 1e-7) -> np.ndarray:
    """d(params in gauge ``to``)/d(theta), for carrying a covariance from the symmetric gauge.

    ``to`` is "symmetric" (identity) or "upper-triangular" (imu_tk's [k, t, b] vector).
    Central differences of the exact conversion: the map is smooth and this is used once per
    report, so a closed form would add code without adding accuracy that matters.
    """
    theta = np.asarray(theta, dtype=float)
    if to == "symmetric":
        return np.eye(9)
    if to != "upper-triangular":
        raise ValueError(f"unknown gauge {to!r}: use 'symmetric' or 'upper-triangular'")

    def f(th: np.ndarray) -> np.ndarray:
        s, b = theta_to_sb(th)
        return upper_to_vector(to_upper(s), b)

    jac = np.empty((9, 9))
    for i in range(9):
        h = eps * max(1.0, abs(theta[i]))
        tp, tm = theta.copy(), theta.copy()
        tp[i] += h
        tm[i] -= h
        jac[:, i] = (f(tp) - f(tm)) / (2 * h)
    return jac
