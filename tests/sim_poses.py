"""Pose means drawn exactly from the estimation model, for solver and bound tests (fast: no stream)."""

import numpy as np

from calib_engine.fit import models
from calib_engine.sim.montecarlo import draw_means as _draw
from calib_engine.sim.montecarlo import noise_covs
from calib_engine.sim.render import tour_directions

# An MPU-6050-like part in g: scale errors of a few percent, 1 % cross-axis, 20-60 mg biases.
TRUE_S = np.array([[1.025, 0.008, -0.012], [0.008, 0.978, 0.010], [-0.012, 0.010, 1.041]])
TRUE_B = np.array([0.035, -0.052, 0.021])
TRUE_THETA = models.sb_to_theta(TRUE_S, TRUE_B)


def spread_directions(k: int, rng: np.random.Generator) -> np.ndarray:
    """k directions spread over the whole sphere, turned at random."""
    return tour_directions(k, seed=int(rng.integers(1 << 30)))


def draw_means(directions, mean_covs, rng, theta=TRUE_THETA):
    return _draw(theta, directions, mean_covs, rng)


def covs(k, sd=(4e-3, 4e-3, 4e-3), n=(200,)):
    return noise_covs(k, sd, n)
