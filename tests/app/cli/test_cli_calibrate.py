"""``accelcal calibrate`` and ``accelcal apply`` as a user runs them: outputs and exit statuses."""

import json

import numpy as np
import pytest

from app.cli.commands import main
from calib_engine.fit.models import to_symmetric
from calib_engine.sessions.reader import read_session
from calib_engine.sessions.writer import write_session
from calib_engine.sim.parts import mpu6050
from calib_engine.sim.simulate import simulate_recording


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    rec, truth = simulate_recording(mpu6050(), rate_hz=100, n_poses=20, seed=4)
    path = tmp_path_factory.mktemp("cli") / "session.csv"
    write_session(path, rec)
    return path, truth


def test_calibrate_prints_parameters_in_both_gauges_and_exits_0_when_gates_pass(session, tmp_path, capsys):
    path, truth = session
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(path), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "symmetric gauge" in text and "upper-triangular gauge" in text and "+-" in text
    assert "result: PASSED" in text
    d = json.loads(out.read_text())
    assert np.allclose(d["matrix"], to_symmetric(truth.matrix), atol=3e-3)  # the truth in the file's gauge
    assert np.allclose(d["offset"], truth.offset, atol=3e-3)
    assert d["source"]["sha256"] and d["device"]["id"]


@pytest.mark.parametrize("solver", ["gn", "lm", "gnls"])
def test_every_solver_is_selectable(session, tmp_path, solver):
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(session[0]), "--solver", solver, "--out", str(out)]) == 0
    assert json.loads(out.read_text())["solver"]["name"] == solver


def test_a_failed_gate_exits_3_and_says_which(session, capsys):
    assert main(["calibrate", str(session[0]), "--min-poses", "40"]) == 3
    assert "[FAIL] poses" in capsys.readouterr().out


def test_data_that_cannot_be_calibrated_exit_1_with_the_reason(tmp_path, capsys):
    d = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])
    rec, _ = simulate_recording(mpu6050(), directions=d, rate_hz=100, seed=2)
    path = tmp_path / "faces.csv"
    write_session(path, rec)
    assert main(["calibrate", str(path)]) == 1
    err = capsys.readouterr().err
    assert "could not calibrate" in err and "cross-axis" in err and "what to do" in err


def test_a_missing_file_is_bad_usage_exit_2(tmp_path, capsys):
    assert main(["calibrate", str(tmp_path / "nope.csv")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_an_unknown_option_is_bad_usage_exit_2(session):
    assert main(["calibrate", str(session[0]), "--solver", "newton"]) == 2


def test_a_bad_row_is_named_by_its_line(tmp_path, capsys):
    path = tmp_path / "bad.csv"
    path.write_text("t,ax,ay,az\n0,0,0,1\n0.01,0,zero,1\n0.02,0,0,1\n")
    assert main(["calibrate", str(path)]) == 2
    assert "line 3" in capsys.readouterr().err


def test_export_option_writes_the_c_header(session, tmp_path):
    header = tmp_path / "cal.h"
    assert main(["calibrate", str(session[0]), "--export", f"header:{header}"]) == 0
    assert "static const float" in header.read_text()


def test_apply_writes_calibrated_samples_whose_norm_at_rest_is_one_g(session, tmp_path):
    path, truth = session
    cal = tmp_path / "cal.json"
    out = tmp_path / "calibrated.csv"
    assert main(["calibrate", str(path), "--out", str(cal)]) == 0
    assert main(["apply", str(cal), str(path), "--out", str(out)]) == 0
    rec = read_session(out)
    a, b = truth.rests[0]
    assert np.linalg.norm(rec.acc[a:b].mean(axis=0)) == pytest.approx(1.0, abs=2e-3)


def test_apply_writes_the_calibrations_gravity_in_its_output_not_the_standard_one(session, tmp_path):
    path, truth = session
    cal, out = tmp_path / "cal.json", tmp_path / "calibrated.csv"
    assert main(["calibrate", str(path), "--out", str(cal), "--gravity", "9.81744", "--output-units", "m/s^2"]) == 0
    assert main(["apply", str(cal), str(path), "--out", str(out)]) == 0  # the raw session says nothing of gravity
    rec = read_session(out)
    assert rec.units == "m/s^2" and rec.gravity == 9.81744
    a, b = truth.rests[0]
    assert np.linalg.norm(rec.acc[a:b].mean(axis=0)) == pytest.approx(rec.gravity, abs=2e-2)


@pytest.mark.filterwarnings("ignore::UserWarning")  # the reader also warns that the option contradicts the file
def test_apply_refuses_samples_in_other_units_than_the_calibration(session, tmp_path, capsys):
    path, _ = session
    cal = tmp_path / "cal.json"
    assert main(["calibrate", str(path), "--out", str(cal)]) == 0
    assert main(["apply", str(cal), str(path), "--units", "m/s^2", "--out", str(tmp_path / "o.csv")]) == 2
    assert "expects g" in capsys.readouterr().err


def test_output_in_m_per_s2_uses_the_gravity_from_latitude(session, tmp_path):
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(session[0]), "--output-units", "m/s^2", "--latitude", "45", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["output_units"] == "m/s^2"
    assert d["gravity"] == pytest.approx(9.80620, abs=1e-4)


def test_a_device_that_cannot_be_opened_exits_1_with_advice_not_a_traceback(tmp_path, capsys):
    assert main(["calibrate", f"serial://{tmp_path}/ttyNOPE"]) == 1
    err = capsys.readouterr().err
    assert "does not exist" in err and "what to do" in err and "Traceback" not in err


def test_apply_refuses_to_overwrite_the_raw_session(session, tmp_path, capsys):
    path, _ = session
    cal = tmp_path / "cal.json"
    assert main(["calibrate", str(path), "--out", str(cal)]) == 0
    before = path.read_bytes()
    assert main(["apply", str(cal), str(path), "--out", str(path)]) == 2
    assert "raw session itself" in capsys.readouterr().err
    assert path.read_bytes() == before


def test_apply_refuses_an_existing_output_unless_told_to_overwrite(session, tmp_path):
    path, _ = session
    cal, out = tmp_path / "cal.json", tmp_path / "out.csv"
    out.write_text("keep me")
    assert main(["calibrate", str(path), "--out", str(cal)]) == 0
    assert main(["apply", str(cal), str(path), "--out", str(out)]) == 2
    assert out.read_text() == "keep me"
    assert main(["apply", str(cal), str(path), "--out", str(out), "--overwrite"]) == 0


def test_apply_keeps_the_extra_columns_of_the_session(tmp_path):
    rec, _ = simulate_recording(mpu6050(), rate_hz=100, n_poses=16, seed=5)
    rec.columns["gx"] = np.arange(len(rec), dtype=float)
    raw, cal, out = tmp_path / "raw.csv", tmp_path / "cal.json", tmp_path / "out.csv"
    write_session(raw, rec)
    assert main(["calibrate", str(raw), "--out", str(cal)]) == 0
    assert main(["apply", str(cal), str(raw), "--out", str(out)]) == 0
    assert np.array_equal(read_session(out).columns["gx"], rec.columns["gx"])


def test_an_unknown_export_format_is_refused_before_any_work(session, tmp_path, capsys):
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(session[0]), "--out", str(out), "--export", "matlab:x.m"]) == 2
    assert "unknown format 'matlab'" in capsys.readouterr().err
    assert not out.exists()


def test_pose_means_table_calibrates_with_means(realdata, capsys):
    assert main(["calibrate", str(realdata / "hassan2020/innalabs_24pose_means_g.csv"), "--means", "--solver", "lm",
                 "--min-poses", "12"]) in (0, 3)
    out = capsys.readouterr().out
    assert "rests found: 24" in out and "sx =  1.0075165" in out


def test_a_character_device_path_is_treated_as_a_serial_port():
    from app.cli.calibrate import is_live

    assert is_live("/dev/null") and not is_live(__file__) and is_live("sim://?seed=1")


def test_an_unwritable_output_is_exit_1_naming_the_path(session, tmp_path, capsys):
    assert main(["calibrate", str(session[0]), "--out", "/proc/nope/cal.json"]) == 1
    assert "/proc/nope" in capsys.readouterr().err


# ---------------------------------------------------------------- options and messages speak CLI


@pytest.fixture(scope="module")
def counts_session(tmp_path_factory):
    """A headerless MPU-6050 log in raw counts (16384 LSB/g) that says nothing of its units."""
    rec, _ = simulate_recording(mpu6050(), rate_hz=100, n_poses=20, seed=5, units="counts")
    path = tmp_path_factory.mktemp("counts") / "raw_counts.txt"
    np.savetxt(path, np.column_stack([rec.t, np.round(rec.acc)]), fmt=["%.2f", "%d", "%d", "%d"])
    return path


def test_apply_takes_units_and_lsb_per_g_from_the_calibration(counts_session, tmp_path, capsys):
    cal = tmp_path / "cal.json"
    assert main(["calibrate", str(counts_session), "--units", "counts", "--lsb-per-g", "16384", "--out", str(cal)]) == 0
    out = tmp_path / "calibrated.csv"
    assert main(["apply", str(cal), str(counts_session), "--out", str(out)]) == 0
    norm = np.linalg.norm(read_session(out).acc, axis=1)
    assert np.median(norm) == pytest.approx(1.0, abs=0.01)


def test_apply_refuses_a_file_that_states_other_units_than_the_calibration(session, tmp_path, capsys):
    path = session[0]
    cal = tmp_path / "cal.json"
    assert main(["calibrate", str(path), "--out", str(cal)]) == 0
    rec = read_session(path)
    rec.acc, rec.units = rec.acc * 9.80665, "m/s^2"
    other = tmp_path / "mps2.csv"
    write_session(other, rec)
    capsys.readouterr()
    assert main(["apply", str(cal), str(other), "--out", str(tmp_path / "o.csv")]) == 2
    assert "samples are in m/s^2 (the file says so)" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["calibrate", "apply"])
@pytest.mark.parametrize("option, value, says", [
    ("--lsb-per-g", "0", "0 must be > 0"),
    ("--rate", "-100", "-100 must be > 0"),
    ("--skip-rows", "-1", "-1 must be >= 0"),
    ("--time-scale", "nan", "'nan' is not a finite number"),
])  # fmt: skip
def test_bad_reading_options_are_usage_errors_at_parse_time(session, tmp_path, capsys, command, option, value, says):
    args = [command, "cal.json", str(session[0])] if command == "apply" else [command, str(session[0])]
    if command == "apply":
        args += ["--out", str(tmp_path / "o.csv")]
    assert main(args + [option, value]) == 2
    err = capsys.readouterr().err
    assert f"argument {option}: {says}" in err and "Traceback" not in err


@pytest.mark.parametrize("option, value, says", [
    ("--min-rest", "-1", "-1 must be >= 0"),
    ("--min-poses", "-5", "-5 must be >= 1"),
    ("--min-poses", "many", "'many' is not an integer"),
    ("--max-bias", "-0.1", "-0.1 must be >= 0"),
])  # fmt: skip
def test_bad_solve_options_are_usage_errors_at_parse_time(session, capsys, option, value, says):
    assert main(["calibrate", str(session[0]), option, value]) == 2
    err = capsys.readouterr().err
    assert f"argument {option}: {says}" in err and "Traceback" not in err


def test_min_rest_help_says_what_it_means_and_its_default(capsys):
    assert main(["calibrate", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--min-rest SECONDS shortest pause counted as a rest, in seconds" in text and "(default: 1.2)" in text


def test_reading_errors_name_the_cli_option_not_a_keyword_argument(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    p.write_text("t,ax,ay,az\n0,0,0,1\n0.01,0,oops,1\n0.02,0,0,1\n")
    assert main(["calibrate", str(p)]) == 2
    err = capsys.readouterr().err
    assert "pass --skip-bad-rows to skip bad rows" in err and "skip_bad_rows" not in err
    p.write_text("0.1 0.2 0.9\n0.1 0.2 0.95\n0.1 0.2 0.97\n")
    assert main(["calibrate", str(p)]) == 2
    err = capsys.readouterr().err
    assert "--rate HZ" in err and "(rate_hz=)" not in err
