"""ArduPilot parameter file: INS_ACCOFFS_X/Y/Z, INS_ACCSCAL_X/Y/Z, INS_ACC_ID (Mission Planner ``NAME,VALUE``).

Consumer formula (ArduPilot ``libraries/AP_InertialSensor/AP_InertialSensor_Backend.cpp``,
``AP_InertialSensor_Backend::_rotate_and_correct_accel``): ``accel.rotate(_accel_orientation)``
(the sensor's rotation on the flight controller), ``accel -= _accel_offset``,
``accel.x *= _accel_scale.x`` (y, z alike), then ``accel.rotate(_board_orientation)``
(AHRS_ORIENTATION). The backends make ``accel`` from counts with ``GRAVITY_MSS / LSB``.
So ``a = diag(INS_ACCSCAL) (v - INS_ACCOFFS)`` on the driver's m/s^2 ``v``; INS_ACCOFFS_* are
m/s/s with @Range -3.5 3.5 and INS_ACCSCAL_* have @Range 0.8 1.2 (``AP_InertialSensor.cpp``).

Gravity convention (``driver_units.py``): ArduPilot's output = ``9.80665 / (1 g in output units)``
x ``accelcal apply``'s output, i.e. 1 local g reads GRAVITY_MSS, as ArduPilot's own accel
calibration makes it (it fits |a| = GRAVITY_MSS); the local gravity cancels out.

Frame: the calibration's own axes, taken to be the frame ArduPilot applies offsets in (after the
sensor's rotation, before AHRS_ORIENTATION, which never changes these numbers). A calibration
made on the bare chip's axes needs ``rotation=`` (ArduPilot's Rotation enum, ``rotations.py``):
the export is then in the rotated frame and ArduPilot's output is R times apply's.

ArduPilot has no cross-axis terms: the scales are the diagonal of the symmetric gauge S
(``diagonal.py``); the file says what that drops and what it costs, and by how many degrees the
scale+offset model turns the output frame against ``apply`` when the calibration's matrix is not
symmetric. INS_ACC_ID (INS_ACC2_ID, INS_ACC3_ID) must equal the detected sensor's id or
ArduPilot refuses to arm ("3D Accel calibration needed", ``AP_InertialSensor::register_accel``
sets ``_accel_id_ok`` only when the saved id matches; ``accel_calibrated_ok_all``): it is
written when known (``ardupilot_device_id=`` or ``cal.device["ardupilot_device_id"]``), else a
warning gives the step. Offsets beyond the documented range are refused unless ``force``.
Every comment is escaped (``text_safety.py``): no input string can start a parameter line.
"""

from __future__ import annotations

from calib_engine.calibration.result import Calibration
from calib_engine.exporters.driver_units import (
    check_int,
    int32,
    known_device_id,
    offset_limits,
    scale_offset_export,
)
from calib_engine.exporters.identity import device_id
from calib_engine.exporters.text_safety import comment_text, safe_line

SUFFIX = ".param"
DESCRIPTION = "ArduPilot INS_ACCOFFS_*/INS_ACCSCAL_*/INS_ACC_ID (.param, m/s^2, 1 g = 9.80665, no cross-axis terms)"

PREFIXES = {0: ("INS_ACCOFFS", "INS_ACCSCAL"), 1: ("INS_ACC2OFFS", "INS_ACC2SCAL"), 2: ("INS_ACC3OFFS", "INS_ACC3SCAL")}
ID_NAMES = {0: "INS_ACC_ID", 1: "INS_ACC2_ID", 2: "INS_ACC3_ID"}
OFFSET_LIMIT = 3.5  # m/s^2, INS_ACCOFFS_* @Range in AP_InertialSensor.cpp
SCALE_RANGE = (0.8, 1.2)  # INS_ACCSCAL_* @Range


def render(cal: Calibration, instance: int = 0, gravity: float | None = None, lsb_per_g: float | None = None,
           ardupilot_device_id: int | None = None, rotation: str | int | None = None, force: bool = False,
           **_: object) -> tuple[str, list[str]]:
    """The .param text and its warnings (what ArduPilot drops, will not accept, or needs)."""
    instance = check_int(instance, "--instance (ArduPilot accelerometer: 0 = INS_ACC, 1 = INS_ACC2, 2 = INS_ACC3)", 0, 2)
    fit = scale_offset_export(cal, "ardupilot", "GRAVITY_MSS", lsb_per_g, rotation, gravity, force)
    drv, warnings = fit.drv, fit.warnings
    off_name, scal_name = PREFIXES[instance]
    id_name = ID_NAMES[instance]
    warnings += offset_limits([f"{off_name}_{a}" for a in "XYZ"], fit.offset, OFFSET_LIMIT, "ArduPilot",
                              "INS_ACCOFFS @Range in AP_InertialSensor.cpp", force)
    for axis, s in zip("XYZ", fit.scale):
        if not SCALE_RANGE[0] <= s <= SCALE_RANGE[1]:
            warnings.append(f"{scal_name}_{axis} = {s:.4g} is outside ArduPilot's range 0.8..1.2 "
                            "(its own accel calibration would reject it)")
    offsets = [f"{o:.7g}" for o in fit.offset]
    if all(float(o) == 0.0 for o in offsets):
        warnings.append(f"{off_name}_X/Y/Z are all exactly 0: ArduPilot reads that as never calibrated "
                        "('3D Accel calibration needed')")
    dev = known_device_id(ardupilot_device_id, cal, "ardupilot_device_id", "--ardupilot-device-id")
    if dev is None:
        warnings.append(
            f"{id_name} not written: ArduPilot refuses to arm ('3D Accel calibration needed') until {id_name} "
            f"holds the id of the accelerometer it detects. Connect the vehicle, read {id_name} (ArduPilot puts "
            f"the detected id there at boot: Mission Planner's Full Parameter List, or MAVProxy 'param show "
            f"{id_name}') and export again with --ardupilot-device-id <that number>"
        )
    comments = [
        f"AccelCal calibration for device {comment_text(device_id(cal))}, calibrated {comment_text(cal.created)}",
        f"ArduPilot applies: accel = (v - {off_name}) * {scal_name} per axis, v = the driver's m/s^2 "
        "(AP_InertialSensor_Backend::_rotate_and_correct_accel)",
        drv.convention(),
        f"frame: {fit.frame}; ArduPilot applies these after the sensor's own rotation and before AHRS_ORIENTATION",
        *(f"WARNING: {w}" for w in warnings),
    ]
    lines = [safe_line(f"# {c}") for c in comments]
    if dev is not None:
        lines.append(f"{id_name},{int32(dev)}")
    lines += [f"{off_name}_{a},{o}" for a, o in zip("XYZ", offsets)]
    lines += [f"{scal_name}_{a},{s:.7g}" for a, s in zip("XYZ", fit.scale)]
    return "\n".join(lines) + "\n", warnings


def parse(text: str, where: str = "ardupilot.param", instance: int = 0, **_: object) -> Calibration:
    """Read INS_ACC*OFFS/SCAL back (Mission Planner ``NAME,VALUE`` or MAVProxy ``NAME VALUE``)."""
    import numpy as np

    from calib_engine.calibration.result import CalibrationFileError

    off_name, scal_name = PREFIXES[check_int(instance, "--instance", 0, 2)]
    values: dict[str, float] = {}
    for lineno, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) < 2:
            raise CalibrationFileError(f"{where}: line {lineno}: expected NAME,VALUE")
        try:
            values[parts[0]] = float(parts[1])
        except ValueError:
            raise CalibrationFileError(f"{where}: line {lineno}: {parts[1]!r} is not a number") from None
    names = [f"{off_name}_{a}" for a in "XYZ"] + [f"{scal_name}_{a}" for a in "XYZ"]
    missing = [n for n in names if n not in values]
    if missing:
        raise CalibrationFileError(f"{where}: missing {', '.join(missing)}")
    return Calibration(
        matrix=np.diag([values[n] for n in names[3:]]), offset=np.array([values[n] for n in names[:3]]),
        input_units="m/s^2", output_units="m/s^2", gravity=9.80665, source={"file": where},
        device={"ardupilot_device_id": int(values[ID_NAMES[instance]]) % (1 << 32)} if ID_NAMES[instance] in values else {},
    )
