"""ROS ``imu_calib`` YAML (dpkoch/imu_calib's ``accel_calib``, read by its ``apply_calib`` node).

Checked against imu_calib's ``src/accel_calib/accel_calib.cpp``: ``loadCalib`` reads ``SM``
(a 9-element sequence, row-major 3x3) and ``bias`` (3 elements); ``applyCalib`` computes
``corrected = SM * raw - bias``. Our ``a = M (y - b)`` is therefore ``SM = M`` and
``bias = M b`` (the bias is in the corrected frame and units, not the raw one). The node
calibrates ``sensor_msgs/Imu.linear_acceleration``, which REP 103 puts in m/s^2, so the export
is converted to m/s^2 in and out. Nothing is dropped: SM holds the full matrix. A few extra keys
(``device_id``, ``created``, units) are ignored by imu_calib and let our reader round-trip.
"""

from __future__ import annotations

import json
import re

import numpy as np

from ..calibration import Calibration, CalibrationFileError
from .identity import device_id
from .units import convert

SUFFIX = ".yaml"
DESCRIPTION = "ROS imu_calib YAML (SM, bias; corrected = SM raw - bias, m/s^2)"


def render(cal: Calibration, gravity: float | None = None, **_: object) -> tuple[str, list[str]]:
    warnings = []
    if cal.input_units != "m/s^2" or cal.output_units != "m/s^2":
        cal = convert(cal, input_units="m/s^2", output_units="m/s^2", gravity=gravity)
        warnings.append(
            f"imu_calib works on sensor_msgs/Imu in m/s^2: converted with g = {cal.extra['local_gravity']:.6g} m/s^2"
        )
    sm = np.asarray(cal.matrix, float)
    bias = sm @ np.asarray(cal.offset, float)
    nums = lambda xs: "[" + ", ".join(repr(float(x)) for x in xs) + "]"  # noqa: E731
    text = (
        f"# AccelCal calibration for device {json.dumps(device_id(cal))}, calibrated {cal.created}\n"
        "# imu_calib model: corrected = SM * raw - bias (SM row-major 3x3), raw and corrected in m/s^2\n"
        f"SM: {nums(sm.ravel())}\n"
        f"bias: {nums(bias)}\n"
        f"device_id: {json.dumps(device_id(cal))}\n"
        f"created: {json.dumps(cal.created)}\n"
        "input_units: \"m/s^2\"\n"
        "output_units: \"m/s^2\"\n"
    )
    return text, warnings


def _simple_yaml(text: str, where: str) -> dict:
    """The YAML subset imu_calib files use: ``key: scalar``, ``key: [flow, list]``, block lists."""
    out: dict = {}
    key = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = re.sub(r"\s+#.*$", "", raw) if not raw.lstrip().startswith("#") else ""
        if not line.strip():
            continue
        m = re.match(r"^([A-Za-z_][\w-]*)\s*:\s*(.*)$", line)
        item = re.match(r"^\s*-\s*(.+)$", line)
        if m:
            key, value = m.group(1), m.group(2).strip()
            if value.startswith("["):
                if not value.endswith("]"):
                    raise CalibrationFileError(f"{where}: line {lineno}: unterminated list for {key!r}")
                inner = value[1:-1].strip()
                out[key] = [v.strip() for v in inner.split(",")] if inner else []
            elif value == "":
                out[key] = []
            else:
                out[key] = value.strip().strip('"').strip("'")
        elif item and key is not None and isinstance(out.get(key), list):
            out[key].append(item.group(1).strip())
        else:
            raise CalibrationFileError(f"{where}: line {lineno}: not understood: {raw.strip()!r}")
    return out


def parse(text: str, where: str = "imu_calib.yaml", **_: object) -> Calibration:
    d = _simple_yaml(text, where)
    for key, n in (("SM", 9), ("bias", 3)):
        if not isinstance(d.get(key), list) or len(d[key]) != n:
            raise CalibrationFileError(f"{where}: {key!r} must be a list of {n} numbers")
    try:
        sm = np.array([float(v) for v in d["SM"]]).reshape(3, 3)
        bias = np.array([float(v) for v in d["bias"]])
    except ValueError as e:
        raise CalibrationFileError(f"{where}: {e}") from None
    return Calibration(
        matrix=sm, offset=np.linalg.solve(sm, bias), input_units="m/s^2", output_units="m/s^2",
        gravity=9.80665, device={"id": d["device_id"]} if d.get("device_id") else {},
        created=d.get("created", ""), source={"file": where},
    )
