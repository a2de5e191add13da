"""Recordings that are not (all) calibration data: refused or trimmed, each for its true reason.

The fixtures are written the way a logger writes them (a header line, then time and three
accelerometer columns) and read back through the same reader as ``accelcal calibrate``.
"""

import numpy as np
import pytest

from app.cli.commands import main
from calib_engine.detection import offline as detection
from calib_engine.detection import screening
from calib_engine.detection import turns
from calib_engine.detection.config import DetectorConfig
from calib_engine.detection.offline import detect_offline
from calib_engine.detection.screening import drift_ratio
from calib_engine.support.errors import CalibrationError
from calib_engine.pipeline import CalibrateOptions, calibrate_recording
from calib_engine.quality import Gates
from calib_engine.sessions.recording import Recording
from calib_engine.sessions.reader import read_session
from calib_engine.sim.parts import mpu6050
from calib_engine.sim.render import Environment
from calib_engine.sim.simulate import simulate_recording, simulate_slow_rotation


def logger_csv(path, t, acc, counts=False):
    """A logger's file: 'time,ax,ay,az', seconds with 4 decimals, counts as integers."""
    fmt = "{:.0f}" if counts else "{:.6f}"
    lines = ["time,ax,ay,az"] + [f"{ti:.4f}," + ",".join(fmt.format(v) for v in row) for ti, row in zip(t, acc)]
    path.write_text("\n".join(lines) + "\n")
    return path


def every_message(cal_or_error) -> str:
    if isinstance(cal_or_error, CalibrationError):
        return f"{cal_or_error.reason} {cal_or_error.advice}"
    q = cal_or_error.quality
    return " ".join(q.get("notes", []) + [c["reason"] + " " + c["advice"] for c in q["checks"]])


# -- saturation ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def saturated(tmp_path_factory):
    """An MPU-6050 at +-2 g whose z reads 1.3 g high: every rest with z up is pinned at 32767."""
    part = mpu6050(full_scale_g=2.0)
    part.bias = part.bias + np.array([0.0, 0.0, 1.3])
    rec, truth = simulate_recording(part, seed=2, units="counts")
    path = logger_csv(tmp_path_factory.mktemp("sat") / "saturated.csv", rec.t, rec.acc, counts=True)
    return read_session(path, units="counts", lsb_per_g=16384), truth


def test_rests_pinned_at_full_scale_are_left_out_with_a_message(saturated):
    rec, truth = saturated
    clipped = [k for k, (a, b) in enumerate(truth.rests) if np.mean(rec.acc[a:b, 2] == 32767) > 0.5]
    assert len(clipped) >= 3
    det = detect_offline(rec.t, rec.acc, units=rec.units)
    assert len(det.extra["clipped_rests"]) == len(clipped)
    assert all(np.mean(rec.acc[p.i_start:p.i_end, 2] == 32767) == 0 for p in det.poses)
    assert "clipped at full scale (saturated)" in det.notes[0] and "z at 32767" in det.notes[0]


def test_a_saturated_session_never_passes_silently_even_with_the_bias_gate_opened(saturated):
    rec, _ = saturated
    cal = calibrate_recording(rec, CalibrateOptions(gates=Gates(max_bias_g=2.0)))
    assert any("saturated" in n for n in cal.quality["notes"])


def test_a_rest_pinned_at_a_plausible_full_scale_is_clipped_even_when_a_glitch_reads_higher():
    rng = np.random.default_rng(1)
    seg = np.column_stack([rng.normal(0, 0.004, 200), rng.normal(0, 0.004, 200), np.full(200, 2.0)])
    hi = np.array([0.5, 0.5, 3.0])  # one glitch above the clip level elsewhere in the recording
    assert screening.clipped_axes(seg, -hi, hi, units="g") == [(2, 2.0)]
    assert screening.clipped_axes(seg[:, [0, 1, 0]], -hi, hi, units="g") == []


@pytest.fixture(scope="module")
def z_stops_at_0_85_g():
    """A part whose z output stops at 0.85 g: every rest lying flat (z up) reads 0.85 on z."""
    rec, _ = simulate_recording(mpu6050(), seed=3)
    rec.acc[:, 2] = np.minimum(rec.acc[:, 2], 0.85)
    return rec


def test_an_axis_clipping_below_1_g_fails_the_clipping_gate_naming_the_axis_its_level_and_the_range(z_stops_at_0_85_g):
    cal = calibrate_recording(z_stops_at_0_85_g)
    failed = [c for c in cal.quality["checks"] if not c["pass"]]
    assert [c["name"] for c in failed] == ["clipping"]  # the rests left fit well: only this gate sees it
    assert not cal.passed
    assert "Z at" in failed[0]["reason"] and "raw 0.85 g" in failed[0]["reason"]
    assert "cannot read gravity" in failed[0]["reason"] and "range" in failed[0]["advice"]


def test_calibrate_exits_3_when_an_axis_clips_below_1_g(z_stops_at_0_85_g, tmp_path, capsys):
    rec = z_stops_at_0_85_g
    path = logger_csv(tmp_path / "clips.csv", rec.t, rec.acc)
    assert main(["calibrate", str(path)]) == 3
    out = capsys.readouterr().out
    assert "[FAIL] clipping" in out and "Z at" in out and "wider range" in out


def test_clipping_only_during_motion_above_1_2_g_passes():
    rec, _ = simulate_recording(mpu6050(), seed=3, env=Environment(hand_accel_g=0.3))
    assert np.mean(np.abs(rec.acc) > 1.2) > 0.005  # the moves do go beyond the range
    rec.acc = np.clip(rec.acc, -1.2, 1.2)
    cal = calibrate_recording(rec)
    assert cal.passed
    assert [c["pass"] for c in cal.quality["checks"] if c["name"] == "clipping"] == [True]


# -- slow continuous rotation ----------------------------------------------------------------


@pytest.fixture(scope="module")
def steady_turns():
    """Steady turns with no pause, by turn speed (deg/s), the board on a smooth mount."""
    return {dps: simulate_slow_rotation(deg_per_s=dps, env=Environment(hand_accel_g=0.0), seed=1,
                                        turn_deg_per_s=60.0) for dps in (2.0, 6.0, 10.0)}


@pytest.mark.parametrize("assumed_rate", [10.0, 16.0, 22.0, 50.0, 83.0, 300.0, 1000.0])
@pytest.mark.parametrize("deg_per_s", [2.0, 6.0, 10.0])
def test_a_steady_turn_never_passes_at_any_assumed_rate_even_with_the_chi2_gate_off(steady_turns, deg_per_s,
                                                                                     assumed_rate):
    turn = steady_turns[deg_per_s]
    rec = Recording(t=np.arange(len(turn.acc)) / assumed_rate, acc=turn.acc, units="g")  # rows at a rate assumed
    try:
        cal = calibrate_recording(rec, CalibrateOptions(gates=Gates(max_chi2_dof=None)))
    except CalibrationError as e:
        assert "slow" in every_message(e) and "turn" in every_message(e)  # the refusal says what was seen
        return
    assert not cal.passed, f"{len(cal.poses)} rests found in a steady turn"


def test_two_still_rests_with_a_gentle_tilt_between_them_are_both_kept(rng):
    # no window between them moves above the hysteresis: one still period that wanders, yet each is still
    still = [np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.08, 1.0])]
    tilt = np.linspace(still[0], still[1], 40)
    acc = np.concatenate([np.tile(still[0], (300, 1)), tilt, np.tile(still[1], (300, 1))])
    acc = acc + rng.normal(0, 0.004, acc.shape)
    cfg = DetectorConfig(multiplier=10.0, min_rest_s=1.2)
    det = detect_offline(np.arange(len(acc)) / 100.0, acc, cfg)
    assert len(det.poses) == 2 and not det.notes


def test_the_rests_own_slopes_carry_the_step_between_pieces_of_a_turn_but_not_between_still_rests(rng):
    ramp = np.outer(np.arange(400), [1e-3, 0.0, 0.0]) + rng.normal(0, 0.004, (400, 3))
    assert 0.7 < turns.carried_fraction(ramp[:150], ramp[250:], 250.0) < 1.3
    step = np.concatenate([np.zeros((150, 3)), np.full((150, 3), [0.3, 0.0, 0.0])]) + rng.normal(0, 0.004, (300, 3))
    assert abs(turns.carried_fraction(step[:150], step[150:], 200.0)) < 0.1


@pytest.mark.parametrize("assumed_rate", [95.0, 80.0])
def test_a_slow_steady_rotation_yields_no_rests_at_any_assumed_rate(assumed_rate, tmp_path):
    rec = simulate_slow_rotation(deg_per_s=6.0, env=Environment(hand_accel_g=0.0), seed=1)
    # no timestamps in the file: rows at a rate the user assumes
    path = tmp_path / "rotation.csv"
    path.write_text("ax,ay,az\n" + "\n".join(",".join(f"{v:.5f}" for v in r) for r in rec.acc) + "\n")
    read = read_session(path, rate_hz=assumed_rate)
    det = detect_offline(read.t, read.acc)
    assert det.poses == []
    with pytest.raises(CalibrationError) as e:
        calibrate_recording(read)
    assert "add rests" not in every_message(e.value)


@pytest.mark.parametrize("assumed_rate", [95.0, 80.0])
def test_a_hand_held_slow_rotation_does_not_calibrate_at_any_assumed_rate(assumed_rate):
    rec = simulate_slow_rotation(deg_per_s=6.0, seed=2)  # tremor and hand acceleration too
    rec.t = np.arange(len(rec.t)) / assumed_rate
    det = detect_offline(rec.t, rec.acc)
    assert len(det.poses) <= 6  # a few hand-held moments of a few seconds, never 100 fragments
    assert all(p.duration > 1.0 for p in det.poses)
    assert "drifts beyond their noise" in det.notes[-1]
    with pytest.raises(CalibrationError):
        calibrate_recording(rec)


def test_a_rest_whose_mean_drifts_beyond_its_noise_is_not_a_rest(rng):
    noise = rng.normal(0, 0.004, (150, 3))
    ramp = np.outer(np.linspace(0, 1, 150), [0.004 * 2 * screening.DRIFT_LIMIT, 0, 0])
    step = np.full(3, 1 / 16384)
    assert drift_ratio(noise, step, 25) < 3
    assert drift_ratio(noise + ramp, step, 25) > screening.DRIFT_LIMIT


def test_a_long_segment_turning_back_and_forth_is_not_a_rest(rng):
    # a line fits a sweep there and back badly: the block means see it
    t = np.linspace(0, 1, 3000)
    sweep = np.column_stack([0.3 * np.sin(2 * np.pi * t), np.zeros_like(t), np.zeros_like(t)])
    assert drift_ratio(sweep + rng.normal(0, 0.004, (3000, 3)), np.full(3, 1e-5), 25) > screening.DRIFT_LIMIT


# -- samples no accelerometer produces -------------------------------------------------------


def test_impossible_samples_inside_rests_are_left_out_and_counted_without_losing_a_rest():
    rec, truth = simulate_recording(seed=5, rest_s=(2.0, 2.6))
    clean = detect_offline(rec.t, rec.acc)
    acc = rec.acc.copy()
    for k, (a, b) in enumerate(truth.rests[:9]):
        acc[(a + b) // 2] = [(1e8, 0.0, 0.0), (np.inf, 0.0, 1.0), (np.nan, np.nan, np.nan)][k % 3]
    det = detect_offline(rec.t, acc)
    assert det.extra["rejected_samples"] == 9
    assert len(det.poses) == len(clean.poses)
    assert all(np.isfinite(p.mean).all() and np.linalg.norm(p.mean) < 2 for p in det.poses)
    assert "9 sample(s) no accelerometer produces" in det.notes[0]
    rec.acc = acc
    cal = calibrate_recording(rec)
    assert cal.passed and "add rests" not in every_message(cal)


def test_an_impossible_value_in_a_logged_file_is_counted_in_the_calibration_notes(tmp_path):
    rec, truth = simulate_recording(seed=6, rest_s=(2.0, 2.6))
    a, b = truth.rests[4]
    rec.acc[(a + b) // 2] = [1e8, 1e8, 1e8]
    read = read_session(logger_csv(tmp_path / "glitch.csv", rec.t, rec.acc))
    cal = calibrate_recording(read)
    assert any("1 sample(s) no accelerometer produces" in n for n in cal.quality["notes"])
    clean = np.delete(np.arange(len(rec.t)), (a + b) // 2)
    assert len(cal.poses) == len(detect_offline(rec.t[clean], rec.acc[clean]).poses)


# -- --min-rest ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def short_rests(tmp_path_factory):
    rec, _ = simulate_recording(seed=1, rest_s=(0.6, 0.8), motion_s=(1.0, 2.0), n_poses=30)
    return logger_csv(tmp_path_factory.mktemp("short") / "short_rests.csv", rec.t, rec.acc)


def test_rests_all_shorter_than_min_rest_are_refused_naming_the_min_rest_that_uses_them(short_rests):
    rec = read_session(short_rests)
    with pytest.raises(CalibrationError) as e:
        calibrate_recording(rec)
    assert "30 still segment(s), all shorter than 1.2 s" in e.value.reason
    suggested = float(e.value.reason.split("--min-rest ")[1].split()[0])
    assert 0.5 <= suggested < 1.2
    cal = calibrate_recording(rec, CalibrateOptions(detector=DetectorConfig(min_rest_s=suggested)))
    assert len(cal.poses) >= 12


def test_the_command_line_refusal_names_the_min_rest_option(short_rests, capsys):
    assert main(["calibrate", str(short_rests)]) == 1
    err = capsys.readouterr()
    assert "all shorter than 1.2 s" in err.out + err.err and "--min-rest 0." in err.out + err.err


# -- what |a| cannot show --------------------------------------------------------------------


def test_a_sign_flipped_or_swapped_axis_fits_as_well_and_the_readme_says_so():
    from pathlib import Path

    rec, _ = simulate_recording(seed=7)
    base = calibrate_recording(rec)
    flipped = rec.acc * np.array([1.0, -1.0, 1.0])
    swapped = rec.acc[:, [1, 0, 2]]
    for acc in (flipped, swapped):
        rec.acc = acc
        cal = calibrate_recording(rec)
        assert cal.passed and abs(cal.quality["rms_residual"] - base.quality["rms_residual"]) < 1e-6
    readme = (Path(__file__).resolve().parents[3] / "README.md").read_text()
    assert "sign flipped" in readme and "swapped" in readme and "cannot be seen" in readme
