"""Pose means drawn exactly from the estimation model, for solver and bound tests (fast: no stream)."""

import numpy as np

from calib_engine import models
from calib_engine.fisher import ideal_means

# An MPU-6050-like part in g: scale errors of a few percent, 1 % cross-axis, 20-60 mg biases.
TRUE_S = np.array([[1.025, 0.008, -0.012], [0.008, 0.978, 0.010], [-0.012, 0.010, 1.041]])
TRUE_B = np.array([0.035, -0.052, 0.021])
TRUE_THETA = models.sb_to_theta(TRUE_S, TRUE_B)


def spread_directions(k: int, rng: np.random.Generator) -> np.ndarray:
    """k directions spread over the whole sphere (a jittered Fibonacci lattice)."""
    i = np.arange(k) + 0.5
    z = 1 - 2 * i / k
    phi = np.pi * (1 + 5**0.5) * i + rng.uniform(0, 2 * np.pi)
    d = np.column_stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z])
    return d


def draw_means(directions, mean_covs, rng, theta=TRUE_THETA):
    """Noisy pose means: ideal readings plus N(0, mean_cov_k)."""
    ideal = ideal_means(theta, directions)
    chol = np.linalg.cholesky(mean_covs)
    return ideal + np.einsum("kij,kj->ki", chol, rng.standard_normal(ideal.shape))


def covs(k, sd=(4e-3, 4e-3, 4e-3), n=(200,)):
    """Mean covariances diag(sd^2)/n_k for k poses (n cycles through the given counts)."""
    n_k = np.resize(np.asarray(n, float), k)
    return np.array([np.diag(np.square(sd)) / nk for nk in n_k])
