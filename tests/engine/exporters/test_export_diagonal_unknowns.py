"""A diagonal calibration in the full-matrix formats: its unfitted cross-axis terms are said to be
unknown (a comment in the file and a warning), or the export is refused where the file cannot say it."""

from __future__ import annotations

import pytest
import yaml

from app.cli.commands import main
from calib_engine.support.errors import EXIT_OK, EXIT_USAGE
from calib_engine.exporters import ExportError, read, render
from calib_engine.pipeline import CalibrateOptions, calibrate_poses
from tests.export_fixtures import make_calibration


@pytest.fixture(scope="module")
def diagonal():
    cal = make_calibration()
    return calibrate_poses(cal.poses, cal.input_units, cal.lsb_per_g, cal.gravity, CalibrateOptions(model="diagonal"))


def _unknown(text: str) -> bool:
    return "cross-axis terms" in text and "UNKNOWN" in text and "not measured as 0" in text


def test_the_c_header_of_a_diagonal_calibration_says_in_its_comment_that_the_cross_axis_terms_are_unknown(diagonal):
    text, warnings = render(diagonal, "header")
    comment = " ".join(line.lstrip(" /*") for line in text.split("*/", 1)[0].splitlines())
    assert _unknown(comment) and "off-diagonal elements of the matrix" in comment
    assert any(_unknown(w) for w in warnings)


def test_the_ros_yaml_of_a_diagonal_calibration_says_in_a_comment_that_the_cross_axis_terms_are_unknown(diagonal):
    text, warnings = render(diagonal, "ros-yaml")
    comments = [line for line in text.splitlines() if line.startswith("#")]
    assert any(_unknown(c) and "off-diagonal elements of SM" in c for c in comments)
    assert any(_unknown(w) for w in warnings)
    assert len(yaml.safe_load(text)["SM"]) == 9  # still what imu_calib's loader reads


def test_the_imu_tk_export_of_a_diagonal_calibration_is_refused_as_its_file_cannot_say_so(diagonal):
    with pytest.raises(ExportError, match="holds no comment") as e:
        render(diagonal, "imu_tk")
    assert _unknown(str(e.value)) and "--force" in str(e.value)


def test_the_cli_refuses_a_diagonal_imu_tk_export_and_with_force_writes_it_with_a_warning(diagonal, tmp_path, capsys):
    diagonal.save(tmp_path / "cal.json")
    out = tmp_path / "d.calib"
    args = ["export", str(tmp_path / "cal.json"), "--format", "imu_tk", "--out", str(out)]
    assert main(args) == EXIT_USAGE and not out.exists()
    assert "holds no comment" in capsys.readouterr().err
    assert main([*args, "--force"]) == EXIT_OK
    assert any(_unknown(line) for line in capsys.readouterr().err.splitlines() if line.startswith("warning: "))
    assert len(out.read_text().split()) == 21  # imu_tk's layout: T, K, b and nothing else
    back = read(out, "imu_tk", input_units="counts")
    assert abs(back.matrix - diagonal.in_model("upper-triangular").matrix * 9.80665).max() < 1e-9


@pytest.mark.parametrize("fmt", ["header", "ros-yaml", "imu_tk"])
def test_a_full_calibration_is_not_said_to_have_unknown_terms(fmt):
    text, warnings = render(make_calibration(), fmt)
    assert not _unknown(text) and not any(_unknown(w) for w in warnings)
