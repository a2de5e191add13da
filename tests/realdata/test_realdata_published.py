"""End to end on real recordings: the published results of other tools, and honest refusals.

Each test reads a real recording (tests/data/realdata, else ../shared/realdata; skipped when absent) through the same path as
``accelcal calibrate``: session reader -> offline rest detection -> identifiability -> solver.
"""

import numpy as np
import pytest

from calib_engine.support.errors import CalibrationError
from calib_engine.fit.models import split_tk, to_upper
from calib_engine.pipeline import CalibrateOptions, calibrate_recording
from calib_engine.sessions.reader import read_session

IMU_TK_G = 9.81744  # the gravity imu_tk's authors used


def imu_tk_calib(path):
    """T (3x3), K (3x3), b (3) from an imu_tk .calib file."""
    v = np.array(path.read_text().split(), dtype=float)
    return v[:9].reshape(3, 3), v[9:18].reshape(3, 3), v[18:21]


def tk_of(cal):
    t, k = split_tk(to_upper(cal.matrix))
    return t, k


@pytest.fixture
def xsens(realdata):
    rec = read_session(realdata / "imu_tk/xsens_acc.mat", units="counts", gravity=IMU_TK_G)
    return calibrate_recording(rec, CalibrateOptions(output_units="m/s^2", nominal_offset=(32768, 32768, 32768)))


def test_xsens_misalignment_matches_imu_tk_within_a_milliradian(xsens, realdata):
    t_pub, _, _ = imu_tk_calib(realdata / "getovermassif_imu_tk/xsens_result_test_imu_acc.calib")
    t, _ = tk_of(xsens)
    assert np.abs(t - t_pub).max() < 1e-3


def test_xsens_scales_match_imu_tk_within_3e_4_relative(xsens, realdata):
    _, k_pub, _ = imu_tk_calib(realdata / "getovermassif_imu_tk/xsens_result_test_imu_acc.calib")
    _, k = tk_of(xsens)
    assert np.all(np.abs(np.diag(k) / np.diag(k_pub) - 1) < 3e-4)


def test_xsens_biases_match_imu_tk_within_one_and_a_half_counts(xsens, realdata):
    _, _, b_pub = imu_tk_calib(realdata / "getovermassif_imu_tk/xsens_result_test_imu_acc.calib")
    assert np.all(np.abs(xsens.offset - b_pub) < 1.5)


def test_xsens_static_residual_is_below_1_5_mm_per_s2(xsens):
    assert xsens.quality["rms_residual"] < 0.0015
    assert len(xsens.poses) >= 30


# Published imu_tk results for the ROS recordings: imu_tk detects its own intervals and fits
# unweighted in its own gauge; we detect ours and weight by each rest's noise. Two estimators of
# one data set differ by about the quadrature of their sigmas plus what different interval
# choices add, so agreement is asked within 4 of our own sigma plus 1e-4 (imu_tk's printed
# precision is about 1e-6; 1e-4 covers the gauge difference of the start values).
@pytest.mark.parametrize("name", ["data2", "data3", "data4"])
def test_ros_recordings_agree_with_imu_tk_within_four_sigma(name, realdata):
    folder = realdata / "getovermassif_imu_tk" / name
    rec = read_session(folder / "acc_data.txt", units="m/s^2", gravity=IMU_TK_G)
    cal = calibrate_recording(rec, CalibrateOptions(model="upper-triangular"))
    t_pub, k_pub, b_pub = imu_tk_calib(folder / "test_imu_acc.calib")
    ours = cal.params("upper-triangular")
    sig = cal.sigma("upper-triangular")
    published = {
        "kx": k_pub[0, 0], "ky": k_pub[1, 1], "kz": k_pub[2, 2],
        "txy": t_pub[0, 1], "txz": t_pub[0, 2], "tyz": t_pub[1, 2],
        "bx": b_pub[0], "by": b_pub[1], "bz": b_pub[2],
    }
    off = {n: abs(ours[n] - v) / (4 * sig[n] + 1e-4) for n, v in published.items()}
    assert max(off.values()) < 1, off
    assert cal.passed


def test_mostly_moving_ros_recording_is_refused_with_the_reason(realdata):
    rec = read_session(realdata / "getovermassif_imu_tk/data1/acc_data.txt", units="m/s^2", gravity=IMU_TK_G)
    with pytest.raises(CalibrationError, match="distinct directions|poses"):
        calibrate_recording(rec)


def test_six_position_ferraris_session_is_refused_naming_the_cross_axis_terms(realdata):
    rec = read_session(realdata / "imucal/example_ferraris_session.csv", columns=("acc_x", "acc_y", "acc_z"),
                       units="m/s^2", rate_hz=102.4)
    with pytest.raises(CalibrationError, match="sxy, sxz, syz") as e:
        calibrate_recording(rec)
    assert "tilted" in e.value.advice


def test_paper_phone_recording_calibrates_on_its_own_rests(realdata):
    rec = read_session(realdata / "hassan2020/lis3dh_phone_raw_mps2.csv", units="m/s^2", rate_hz=100)
    cal = calibrate_recording(rec)
    assert cal.quality["rms_residual"] < cal.quality["rms_residual_before"] / 3
