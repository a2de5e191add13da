"""ArduPilot parameter file: INS_ACCOFFS_X/Y/Z and INS_ACCSCAL_X/Y/Z (Mission Planner ``NAME,VALUE``).

Conventions, checked against ArduPilot's code: ``AP_InertialSensor_Backend::_rotate_and_correct_accel``
does ``accel -= accel_offset; accel.x *= accel_scale.x ...`` in the sensor frame, before the board
rotation; ``AP_InertialSensor.cpp`` documents INS_ACCOFFS_* in m/s/s (range -3.5..3.5) and
INS_ACCSCAL_* as unitless scales (range 0.8..1.2). So ``a = diag(scale) (y - offset)`` with y the
driver's uncalibrated sensor-frame reading in m/s^2: offset = our bias b and scale = diag(S) after
converting the calibration to m/s^2 in and out. Instance 0 writes INS_ACCOFFS/INS_ACCSCAL,
instance 1 INS_ACC2OFFS/INS_ACC2SCAL, instance 2 INS_ACC3OFFS/INS_ACC3SCAL.

ArduPilot has no cross-axis terms: the symmetric gauge's sxy, sxz, syz are dropped and the file
says so in a comment, with the worst error that leaves (``diagonal.py``). Values outside
ArduPilot's documented ranges are flagged (ArduPilot's own calibration would reject them).
"""

from __future__ import annotations

from ..calibration import Calibration
from .diagonal import diagonal_fit
from .identity import device_id
from .units import convert

SUFFIX = ".param"
DESCRIPTION = "ArduPilot INS_ACCOFFS_*/INS_ACCSCAL_* (.param, m/s^2, no cross-axis terms)"

PREFIXES = {0: ("INS_ACCOFFS", "INS_ACCSCAL"), 1: ("INS_ACC2OFFS", "INS_ACC2SCAL"), 2: ("INS_ACC3OFFS", "INS_ACC3SCAL")}


def render(cal: Calibration, instance: int = 0, gravity: float | None = None, lsb_per_g: float | None = None,
           **_: object) -> tuple[str, list[str]]:
    if instance not in PREFIXES:
        raise ValueError(f"ArduPilot accelerometer instance must be 0, 1 or 2, not {instance}")
    si = convert(cal, input_units="m/s^2", output_units="m/s^2", gravity=gravity, lsb_per_g=lsb_per_g)
    fit = diagonal_fit(si)
    warnings = [fit.warning("m/s^2", "ArduPilot")]
    off_name, scal_name = PREFIXES[instance]
    for axis, o, s in zip("XYZ", fit.offset, fit.scale):
        if abs(o) > 3.5:
            warnings.append(f"{off_name}_{axis} = {o:.4g} m/s^2 is outside ArduPilot's range -3.5..3.5")
        if not 0.8 <= s <= 1.2:
            warnings.append(f"{scal_name}_{axis} = {s:.4g} is outside ArduPilot's range 0.8..1.2")
    lines = [
        f"# AccelCal calibration for device {device_id(cal)}, calibrated {cal.created}",
        "# ArduPilot applies: accel = (raw - INS_ACCOFFS) * INS_ACCSCAL per axis, sensor frame, m/s^2",
        f"# converted with g = {si.extra['local_gravity']:.6g} m/s^2",
    ] + [f"# WARNING: {w}" for w in warnings] + [
        *(f"{off_name}_{a},{o:.7g}" for a, o in zip("XYZ", fit.offset)),
        *(f"{scal_name}_{a},{s:.7g}" for a, s in zip("XYZ", fit.scale)),
    ]
    return "\n".join(lines) + "\n", warnings


def parse(text: str, where: str = "ardupilot.param", instance: int = 0, **_: object) -> Calibration:
    """Read INS_ACC*OFFS/SCAL back (Mission Planner ``NAME,VALUE`` or MAVProxy ``NAME VALUE``)."""
    import numpy as np

    from ..calibration import CalibrationFileError

    off_name, scal_name = PREFIXES[instance]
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
    )
