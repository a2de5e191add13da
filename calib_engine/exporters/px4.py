"""PX4 parameter file (QGroundControl ``.params``): CAL_ACC<n>_ID, _XOFF.._ZOFF, _XSCALE.._ZSCALE.

Conventions, checked against PX4-Autopilot's ``src/lib/sensor_calibration/Accelerometer.hpp``:
``Correct(data) = rotation * ((data - thermal_offset - offset) .emult(scale))``, so
``a = diag(scale) (y - offset)`` in the sensor frame before the board rotation, y in m/s^2
(sensor_accel); the parameter definitions give CAL_ACC0_XOFF in m/s^2 and the scales unitless
(0.1..3.0). offset = our bias b and scale = diag(S) after converting to m/s^2 in and out.
CAL_ACC<n>_ID must equal the sensor's DEVICE_ID or PX4 ignores the whole set
(``FindCalibrationIndex``): it is taken from ``px4_device_id=`` or ``cal.device["px4_device_id"]``
and is left out, with a warning, when unknown.

QGC file rows are ``vehicle-id  component-id  name  value  type`` separated by tabs, type 9 for
REAL32 and 6 for INT32 (MAVLink MAV_PARAM_TYPE). PX4 has no cross-axis terms: they are dropped
and the file says so in a comment, with the worst error that leaves (``diagonal.py``).
"""

from __future__ import annotations

from ..calibration import Calibration
from .diagonal import diagonal_fit
from .identity import device_id
from .units import convert

SUFFIX = ".params"
DESCRIPTION = "PX4 CAL_ACC0_* (QGroundControl .params, m/s^2, no cross-axis terms)"

REAL32, INT32 = 9, 6


def render(cal: Calibration, instance: int = 0, px4_device_id: int | None = None, gravity: float | None = None,
           lsb_per_g: float | None = None, **_: object) -> tuple[str, list[str]]:
    if not 0 <= instance <= 3:
        raise ValueError(f"PX4 accelerometer calibration index must be 0..3, not {instance}")
    si = convert(cal, input_units="m/s^2", output_units="m/s^2", gravity=gravity, lsb_per_g=lsb_per_g)
    fit = diagonal_fit(si)
    warnings = [fit.warning("m/s^2", "PX4")]
    dev_id = px4_device_id if px4_device_id is not None else (cal.device or {}).get("px4_device_id")
    p = f"CAL_ACC{instance}_"
    if dev_id is None:
        warnings.append(
            f"{p}ID not written: PX4 uses these values only for the sensor whose DEVICE_ID equals {p}ID; "
            "keep the vehicle's current value or pass --px4-device-id"
        )
    for axis, s in zip("XYZ", fit.scale):
        if not 0.1 <= s <= 3.0:
            warnings.append(f"{p}{axis}SCALE = {s:.4g} is outside PX4's range 0.1..3.0")
    rows = [
        f"# AccelCal calibration for device {device_id(cal)}, calibrated {cal.created}",
        "# PX4 applies: accel = (raw - CAL_ACCn_OFF) .* CAL_ACCn_SCALE, sensor frame, m/s^2",
        f"# converted with g = {si.extra['local_gravity']:.6g} m/s^2",
        *(f"# WARNING: {w}" for w in warnings),
        "#",
        "# Vehicle-Id Component-Id Name Value Type",
    ]
    if dev_id is not None:
        rows.append(f"1\t1\t{p}ID\t{int(dev_id)}\t{INT32}")
    rows += [f"1\t1\t{p}{a}OFF\t{o:.9g}\t{REAL32}" for a, o in zip("XYZ", fit.offset)]
    rows += [f"1\t1\t{p}{a}SCALE\t{s:.9g}\t{REAL32}" for a, s in zip("XYZ", fit.scale)]
    return "\n".join(rows) + "\n", warnings


def parse(text: str, where: str = "px4.params", instance: int = 0, **_: object) -> Calibration:
    """Read CAL_ACC<n>_* back from a QGC .params file (tab-separated rows)."""
    import numpy as np

    from ..calibration import CalibrationFileError

    p = f"CAL_ACC{instance}_"
    values: dict[str, str] = {}
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split()
        if len(parts) < 4:
            raise CalibrationFileError(f"{where}: line {lineno}: expected vehicle, component, name, value, type")
        values[parts[2]] = parts[3]
    names = [f"{p}{a}OFF" for a in "XYZ"] + [f"{p}{a}SCALE" for a in "XYZ"]
    missing = [n for n in names if n not in values]
    if missing:
        raise CalibrationFileError(f"{where}: missing {', '.join(missing)}")
    try:
        nums = [float(values[n]) for n in names]
    except ValueError as e:
        raise CalibrationFileError(f"{where}: {e}") from None
    device = {"px4_device_id": int(values[f"{p}ID"])} if f"{p}ID" in values else {}
    return Calibration(
        matrix=np.diag(nums[3:]), offset=np.array(nums[:3]), input_units="m/s^2", output_units="m/s^2",
        gravity=9.80665, device=device, source={"file": where},
    )
