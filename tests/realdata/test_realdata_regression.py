"""Every realdata recording that calibrates gives the same numbers as when the fixture was made.

``realdata_regression.json`` holds, for each real recording that calibrates (tests/data/realdata,
else ../shared/realdata) and each published pose-means table, the rests the pipeline fitted (means and their
covariances) and what each solver (gnls, lm, gn) made of them: matrix, offset, sigmas,
RMS residual and chi2/dof. Two checks per case and solver:

* the solver alone, on the stored rests, reproduces the stored result to 1e-9 (this pins the
  solvers, whatever rest detection does later);
* the whole pipeline on the file finds the same rests and the same result.

The tolerance is relative to what each number means: matrix terms to 1e-9 of the largest matrix
term, offsets to 1e-9 g of the error they cause, sigmas to 1e-9 of themselves (plus 1e-9 of
the parameter's scale), RMS and chi2/dof to 1e-9 relative.
Provenance: the numbers were computed by main's solver (commit 62c5dae: augmented lstsq steps)
with the Gauss-Newton polish of ``solvers._polish`` added at its end. Main without the polish
stopped where the cost's rounding noise begins, up to 2e-8 (relative, xsens gnls chi2/dof) short
of the minimum along a path-dependent route, so no faster code could reproduce it to 1e-9; with
the polish both main's and the present normal-equation solver land on the minimum (they agree
to 1.3e-12). Re-pinned after main took the rest-detection changes of issue 11 (h/data: drifting,
clipped and short rests trimmed), which move the rest means; on the rests stored before that
the solvers still reproduced the stored results to 1e-9.
Regenerate (only when a change of results is intended, and say why in the commit):
``PYTHONPATH=. python -m tests.realdata.test_realdata_regression``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from calib_engine.fit.models import theta_to_sb
from calib_engine.pipeline import CalibrateOptions, calibrate_poses, calibrate_recording
from calib_engine.poses import poses_from_means, stack
from calib_engine.sessions.pose_tables import read_pose_means
from calib_engine.sessions.reader import read_session
from calib_engine.fit.solvers import METHODS, solve

from tests.conftest import REALDATA

FIXTURE = Path(__file__).resolve().parents[1] / "realdata_regression.json"
TOL = 1e-9

# (name, path under realdata, read_session keyword arguments, CalibrateOptions keyword arguments)
RECORDINGS = [
    ("xsens", "imu_tk/xsens_acc.mat", {"units": "counts", "gravity": 9.81744},
     {"output_units": "m/s^2", "nominal_offset": [32768, 32768, 32768]}),
    *[(f"ros_{d}", f"getovermassif_imu_tk/{d}/acc_data.txt", {"units": "m/s^2", "gravity": 9.81744}, {})
      for d in ("data2", "data3", "data4")],
    *[(f"staticposes_{i}", f"changhyeonkim93_staticposes/imu_good{i}.txt", {"units": "m/s^2", "gravity": 9.79871}, {})
      for i in (2, 3)],
    *[(f"tyrex_{d}", f"tyrex_smartphones/calib_acc_{d}/accelerometer.txt",
       {"units": "m/s^2" if d.startswith("Nexus") else "g", "gravity": 9.8058}, {})
      for d in ("Nexus5_d1", "Nexus5_d2", "iPhone4S_d2", "iPhone4S_d3", "iPhone4S_d4", "iPhone5_d3")],
    ("lis3dh_phone", "hassan2020/lis3dh_phone_raw_mps2.csv", {"units": "m/s^2", "rate_hz": 100}, {}),
]
MEANS_TABLES = [(f"innalabs_{n}", f"hassan2020/innalabs_{n}pose_means_g.csv") for n in (24, 31, 49)]
CASES = [name for name, *_ in RECORDINGS] + [name for name, _ in MEANS_TABLES]


def _calibrate_case(name: str, solver: str):
    """The Calibration the pipeline makes of case ``name`` with ``solver``."""
    for case, path, read_kw, opt_kw in RECORDINGS:
        if case == name:
            rec = read_session(REALDATA / path, **read_kw)
            opts = CalibrateOptions(solver=solver, **{k: tuple(v) if isinstance(v, list) else v
                                                      for k, v in opt_kw.items()})
            return calibrate_recording(rec, opts)
    path = dict(MEANS_TABLES)[name]
    return calibrate_poses(poses_from_means(read_pose_means(REALDATA / path)), opts=CalibrateOptions(solver=solver))


_UPPER = np.triu_indices(3)


def _unpack_covs(packed: list) -> np.ndarray:
    """(K, 3, 3) symmetric covariances from their stored upper triangles (K, 6)."""
    packed = np.asarray(packed, float)
    covs = np.empty((len(packed), 3, 3))
    covs[:, _UPPER[0], _UPPER[1]] = packed
    covs[:, _UPPER[1], _UPPER[0]] = packed
    return covs


def _numbers(theta, cov, rms, chi2_dof) -> dict:
    sigma = np.sqrt(np.clip(np.diag(np.asarray(cov, float)), 0, None))
    return {"theta": [float(v) for v in theta], "sigma": sigma.tolist(),
            "rms": float(rms), "chi2_dof": None if not np.isfinite(chi2_dof) else float(chi2_dof)}


def _assert_same(got: dict, want: dict, gravity: float, what: str) -> None:
    s0, b0 = theta_to_sb(want["theta"])
    s1, b1 = theta_to_sb(got["theta"])
    d_matrix = np.abs(s1 - s0).max() / np.abs(s0).max()
    d_offset = np.abs(s0 @ (b1 - b0)).max() / gravity
    assert d_matrix <= TOL, f"{what}: matrix moved by {d_matrix:.2e} of its largest term"
    assert d_offset <= TOL, f"{what}: offset moved by {d_offset:.2e} g"
    sig0, sig1 = np.asarray(want["sigma"]), np.asarray(got["sigma"])
    scale = np.r_[np.full(6, np.abs(s0).max()), np.full(3, gravity / np.abs(s0).max())]
    d_sigma = np.abs(sig1 - sig0) / (sig0 + scale)
    assert d_sigma.max() <= TOL, f"{what}: sigma moved by {d_sigma.max():.2e} relative"
    assert got["rms"] == pytest.approx(want["rms"], rel=TOL), f"{what}: RMS residual"
    if want["chi2_dof"] is None:
        assert got["chi2_dof"] is None, f"{what}: chi2/dof"
    else:
        assert got["chi2_dof"] == pytest.approx(want["chi2_dof"], rel=TOL), f"{what}: chi2/dof"


def _fixture() -> dict:
    return json.loads(FIXTURE.read_text())


@pytest.mark.parametrize("solver", METHODS)
@pytest.mark.parametrize("name", CASES)
def test_solver_on_the_stored_rests_reproduces_the_stored_result(name, solver):
    case = _fixture()[name]
    covs = None if case["covs"] is None else _unpack_covs(case["covs"])
    res = solve(np.asarray(case["means"]), covs, method=solver, gravity=case["gravity"])
    got = _numbers(res.theta, res.cov, res.rms, res.chi2_dof)
    _assert_same(got, case["results"][solver], case["gravity"], f"{name} {solver}")


@pytest.mark.parametrize("solver", METHODS)
@pytest.mark.parametrize("name", CASES)
def test_pipeline_on_the_file_finds_the_same_rests_and_result(name, solver):
    case = _fixture()[name]
    cal = _calibrate_case(name, solver)
    means, _ = stack(cal.poses)
    assert means.shape == np.shape(case["means"]), f"{name}: the rests changed (detection), not the solver"
    assert np.allclose(means, case["means"], rtol=1e-12, atol=0), f"{name}: the rest means changed"
    got = _numbers(cal.theta(), cal.covariance, cal.quality["rms_residual"], cal.quality["chi2_dof"] or np.nan)
    _assert_same(got, case["results"][solver], case["gravity"], f"{name} {solver} (pipeline)")


def regenerate() -> None:
    """Write the fixture from today's code (run only when a change of results is intended)."""
    out = {}
    for name in CASES:
        cal = _calibrate_case(name, "gnls")
        means, covs = stack(cal.poses)
        have_covs = bool(np.all(np.isfinite(covs)) and np.all(np.trace(covs, axis1=1, axis2=2) > 0))
        case = {"means": means.tolist(), "covs": covs[:, _UPPER[0], _UPPER[1]].tolist() if have_covs else None, "gravity": float(cal.gravity),
                "results": {}}
        for solver in METHODS:
            c = _calibrate_case(name, solver)
            case["results"][solver] = _numbers(c.theta(), c.covariance, c.quality["rms_residual"],
                                               c.quality["chi2_dof"] if c.quality["chi2_dof"] is not None else np.nan)
        out[name] = case
    FIXTURE.write_text(json.dumps(out, separators=(",", ":")) + "\n")
    print(f"wrote {FIXTURE} ({len(out)} cases)")


if __name__ == "__main__":
    regenerate()
