"""Calibrating from a table of pose means (``accelcal calibrate --means``), with an honest noise.

Why: a published or lab pose table holds one mean per rest and no per-rest noise. The noise is
then either given (``--noise``: the standard deviation of one rest's mean, in the table's
units, one number or one per axis), and every sigma follows from it; or estimated from the
fit's own scatter, which has only K - P degrees of freedom (K rests, P parameters: 9, or 6 for
the diagonal model). Ten rests give 1 degree of freedom: such a sigma is itself uncertain by a
factor of several, so it is said with every result, and the gates on sigmas are not judged
below MIN_SCATTER_DOF (a scatter estimate with 5 dof is within a factor 2 of the truth about
95 % of the time; with 1 dof it is not even within a factor 10 one time in 16).
"""

from __future__ import annotations

import numpy as np

from calib_engine.calibration.result import Calibration
from calib_engine.fit.models import fit_model
from calib_engine.pipeline import CalibrateOptions, calibrate_poses
from calib_engine.poses import DEFAULT_RELATIVE_SIGMA, poses_from_means
from calib_engine.quality import refresh_pass

MIN_SCATTER_DOF = 5  # fewer degrees of freedom in the scatter: the sigma gates are not judged
SIGMA_GATES = ("sigma_scale", "sigma_bias")


def scatter_dof(rests: int, model: str) -> int:
    """Degrees of freedom of the fit's scatter: rests minus fitted parameters."""
    return rests - (6 if fit_model(model) == "diagonal" else 9)


def _skip_sigma_gates(cal: Calibration, dof: int) -> None:
    """Mark the gates on sigmas as not judged, saying why in their own line, and re-decide pass."""
    why = (f"not judged: sigma from the fit's scatter has {dof} degree(s) of freedom, fewer than "
           f"{MIN_SCATTER_DOF}; give the rests' noise with --noise")  # fmt: skip
    checks = cal.quality.get("checks", [])
    for c in checks:
        if c["name"] in SIGMA_GATES:
            c.update(display=f"{c['display']}: {why}", skipped=True, reason="", advice="")
            c["pass"] = True
    refresh_pass(cal.quality)


def calibrate_means(means: np.ndarray, units: str, lsb_per_g: float | None, gravity: float, opts: CalibrateOptions,
                    noise: float | tuple[float, float, float] | None = None) -> tuple[Calibration, str]:  # fmt: skip
    """Calibrate from pose means (K, 3) in ``units``; return the calibration and the one line
    that says where its noise came from and with how many degrees of freedom.

    With ``noise`` every rest's mean gets that standard deviation (per axis when three) and the
    sigmas follow from it. Without, the fit is made with sigmas proportional to each mean's norm,
    then every sigma is scaled so that chi2/dof = 1 (the fit's own scatter) and the fit repeated:
    S and b do not move. The +- of such a fit rest on K - P degrees of freedom; below
    MIN_SCATTER_DOF the sigma gates are marked not judged.
    """
    means = np.asarray(means, dtype=float)
    unit = {"counts": "counts", "m/s^2": "m/s^2"}.get(units, "g")
    kwargs = dict(input_units=units, lsb_per_g=lsb_per_g, gravity=gravity, opts=opts)
    dof = scatter_dof(len(means), opts.model)
    if noise is not None:
        sigma = np.broadcast_to(np.asarray(noise, dtype=float), (3,))
        poses = poses_from_means(means, sigma=sigma)
        cal = calibrate_poses(poses, **kwargs)
        given = f"{sigma[0]:.3g} {unit}" if np.all(sigma == sigma[0]) else \
            "(" + ", ".join(f"{s:.3g}" for s in sigma) + f") {unit} on x, y, z"  # fmt: skip
        how = f"per-rest noise {given} given by --noise; every sigma follows from it"
        cal.quality["sigma_source"] = {"kind": "given", "noise": [float(s) for s in sigma]}
        return cal, how
    poses = poses_from_means(means)
    cal = calibrate_poses(poses, **kwargs)
    chi2 = cal.quality.get("chi2_dof")
    if chi2 is not None and np.isfinite(chi2) and chi2 > 0:
        for p in poses:
            p.cov, p.mean_cov = p.cov * chi2, p.mean_cov * chi2
        cal = calibrate_poses(poses, **kwargs)
        sigma = DEFAULT_RELATIVE_SIGMA * np.sqrt(chi2) * float(np.median(np.linalg.norm(means, axis=1)))
        how = (f"sigma {sigma:.3g} {unit} from the fit's own scatter: chi2/dof = 1 by construction; "
               f"{dof} degree(s) of freedom ({len(means)} rests - {len(means) - dof} parameters), "
               "so every +- is as uncertain as that")  # fmt: skip
    else:
        how = (f"too few rests to estimate sigma from the scatter: {DEFAULT_RELATIVE_SIGMA:g} of each mean's norm "
               "assumed")
    cal.quality["sigma_source"] = {"kind": "scatter", "dof": int(dof), "min_dof": MIN_SCATTER_DOF}
    if dof < MIN_SCATTER_DOF:
        _skip_sigma_gates(cal, dof)
        how += (f"; the sigma gates are not judged below {MIN_SCATTER_DOF} degrees of freedom (give the "
                "rests' noise with --noise)")  # fmt: skip
    return cal, how
