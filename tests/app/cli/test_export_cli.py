"""``accelcal export``, ``accelcal history`` and ``accelcal batch`` from the command line."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from app.cli.commands import main
from calib_engine.calibration.result import Calibration
from calib_engine.support.errors import EXIT_FAILED, EXIT_OK, EXIT_USAGE
from calib_engine.sessions.writer import write_session
from calib_engine.sim.simulate import simulate_recording
from tests.export_fixtures import make_calibration


def test_export_writes_the_format_and_prints_what_it_drops(tmp_path, capsys):
    make_calibration().save(tmp_path / "cal.json")
    code = main(["export", str(tmp_path / "cal.json"), "--format", "ardupilot", "--out", str(tmp_path / "ap.param")])
    err = capsys.readouterr().err
    assert code == EXIT_OK and "INS_ACCSCAL_X" in (tmp_path / "ap.param").read_text()
    assert "warning: ArduPilot has no cross-axis terms" in err


def test_export_of_an_unreadable_calibration_is_bad_usage_naming_the_file(tmp_path, capsys):
    (tmp_path / "bad.json").write_text("{not json")
    assert main(["export", str(tmp_path / "bad.json"), "--format", "csv", "--out", str(tmp_path / "x.csv")]) == EXIT_USAGE
    assert "bad.json: line 1" in capsys.readouterr().err


def test_history_add_list_drift_and_at(tmp_path, capsys):
    for created, seed in (("2026-01-05T10:00:00+00:00", 1), ("2026-02-05T10:00:00+00:00", 2)):
        make_calibration(seed=seed, created=created).save(tmp_path / f"{seed}.json")
    h = ["history", "--history", str(tmp_path / "h")]
    assert main([*h, "add", str(tmp_path / "1.json"), str(tmp_path / "2.json")]) == EXIT_OK
    assert main([*h, "list", "board-7"]) == EXIT_OK
    assert main([*h, "drift", "board-7"]) == EXIT_OK
    assert main([*h, "at", "board-7", "2026-01-20", "--out", str(tmp_path / "inforce.json")]) == EXIT_OK
    out = capsys.readouterr().out
    assert out.count("2026-0") >= 4 and "sigma" in out
    assert Calibration.load(tmp_path / "inforce.json").created.startswith("2026-01-05")
    assert main([*h, "at", "board-7", "2025-12-31"]) == EXIT_USAGE


def test_batch_command_writes_results_prints_the_table_and_exits_1_on_a_bad_file(tmp_path, capsys):
    rec, _ = simulate_recording(seed=3)
    rec.metadata["device"] = "bench-1"
    write_session(tmp_path / "in" / "good.csv", rec)
    (tmp_path / "in" / "bad.csv").write_text("t,ax,ay,az\n0,0,0,1\n")
    code = main(["batch", str(tmp_path / "in"), "--out", str(tmp_path / "out"), "--quiet", "--export", "px4"])
    out = capsys.readouterr().out
    assert code == EXIT_FAILED
    assert "bench-1" in out and "FAILED" in out and "1 passed" in out
    assert (tmp_path / "out" / "bench-1" / "calibration.params").is_file()
    with open(tmp_path / "out" / "summary.csv", newline="") as f:
        assert {r["status"] for r in csv.DictReader(f)} == {"passed", "failed"}


def test_batch_refuses_an_unknown_export_format(tmp_path, capsys):
    assert main(["batch", str(tmp_path), "--out", str(tmp_path / "o"), "--export", "matlab"]) == EXIT_USAGE
    assert "matlab" in capsys.readouterr().err


def test_batch_calibrates_several_live_devices_at_once_each_with_its_own_result(tmp_path, capsys):
    urls = []
    for i in range(2):
        rec, _ = simulate_recording(seed=40 + i, rate_hz=100)
        write_session(tmp_path / f"slot{i}.csv", rec)
        urls.append(f"replay://{tmp_path / f'slot{i}.csv'}?speed=max")
    code = main(["batch", *urls, "--out", str(tmp_path / "out"), "--quiet"])
    assert code == EXIT_OK
    with open(tmp_path / "out" / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["source"] for r in rows] == urls and {r["status"] for r in rows} == {"passed"}
    assert len({r["folder"] for r in rows}) == 2
    assert sorted(p.name for p in (tmp_path / "out" / "recordings").iterdir()) == ["device1.csv", "device2.csv"]


def test_export_records_the_raw_session_hash_when_the_calibration_has_none(tmp_path):
    from calib_engine.exporters.identity import file_sha256

    cal = make_calibration()
    cal.source = {}
    cal.save(tmp_path / "cal.json")
    (tmp_path / "s.csv").write_text("t,ax,ay,az\n0,0,0,1\n")
    assert main(["export", str(tmp_path / "cal.json"), "--format", "json", "--out", str(tmp_path / "out.json"),
                 "--session", str(tmp_path / "s.csv"), "--device-id", "serial-0042"]) == EXIT_OK
    out = Calibration.load(tmp_path / "out.json")
    assert out.source["sha256"] == file_sha256(tmp_path / "s.csv") and out.device["id"] == "serial-0042"


def test_history_at_out_is_written_atomically_so_a_failed_write_keeps_the_old_file(tmp_path, monkeypatch, capsys):
    import calib_engine.support.atomic

    make_calibration(created="2026-01-05T10:00:00+00:00").save(tmp_path / "1.json")
    h = ["history", "--history", str(tmp_path / "h")]
    assert main([*h, "add", str(tmp_path / "1.json")]) == EXIT_OK
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    (out_dir / "inforce.json").write_text("the previous file")

    def disk_full(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(calib_engine.support.atomic.os, "replace", disk_full)
    assert main([*h, "at", "board-7", "2026-01-20", "--out", str(out_dir / "inforce.json")]) == EXIT_FAILED
    assert "No space left on device" in capsys.readouterr().err
    assert (out_dir / "inforce.json").read_text() == "the previous file"
    assert [p.name for p in out_dir.iterdir()] == ["inforce.json"]  # no temporary file left behind


def test_batch_honours_skip_bad_rows_like_calibrate(tmp_path, capsys):
    rec, _ = simulate_recording(seed=3)
    rec.metadata["device"] = "bench-2"
    lines = write_session(tmp_path / "good.csv", rec).read_text().splitlines()
    header_end = next(i for i, line in enumerate(lines) if not line.startswith("#")) + 1
    lines[header_end + 300] = lines[header_end + 300].split(",")[0] + ",0.1,oops,0.9"
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "one_bad_row.csv").write_text("\n".join(lines) + "\n")
    args = ["batch", str(tmp_path / "in"), "--quiet", "--jobs", "1"]
    assert main([*args, "--out", str(tmp_path / "strict")]) == EXIT_FAILED
    capsys.readouterr()
    assert main([*args, "--out", str(tmp_path / "skipping"), "--skip-bad-rows"]) == EXIT_OK
    assert "bench-2" in capsys.readouterr().out
    assert (tmp_path / "skipping" / "bench-2" / "calibration.json").is_file()


def _cal_file(tmp_path, **kw):
    make_calibration(**kw).save(tmp_path / "cal.json")
    return str(tmp_path / "cal.json")


def _export(tmp_path, fmt, *extra):
    return main(["export", _cal_file(tmp_path), "--format", fmt, "--out", str(tmp_path / f"out.{fmt}"), *extra])


@pytest.mark.parametrize("fmt,extra,message", [
    ("ardupilot", ["--instance", "3"], "--instance"),
    ("px4", ["--instance", "4"], "--instance"),
    ("ardupilot", ["--px4-device-id", "5"], "--px4-device-id applies to --format px4 only"),
    ("px4", ["--ardupilot-device-id", "5"], "--ardupilot-device-id applies to --format ardupilot only"),
    ("csv", ["--instance", "1"], "--instance applies to"),
    ("px4", ["--qgc-vehicle-id", "256"], "--qgc-vehicle-id"),
    ("px4", ["--px4-device-id", "twelve"], "--px4-device-id"),
    ("ardupilot", ["--rotation", "1"], "not a right-angle rotation"),
    ("ardupilot", ["--rotation", "ROLL_999"], "--rotation"),
    ("ros-yaml", ["--lsb-per-g", "0"], "--lsb-per-g"),
    ("imu_tk", ["--gravity", "nan"], "--gravity"),
])
def test_bad_export_options_are_usage_errors_with_a_message(tmp_path, capsys, fmt, extra, message):
    assert _export(tmp_path, fmt, *extra) == EXIT_USAGE
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_export_writes_ins_acc_id_rotation_and_qgc_vehicle_id_from_options(tmp_path):
    assert _export(tmp_path, "ardupilot", "--ardupilot-device-id", "2294538", "--rotation", "ROLL_180") == EXIT_OK
    text = (tmp_path / "out.ardupilot").read_text()
    assert "INS_ACC_ID,2294538" in text and "ROTATION_ROLL_180 (8)" in text
    assert _export(tmp_path, "px4", "--qgc-vehicle-id", "42", "--px4-device-id", "0x240009") == EXIT_OK
    assert "42\t1\tCAL_ACC0_ID\t2359305\t6" in (tmp_path / "out.px4").read_text()


def test_unsigned_adc_offsets_are_refused_with_the_reason_unless_forced(tmp_path, capsys):
    from tests.export_fixtures import true_theta

    theta = true_theta("counts")
    theta[6:] = 32768.0  # mid-scale of a 16-bit unsigned ADC
    make_calibration(theta=theta).save(tmp_path / "u.json")
    args = ["export", str(tmp_path / "u.json"), "--format", "ardupilot", "--out", str(tmp_path / "u.param")]
    assert main(args) == EXIT_USAGE
    err = capsys.readouterr().err
    assert "unsigned ADC" in err and "--force" in err and not (tmp_path / "u.param").exists()
    assert main([*args, "--force"]) == EXIT_OK


def test_ros_yaml_export_takes_lsb_per_g_from_the_command_line(tmp_path, capsys):
    cal = make_calibration("counts")
    cal.lsb_per_g = None
    cal.save(tmp_path / "c.json")
    args = ["export", str(tmp_path / "c.json"), "--format", "ros-yaml", "--out", str(tmp_path / "c.yaml")]
    assert main(args) == EXIT_USAGE and "--lsb-per-g" in capsys.readouterr().err
    assert main([*args, "--lsb-per-g", "16384"]) == EXIT_OK
    assert "counts x 9.80665 / 16384 LSB/g" in (tmp_path / "c.yaml").read_text()


# Every realdata recording that calibrates (read and calibrated as test_realdata_published does),
# then `accelcal export` to every format. Offsets of the Xsens' unsigned ADC are refused by the
# autopilot formats unless --force; its counts need the LSB/g the driver would use.
REALDATA_SESSIONS = [
    ("imu_tk/xsens_acc.mat", {"units": "counts", "gravity": 9.81744},
     {"output_units": "m/s^2", "nominal_offset": (32768, 32768, 32768)}),
    *((f"getovermassif_imu_tk/data{i}/acc_data.txt", {"units": "m/s^2", "gravity": 9.81744},
       {"model": "upper-triangular"}) for i in (2, 3, 4)),
    *((f"changhyeonkim93_staticposes/imu_good{i}.txt", {"units": "m/s^2"}, {}) for i in (1, 2, 3)),
    ("hassan2020/lis3dh_phone_raw_mps2.csv", {"units": "m/s^2", "rate_hz": 100}, {}),
    *((f"tyrex_smartphones/{d}/accelerometer.txt", {"units": "m/s^2" if "Nexus" in d else "g"}, {})
      for d in ("calib_acc_Nexus5_d1", "calib_acc_Nexus5_d2", "calib_acc_Nexus5_d3", "calib_acc_Nexus5_d4",
                "calib_acc_iPhone4S_d2", "calib_acc_iPhone4S_d3", "calib_acc_iPhone4S_d4", "calib_acc_iPhone5_d3")),
]


@pytest.mark.parametrize("name,read,opts", REALDATA_SESSIONS, ids=[s[0] for s in REALDATA_SESSIONS])
def test_export_of_every_realdata_calibration_writes_every_format(realdata, tmp_path, capsys, name, read, opts):
    from calib_engine.support.errors import CalibrationError
    from calib_engine.exporters import FORMATS
    from calib_engine.pipeline import CalibrateOptions, calibrate_recording
    from calib_engine.sessions.reader import read_session

    try:
        rec = read_session(realdata / name, **read)
        cal = calibrate_recording(rec, CalibrateOptions(**opts))
    except (CalibrationError, ValueError) as e:
        pytest.skip(f"{name} does not calibrate: {e}")
    cal.save(tmp_path / "cal.json")
    for fmt in FORMATS:
        extra = []
        if fmt in ("ardupilot", "px4", "ros-yaml") and cal.input_units == "counts":
            extra += ["--lsb-per-g", "4069"]  # the Xsens' counts per g (K = 0.00241 m/s^2 per count)
        args = ["export", str(tmp_path / "cal.json"), "--format", fmt, "--out", str(tmp_path / f"out.{fmt}"), *extra]
        code = main(args)
        err = capsys.readouterr().err
        if code == EXIT_USAGE and fmt in ("ardupilot", "px4"):
            assert "unsigned ADC" in err, err  # refused with the reason, then forced
            code = main([*args, "--force"])
            err = capsys.readouterr().err
        assert code == EXIT_OK, (fmt, err)
        assert "Traceback" not in err and (tmp_path / f"out.{fmt}").stat().st_size > 0


def test_calibrate_export_that_the_autopilot_would_refuse_is_a_usage_error_not_a_traceback(tmp_path, capsys):
    import numpy as np

    from calib_engine.sim.parts import SensorErrors

    errors = SensorErrors(matrix=np.eye(3), bias=np.array([0.5, 0.0, 0.0]), noise_sd=np.full(3, 1e-3))
    rec, _ = simulate_recording(errors=errors, seed=5)
    write_session(tmp_path / "s.csv", rec)
    code = main(["calibrate", str(tmp_path / "s.csv"), "--out", str(tmp_path / "c.json"),
                 "--export", f"ardupilot:{tmp_path / 'c.param'}"])
    err = capsys.readouterr().err
    assert code == EXIT_USAGE and "INS_ACCOFFS_X" in err and "accelcal export" in err
    assert Calibration.load(tmp_path / "c.json").offset[0] == pytest.approx(0.5, abs=0.01)


# --lsb-per-g other than the calibration's own: a +-2 g calibration (16384 LSB/g) for a +-16 g driver (2048)
def _rest_range_said(err: str) -> tuple[float, float]:
    import re

    m = re.search(r"would read ([0-9.e+-]+)-([0-9.e+-]+) m/s\^2", err)
    assert m, f"the message does not say what the consumer reads at rest: {err}"
    return float(m.group(1)), float(m.group(2))


@pytest.mark.parametrize("fmt", ["px4", "ardupilot", "ros-yaml"])
def test_export_with_another_lsb_per_g_than_the_calibrations_is_refused_saying_what_the_consumer_reads(
        tmp_path, capsys, fmt):
    make_calibration(lsb_per_g=16384.0).save(tmp_path / "cal.json")
    out = tmp_path / "out.txt"
    code = main(["export", str(tmp_path / "cal.json"), "--format", fmt, "--out", str(out), "--lsb-per-g", "2048"])
    err = capsys.readouterr().err
    assert code == EXIT_USAGE and not out.exists()
    assert "--lsb-per-g 2048 differs from the calibration's own 16384" in err and "--force" in err
    lo, hi = _rest_range_said(err)
    # 1/8 g (1.23 m/s^2) moved by up to 7/8 of the offsets (0.035 g): 0.9-1.5 m/s^2, nowhere near 9.8
    assert 0.85 < lo < 1.23 < hi < 1.6


def test_export_with_the_calibrations_own_lsb_per_g_is_not_refused(tmp_path, capsys):
    make_calibration(lsb_per_g=16384.0).save(tmp_path / "cal.json")
    args = ["export", str(tmp_path / "cal.json"), "--format", "px4", "--out", str(tmp_path / "p.params")]
    assert main([*args, "--lsb-per-g", "16384"]) == EXIT_OK
    assert "differs from the calibration's own" not in capsys.readouterr().err


def test_forced_export_with_another_lsb_per_g_reads_at_rest_what_the_warning_said(tmp_path, capsys):
    from calib_engine.exporters import read

    cal = make_calibration(lsb_per_g=16384.0)
    cal.save(tmp_path / "cal.json")
    out = tmp_path / "p.params"
    code = main(["export", str(tmp_path / "cal.json"), "--format", "px4", "--out", str(out), "--lsb-per-g", "2048",
                 "--force"])
    err = capsys.readouterr().err
    assert code == EXIT_OK and "exported because --force was given" in err
    lo, hi = _rest_range_said(err)
    px4 = read(out, "px4")
    # the sensor at +-16 g gives 1/8 of the +-2 g counts; PX4's driver scales them by 9.80665 / 2048
    driver = np.array([p.mean for p in cal.poses]) * (2048 / 16384) * 9.80665 / 2048
    seen = np.linalg.norm(px4.apply(driver), axis=1)
    assert seen.min() == pytest.approx(lo, rel=0.01) and seen.max() == pytest.approx(hi, rel=0.01)
