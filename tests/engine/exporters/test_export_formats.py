"""Every export format: what it writes, what its reader gives back, and what it drops."""

from __future__ import annotations

import numpy as np
import pytest

from calib_engine.calibration.result import Calibration
from calib_engine.exporters import FORMATS, ExportError, export, read, readable_formats, render
from calib_engine.exporters.identity import file_sha256
from calib_engine.exporters.units import convert
from tests.export_fixtures import make_calibration

G = 9.80665
RAW = np.array([[300.0, -200.0, 16900.0], [16700.0, -150.0, 600.0], [-9000.0, 12000.0, -8000.0]])


def diagonal_calibration() -> Calibration:
    """A calibration without cross-axis terms, which scale+offset formats hold exactly."""
    cal = make_calibration("m/s^2")
    cal.matrix, cal.offset = np.diag([1.01, 0.99, 1.004]), np.array([0.2, -0.1, 0.35])
    return cal


def test_registry_has_exactly_the_design_formats():
    assert list(FORMATS) == ["json", "header", "csv", "imu_tk", "ros-yaml", "ardupilot", "px4"]
    assert {"json", "csv", "imu_tk", "ros-yaml"} <= set(readable_formats())


def test_unknown_format_is_refused_with_the_list_of_formats(tmp_path):
    with pytest.raises(ExportError, match="json, header, csv"):
        export(make_calibration(), "matlab", tmp_path / "x")


def test_units_conversion_keeps_the_calibrated_values_and_inverts_exactly():
    cal = make_calibration("counts")
    si = convert(cal, input_units="m/s^2", output_units="m/s^2")
    raw_si = RAW / cal.lsb_per_g * G
    np.testing.assert_allclose(si.apply(raw_si), cal.apply(RAW) * G, rtol=1e-12)
    back = convert(si, input_units="counts", output_units="g")
    np.testing.assert_allclose(back.matrix, cal.matrix, rtol=1e-12)
    np.testing.assert_allclose(back.covariance, cal.covariance, rtol=1e-10)


def test_json_round_trip_keeps_everything_and_adds_session_hash_and_device_id(tmp_path):
    session = tmp_path / "board.csv"
    session.write_text("t,ax,ay,az\n0,0,0,1\n")
    cal = make_calibration()
    cal.device, cal.source = {"name": "bench-3"}, {}
    out = export(cal, "json", tmp_path / "cal.json", session=session)
    back = read(out.path)
    np.testing.assert_array_equal(back.matrix, cal.matrix)
    np.testing.assert_array_equal(back.offset, cal.offset)
    np.testing.assert_allclose(back.covariance, cal.covariance)
    assert len(back.poses) == len(cal.poses) and back.quality == cal.quality
    assert back.device == {"name": "bench-3", "id": "bench-3"}
    assert back.source == {"file": str(session), "sha256": file_sha256(session)}
    assert cal.device == {"name": "bench-3"}  # the caller's object is left alone


def test_csv_round_trip_is_bit_exact_and_append_adds_rows(tmp_path):
    a, b = make_calibration(device="a"), make_calibration(device="b", seed=2)
    path = tmp_path / "cals.csv"
    export(a, "csv", path)
    export(b, "csv", path, append=True)
    rows = read(path)
    assert [r.device["id"] for r in rows] == ["a", "b"]
    for got, want in zip(rows, (a, b)):
        np.testing.assert_array_equal(got.matrix, want.matrix)
        np.testing.assert_array_equal(got.offset, want.offset)
        assert (got.input_units, got.output_units, got.lsb_per_g, got.created) == (
            want.input_units, want.output_units, want.lsb_per_g, want.created)
        assert got.passed and got.source == want.source
        assert got.extra["sigma_csv"] == pytest.approx(want.sigma("symmetric"))


def test_csv_reader_names_the_line_and_column_of_a_bad_number(tmp_path):
    path = export(make_calibration(), "csv", tmp_path / "c.csv").path
    text = path.read_text().splitlines()
    text[1] = text[1].replace("counts,g,16384.0", "counts,g,lots")
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(ValueError, match="line 2, column lsb_per_g"):
        read(path)


def test_imu_tk_round_trip_is_the_same_calibration_in_the_upper_gauge_in_m_s2(tmp_path):
    cal = make_calibration("counts")
    res = export(cal, "imu_tk", tmp_path / "acc.calib")
    assert any("m/s^2" in w for w in res.warnings)
    back = read(res.path, input_units="counts")
    assert back.output_units == "m/s^2"
    upper = convert(cal.in_model("upper-triangular"), output_units="m/s^2")
    np.testing.assert_allclose(back.matrix, upper.matrix, rtol=1e-8, atol=1e-15)
    np.testing.assert_allclose(back.apply(RAW), upper.apply(RAW), rtol=1e-8, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(back.apply(RAW), axis=1), np.linalg.norm(cal.apply(RAW), axis=1) * G, rtol=1e-8)


def test_imu_tk_file_has_imu_tk_layout_t_k_b_with_blank_lines(tmp_path, realdata):
    published = (realdata / "getovermassif_imu_tk" / "xsens_result_test_imu_acc.calib").read_text()
    ours, _ = render(read(realdata / "getovermassif_imu_tk" / "xsens_result_test_imu_acc.calib"), "imu_tk")
    shape = lambda text: [len(line.split()) for line in text.splitlines()]  # noqa: E731
    assert shape(ours) == shape(published) == [3, 3, 3, 0, 3, 3, 3, 0, 1, 1, 1, 0]


def test_imu_tk_reader_reproduces_the_published_xsens_result_on_its_rest(realdata):
    cal = read(realdata / "getovermassif_imu_tk" / "xsens_result_test_imu_acc.calib")
    assert cal.input_units == "counts"
    np.testing.assert_allclose(cal.offset, [33124.2, 33275.2, 32364.4])
    data = np.loadtxt(realdata / "imu_tk" / "xsens_acc.mat")
    rest = data[data[:, 0] - data[0, 0] < 40.0, 1:4].mean(axis=0)  # the first 50 s are static
    assert np.linalg.norm(cal.apply(rest)) == pytest.approx(9.81744, abs=0.01)


def test_ros_yaml_follows_imu_calib_corrected_equals_sm_raw_minus_bias(tmp_path):
    cal = make_calibration("counts")
    path = export(cal, "ros-yaml", tmp_path / "imu_calib.yaml").path
    text = path.read_text()
    sm = np.array(eval(text.split("SM:")[1].split("\n")[0])).reshape(3, 3)  # the flow list as imu_calib reads it
    bias = np.array(eval(text.split("bias:")[1].split("\n")[0]))
    raw_si = RAW / cal.lsb_per_g * G
    np.testing.assert_allclose(raw_si @ sm.T - bias, cal.apply(RAW) * G, rtol=1e-12, atol=1e-12)
    back = read(path)
    np.testing.assert_allclose(back.apply(raw_si), cal.apply(RAW) * G, rtol=1e-12, atol=1e-12)
    assert back.device["id"] == "board-7"


def test_ros_yaml_reader_accepts_imu_calib_block_lists(tmp_path):
    path = tmp_path / "calib.yaml"
    path.write_text("SM:\n  - 1.0\n  - 0\n  - 0\n  - 0\n  - 2\n  - 0\n  - 0\n  - 0\n  - 1\nbias:\n  - 0.5\n  - 1\n  - 0\n")
    cal = read(path)
    np.testing.assert_allclose(cal.apply(np.array([1.0, 1.0, 1.0])), [0.5, 1.0, 1.0])


@pytest.mark.parametrize("fmt,name", [("ardupilot", "INS_ACCOFFS_X"), ("px4", "CAL_ACC0_XOFF")])
def test_autopilot_params_round_trip_a_diagonal_calibration_in_m_s2(tmp_path, fmt, name):
    cal = diagonal_calibration()
    res = export(cal, fmt, tmp_path / f"p.{fmt}")
    assert name in res.path.read_text()
    back = read(res.path, fmt=fmt)
    raw = RAW / 16384 * G
    np.testing.assert_allclose(back.apply(raw), cal.apply(raw), rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("fmt", ["ardupilot", "px4"])
def test_autopilot_offset_is_subtracted_then_scale_multiplied_like_the_firmware(tmp_path, fmt):
    cal = diagonal_calibration()
    back = read(export(cal, fmt, tmp_path / "p").path, fmt=fmt)
    raw = np.array([0.5, -9.0, 1.0])
    firmware = (raw - back.offset) * np.diag(back.matrix)  # accel -= offset; accel *= scale
    np.testing.assert_allclose(firmware, cal.apply(raw), rtol=1e-6)
    np.testing.assert_allclose(back.offset, cal.offset, rtol=1e-6)  # offsets in m/s^2, same sign


@pytest.mark.parametrize("fmt", ["ardupilot", "px4"])
def test_autopilot_export_says_which_cross_axis_terms_it_drops_and_what_it_costs(tmp_path, fmt):
    cal = make_calibration("counts")
    res = export(cal, fmt, tmp_path / "p")
    text = res.path.read_text()
    drop = [w for w in res.warnings if "cross-axis" in w]
    assert drop and "sxy=" in drop[0] and "m/s^2 at 1 g" in drop[0]
    assert f"# WARNING: {drop[0]}" in text


def test_px4_writes_device_id_when_known_and_warns_when_not(tmp_path):
    cal = diagonal_calibration()
    with_id = export(cal, "px4", tmp_path / "a.params", px4_device_id=2359554)
    assert "1\t1\tCAL_ACC0_ID\t2359554\t6" in with_id.path.read_text()
    assert not any("CAL_ACC0_ID" in w for w in with_id.warnings)
    without = export(cal, "px4", tmp_path / "b.params")
    assert "CAL_ACC0_ID\t" not in without.path.read_text()
    assert any("CAL_ACC0_ID not written" in w for w in without.warnings)


def test_counts_without_lsb_per_g_cannot_become_m_s2_and_the_error_says_what_to_give(tmp_path):
    cal = make_calibration("counts")
    cal.lsb_per_g = None
    with pytest.raises(ExportError, match="lsb-per-g"):
        export(cal, "ardupilot", tmp_path / "p")
    export(cal, "ardupilot", tmp_path / "p", lsb_per_g=16384.0)


@pytest.mark.parametrize("fmt", ["json", "header", "csv", "imu_tk", "ros-yaml", "ardupilot", "px4"])
def test_every_export_ends_with_a_newline(fmt):
    text, _ = render(make_calibration(), fmt)
    assert text.endswith("\n")


def test_the_ardupilot_file_of_every_writer_ends_with_a_newline_and_loads_in_pymavlink(tmp_path):
    from app.cli.commands import main
    from app.model.export_files import write_export
    from calib_engine.production.batch import BatchJob, run_job
    from calib_engine.sessions.writer import write_session
    from calib_engine.sim.simulate import simulate_recording
    from tests.engine.exporters.test_export_consumers import ardupilot_params

    cal = make_calibration()
    cal.save(tmp_path / "cal.json")
    rec, _ = simulate_recording(seed=3)
    write_session(tmp_path / "s.csv", rec)
    assert main(["export", str(tmp_path / "cal.json"), "--format", "ardupilot", "--out", str(tmp_path / "cli.param")]) == 0
    assert main(["calibrate", str(tmp_path / "s.csv"), "--export", f"ardupilot:{tmp_path / 'calibrate.param'}"]) == 0
    write_export(cal, "ardupilot", tmp_path / "gui-FAILED.param", tag="FAILED")
    res = run_job(BatchJob(str(tmp_path / "s.csv"), exports=("ardupilot",)))
    (tmp_path / "batch.param").write_text(res.files["calibration.param"])
    for name in ("cli", "calibrate", "gui-FAILED", "batch"):
        path = tmp_path / f"{name}.param"
        assert path.read_bytes().endswith(b"\n"), name
        assert "INS_ACCSCAL_Z" in ardupilot_params(path), name
