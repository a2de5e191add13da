"""Identifiability refusals, outliers and quality gates: each says why."""

import numpy as np
import pytest

from calib_engine import quality
from calib_engine.support.errors import CalibrationError
from calib_engine.fit.fisher import ideal_means
from calib_engine.pipeline import CalibrateOptions, calibrate_poses
from calib_engine.poses import Pose
from calib_engine.fit.solvers import solve
from tests.sim_poses import TRUE_THETA, covs, draw_means, spread_directions

BOX = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])


def poses_for(directions, rng, cov_scale=1.0, shift=None):
    k = len(directions)
    c = covs(k) * cov_scale
    means = draw_means(directions, c, rng)
    if shift is not None:
        means = means + shift
    return [Pose(t_start=i, t_end=i + 1, n=200, mean=m, cov=cc * 200, mean_cov=cc) for i, (m, cc) in enumerate(zip(means, c))]


def test_six_box_faces_are_refused_naming_the_cross_axis_terms(rng):
    with pytest.raises(CalibrationError, match="sxy, sxz, syz") as e:
        calibrate_poses(poses_for(np.repeat(BOX, 3, axis=0), rng))
    assert "tilted" in e.value.advice


def test_fewer_than_nine_distinct_directions_are_refused_with_the_count(rng):
    d = spread_directions(7, rng)
    with pytest.raises(CalibrationError, match="only 7 distinct directions"):
        calibrate_poses(poses_for(np.repeat(d, 3, axis=0), rng))


def test_one_hemisphere_is_refused_naming_the_bias_of_the_vertical_axis(rng):
    d = spread_directions(40, rng)
    upper = d[d[:, 2] > 0.2]
    with pytest.raises(CalibrationError, match="bz") as e:
        calibrate_poses(poses_for(upper, rng))
    assert "-Z up" in e.value.advice


def test_a_missing_negative_x_side_is_refused_naming_bx(rng):
    d = spread_directions(40, rng)
    with pytest.raises(CalibrationError, match="bx"):
        calibrate_poses(poses_for(d[d[:, 0] > 0.15], rng))


def test_hemisphere_axis_is_none_for_a_whole_sphere(rng):
    axis, margin = quality.hemisphere_axis(spread_directions(20, rng))
    assert axis is None and margin <= 0


def test_direction_analysis_merges_rests_closer_than_three_degrees_and_no_further(rng):
    near = np.radians(2.0)  # a board put down again on the same face
    d = np.array([[0, 0, 1.0], [0, np.sin(near), np.cos(near)], [1.0, 0, 0], [np.cos(0.1), np.sin(0.1), 0]])
    assert quality.analyse_directions(d)["distinct_directions"] == 3


def test_the_summary_prints_one_count_of_distinct_directions_the_poses_gate_s(rng):
    from calib_engine.production.summary import format_summary

    cal = calibrate_poses(poses_for(spread_directions(20, rng), rng))
    text = format_summary(cal)
    assert text.count("distinct directions") == 1
    assert f"[pass] poses: 20 distinct directions among 20 rests, within {quality.GATE_DISTINCT_DEG:g} deg" in text
    assert quality.DISTINCT_ANGLE_DEG == quality.GATE_DISTINCT_DEG


def test_well_spread_poses_pass_every_gate(rng):
    cal = calibrate_poses(poses_for(spread_directions(20, rng), rng))
    assert cal.passed, [c for c in cal.quality["checks"] if not c["pass"]]
    assert np.allclose(cal.theta(), TRUE_THETA, atol=2e-3)


def test_too_few_poses_fail_the_pose_gate_with_a_reason(rng):
    cal = calibrate_poses(poses_for(spread_directions(10, rng), rng))
    gate = next(c for c in cal.quality["checks"] if c["name"] == "poses")
    assert not gate["pass"] and "fewer than the 12" in gate["reason"]
    assert not cal.passed


def test_large_bias_fails_the_bias_gate(rng):
    cal = calibrate_poses(poses_for(spread_directions(20, rng), rng, shift=np.array([0.0, 0.3, 0.0])))
    gate = next(c for c in cal.quality["checks"] if c["name"] == "bias")
    assert not gate["pass"] and "on Y" in gate["reason"]


def test_noisy_rests_fail_the_sigma_gate(rng):
    cal = calibrate_poses(poses_for(spread_directions(14, rng), rng, cov_scale=400.0))
    failed = {c["name"] for c in cal.quality["checks"] if not c["pass"]}
    assert {"sigma_scale", "sigma_bias"} & failed


def test_gates_are_configurable(rng):
    opts = CalibrateOptions(gates=quality.Gates(min_poses=8))
    cal = calibrate_poses(poses_for(spread_directions(10, rng), rng), opts=opts)
    assert next(c for c in cal.quality["checks"] if c["name"] == "poses")["pass"]


def test_a_bumped_rest_is_flagged_as_an_outlier(rng):
    poses = poses_for(spread_directions(20, rng), rng)
    poses[5].mean = poses[5].mean * 1.02
    cal = calibrate_poses(poses)
    assert cal.quality["outliers"] == [5]


def test_refit_without_outliers_drops_the_bumped_rest_and_recovers_the_truth(rng):
    poses = poses_for(spread_directions(20, rng), rng)
    poses[5].mean = poses[5].mean * 1.02
    cal = calibrate_poses(poses, opts=CalibrateOptions(refit_without_outliers=True))
    assert cal.quality["removed_outliers"] == [5]
    assert not cal.poses[5].enabled
    assert cal.quality["poses"] == 19
    assert np.allclose(cal.theta(), TRUE_THETA, atol=2e-3)


def equator(k=14):
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    return np.column_stack([np.cos(ang), np.sin(ang), np.zeros(k)])


def test_directions_on_one_great_circle_are_refused_naming_the_unseen_axis(rng):
    with pytest.raises(CalibrationError, match="one plane.*sz and bz") as e:
        calibrate_poses(poses_for(equator(), rng))
    assert "-Z up" in e.value.advice


def test_conditioning_check_names_the_undetermined_parameters(rng):
    means = ideal_means(TRUE_THETA, equator())
    result = solve(means, covs(14), method="lm")
    with pytest.raises(CalibrationError, match="rank|condition") as e:
        quality.check_conditioning(result)
    assert "sz" in str(e.value) or "bz" in str(e.value)


def test_counts_of_unknown_scale_skip_the_scale_gate_and_say_nothing_false(rng):
    poses = poses_for(spread_directions(20, rng), rng)
    for p in poses:
        p.mean = p.mean * 16384 + 32768
        p.mean_cov = p.mean_cov * 16384**2
    cal = calibrate_poses(poses, input_units="counts", opts=CalibrateOptions(nominal_offset=(32768,) * 3))
    names = {c["name"] for c in cal.quality["checks"]}
    assert "scale_error" not in names
    assert cal.passed


def test_ready_is_false_until_the_rests_pass_the_same_checks_as_the_solve(rng):
    from calib_engine.pipeline import ready

    d = spread_directions(30, rng)
    upper = poses_for(d[d[:, 2] > 0.1], rng)
    ok, why = ready(upper)
    assert not ok and "hemisphere" in why
    ok, why = ready(poses_for(d, rng))
    assert ok and "30 rests" in why


def counts_poses(rng, lsb_per_g, zero_g):
    """20 well-spread rests read by an ADC of lsb_per_g counts per g whose zero g is zero_g."""
    poses = poses_for(spread_directions(20, rng), rng)
    for p in poses:
        p.mean = p.mean * lsb_per_g + zero_g
        p.mean_cov = p.mean_cov * lsb_per_g**2
    return poses


def test_counts_with_known_lsb_but_no_nominal_offset_are_centred_before_judging_directions(rng):
    cal = calibrate_poses(counts_poses(rng, 16384, 32768), input_units="counts", lsb_per_g=16384)
    assert cal.quality["identifiability"]["distinct_directions"] == 20


def test_outliers_are_not_flagged_with_fewer_than_three_degrees_of_freedom(rng):
    poses = poses_for(spread_directions(11, rng), rng)
    poses[5].mean = poses[5].mean * 1.02
    cal = calibrate_poses(poses, opts=CalibrateOptions(gates=quality.Gates(min_poses=9)))
    assert cal.quality["outliers"] == []


def test_a_refit_that_would_leave_fewer_than_three_degrees_of_freedom_is_not_done_and_says_why(rng, monkeypatch):
    poses = poses_for(spread_directions(12, rng), rng)
    # with 3 degrees of freedom one bad rest smears over all residuals, so flag it by hand
    monkeypatch.setattr(quality, "outliers", lambda result: np.array([5]))
    cal = calibrate_poses(poses, opts=CalibrateOptions(refit_without_outliers=True))
    assert cal.quality["outliers"] == [5] and cal.quality["removed_outliers"] == []
    assert "degrees of freedom" in cal.quality["notes"][0]
    assert all(p.enabled for p in cal.poses)


def test_outlier_and_residual_indices_refer_to_the_poses_list_when_some_were_disabled(rng):
    poses = poses_for(spread_directions(21, rng), rng)
    poses[0].enabled = False
    poses[6].mean = poses[6].mean * 1.02
    cal = calibrate_poses(poses)
    assert cal.quality["outliers"] == [6]
    assert cal.quality["pose_index"] == list(range(1, 21))
    assert len(cal.quality["residuals"]) == 20


def test_ready_with_a_single_rest_in_counts_says_what_is_missing():
    from calib_engine.pipeline import ready
    from calib_engine.poses import poses_from_means

    ok, why = ready(poses_from_means(np.array([[32768.0, 32768.0, 49152.0]])), "counts")
    assert not ok and "distinct directions" in why


def _random_caps(rng, count):
    """Direction sets of 3-60 rests inside caps of 20-140 deg half-angle: hemispheres and not."""
    for _ in range(count):
        c = rng.normal(size=3)
        d = rng.normal(size=(int(rng.integers(3, 60)), 3))
        d /= np.linalg.norm(d, axis=1)[:, None]
        d = d[d @ (c / np.linalg.norm(c)) > np.cos(np.radians(rng.uniform(20, 140)))]
        if len(d):
            yield d


def test_hemisphere_check_in_numpy_gives_the_linear_programme_s_verdict(rng):
    decided = total = 0
    for d in _random_caps(rng, 300):
        total += 1
        numpy_answer = quality._hemisphere_by_nearest_point(d)
        if numpy_answer is None:
            continue
        decided += 1
        axis, margin = numpy_answer
        lp_axis, lp_margin = quality._hemisphere_by_lp(d)
        if (axis is None) != (lp_axis is None):
            # only at the limit, where the LP's box-constrained axis is the less exact one
            assert axis is not None and abs(lp_margin - np.arcsin(quality.HEMISPHERE_MARGIN)) < np.radians(0.5)
        if axis is not None:  # a real certificate: every direction is that far to the axis's side
            assert np.min(d @ axis) >= np.sin(margin) - 1e-12 > quality.HEMISPHERE_MARGIN
            assert margin > lp_margin - np.radians(1.0)
    assert decided >= 0.95 * total  # the LP fallback is for the rare set whose margin sits at the limit


def test_calibrating_from_the_command_line_does_not_import_scipy_optimize(tmp_path):
    import subprocess
    import sys

    from calib_engine.sim.simulate import simulate_recording

    rec, _ = simulate_recording(seed=3, units="g")
    path = tmp_path / "session.csv"
    rows = np.column_stack([rec.t, rec.acc])
    path.write_text("t,ax,ay,az\n" + "\n".join(",".join(f"{v:.6f}" for v in r) for r in rows) + "\n")
    code = (
        "import sys\nfrom app.cli.commands import main\n"
        f"rc = main(['calibrate', {str(path)!r}, '--out', {str(tmp_path / 'cal.json')!r}])\n"
        "assert rc == 0, rc\n"
        "print(sorted(m for m in sys.modules if m.startswith('scipy.optimize')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def _check_named(cal, name):
    return next(c for c in cal.quality["checks"] if c["name"] == name)


def test_rests_that_disagree_with_the_model_far_beyond_their_noise_fail_the_chi2_gate_by_default(rng):
    poses = poses_for(spread_directions(24, rng), rng)
    for p in poses:  # motion in every rest: each mean off by ~8x its own noise
        p.mean = p.mean + rng.normal(size=3) * 8 * np.sqrt(np.diag(p.mean_cov))
    cal = calibrate_poses(poses)
    chi2 = _check_named(cal, "chi2_dof")
    assert not chi2["pass"] and chi2["limit"] == quality.Gates().max_chi2_dof
    assert "beyond their own noise" in chi2["reason"] and "filtered" in chi2["advice"]
    assert "more rests" in chi2["advice"] and "add rests" not in chi2["advice"]
    for c in cal.quality["checks"]:
        assert "add rests" not in c["advice"], c


def test_rests_known_only_by_their_means_are_not_judged_on_an_assumed_noise(rng):
    from calib_engine.poses import poses_from_means

    means = draw_means(spread_directions(20, rng), covs(20, sd=(2e-2,) * 3, n=(1,)), rng)
    cal = calibrate_poses(poses_from_means(means))
    assert "chi2_dof" not in [c["name"] for c in cal.quality["checks"]]


def test_one_rest_split_in_six_counts_as_one_direction_in_the_poses_gate(rng):
    d = spread_directions(9, rng)
    split = np.vstack([d, np.repeat(d[:1], 5, axis=0)])  # 14 rests, 9 directions
    cal = calibrate_poses(poses_for(split, rng))
    poses = _check_named(cal, "poses")
    assert not poses["pass"] and poses["value"] == 9
    assert "9 distinct directions among 14 rests" in poses["display"] and "split" in poses["reason"]


def test_a_half_g_offset_in_signed_data_is_not_blamed_on_an_unsigned_adc(rng):
    cal = calibrate_poses(poses_for(spread_directions(20, rng), rng, shift=np.array([0.5, 0.0, 0.0])))
    bias = _check_named(cal, "bias")
    assert not bias["pass"]
    assert "unsigned" in bias["advice"] and "not an unsigned-ADC problem" in bias["advice"]
    assert "--nominal-offset" not in bias["advice"] and "--max-bias 0.6" in bias["advice"]


def test_counts_at_the_middle_of_an_unsigned_adc_name_the_nominal_offset_to_pass(rng):
    cal = calibrate_poses(counts_poses(rng, 2048, 2048), input_units="counts", lsb_per_g=2048)
    assert "--nominal-offset 2048" in _check_named(cal, "bias")["advice"]
