"""Verification: new rests checked against a calibration, |a| - g at each versus its predicted uncertainty.

A calibration says, through its covariance, how well it knows |a| in any orientation. A new rest
(not one the calibration was fitted to) is corrected and its |a| compared with the calibration's
gravity; the residual passes when it is within ``k`` standard deviations of what is expected,
where the expected variance of a rest's |a| - g is the sum of

* the calibration's own uncertainty there, J_theta C J_theta^T (C: the 9x9 parameter
  covariance of the symmetric gauge; |S (r - b)| is the same in every gauge),
* the rest mean's noise, u^T S Sigma_mean S^T u (u the corrected direction),
* the scatter the calibration left on its own rests (the fit's RMS residual): the model error
  (nonlinearity, temperature, filtering) that every new rest carries too. Without it a real
  board whose parameters are known to 0.1 mg would fail on its 1 mg of model error.

Pure numpy over the calibration's arrays, shared by the GUI's Verify step and ``accelcal verify``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calib_engine.calibration.result import Calibration
from calib_engine.fit.models import theta_to_sb

DEFAULT_K = 3.0  # a residual beyond 3 sigma fails (0.27 % of good rests would, by chance)


@dataclass
class RestCheck:
    """One verification rest: its residual |a| - g and the limit it was held to, both in mg."""

    residual_mg: float
    sigma_mg: float
    limit_mg: float
    passed: bool


@dataclass
class Verification:
    """Every rest's check, and the verdict: passed when every rest is within its limit."""

    checks: list[RestCheck] = field(default_factory=list)
    k: float = DEFAULT_K

    @property
    def passed(self) -> bool:
        return bool(self.checks) and all(c.passed for c in self.checks)

    @property
    def max_abs_mg(self) -> float:
        return max((abs(c.residual_mg) for c in self.checks), default=float("nan"))

    @property
    def rms_mg(self) -> float:
        r = np.array([c.residual_mg for c in self.checks], float)
        return float(np.sqrt(np.mean(r * r))) if len(r) else float("nan")

    def to_dict(self) -> dict:
        return {"passed": self.passed, "k": self.k, "rms_mg": self.rms_mg, "max_abs_mg": self.max_abs_mg,
                "rests": [c.__dict__.copy() for c in self.checks]}


def one_g(cal: Calibration) -> float:
    """One g in the calibration's output units (its gravity for m/s^2, 1 for g)."""
    return float(cal.gravity) if cal.output_units == "m/s^2" else 1.0


def magnitude_jacobian(theta: np.ndarray, raw: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """|a| = |S (raw - b)| and its derivatives by theta (9,) and by raw (3,)."""
    s, b = theta_to_sb(theta)
    r = np.asarray(raw, float) - b
    a = s @ r
    mag = float(np.linalg.norm(a))
    u = a / mag if mag > 0 else np.zeros(3)
    # d a / d theta: the symmetric entries (sxx, syy, szz, sxy, sxz, syz) then the bias
    da = np.zeros((3, 9))
    da[0, 0], da[1, 1], da[2, 2] = r[0], r[1], r[2]
    da[:, 3] = [r[1], r[0], 0.0]
    da[:, 4] = [r[2], 0.0, r[0]]
    da[:, 5] = [0.0, r[2], r[1]]
    da[:, 6:9] = -s
    return mag, u @ da, u @ s


def verify_rests(
    cal: Calibration,
    means: np.ndarray,
    mean_covs: np.ndarray | None = None,
    k: float = DEFAULT_K,
    model_error: float | None = None,
) -> Verification:
    """Check new rests (raw means (n, 3) in the calibration's input units, with the covariances
    (n, 3, 3) of those means when known) against ``cal``.

    ``model_error``: the standard deviation of |a| - g every rest carries beyond the noise, in
    output units (None: the calibration's own RMS residual, 0 when it has none).
    """
    if not k > 0:
        raise ValueError(f"k must be positive, got {k}")
    means = np.asarray(means, float).reshape(-1, 3)
    if not np.all(np.isfinite(means)):
        raise ValueError("rest means must be finite")
    covs = None if mean_covs is None else np.asarray(mean_covs, float).reshape(-1, 3, 3)
    if covs is not None and len(covs) != len(means):
        raise ValueError(f"{len(covs)} covariances for {len(means)} rest means")
    theta = cal.theta()
    c = None if cal.covariance is None else np.asarray(cal.covariance, float)
    if model_error is None:
        model_error = float(cal.quality.get("rms_residual") or 0.0)
    g = one_g(cal)
    to_mg = 1000.0 / g
    out = Verification(k=float(k))
    for i, m in enumerate(means):
        mag, j_theta, j_raw = magnitude_jacobian(theta, m)
        var = model_error ** 2
        if c is not None:
            var += float(j_theta @ c @ j_theta)
        if covs is not None:
            var += float(j_raw @ covs[i] @ j_raw)
        sigma = float(np.sqrt(max(var, 0.0)))
        residual = mag - float(cal.gravity if cal.output_units == "m/s^2" else 1.0)
        out.checks.append(RestCheck(residual * to_mg, sigma * to_mg, k * sigma * to_mg, abs(residual) <= k * sigma))
    return out


__all__ = ["Verification", "RestCheck", "verify_rests", "magnitude_jacobian", "DEFAULT_K"]
