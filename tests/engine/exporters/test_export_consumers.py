"""Each export put through its consumer's own formula or loader: the consumer does what ``apply`` does.

The formulas below are transcribed from the consumers' sources (cited at each), not from our
exporters. The calibrations are made by the real pipeline from raw counts (16384 LSB/g) with a
local gravity of 9.81744 m/s^2, so a gravity-convention slip between the exporter and the
consumer's driver (which always scales counts by 9.80665 / LSB) shows as a mismatch.
"""

from __future__ import annotations

import numpy as np
import pytest

from calib_engine.exporters import ExportError, render
from calib_engine.exporters.rotations import ARDUPILOT_ROTATIONS, PX4_ROTATIONS, lookup, matrix
from calib_engine.pipeline import CalibrateOptions, calibrate_poses
from calib_engine.poses import Pose
from tests.export_fixtures import directions

LSB = 16384.0
LOCAL_G = 9.81744
GRAVITY_MSS = 9.80665  # ArduPilot AP_Math/definitions.h GRAVITY_MSS; PX4 CONSTANTS_ONE_G

# A sensor with per-axis scales and large offsets (0.05-0.09 g), and one with cross-axis terms.
DIAG_S = np.diag([1.012, 0.991, 1.005]) / LSB
CROSS_S = np.array([[1.012, 0.004, -0.006], [0.004, 0.991, 0.002], [-0.006, 0.002, 1.005]]) / LSB
OFFSET = np.array([800.0, -1200.0, 1500.0])


def orientations_14() -> np.ndarray:
    """6 faces and 8 corners of a cube: the unit gravity directions the consumers are checked at."""
    faces = np.vstack([np.eye(3), -np.eye(3)])
    corners = np.array([[x, y, z] for x in (1, -1) for y in (1, -1) for z in (1, -1)]) / np.sqrt(3)
    return np.vstack([faces, corners])


def counts_at(s: np.ndarray, b: np.ndarray, units_g: np.ndarray) -> np.ndarray:
    """Raw counts of the sensor ``a = S (y - b)`` with the given outputs (rows, in local g)."""
    return b + units_g @ np.linalg.inv(s).T


def calibration(s: np.ndarray = DIAG_S, b: np.ndarray = OFFSET, output_units: str = "m/s^2",
                model: str = "symmetric", lsb: float | None = LSB):
    """Calibrate through ``calibrate_poses`` from noise-free rest means in counts (local g 9.81744)."""
    means = counts_at(s, b, directions(26))
    cov = np.eye(3) * 4.0
    poses = [Pose(t_start=2.0 * k, t_end=2.0 * k + 1.5, n=200, mean=m, cov=cov, mean_cov=cov / 200)
             for k, m in enumerate(means)]
    return calibrate_poses(poses, input_units="counts", lsb_per_g=lsb, gravity=LOCAL_G,
                           opts=CalibrateOptions(output_units=output_units, model=model))


def one_constant(consumer: np.ndarray, applied: np.ndarray) -> float:
    """The constant c with consumer = c * applied, asserted to 2e-5 of |a| at every orientation."""
    c = float(np.sum(consumer * applied) / np.sum(applied * applied))
    err = np.linalg.norm(consumer - c * applied, axis=1) / np.linalg.norm(c * applied, axis=1)
    assert err.max() < 2e-5, err.max()
    return c


# --- the consumers, transcribed ------------------------------------------------------------------

def ardupilot_params(path) -> dict[str, float]:
    """pymavlink's own loader (``pymavlink.mavparm.MAVParmDict.load``), as MAVProxy loads a .param."""
    from pymavlink.mavparm import MAVParmDict

    d = MAVParmDict()
    assert d.load(str(path)) is True
    return dict(d)


def ardupilot_accel(params: dict, raw_counts: np.ndarray, instance: int = 0, sensor_rotation: int = 0) -> np.ndarray:
    """ArduPilot: the backend scales counts by GRAVITY_MSS / LSB (e.g. AP_InertialSensor_Invensense
    ``_accel_scale``), then ``AP_InertialSensor_Backend::_rotate_and_correct_accel`` does
    ``accel.rotate(_accel_orientation); accel -= _accel_offset; accel.x *= _accel_scale.x ...``."""
    off, scal = {0: ("INS_ACCOFFS", "INS_ACCSCAL"), 1: ("INS_ACC2OFFS", "INS_ACC2SCAL"),
                 2: ("INS_ACC3OFFS", "INS_ACC3SCAL")}[instance]
    _, roll, pitch, yaw = ARDUPILOT_ROTATIONS[sensor_rotation]
    accel = raw_counts * (GRAVITY_MSS / LSB)
    accel = accel @ matrix(roll, pitch, yaw).T
    accel = accel - np.array([params[f"{off}_{a}"] for a in "XYZ"])
    return accel * np.array([params[f"{scal}_{a}"] for a in "XYZ"])


def qgc_read(text: str, vehicle_id: int = 1) -> dict[str, tuple[int, str, int]]:
    """QGroundControl ``ParameterManager::readParametersFromStream``: skip lines starting with '#',
    split the others on tabs; a 5-field line from another system id refuses the whole file."""
    out = {}
    for line in text.split("\n"):
        if line.startswith("#"):
            continue
        fields = line.split("\t")
        if len(fields) == 5:
            if int(fields[0]) != vehicle_id:
                raise ValueError(f"saved from System Id {fields[0]}, the vehicle has {vehicle_id}")
            out[fields[2]] = (int(fields[1]), fields[3], int(fields[4]))
    return out


def px4_accel(rows: dict, raw_counts: np.ndarray, instance: int = 0, driver_rotation: int = 0) -> np.ndarray:
    """PX4: ``PX4Accelerometer`` scales counts by CONSTANTS_ONE_G / LSB and turns them by the driver's
    rotation (``rotate_3f``); ``calibration::Accelerometer`` starts from ``Reset()`` (offset 0,
    scale 1,1,1) and takes a parameter vector only when ``Vector3f(current - new).longerThan(0.01f)``
    (``set_offset``/``set_scale``); ``Correct`` = ``_rotation * (data - _thermal_offset - _offset).emult(_scale)``
    (SENS_BOARD_ROT taken as none, no thermal offset)."""
    p = f"CAL_ACC{instance}_"
    offset, scale = np.zeros(3), np.ones(3)
    new_off = np.array([float(rows[f"{p}{a}OFF"][1]) for a in "XYZ"], dtype=np.float32)
    new_scale = np.array([float(rows[f"{p}{a}SCALE"][1]) for a in "XYZ"], dtype=np.float32)
    if np.linalg.norm(offset - new_off) > 0.01:
        offset = new_off
    if np.linalg.norm(scale - new_scale) > 0.01 and np.all(new_scale > 0):
        scale = new_scale
    _, roll, pitch, yaw = PX4_ROTATIONS[driver_rotation]
    data = (raw_counts * (GRAVITY_MSS / LSB)) @ matrix(roll, pitch, yaw).T
    return (data - offset) * scale


def imu_calib_apply(text: str, raw_counts: np.ndarray) -> np.ndarray:
    """imu_calib ``AccelCalib::loadCalib`` (SM row-major 9, bias 3, via yaml-cpp; PyYAML here) and
    ``AccelCalib::applyCalib``: ``corrected = SM * raw - bias``, raw the Imu message's m/s^2."""
    yaml = pytest.importorskip("yaml")
    node = yaml.safe_load(text)
    sm = np.array([float(v) for v in node["SM"]]).reshape(3, 3)
    bias = np.array([float(v) for v in node["bias"]])
    raw = raw_counts * (GRAVITY_MSS / LSB)
    return raw @ sm.T - bias


def imu_tk_apply(text: str, raw: np.ndarray) -> np.ndarray:
    """imu_tk ``CalibratedTriad_::load`` (T, K row-major, then b: 21 numbers) and
    ``unbiasNormalize``: ``ms_mat_ * (raw - bias_vec_)``, ``ms_mat_ = mis_mat_ * scale_mat_``."""
    v = np.array(text.split(), dtype=float)
    assert v.size == 21
    t, k, b = v[:9].reshape(3, 3), v[9:18].reshape(3, 3), v[18:21]
    return (raw - b) @ (t @ k).T


# --- gravity convention --------------------------------------------------------------------------

@pytest.mark.parametrize("output_units,expected_c", [("m/s^2", GRAVITY_MSS / LOCAL_G), ("g", GRAVITY_MSS)])
def test_ardupilot_output_is_apply_times_one_constant_9_80665_per_local_g(tmp_path, output_units, expected_c):
    cal = calibration(output_units=output_units)
    path = tmp_path / "cal.param"
    path.write_text(render(cal, "ardupilot", ardupilot_device_id=2294538)[0])
    raw = counts_at(DIAG_S, OFFSET, orientations_14())
    c = one_constant(ardupilot_accel(ardupilot_params(path), raw), cal.apply(raw))
    assert c == pytest.approx(expected_c, rel=1e-6)


@pytest.mark.parametrize("output_units,expected_c", [("m/s^2", GRAVITY_MSS / LOCAL_G), ("g", GRAVITY_MSS)])
def test_px4_output_is_apply_times_one_constant_9_80665_per_local_g(output_units, expected_c):
    cal = calibration(output_units=output_units)
    rows = qgc_read(render(cal, "px4", px4_device_id=2359554)[0])
    raw = counts_at(DIAG_S, OFFSET, orientations_14())
    c = one_constant(px4_accel(rows, raw), cal.apply(raw))
    assert c == pytest.approx(expected_c, rel=1e-6)


@pytest.mark.parametrize("gravity,expected_c", [(None, GRAVITY_MSS / LOCAL_G), (LOCAL_G, 1.0)])
def test_imu_calib_output_is_apply_times_one_constant_its_reference_per_local_g(gravity, expected_c):
    cal = calibration(CROSS_S)  # imu_calib's SM holds the full matrix: cross-axis terms included
    raw = counts_at(CROSS_S, OFFSET, orientations_14())
    text, _ = render(cal, "ros-yaml", gravity=gravity)
    c = one_constant(imu_calib_apply(text, raw), cal.apply(raw))
    assert c == pytest.approx(expected_c, rel=1e-9)


def test_imu_tk_output_is_apply_times_its_g_for_an_upper_triangular_calibration():
    cal = calibration(CROSS_S, output_units="g", model="upper-triangular")
    raw = counts_at(CROSS_S, OFFSET, orientations_14())
    text, warnings = render(cal, "imu_tk", gravity=LOCAL_G)
    assert one_constant(imu_tk_apply(text, raw), cal.apply(raw)) == pytest.approx(LOCAL_G, rel=1e-8)
    assert not any("turned" in w for w in warnings)  # same gauge: the frame is apply's


def test_the_exported_file_states_its_gravity_convention():
    cal = calibration(output_units="m/s^2")
    for fmt in ("ardupilot", "px4", "ros-yaml"):
        text, _ = render(cal, fmt)
        assert f"output = {GRAVITY_MSS / LOCAL_G:.9g} x accelcal apply's output (1 g -> 9.80665 m/s^2)" in text, fmt
        assert "counts x 9.80665 / 16384 LSB/g" in text, fmt


# --- frames ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("rotation", [8, 2, "ROLL_180_YAW_90", "Pitch270"])
def test_autopilots_with_a_sensor_rotation_give_that_rotation_of_apply(tmp_path, rotation):
    cal = calibration()
    number, _, r = lookup(rotation, "px4")
    raw = counts_at(DIAG_S, OFFSET, orientations_14())
    path = tmp_path / "r.param"
    path.write_text(render(cal, "ardupilot", rotation=rotation)[0])
    expected = cal.apply(raw) @ r.T
    one_constant(ardupilot_accel(ardupilot_params(path), raw, sensor_rotation=number), expected)
    one_constant(px4_accel(qgc_read(render(cal, "px4", rotation=rotation)[0]), raw, driver_rotation=number), expected)


def test_a_rotation_that_is_not_a_right_angle_is_refused():
    with pytest.raises(ExportError, match="not a right-angle rotation"):
        render(calibration(), "ardupilot", rotation=1)  # YAW_45
    with pytest.raises(ExportError, match="not a rotation of px4's enum"):
        render(calibration(), "px4", rotation=99)


def test_rotation_tables_agree_where_both_autopilots_number_alike():
    assert all(ARDUPILOT_ROTATIONS[n] == PX4_ROTATIONS[n] for n in range(41))
    assert ARDUPILOT_ROTATIONS[41][0] == "PITCH_7" and PX4_ROTATIONS[41][0] == "ROLL_270_YAW_180"
    np.testing.assert_array_equal(matrix(0, 0, 90) @ [1, 0, 0], [0, 1, 0])  # ArduPilot YAW_90: x' = -y, y' = x


def test_imu_tk_of_a_symmetric_calibration_warns_with_the_angle_its_frame_is_turned():
    cal = calibration(CROSS_S, output_units="g")
    raw = counts_at(CROSS_S, OFFSET, orientations_14())
    text, warnings = render(cal, "imu_tk", gravity=LOCAL_G)
    out = imu_tk_apply(text, raw)
    applied = cal.apply(raw) * LOCAL_G
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), np.linalg.norm(applied, axis=1), rtol=1e-8)
    # the turn between the two, measured on the consumer's output itself (Kabsch)
    u, _, vt = np.linalg.svd(out.T @ applied)
    turn = np.degrees(np.arccos((np.trace(u @ vt) - 1) / 2))
    assert turn > 0.1
    [w] = [w for w in warnings if "turned" in w]
    assert f"turned by {turn:.3f} degrees" in w


def test_autopilot_exports_of_an_upper_triangular_calibration_warn_with_the_angle():
    cal = calibration(CROSS_S, model="upper-triangular")
    for fmt in ("ardupilot", "px4"):
        text, warnings = render(cal, fmt)
        turned = [w for w in warnings if "output frame is turned by" in w]
        assert turned and float(turned[0].split("turned by ")[1].split()[0]) > 0.1
        assert f"# WARNING: {turned[0]}" in text


def test_each_export_says_which_frame_it_is_in():
    cal = calibration()
    assert "frame: the calibration's axes turned by ROTATION_ROLL_180 (8)" in render(cal, "px4", rotation=8)[0]
    assert "frame: the calibration's axes; ArduPilot applies" in render(cal, "ardupilot")[0]
    assert "frame: the Imu message's frame" in render(cal, "ros-yaml")[0]


# --- PX4 dead-band ---------------------------------------------------------------------------------

def test_px4_says_which_values_it_will_not_apply_and_the_error_left():
    s = np.diag([1.004, 0.997, 1.003]) / LSB  # |scale - 1| = 0.0058 < 0.01: PX4 keeps 1, 1, 1
    cal = calibration(s)
    text, warnings = render(cal, "px4")
    [w] = [w for w in warnings if "will not apply" in w]
    assert "CAL_ACC0_XSCALE..ZSCALE" in w and "dead-band of 0.01" in w
    assert f"# WARNING: {w}" in text
    stated_mg = float(w.split("error of up to ")[1].split()[0])
    raw = counts_at(s, OFFSET, orientations_14())
    px4 = px4_accel(qgc_read(text), raw)
    worst_mg = 1000 * np.max(np.linalg.norm(px4 - cal.apply(raw) * GRAVITY_MSS / LOCAL_G, axis=1)) / GRAVITY_MSS
    assert 0.5 * stated_mg < worst_mg <= stated_mg * 1.001


def test_px4_applies_a_calibration_outside_its_dead_band_without_a_word():
    assert not any("will not apply" in w for w in render(calibration(), "px4")[1])


# --- ids, vehicle id, limits -----------------------------------------------------------------------

def test_ardupilot_writes_ins_acc_id_for_the_instance_when_known(tmp_path):
    path = tmp_path / "a.param"
    text, warnings = render(calibration(), "ardupilot", instance=1, ardupilot_device_id="0x230a0a")
    path.write_text(text)
    params = ardupilot_params(path)
    assert params["INS_ACC2_ID"] == 0x230A0A
    assert set(params) == {"INS_ACC2_ID"} | {f"INS_ACC2{k}_{a}" for k in ("OFFS", "SCAL") for a in "XYZ"}
    assert not any("_ID not written" in w for w in warnings)


def test_ardupilot_without_a_device_id_warns_with_the_exact_step():
    text, warnings = render(calibration(), "ardupilot")
    [w] = [w for w in warnings if "INS_ACC_ID not written" in w]
    assert "3D Accel calibration needed" in w and "--ardupilot-device-id" in w and "param show INS_ACC_ID" in w
    assert "INS_ACC_ID," not in text


def test_qgc_layout_field_by_field_with_the_vehicle_id_option():
    text, _ = render(calibration(), "px4", px4_device_id=2359554, qgc_vehicle_id=7, instance=2)
    data = [line for line in text.splitlines() if not line.startswith("#")]
    assert len(data) == 7
    for line in data:
        vehicle, component, name, value, mav_type = line.split("\t")
        assert vehicle == "7" and component == "1"
        assert name.startswith("CAL_ACC2_")
        assert mav_type == ("6" if name == "CAL_ACC2_ID" else "9")  # MAV_PARAM_TYPE_INT32 / _REAL32
        float(value)
    assert qgc_read(text, vehicle_id=7)["CAL_ACC2_ID"] == (1, "2359554", 6)
    with pytest.raises(ValueError, match="System Id 7"):
        qgc_read(text, vehicle_id=1)  # QGC refuses a file saved for another vehicle


def test_unsigned_adc_offsets_are_refused_for_the_autopilots_unless_forced():
    cal = calibration(b=np.array([32768.0, 32768.0, 32768.0]))
    for fmt in ("ardupilot", "px4"):
        with pytest.raises(ExportError, match="unsigned ADC.*--force"):
            render(cal, fmt)
        text, warnings = render(cal, fmt, force=True)
        assert any("--force was given" in w for w in warnings)


@pytest.mark.parametrize("fmt,options,message", [
    ("ardupilot", {"instance": 3}, "--instance"),
    ("px4", {"instance": -1}, "--instance"),
    ("px4", {"qgc_vehicle_id": 0}, "--qgc-vehicle-id"),
    ("px4", {"px4_device_id": "12\nARMING_CHECK 0"}, "--px4-device-id"),
    ("ardupilot", {"ardupilot_device_id": 1 << 32}, "--ardupilot-device-id"),
])
def test_bad_export_options_are_export_errors_naming_the_option(fmt, options, message):
    with pytest.raises(ExportError, match=message):
        render(calibration(), fmt, **options)


def test_ros_yaml_honours_lsb_per_g_when_the_calibration_has_none():
    cal = calibration(lsb=None)
    with pytest.raises(ExportError, match="--lsb-per-g"):
        render(cal, "ros-yaml")
    raw = counts_at(DIAG_S, OFFSET, orientations_14())
    text, _ = render(cal, "ros-yaml", lsb_per_g=LSB)
    assert one_constant(imu_calib_apply(text, raw), cal.apply(raw)) == pytest.approx(GRAVITY_MSS / LOCAL_G)


def test_px4_names_a_tiny_offset_it_will_not_apply_and_its_error_in_mg():
    b = np.array([5.0, -3.0, 4.0])  # 0.3 mg: |offset| about 0.004 m/s^2, inside PX4's 0.01
    cal = calibration(b=b)
    text, warnings = render(cal, "px4")
    [w] = [w for w in warnings if "will not apply" in w]
    assert "CAL_ACC0_XOFF..ZOFF" in w
    stated_mg = float(w.split("error of up to ")[1].split()[0])
    raw = counts_at(DIAG_S, b, orientations_14())
    px4 = px4_accel(qgc_read(text), raw)
    worst_mg = 1000 * np.max(np.linalg.norm(px4 - cal.apply(raw) * GRAVITY_MSS / LOCAL_G, axis=1)) / GRAVITY_MSS
    assert worst_mg == pytest.approx(stated_mg, rel=1e-3)
