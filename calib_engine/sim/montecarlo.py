"""Monte Carlo of the solvers on pose means drawn exactly from the estimation model.

Pose means, not whole streams: it isolates the estimator (no detection, no vibration), so its
RMSE can be compared with the Cramer-Rao bound the engine computes. Used by the solver
benchmark and by the tests that check GNLS reaches the bound.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from calib_engine.fit.fisher import crlb, ideal_means
from calib_engine.fit.residuals import residuals
from calib_engine.fit.solvers import ellipsoid_fit, solve


def draw_means(theta: np.ndarray, directions: np.ndarray, mean_covs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Noisy pose means: the ideal readings of ``theta`` plus N(0, mean_cov_k) per pose."""
    ideal = ideal_means(theta, directions)
    chol = np.linalg.cholesky(mean_covs)
    return ideal + np.einsum("kij,kj->ki", chol, rng.standard_normal(ideal.shape))


def noise_covs(k: int, sd: tuple[float, float, float], n: tuple[int, ...]) -> np.ndarray:
    """Mean covariances diag(sd^2) / n_k for k poses, n cycling through the given sample counts."""
    n_k = np.resize(np.asarray(n, float), k)
    return np.array([np.diag(np.square(sd)) / nk for nk in n_k])


def paper_weights(means: np.ndarray) -> np.ndarray:
    """Hassan & Bao's own "GNLS" weights: 1 / r_k^2, fixed at the initial (ellipsoid) guess."""
    theta0 = ellipsoid_fit(means)
    r0 = residuals(theta0, means)
    return 1.0 / np.maximum(r0 * r0, 1e-30)


@dataclass
class TrialStats:
    """Per-parameter RMSE / CRLB and bias / CRLB over the trials, and solver cost figures."""

    name: str
    rmse_over_crlb: np.ndarray
    bias_over_crlb: np.ndarray
    mean_iterations: float
    mean_ms: float
    failures: int


def run_trials(
    theta: np.ndarray,
    directions: np.ndarray,
    mean_covs: np.ndarray,
    trials: int,
    rng: np.random.Generator,
    schemes: tuple[str, ...] = ("gn", "lm", "gnls", "paper"),
) -> list[TrialStats]:
    """Solve the same noisy draws with each scheme; "paper" is GN with paper_weights()."""
    bound = np.sqrt(np.diag(crlb(theta, ideal_means(theta, directions), mean_covs)))
    errors = {s: [] for s in schemes}
    iters = {s: [] for s in schemes}
    secs = {s: [] for s in schemes}
    fails = dict.fromkeys(schemes, 0)
    for _ in range(trials):
        means = draw_means(theta, directions, mean_covs, rng)
        for s in schemes:
            t0 = time.perf_counter()
            if s == "paper":
                res = solve(means, mean_covs, method="gn", fixed_weights=paper_weights(means))
            else:
                res = solve(means, mean_covs, method=s)
            secs[s].append(time.perf_counter() - t0)
            if not res.converged:
                fails[s] += 1
            errors[s].append(res.theta - theta)
            iters[s].append(res.iterations)
    out = []
    for s in schemes:
        e = np.array(errors[s])
        out.append(
            TrialStats(
                name=s,
                rmse_over_crlb=np.sqrt(np.mean(e * e, axis=0)) / bound,
                bias_over_crlb=e.mean(axis=0) / bound,
                mean_iterations=float(np.mean(iters[s])),
                mean_ms=1e3 * float(np.mean(secs[s])),
                failures=fails[s],
            )
        )
    return out
