"""The simulator of realistic recordings and of the live board (calib_engine.sim)."""

import numpy as np
import pytest

from calib_engine.fit.models import apply, to_symmetric
from calib_engine.sim.live_board import BoardSimulator
from calib_engine.sim.parts import SensorErrors, low_noise, mpu6050, noisy
from calib_engine.sim.render import Environment, tour_directions
from calib_engine.sim.simulate import simulate_recording


def rest_samples(rec, truth, k):
    a, b = truth.rests[k]
    return rec.acc[a:b]


def test_same_seed_gives_the_same_recording_and_another_seed_does_not():
    a, _ = simulate_recording(mpu6050(), seed=7)
    b, _ = simulate_recording(mpu6050(), seed=7)
    c, _ = simulate_recording(mpu6050(), seed=8)
    assert np.array_equal(a.acc, b.acc)
    assert len(a) != len(c) or not np.array_equal(a.acc, c.acc)


@pytest.mark.parametrize("units", ["g", "counts", "m/s^2"])
def test_the_true_calibration_turns_every_rest_into_one_g(units):
    rec, truth = simulate_recording(mpu6050(), seed=1, units=units)
    target = rec.gravity if units == "m/s^2" else 1.0
    for k in range(len(truth.rests)):
        a = apply(truth.matrix, truth.offset, rest_samples(rec, truth, k)).mean(axis=0)
        # 4 mg noise over >= 200 samples: the mean norm is within ~1 mg of one g
        assert abs(np.linalg.norm(a) / target - 1) < 1.5e-3
        assert np.degrees(np.arccos(np.clip(a @ truth.directions[k] / np.linalg.norm(a), -1, 1))) < 0.2


def test_rest_noise_per_axis_is_the_parts_white_noise():
    errors = mpu6050()
    rec, truth = simulate_recording(errors, seed=2, rest_s=(5, 6))
    sd = np.mean([rest_samples(rec, truth, k).std(axis=0) for k in range(len(truth.rests))], axis=0)
    # white noise plus 0.5 mg table vibration, seen through S_true^-1 (a few % scale)
    np.testing.assert_allclose(sd, errors.noise_sd, rtol=0.08)


def test_hand_motion_is_far_more_dispersed_than_a_rest():
    rec, truth = simulate_recording(mpu6050(), seed=3)
    moving = np.ones(len(rec), bool)
    for a, b in truth.rests:
        moving[a:b] = False
    rest_var = np.mean([rest_samples(rec, truth, k).var(axis=0).sum() for k in range(len(truth.rests))])
    idx = np.flatnonzero(moving)
    # windows of 0.5 s inside moves
    win = [rec.acc[i : i + 50].var(axis=0).sum() for i in idx[::50] if moving[i : i + 50].all() and i + 50 <= len(rec)]
    assert np.median(win) > 50 * rest_var


def test_counts_are_integers_and_g_readings_sit_on_the_lsb_grid():
    rec_c, _ = simulate_recording(mpu6050(), seed=4, units="counts")
    rec_g, _ = simulate_recording(mpu6050(), seed=4, units="g")
    assert np.array_equal(rec_c.acc, np.round(rec_c.acc))
    np.testing.assert_allclose(rec_g.acc * 16384, np.round(rec_g.acc * 16384), atol=1e-6)
    np.testing.assert_allclose(rec_c.acc, rec_g.acc * 16384, atol=1e-6)
    assert rec_c.lsb_per_g == 16384


def test_counts_need_a_part_with_an_lsb():
    part = SensorErrors(np.eye(3), np.zeros(3), 1e-3, lsb_per_g=None)
    with pytest.raises(ValueError, match="lsb_per_g"):
        simulate_recording(part, units="counts")


def test_mpu6050_preset_has_datasheet_sized_errors_and_a_non_symmetric_matrix():
    e = mpu6050()
    scale = np.linalg.svd(e.response, compute_uv=False)
    assert np.all(np.abs(scale - 1) < 0.045)
    off = e.matrix - np.diag(np.diag(e.matrix))
    assert 0.001 < np.max(np.abs(off)) < 0.03
    assert not np.allclose(e.matrix, e.matrix.T)
    assert np.all((np.abs(e.bias) >= 0.02) & (np.abs(e.bias) <= 0.06))
    assert np.all(np.abs(e.noise_sd - 0.004) < 0.001)
    assert e.lsb_per_g == 16384


def test_noise_presets_span_one_to_ten_mg():
    assert np.all(np.abs(low_noise().noise_sd - 0.001) < 0.0003)
    assert np.all(np.abs(noisy().noise_sd - 0.010) < 0.002)


def test_symmetric_truth_has_the_same_gram_matrix_as_s_true():
    e = mpu6050()
    s_sym = to_symmetric(e.matrix)
    np.testing.assert_allclose(s_sym.T @ s_sym, e.matrix.T @ e.matrix, atol=1e-12)
    np.testing.assert_allclose(e.theta[6:], e.bias)


def test_a_perfect_part_from_components_is_the_identity():
    e = SensorErrors.from_components(np.zeros(3), np.zeros(6), np.zeros(3), np.zeros(3), 0.0)
    np.testing.assert_allclose(e.matrix, np.eye(3), atol=1e-15)


def test_tour_directions_are_unit_well_spread_in_both_hemispheres_and_not_box_faces():
    d = tour_directions(24)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1, atol=1e-12)
    for axis in range(3):
        assert (d[:, axis] > 0.3).any() and (d[:, axis] < -0.3).any()
    assert np.max(np.abs(d)) < 0.999  # no direction on an axis
    cos = d @ d.T - 2 * np.eye(24)
    assert np.degrees(np.arccos(cos.max())) > 25
    np.testing.assert_allclose(np.linalg.eigvalsh(d.T @ d / 24), 1 / 3, atol=0.03)


def test_tour_moves_are_comfortable_turns():
    d = tour_directions(24)
    steps = np.degrees(np.arccos(np.clip(np.sum(d[1:] * d[:-1], axis=1), -1, 1)))
    assert np.median(steps) < 60


def test_temperature_drift_moves_the_bias_by_its_coefficient():
    part = mpu6050(temp_coeff=np.array([1e-3, 0.0, -1e-3]))
    env = Environment(temp_rise=10.0, temp_tau_s=20.0)
    rec, truth = simulate_recording(part, seed=5, env=env, directions=np.tile([[0, 0, 1.0]], (12, 1)))
    first, last = rest_samples(rec, truth, 0).mean(axis=0), rest_samples(rec, truth, 11).mean(axis=0)
    d_temp = rec.temp[truth.rests[11][0] : truth.rests[11][1]].mean() - rec.temp[truth.rests[0][0] : truth.rests[0][1]].mean()
    assert d_temp > 5
    np.testing.assert_allclose(last - first, part.temp_coeff * d_temp, atol=1e-3)


def test_outlier_bumps_happen_at_their_rate_and_show_in_the_samples():
    part = mpu6050(bump_rate_hz=0.5)
    rec, truth = simulate_recording(part, seed=6, duration_s=200)
    assert 60 < len(truth.bumps) < 140
    rest_bumps = [i for i in truth.bumps if any(a <= i < b - 3 for a, b in truth.rests)]
    assert rest_bumps
    quiet = np.median(np.abs(np.diff(rec.acc, axis=0)))
    assert all(np.abs(rec.acc[i : i + 3] - rec.acc[i - 1]).max() > 20 * quiet for i in rest_bumps if i > 0)


def test_duration_cuts_the_stream_and_cycles_the_directions():
    rec, truth = simulate_recording(mpu6050(), rate_hz=200, seed=1, n_poses=6, duration_s=120)
    assert len(rec) == 24000
    assert len(truth.rests) > 6
    np.testing.assert_allclose(truth.directions[6], truth.directions[0])
    assert truth.rests[-1][1] <= len(rec)


def test_board_samples_do_not_depend_on_batch_sizes():
    a = BoardSimulator(mpu6050(), 100, seed=3)
    b = BoardSimulator(mpu6050(), 100, seed=3)
    ta, xa, pa = a.generate(1000)
    parts = [b.generate(n) for n in (1, 17, 250, 3, 729)]
    np.testing.assert_array_equal(xa, np.vstack([p[1] for p in parts]))
    np.testing.assert_array_equal(ta, np.concatenate([p[0] for p in parts]))
    np.testing.assert_array_equal(pa, np.concatenate([p[2] for p in parts]))
    np.testing.assert_allclose(np.diff(ta), 0.01)


def test_board_tour_visits_many_rests():
    board = BoardSimulator(mpu6050(), 100, seed=1, units="counts")
    seen = []
    for _ in range(300):  # 120 s
        board.generate(40)
        if board.at_rest and (not seen or seen[-1] @ board.true_direction < 0.99):
            seen.append(board.true_direction)
    assert len(seen) >= 15


def test_board_set_direction_turns_there_and_rests():
    board = BoardSimulator(mpu6050(), 100, seed=2, tour=True)
    board.generate(150)
    target = np.array([1.0, -1.0, 0.5])
    board.set_direction(target)
    assert not board.tour
    board.generate(500)  # moves take at most 2.5 s
    _, x, _ = board.generate(300)
    assert board.at_rest
    np.testing.assert_allclose(board.true_direction, target / np.linalg.norm(target), atol=1e-12)
    m, b = board.truth()
    a = apply(m, b, x).mean(axis=0)
    assert np.degrees(np.arccos(a @ target / np.linalg.norm(a) / np.linalg.norm(target))) < 0.3


def test_board_resumes_its_tour():
    board = BoardSimulator(mpu6050(), 100, seed=2, tour=False)
    board.generate(300)
    first = board.true_direction
    assert board.at_rest
    board.set_tour(True)
    moved = False
    for _ in range(100):
        board.generate(10)
        moved |= board.true_direction @ first < 0.95
    assert moved


def test_board_rejects_bad_settings():
    with pytest.raises(ValueError, match="rate_hz"):
        BoardSimulator(rate_hz=0)
    with pytest.raises(ValueError, match="units"):
        BoardSimulator(units="furlongs")
    with pytest.raises(ValueError, match="non-zero"):
        BoardSimulator().set_direction([0, 0, 0])
