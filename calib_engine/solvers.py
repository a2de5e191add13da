"""Solvers of the 9-parameter calibration from pose means: Gauss-Newton, Levenberg-Marquardt, GNLS.

All three minimise a sum of squared residuals r_k = |S (ybar_k - b)| - g (residuals.py):
- ``gn``: Gauss-Newton, every pose weighted equally, a backtracking step so it never goes uphill;
- ``lm``: Levenberg-Marquardt with Marquardt's diagonal scaling and Nielsen's gain-ratio update;
- ``gnls`` (default): generalized least squares. Each residual is weighted by 1/sigma_k^2, the
  variance its pose's noise propagates to it, re-weighted at every accepted step and safeguarded
  like LM. With the directions eliminated, J^T W J is the Fisher information, so the estimate
  reaches the Cramer-Rao bound and (J^T W J)^-1 is its covariance (scaled by chi2/dof when the
  fit is worse than the noise explains).

Convergence is relative: the cost stops changing by more than ``ftol`` of itself, or the step is
below ``xtol`` of the parameters, or the gradient vanishes; never "the first improving step".
Inputs may be in any units (counts, m/s^2, g): they are centred and scaled to about one before
the solve and the result is carried back exactly, so conditioning does not depend on units.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .models import sb_to_theta, symmetric_from_gram, theta_to_sb
from .residuals import residual_variances, residuals_and_jacobian

METHODS: tuple[str, ...] = ("gnls", "lm", "gn")
N_PARAMS = 9


@dataclass
class SolveResult:
    """Estimate, uncertainty and diagnostics of one solve (in the units of the input means).

    ``weights`` are the final 1/sigma_k^2 (gnls) or ones (gn, lm); ``sigma_r`` the predicted
    standard deviation of each residual from the pose covariances (NaN when none were given);
    ``normal_matrix`` is J^T W J at the solution in the solver's normalised units, for
    identifiability diagnostics (its conditioning does not depend on the input units).
    """

    method: str
    theta: np.ndarray
    cov: np.ndarray
    sigma: np.ndarray
    iterations: int
    converged: bool
    history: list[float]
    residuals: np.ndarray
    weights: np.ndarray
    sigma_r: np.ndarray
    chi2_dof: float
    rms: float
    gravity: float
    message: str = ""
    init: np.ndarray | None = None
    normal_matrix: np.ndarray | None = None
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def matrix(self) -> np.ndarray:
        return theta_to_sb(self.theta)[0]

    @property
    def offset(self) -> np.ndarray:
        return theta_to_sb(self.theta)[1]

    @property
    def normalized_residuals(self) -> np.ndarray:
        """r_k / sigma_k: about N(0, 1) per pose when the pose covariances are right."""
        return self.residuals / self.sigma_r


def ellipsoid_fit(means: np.ndarray) -> np.ndarray | None:
    """Linear ellipsoid fit: 9 unknowns of x^T A x + 2 p^T x = 1, converted to theta with |a| = 1.

    Returns None when the fit is not an ellipsoid (too few or degenerate directions).
    """
    x, y, z = means.T
    design = np.column_stack([x * x, y * y, z * z, 2 * x * y, 2 * x * z, 2 * y * z, 2 * x, 2 * y, 2 * z])
    coef, _, rank, _ = np.linalg.lstsq(design, np.ones(len(means)), rcond=None)
    if rank < 9:
        return None
    a = np.array([[coef[0], coef[3], coef[4]], [coef[3], coef[1], coef[5]], [coef[4], coef[5], coef[2]]])
    p = coef[6:9]
    try:
        centre = -np.linalg.solve(a, p)
    except np.linalg.LinAlgError:
        return None
    scale = 1.0 + centre @ a @ centre
    if not np.isfinite(scale) or scale <= 0:
        return None
    try:
        s = symmetric_from_gram(a / scale)
    except ValueError:
        return None
    return sb_to_theta(s, centre)


def _normalise(means: np.ndarray) -> tuple[np.ndarray, float]:
    centre = means.mean(axis=0)
    spread = float(np.sqrt(np.mean(np.sum((means - centre) ** 2, axis=1))))
    if not np.isfinite(spread) or spread == 0:
        spread = 1.0
    return centre, spread


def _to_normalised(theta: np.ndarray, centre: np.ndarray, spread: float, gravity: float) -> np.ndarray:
    s, b = theta_to_sb(theta)
    return sb_to_theta(s * spread / gravity, (b - centre) / spread)


def _from_normalised(theta: np.ndarray, centre: np.ndarray, spread: float, gravity: float) -> tuple[np.ndarray, np.ndarray]:
    """theta in input units, and d theta / d theta_normalised (diagonal, as a vector)."""
    s, b = theta_to_sb(theta)
    scale = np.r_[np.full(6, gravity / spread), np.full(3, spread)]
    return sb_to_theta(s * gravity / spread, centre + spread * b), scale


def _solve_normal(jac_w: np.ndarray, r_w: np.ndarray, damping: np.ndarray | None = None) -> np.ndarray:
    """Step minimising |J_w d + r_w|^2 (+ d^T diag(damping) d), by least squares on an augmented J."""
    if damping is not None:
        jac_w = np.vstack([jac_w, np.diag(np.sqrt(damping))])
        r_w = np.r_[r_w, np.zeros(len(damping))]
    step, *_ = np.linalg.lstsq(jac_w, -r_w, rcond=None)
    return step


def solve(
    means: np.ndarray,
    mean_covs: np.ndarray | None = None,
    method: str = "gnls",
    gravity: float = 1.0,
    init: np.ndarray | None = None,
    max_iter: int = 100,
    ftol: float = 1e-14,
    xtol: float = 1e-12,
    fixed_weights: np.ndarray | None = None,
) -> SolveResult:
    """Fit theta to pose means (K, 3) so that |S (ybar_k - b)| = gravity.

    ``mean_covs`` (K, 3, 3) are the covariances of the means, needed by ``gnls`` (without them
    every pose gets the same isotropic noise, and gnls weights by the propagated variance alone).
    ``init`` is a starting theta in input units; by default the ellipsoid fit, else identity.
    ``fixed_weights`` replaces the weights by given constants (for benchmarks of other schemes).
    """
    t0 = time.perf_counter()
    if method not in METHODS:
        raise ValueError(f"unknown solver {method!r}: choose one of {', '.join(METHODS)}")
    means = np.asarray(means, dtype=float)
    if means.ndim != 2 or means.shape[1] != 3:
        raise ValueError(f"means must have shape (K, 3), got {means.shape}")
    k = len(means)
    if k < N_PARAMS:
        raise ValueError(f"{k} poses cannot determine {N_PARAMS} parameters: at least {N_PARAMS} are needed")
    have_covs = mean_covs is not None
    centre, spread = _normalise(means)
    y = (means - centre) / spread
    covs = (np.asarray(mean_covs, float) if have_covs else np.broadcast_to(np.eye(3), (k, 3, 3))) / spread**2

    message = ""
    if init is not None:
        theta = _to_normalised(np.asarray(init, float), centre, spread, gravity)
        start = "given"
    else:
        fit = ellipsoid_fit(y)
        if fit is None:
            theta, start = sb_to_theta(np.eye(3), np.zeros(3)), "identity (the ellipsoid fit failed)"
        else:
            theta, start = fit, "ellipsoid fit"
    theta_init = theta.copy()

    def weights_at(th: np.ndarray) -> np.ndarray:
        if fixed_weights is not None:
            return np.asarray(fixed_weights, float)
        if method == "gnls":
            return 1.0 / residual_variances(th, y, covs)
        return np.ones(k)

    r, jac, _ = residuals_and_jacobian(theta, y)
    w = weights_at(theta)
    cost = float(np.sum(w * r * r))
    history = [cost]
    converged = False
    lam = None
    nu = 2.0
    it = 0
    for it in range(1, max_iter + 1):
        sw = np.sqrt(w)
        jw, rw = jac * sw[:, None], r * sw
        grad = jw.T @ rw
        jtj_diag = np.sum(jw * jw, axis=0)
        if np.max(np.abs(grad)) <= 1e-15 * max(1.0, cost):
            converged, message = True, "gradient vanished"
            break
        if method == "gn":
            step = _solve_normal(jw, rw)
            alpha = 1.0
            while True:
                trial = theta + alpha * step
                r_t = residuals_and_jacobian(trial, y)[0]
                cost_t = float(np.sum(w * r_t * r_t))
                if cost_t <= cost or alpha < 1e-6:
                    break
                alpha *= 0.5
            accepted = cost_t <= cost
            step = alpha * step
        else:
            if lam is None:  # dimensionless: the damping is lam * diag(J^T W J) (Marquardt scaling)
                lam = 1e-3
            step = _solve_normal(jw, rw, lam * jtj_diag)
            trial = theta + step
            r_t = residuals_and_jacobian(trial, y)[0]
            cost_t = float(np.sum(w * r_t * r_t))
            predicted = float(step @ (lam * jtj_diag * step - grad))  # L(0) - L(step), times 2
            rho = (cost - cost_t) / predicted if predicted > 0 else -1.0
            accepted = rho > 0
            if accepted:
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
            else:
                lam *= nu
                nu *= 2.0
        small_step = np.linalg.norm(step) <= xtol * (np.linalg.norm(theta) + xtol)
        if accepted:
            theta = trial
            old_cost = cost
            r, jac, _ = residuals_and_jacobian(theta, y)
            w = weights_at(theta)
            cost = float(np.sum(w * r * r))
            history.append(cost)
            if abs(old_cost - cost_t) <= ftol * max(old_cost, 1e-300) or small_step:
                converged, message = True, "relative cost change or step below tolerance"
                break
        elif small_step or (lam is not None and lam > 1e16):
            # No step of any size improves the cost: the current point is the minimum.
            converged, message = True, "no further decrease possible"
            break
    else:
        message = f"did not converge in {max_iter} iterations"

    sw = np.sqrt(w)
    jw = jac * sw[:, None]
    normal = jw.T @ jw
    dof = k - N_PARAMS
    var_r = residual_variances(theta, y, covs)
    chi2 = float(np.sum(r * r / var_r))
    chi2_dof = chi2 / dof if dof > 0 else float("nan")
    try:
        inv = np.linalg.inv(normal)
    except np.linalg.LinAlgError:
        inv = np.full((N_PARAMS, N_PARAMS), np.nan)
    if method == "gnls" and fixed_weights is None and have_covs:
        cov_n = inv * (max(1.0, chi2_dof) if dof > 0 else 1.0)
    else:  # the noise level is not known a priori: estimate it from the fit's own scatter
        s2 = float(np.sum(w * r * r)) / dof if dof > 0 else float("nan")
        cov_n = inv * s2

    theta_out, scale = _from_normalised(theta, centre, spread, gravity)
    cov = cov_n * np.outer(scale, scale)
    sigma_r = np.sqrt(var_r) * gravity if have_covs else np.full(k, np.nan)
    res = r * gravity
    return SolveResult(
        method=method,
        theta=theta_out,
        cov=cov,
        sigma=np.sqrt(np.clip(np.diag(cov), 0, None)),
        iterations=it,
        converged=converged,
        history=history,
        residuals=res,
        weights=w / gravity**2,
        sigma_r=sigma_r,
        chi2_dof=chi2_dof if have_covs else float("nan"),
        rms=float(np.sqrt(np.mean(res * res))),
        gravity=gravity,
        message=f"{message}; start: {start}",
        init=_from_normalised(theta_init, centre, spread, gravity)[0],
        normal_matrix=normal,
        seconds=time.perf_counter() - t0,
    )
