"""The 6-parameter diagonal model a = diag(s) (y - b): fit, bound, identifiability, file, exports."""

import json

import numpy as np
import pytest

from app.cli.commands import main
from calib_engine.calibration.result import Calibration
from calib_engine.support.errors import CalibrationError
from calib_engine.exporters.diagonal import DIRECT, SYMMETRIC_DIAGONAL, best_diagonal_fit, diagonal_fit, rest_rms
from calib_engine.exporters.units import convert
from calib_engine.fit.fisher import crlb, ideal_means, information_matrix
from calib_engine.fit.models import free_index, sb_to_theta, theta_to_sb
from calib_engine.pipeline import CalibrateOptions, calibrate_poses, calibrate_recording
from calib_engine.poses import stack
from calib_engine.quality import check_identifiable_diagonal
from calib_engine.sessions.reader import read_session
from calib_engine.fit.solvers import METHODS, solve
from tests.sim_poses import TRUE_B, covs, draw_means, spread_directions
from tests.engine.test_quality import poses_for

BOX = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])
DIAG_THETA = sb_to_theta(np.diag([1.025, 0.978, 1.041]), TRUE_B)
FREE = free_index("diagonal")


def box_poses(rng, repeats=3, theta=DIAG_THETA):
    c = covs(6 * repeats)
    means = draw_means(np.repeat(BOX, repeats, axis=0), c, rng, theta=theta)
    return means, c


def brute_force_diagonal_information(theta, directions, mean_covs):
    """Fisher information of the 6 diagonal parameters with each pose's direction (2 angles) as a
    nuisance parameter: numerical Jacobian of all 3K means, Schur complement onto the 6."""
    k = len(directions)
    el, az = np.arcsin(directions[:, 2]), np.arctan2(directions[:, 1], directions[:, 0])
    p0 = np.r_[theta[FREE], az, el]

    def means(p):
        s, b = np.diag(p[:3]), p[3:6]
        a, e = p[6:6 + k], p[6 + k:]
        u = np.column_stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        return (np.linalg.solve(s, u.T).T + b).ravel()

    jac = np.empty((3 * k, len(p0)))
    for i in range(len(p0)):
        pp, pm = p0.copy(), p0.copy()
        pp[i] += 1e-6
        pm[i] -= 1e-6
        jac[:, i] = (means(pp) - means(pm)) / 2e-6
    w = np.zeros((3 * k, 3 * k))
    for j, c in enumerate(mean_covs):
        w[3 * j:3 * j + 3, 3 * j:3 * j + 3] = np.linalg.inv(c)
    return np.linalg.inv(np.linalg.inv(jac.T @ w @ jac)[:6, :6])


# -- solver and bound --------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_every_solver_recovers_the_diagonal_model_from_six_box_faces(method, rng):
    means, c = box_poses(rng)
    res = solve(draw_means(np.repeat(BOX, 3, axis=0), c * 1e-12, rng, theta=DIAG_THETA), c, method=method,
                model="diagonal")
    assert res.converged and res.model == "diagonal"
    assert np.allclose(res.theta, DIAG_THETA, atol=1e-7)
    assert res.cov.shape == (6, 6) and res.sigma.shape == (6,)
    assert np.all(res.theta[3:6] == 0)


def test_diagonal_fisher_information_equals_brute_force_with_nuisance_directions(rng):
    d = spread_directions(12, rng)  # (exact box faces put +-Z on the poles, where azimuth is undefined)
    c = covs(12, sd=(3e-3, 5e-3, 8e-3), n=(100, 400, 1000))
    engine = information_matrix(DIAG_THETA, ideal_means(DIAG_THETA, d), c, model="diagonal")
    brute = brute_force_diagonal_information(DIAG_THETA, d, c)
    assert engine.shape == (6, 6)
    assert np.allclose(engine, brute, rtol=1e-5, atol=1e-6 * np.abs(brute).max())


def test_six_box_faces_have_a_diagonal_cramer_rao_bound():
    c = covs(6)
    bound = crlb(DIAG_THETA, ideal_means(DIAG_THETA, BOX), c, model="diagonal")
    assert bound.shape == (6, 6) and np.all(np.diag(bound) > 0)


def test_diagonal_gnls_covariance_is_the_inverse_fisher_information(rng):
    means, c = box_poses(rng)
    res = solve(means, c, model="diagonal")
    info = information_matrix(res.theta, means, c, model="diagonal")
    assert np.allclose(res.cov, np.linalg.inv(info) * max(1.0, res.chi2_dof), rtol=1e-6)


def test_diagonal_gnls_reaches_the_cramer_rao_bound_over_many_box_sessions():
    rng = np.random.default_rng(11)
    d = np.repeat(BOX, 2, axis=0)
    c = covs(12, sd=(3e-3, 3e-3, 12e-3), n=(50, 500, 120))
    bound = np.sqrt(np.diag(crlb(DIAG_THETA, ideal_means(DIAG_THETA, d), c, model="diagonal")))
    errs = np.array([solve(draw_means(d, c, rng, theta=DIAG_THETA), c, model="diagonal").theta[FREE] - DIAG_THETA[FREE]
                     for _ in range(400)])
    ratio = np.sqrt(np.mean(errs**2, axis=0)) / bound
    assert np.all((ratio > 0.85) & (ratio < 1.15)), ratio


# -- identifiability ---------------------------------------------------------------------------
def test_six_box_faces_are_enough_for_the_diagonal_model():
    info = check_identifiable_diagonal(BOX)
    assert info["distinct_directions"] == 6


def test_five_directions_are_refused_for_the_diagonal_model():
    with pytest.raises(CalibrationError, match="need at least 6 well-spread directions"):
        check_identifiable_diagonal(BOX[:5])


def test_one_hemisphere_still_ruins_the_vertical_bias_of_the_diagonal_model(rng):
    d = spread_directions(40, rng)
    d = d[d[:, 2] > 0.2]
    with pytest.raises(CalibrationError, match="bias bz .* cannot be separated from its scale sz"):
        check_identifiable_diagonal(d)


def test_directions_in_a_plane_are_refused_for_the_diagonal_model():
    ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    with pytest.raises(CalibrationError, match="sz and bz cannot be determined"):
        check_identifiable_diagonal(np.column_stack([np.cos(ang), np.sin(ang), np.zeros(12)]))


def test_the_full_model_refusal_of_box_faces_names_the_diagonal_model(rng):
    with pytest.raises(CalibrationError, match="sxy, sxz, syz") as e:
        calibrate_poses(poses_for(np.repeat(BOX, 3, axis=0), rng))
    assert "--model diagonal" in e.value.advice


# -- pipeline and file -------------------------------------------------------------------------
@pytest.fixture
def box_cal(rng):
    return calibrate_poses(poses_for(np.repeat(BOX, 3, axis=0), rng), opts=CalibrateOptions(model="diagonal"))


def test_box_face_session_calibrates_with_the_diagonal_model(box_cal):
    assert box_cal.model == "diagonal" and box_cal.passed, box_cal.quality["checks"]
    assert np.count_nonzero(box_cal.matrix - np.diag(np.diag(box_cal.matrix))) == 0
    assert box_cal.covariance.shape == (6, 6)
    assert "cross_axis" not in [c["name"] for c in box_cal.quality["checks"]]
    assert set(box_cal.sigma()) == {"sx", "sy", "sz", "bx", "by", "bz"}


def test_diagonal_file_says_the_cross_axis_terms_are_unknown(box_cal, tmp_path):
    d = json.loads(box_cal.save(tmp_path / "cal.json").read_text())
    assert d["model"] == "diagonal"
    assert all(d["params"][n] is None for n in ("sxy", "sxz", "syz"))
    assert not {"sxy", "sxz", "syz"} & set(d["sigma"])
    assert d["unknown_params"] == ["sxy", "sxz", "syz"] and "unknown" in d["note"]
    back = Calibration.load(tmp_path / "cal.json")
    assert back.model == "diagonal" and back.sigma() == pytest.approx(box_cal.sigma())
    assert back.in_model("upper-triangular").model == "diagonal"


def test_the_diagonal_models_poses_gate_asks_for_the_six_faces_at_most(box_cal, rng):
    poses = next(c for c in box_cal.quality["checks"] if c["name"] == "poses")
    assert poses["limit"] == 6 and poses["pass"]
    full = calibrate_poses(poses_for(spread_directions(16, rng), rng))
    assert next(c for c in full.quality["checks"] if c["name"] == "poses")["limit"] == 12


def test_a_diagonal_calibration_converts_units_with_its_6x6_covariance(box_cal):
    si = convert(box_cal, input_units="m/s^2", output_units="m/s^2", gravity=9.80665)
    assert si.covariance.shape == (6, 6)
    assert si.sigma()["bx"] == pytest.approx(box_cal.sigma()["bx"] * 9.80665)
    assert np.allclose(stack(si.poses)[0], stack(box_cal.poses)[0] * 9.80665)


def test_the_diagonal_model_on_imucals_ferraris_session_matches_imucals_published_result(realdata):
    """imucal's Ferraris fit (legacy_calibration_pre_2.0.json: acc = R^-1 K^-1 (counts - b), 2048
    LSB per 9.81 m/s^2) allows a misalignment R our diagonal model has not: scales are compared with
    the diagonal of R^-1 K^-1, which that misalignment (1.5 %) moves by about 2e-4."""
    rec = read_session(realdata / "imucal/example_ferraris_session.csv", columns=("acc_x", "acc_y", "acc_z"),
                       units="m/s^2", rate_hz=102.4)
    cal = calibrate_recording(rec, CalibrateOptions(model="diagonal"))
    pub = json.loads((realdata / "imucal/legacy_calibration_pre_2.0.json").read_text())
    lsb = 2048 / 9.81
    m = np.linalg.inv(np.array(pub["R_a"])) @ np.linalg.inv(np.array(pub["K_a"])) * lsb
    b = np.array(pub["b_a"]) / lsb
    sig = cal.sigma()
    sig_s, sig_b = np.array([sig[n] for n in ("sx", "sy", "sz")]), np.array([sig[n] for n in ("bx", "by", "bz")])
    assert np.all(np.abs(np.diag(cal.matrix) - np.diag(m)) < 3 * sig_s + 3e-4)
    assert np.all(np.abs(cal.offset - b) < 3 * sig_b)


def test_cli_calibrates_box_faces_with_model_diagonal_and_refuses_them_without(realdata, tmp_path, capsys):
    args = ["calibrate", str(realdata / "imucal/example_ferraris_session.csv"), "--columns", "acc_x,acc_y,acc_z",
            "--units", "m/s^2", "--rate", "102.4"]
    assert main(args) == 1
    assert "--model diagonal" in capsys.readouterr().err
    # rest 1 of this session is a 8.6-sigma outlier (chi2/dof 24 with it, 2.5 without)
    assert main([*args, "--model", "diagonal", "--refit-without-outliers", "--out", str(tmp_path / "cal.json")]) == 0
    out = capsys.readouterr().out
    assert "sxy = unknown" in out
    assert "[pass] poses: 6 distinct directions among 12 rests" in out and "(limit 6)" in out
    assert json.loads((tmp_path / "cal.json").read_text())["model"] == "diagonal"


# -- scale+offset exports: the better of two -----------------------------------------------------
@pytest.fixture
def full_cal(rng):
    theta = sb_to_theta(np.array([[1.02, 0.03, -0.02], [0.03, 0.98, 0.025], [-0.02, 0.025, 1.04]]), TRUE_B)
    d = spread_directions(24, rng)
    c = covs(24)
    means = draw_means(d, c, rng, theta=theta)
    from calib_engine.poses import Pose

    poses = [Pose(t_start=i, t_end=i + 1, n=200, mean=m, cov=cc * 200, mean_cov=cc) for i, (m, cc) in enumerate(zip(means, c))]
    return calibrate_poses(poses)


def test_best_diagonal_fit_keeps_the_smaller_rms_on_the_rests_and_reports_both(full_cal):
    fit = best_diagonal_fit(full_cal)
    means = stack(full_cal.poses)[0]
    base = diagonal_fit(full_cal)
    assert set(fit.rms_rests) == {SYMMETRIC_DIAGONAL, DIRECT} and fit.rests == 24
    assert fit.rms_rests[SYMMETRIC_DIAGONAL] == pytest.approx(rest_rms(base.scale, base.offset, means, 1.0))
    assert fit.rms_rests[fit.source] == min(fit.rms_rests.values())
    assert rest_rms(fit.scale, fit.offset, means, 1.0) == pytest.approx(fit.rms_rests[fit.source])
    text = fit.warning("g", "ArduPilot")
    assert "ArduPilot has no cross-axis terms: dropped sxy=" in text and "RMS of |a| - g on the 24 rests" in text


def test_the_direct_fit_never_leaves_more_rms_than_the_diagonal_of_s(full_cal):
    fit = best_diagonal_fit(full_cal)  # it starts there and minimises that very RMS
    assert fit.source == DIRECT
    assert fit.rms_rests[DIRECT] < fit.rms_rests[SYMMETRIC_DIAGONAL]


@pytest.mark.parametrize(("name", "units"), [("Nexus5_d1", "m/s^2"), ("iPhone4S_d4", "g")])
def test_on_phone_recordings_the_direct_fit_cuts_the_rest_rms_by_more_than_half(name, units, realdata):
    rec = read_session(realdata / f"tyrex_smartphones/calib_acc_{name}/accelerometer.txt", units=units, gravity=9.8058)
    fit = best_diagonal_fit(calibrate_recording(rec))
    assert fit.source == DIRECT
    assert fit.rms_rests[DIRECT] < 0.5 * fit.rms_rests[SYMMETRIC_DIAGONAL]


def test_without_rests_the_diagonal_of_s_is_kept(full_cal):
    full_cal.poses = []
    fit = best_diagonal_fit(full_cal)
    assert fit.source == SYMMETRIC_DIAGONAL and fit.rms_rests == {}
    assert np.array_equal(fit.scale, diagonal_fit(full_cal).scale)


def test_a_diagonal_calibration_exports_as_itself_with_nothing_dropped(box_cal):
    fit = best_diagonal_fit(box_cal)
    assert fit.dropped == {} and fit.max_error == pytest.approx(0.0, abs=1e-12)
    assert np.array_equal(fit.scale, np.diag(box_cal.matrix))
    assert "is the diagonal model" in fit.warning("g", "PX4")


def test_best_diagonal_fit_is_the_same_model_in_other_units(full_cal):
    fit_g = best_diagonal_fit(full_cal)
    fit_si = best_diagonal_fit(convert(full_cal, input_units="m/s^2", output_units="m/s^2", gravity=9.80665))
    assert fit_si.source == fit_g.source
    assert np.allclose(fit_si.scale, fit_g.scale, rtol=1e-9)
    assert np.allclose(fit_si.offset, fit_g.offset * 9.80665, rtol=1e-9)


def test_theta_of_a_diagonal_fit_holds_zero_cross_terms_as_the_model_applies_them(box_cal):
    s, _ = theta_to_sb(box_cal.theta())
    assert np.array_equal(s, np.diag(np.diag(s)))


@pytest.mark.parametrize("fmt", ["ardupilot", "px4"])
def test_the_autopilot_exports_carry_the_better_scale_and_offset_model(full_cal, fmt, tmp_path):
    from calib_engine.exporters import export, render

    text, warnings = render(full_cal, fmt)
    assert any("RMS of |a| - g on the 24 rests" in w for w in warnings)
    back_scales = [float(line.replace(",", " ").split()[-2 if fmt == "px4" else -1])
                   for line in text.splitlines() if ("SCAL_" in line or "SCALE" in line) and not line.startswith("#")]
    assert len(back_scales) == 3
    direct = best_diagonal_fit(full_cal)
    assert direct.source == DIRECT
    # the exported scales are the direct fit's (in the drivers' m/s^2 the scales are unitless)
    assert np.allclose(back_scales, direct.scale, rtol=1e-5)
