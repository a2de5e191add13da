"""No input becomes code: every hostile string in every text field each exporter writes.

The calibration file is untrusted input. For json, csv, imu_tk, ros-yaml, ardupilot and px4,
each string of ``tests/hostile_strings.HOSTILE`` goes into each text field (device id, serial,
name, source file and hash, solver name, quality strings, created, units, model, the
autopilot device ids); the output is then read by the consumer's own reader (pymavlink, QGC's
layout, PyYAML, csv, json) and must hold exactly the expected parameters, keys or rows.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import re

import numpy as np
import pytest

from calib_engine.calibration.result import CalibrationFileError
from calib_engine.exporters import ExportError, render
from calib_engine.exporters.csv_format import COLUMNS
from calib_engine.exporters.identity import device_id
from calib_engine.exporters.text_safety import MAX_TEXT, ascii_escape, csv_text, yaml_string, yaml_unquote
from tests.export_fixtures import make_calibration
from tests.fakes.hostile_strings import HOSTILE
from tests.engine.exporters.test_export_consumers import ardupilot_params, qgc_read

FORMATS = ["json", "csv", "imu_tk", "ros-yaml", "ardupilot", "px4"]
BASE = make_calibration("counts")
BASE.poses = BASE.poses[:3]  # the text fields are what is under test; three rests keep 6000 renders fast

# every text field an exporter may copy out of the calibration, as a function that plants a string
FIELDS = {
    "device.id": lambda c, s: c.device.update(id=s),
    "device.serial": lambda c, s: (c.device.pop("id", None), c.device.update(serial=s)),
    "device.name": lambda c, s: (c.device.pop("id", None), c.device.update(name=s)),
    "source.file": lambda c, s: (c.device.pop("id", None), c.source.update(file=s)),
    "source.sha256": lambda c, s: c.source.update(sha256=s),
    "solver.name": lambda c, s: c.solver.update(name=s),
    "quality.reason": lambda c, s: c.quality["checks"][0].update(reason=s),
    "quality.rms_residual": lambda c, s: c.quality.update(rms_residual=s, poses=s),
    "created": lambda c, s: setattr(c, "created", s),
    "input_units": lambda c, s: setattr(c, "input_units", s),
    "output_units": lambda c, s: setattr(c, "output_units", s),
    "model": lambda c, s: setattr(c, "model", s),
    "device.px4_device_id": lambda c, s: c.device.update(px4_device_id=s),
    "device.ardupilot_device_id": lambda c, s: c.device.update(ardupilot_device_id=s),
}
# fields whose hostile values an exporter may refuse (ExportError) instead of writing them escaped
REFUSABLE = {"input_units", "output_units", "model", "device.px4_device_id", "device.ardupilot_device_id"}
# the JSON writer re-reads what it writes through the file's validation, which wants these to be
# an ISO 8601 date and a number: a string there is refused, never written
REFUSABLE_JSON = {"created", "quality.rms_residual"}
PRINTABLE = re.compile(r"[\x20-\x7e\n]*\Z")


def planted(field: str, text: str):
    cal = copy.deepcopy(BASE)
    FIELDS[field](cal, text)
    return cal


def cut(text: str) -> str:
    """What an escaped text field stands for: the input, cut to MAX_TEXT characters."""
    return text if len(text) <= MAX_TEXT else text[:MAX_TEXT] + f"...(+{len(text) - MAX_TEXT} chars)"


def exported(fmt: str, cal):
    """The export's text, or None when the exporter refused the input with an ExportError."""
    try:
        return render(cal, fmt)[0]
    except (ExportError, CalibrationFileError):
        return None


def check_ardupilot(text: str, cal, tmp_path) -> None:
    names = {f"INS_ACC{k}_{a}" for k in ("OFFS", "SCAL") for a in "XYZ"}
    data = [line for line in text.splitlines() if not line.startswith("#")]
    assert all(re.fullmatch(r"INS_ACC(OFFS|SCAL)_[XYZ],-?[0-9.e+-]+", line) for line in data), data
    path = tmp_path / "h.param"
    path.write_text(text)
    assert set(ardupilot_params(path)) == names  # pymavlink's own loader: nothing more, nothing less


def check_px4(text: str, cal, tmp_path) -> None:
    names = {f"CAL_ACC0_{a}{k}" for k in ("OFF", "SCALE") for a in "XYZ"}
    data = [line for line in text.split("\n") if line and not line.startswith("#")]
    assert all(len(line.split("\t")) == 5 for line in data)
    assert set(qgc_read(text)) == names


def check_ros_yaml(text: str, cal, tmp_path) -> None:
    yaml = pytest.importorskip("yaml")
    node = yaml.safe_load(text)
    assert set(node) == {"SM", "bias", "device_id", "created", "input_units", "output_units"}
    assert len(node["SM"]) == 9 and len(node["bias"]) == 3
    assert node["device_id"] == cut(device_id(cal)) and node["created"] == cut(cal.created)


def check_csv(text: str, cal, tmp_path) -> None:
    rows = list(csv.reader(io.StringIO(text)))
    assert len(rows) == 2 and rows[0] == COLUMNS and len(rows[1]) == len(COLUMNS)
    assert not any(cell.startswith(("=", "+", "@")) for cell in rows[1])
    row = dict(zip(COLUMNS, rows[1]))
    assert row["device_id"] == csv_text(device_id(cal)) and row["solver"] == csv_text(cal.solver["name"])
    assert row["rms_residual"] == "" or float(row["rms_residual"]) >= 0  # a number we formatted, or nothing


def check_json(text: str, cal, tmp_path) -> None:
    d = json.loads(text)
    for key in ("id", "serial", "name"):
        if cal.device.get(key):
            assert d["device"][key] == cal.device[key]  # the exact string back: JSON escaped it
    assert d["source"] == cal.source and d["solver"]["name"] == cal.solver["name"] and d["created"] == (cal.created or d["created"])


def check_imu_tk(text: str, cal, tmp_path) -> None:
    assert re.fullmatch(r"[0-9eE.+\- \n]*", text)
    assert len(text.split()) == 21


CHECKS = {"ardupilot": check_ardupilot, "px4": check_px4, "ros-yaml": check_ros_yaml, "csv": check_csv,
          "json": check_json, "imu_tk": check_imu_tk}


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("field", list(FIELDS))
def test_every_hostile_string_in_every_field_stays_data(fmt, field, tmp_path):
    written = 0
    for s in HOSTILE:
        cal = planted(field, s)
        text = exported(fmt, cal)
        refusable = REFUSABLE | (REFUSABLE_JSON if fmt == "json" else set())
        if text is None:  # refused (e.g. units it does not know, a device id that is no number)
            assert field in refusable, (fmt, field, s)
            continue
        written += 1
        assert PRINTABLE.match(text.replace("\t", " ")), (fmt, field, s)  # no control, bidi or non-ASCII
        CHECKS[fmt](text, cal, tmp_path)
    assert field in refusable or written == len(HOSTILE)


def test_a_device_id_with_newlines_injects_no_parameter_line(tmp_path):
    cal = planted("device.id", "\nARMING_CHECK 0\n1\t1\tCOM_ARM_WO_GPS\t1\t6\n")
    text, _ = render(cal, "ardupilot")
    path = tmp_path / "x.param"
    path.write_text(text)
    assert "ARMING_CHECK" not in ardupilot_params(path)
    assert "COM_ARM_WO_GPS" not in qgc_read(render(cal, "px4")[0])
    assert "# AccelCal calibration for device \\x0aARMING_CHECK 0\\x0a1\\x091" in text


def test_an_autopilot_device_id_that_is_not_a_number_is_refused_naming_the_option():
    with pytest.raises(ExportError, match="--px4-device-id"):
        render(planted("device.px4_device_id", "7\nARMING_CHECK 0"), "px4")


def test_escaping_keeps_printable_ascii_and_shows_everything_else():
    assert ascii_escape("board-7 (rev B)") == "board-7 (rev B)"
    assert ascii_escape("a\u2028b\\") == "a\\u2028b\\\\"
    assert ascii_escape("\U0001F600") == "\\U0001f600"
    assert csv_text("=HYPERLINK(1)") == "'=HYPERLINK(1)"


@pytest.mark.parametrize("s", HOSTILE)
def test_yaml_strings_parse_back_to_the_input(s):
    assert yaml_unquote(yaml_string(s)[1:-1]) == cut(s)


def test_units_no_consumer_knows_are_refused_not_written():
    for fmt in ("ardupilot", "px4", "ros-yaml", "imu_tk"):
        with pytest.raises(ExportError, match="units"):
            render(planted("output_units", "g\n#define EVIL 1"), fmt)
    assert np.isfinite(BASE.matrix).all()


@pytest.mark.parametrize("fmt", ["imu_tk", "ros-yaml", "ardupilot", "px4"])
def test_a_non_finite_matrix_is_refused_not_written_as_nan(fmt):
    cal = copy.deepcopy(BASE)
    cal.matrix = cal.matrix.copy()
    cal.matrix[0, 0] = np.nan
    with pytest.raises((ExportError, ValueError)):
        render(cal, fmt)
