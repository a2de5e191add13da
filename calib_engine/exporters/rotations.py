"""The autopilots' sensor-rotation enums, as data: number -> (name, roll, pitch, yaw in degrees).

Sources: ArduPilot ``libraries/AP_Math/rotations.h`` (``enum Rotation``) and PX4-Autopilot
``src/lib/conversion/rotation.h`` (``enum Rotation`` and its ``rot_lookup[]`` table of roll,
pitch, yaw). Numbers 0-40 are the same in both (they follow MAVLink's MAV_SENSOR_ORIENTATION);
above 40 they differ. Both turn a vector by ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (PX4's
``get_rot_matrix`` builds ``Dcmf(Eulerf(roll, pitch, yaw))``; ArduPilot's ``Vector3::rotate``
writes the same products out by hand, e.g. YAW_90: ``x' = -y, y' = x``).

Where it matters for an export: ArduPilot (``AP_InertialSensor_Backend::_rotate_and_correct_accel``)
turns the chip's axes by the sensor's rotation on the flight controller first, then applies
INS_ACCOFFS/INS_ACCSCAL, then AHRS_ORIENTATION; PX4's drivers turn the chip's axes by their
rotation before publishing ``sensor_accel``, and ``calibration::Accelerometer::Correct`` applies
CAL_ACCn_OFF/SCALE before SENS_BOARD_ROT. So AHRS_ORIENTATION and SENS_BOARD_ROT never touch the
exported numbers; the sensor's own rotation (hwdef, or the driver's ``-R``) does, when the
calibration was made from readings in the bare chip axes.
"""

from __future__ import annotations

import numpy as np

from calib_engine.exporters.errors import ExportError

_SHARED: dict[int, tuple[str, int, int, int]] = {
    0: ("NONE", 0, 0, 0), 1: ("YAW_45", 0, 0, 45), 2: ("YAW_90", 0, 0, 90), 3: ("YAW_135", 0, 0, 135),
    4: ("YAW_180", 0, 0, 180), 5: ("YAW_225", 0, 0, 225), 6: ("YAW_270", 0, 0, 270), 7: ("YAW_315", 0, 0, 315),
    8: ("ROLL_180", 180, 0, 0), 9: ("ROLL_180_YAW_45", 180, 0, 45), 10: ("ROLL_180_YAW_90", 180, 0, 90),
    11: ("ROLL_180_YAW_135", 180, 0, 135), 12: ("PITCH_180", 0, 180, 0), 13: ("ROLL_180_YAW_225", 180, 0, 225),
    14: ("ROLL_180_YAW_270", 180, 0, 270), 15: ("ROLL_180_YAW_315", 180, 0, 315), 16: ("ROLL_90", 90, 0, 0),
    17: ("ROLL_90_YAW_45", 90, 0, 45), 18: ("ROLL_90_YAW_90", 90, 0, 90), 19: ("ROLL_90_YAW_135", 90, 0, 135),
    20: ("ROLL_270", 270, 0, 0), 21: ("ROLL_270_YAW_45", 270, 0, 45), 22: ("ROLL_270_YAW_90", 270, 0, 90),
    23: ("ROLL_270_YAW_135", 270, 0, 135), 24: ("PITCH_90", 0, 90, 0), 25: ("PITCH_270", 0, 270, 0),
    26: ("PITCH_180_YAW_90", 0, 180, 90), 27: ("PITCH_180_YAW_270", 0, 180, 270),
    28: ("ROLL_90_PITCH_90", 90, 90, 0), 29: ("ROLL_180_PITCH_90", 180, 90, 0),
    30: ("ROLL_270_PITCH_90", 270, 90, 0), 31: ("ROLL_90_PITCH_180", 90, 180, 0),
    32: ("ROLL_270_PITCH_180", 270, 180, 0), 33: ("ROLL_90_PITCH_270", 90, 270, 0),
    34: ("ROLL_180_PITCH_270", 180, 270, 0), 35: ("ROLL_270_PITCH_270", 270, 270, 0),
    36: ("ROLL_90_PITCH_180_YAW_90", 90, 180, 90), 37: ("ROLL_90_YAW_270", 90, 0, 270),
    38: ("ROLL_90_PITCH_68_YAW_293", 90, 68, 293), 39: ("PITCH_315", 0, 315, 0),
    40: ("ROLL_90_PITCH_315", 90, 315, 0),
}

ARDUPILOT_ROTATIONS = {**_SHARED, 41: ("PITCH_7", 0, 7, 0)}
PX4_ROTATIONS = {
    **_SHARED,
    41: ("ROLL_270_YAW_180", 270, 0, 180), 42: ("ROLL_270_YAW_270", 270, 0, 270),
    43: ("PITCH_90_YAW_180", 0, 90, 180), 44: ("PITCH_9_YAW_180", 0, 9, 180), 45: ("PITCH_45", 0, 45, 0),
    46: ("ROLL_270_YAW_225", 270, 0, 225), 47: ("ROLL_270_YAW_315", 270, 0, 315),
}
TABLES = {"ardupilot": ARDUPILOT_ROTATIONS, "px4": PX4_ROTATIONS}


def matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` (degrees), rounded to exact 0/+-1 where the angle is a right one."""
    r, p, y = np.radians([roll, pitch, yaw])
    cx, sx, cy, sy, cz, sz = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    m = rz @ ry @ rx
    return np.where(np.abs(m - np.round(m)) < 1e-12, np.round(m), m)


def lookup(value: str | int, autopilot: str) -> tuple[int, str, np.ndarray]:
    """(number, name, matrix) of a rotation given by number or name (``ROLL_180``, ``Roll180``).

    Only the 24 right-angle rotations are accepted: a scale-per-axis calibration turned by 45
    degrees is no longer a scale per axis, so the export could not hold it.
    """
    table = TABLES[autopilot]
    text = str(value).strip()
    if text.lstrip("-").isdigit():
        number = int(text)
    else:
        key = text.upper().removeprefix("ROTATION_").replace("-", "_")
        squashed = {name.replace("_", ""): n for n, (name, *_) in table.items()}
        number = squashed.get(key.replace("_", ""), -1)
    if number not in table:
        raise ExportError(
            f"--rotation {text}: not a rotation of {autopilot}'s enum (0..{max(table)} or a name such as ROLL_180)"
        )
    name, roll, pitch, yaw = table[number]
    m = matrix(roll, pitch, yaw)
    if not np.all(np.isin(m, (-1.0, 0.0, 1.0))):
        raise ExportError(
            f"--rotation {number} ({name}) is not a right-angle rotation: per-axis scales turned by it "
            "are no longer per-axis, so this export cannot hold them; use a rotation of 90-degree steps"
        )
    return number, name, m
