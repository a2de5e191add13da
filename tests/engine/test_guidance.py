"""Next-pose guidance (D-optimal), predicted accuracy if stopped now, and the words for a pose."""

import re

import numpy as np
import pytest

from calib_engine import coverage, guidance
from calib_engine.fit import fisher

BOX = np.vstack([np.eye(3), -np.eye(3)])
AXES = "XYZ"


def uniform_directions(rng: np.random.Generator, n: int) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1)[:, None]


def angle_to_nearest_axis(d: np.ndarray) -> float:
    d = d / np.linalg.norm(d)
    return float(np.degrees(np.arccos(np.max(np.abs(d)))))


def mean_relative_sigma(directions: np.ndarray) -> float:
    """Mean over the nine parameters of the predicted sigma (relative, or g for biases)."""
    groups = guidance.predicted_sigma(directions)
    return float(np.mean([s for g in groups.values() for s in g.relative.values()]))


# --------------------------------------------------------------------------- next pose

def test_after_the_six_box_faces_the_suggestion_is_off_axis():
    s = guidance.next_pose(BOX)
    assert angle_to_nearest_axis(s.direction) > 30  # cross-axis terms need a tilt between axes
    assert s.kind in ("corner", "tilt")


def test_after_one_hemisphere_the_suggestion_is_in_the_other(rng):
    d = uniform_directions(rng, 15)
    d[:, 2] = np.abs(d[:, 2]) + 0.2
    s = guidance.next_pose(d)
    assert s.direction[2] < -0.5


def test_after_one_rest_the_suggestion_is_far_from_it():
    s = guidance.next_pose(np.array([[0.0, 0.0, 1.0]]))
    assert np.degrees(np.arccos(s.direction[2])) >= 60


def test_following_the_suggestions_from_nothing_determines_all_nine_parameters_in_nine_rests():
    d = np.zeros((0, 3))
    for _ in range(9):
        d = np.vstack([d, guidance.next_pose(d).direction])
    assert guidance.information_rank(d) == 9
    assert coverage.distinct_directions(d) == 9


def test_the_suggested_rest_reduces_the_predicted_sigma_more_than_a_random_rest():
    rng = np.random.default_rng(2024)
    wins, ratios = 0, []
    for _ in range(20):
        d = uniform_directions(rng, 10)
        suggested = mean_relative_sigma(np.vstack([d, guidance.next_pose(d).direction]))
        random = mean_relative_sigma(np.vstack([d, uniform_directions(rng, 1)]))
        wins += suggested < random
        ratios.append(suggested / random)
    assert wins >= 18
    assert np.mean(ratios) < 0.95


def test_gain_is_largest_where_no_rest_is_yet():
    d = coverage.fibonacci_sphere(20)
    gains = guidance.candidate_gains(d, np.vstack([d[:1], -d[:1] + [0.3, 0.0, 0.0]]))
    far = guidance.candidate_gains(d, coverage.fibonacci_sphere(500)).max()
    assert np.all(gains >= 0)
    assert far > gains[0]


def test_repeating_a_rest_gains_less_each_time():
    d = coverage.fibonacci_sphere(12)
    probe = np.array([[0.0, 0.0, 1.0]])
    g1 = guidance.candidate_gains(d, probe)[0]
    g2 = guidance.candidate_gains(np.vstack([d, probe]), probe)[0]
    assert 0 < g2 < g1


def test_suggestion_text_says_why_before_and_after_the_parameters_are_determined():
    early = guidance.next_pose(BOX)
    assert "cannot determine every parameter" in early.text
    late = guidance.next_pose(coverage.fibonacci_sphere(20))
    assert re.search(r"improves the accuracy by about \d+ %", late.text)
    assert 0 < late.score < early.score < 1
    assert late.text.startswith(late.description)


def test_suggestions_are_easy_rests_when_nearly_as_good():
    s = guidance.next_pose(BOX)
    simple = guidance.simple_directions()
    assert np.min(np.linalg.norm(simple - s.direction, axis=1)) < 1e-9


def test_measured_pose_noise_is_used_for_the_rests_so_far():
    d = coverage.fibonacci_sphere(12)
    quiet = np.broadcast_to(1e-9 * np.eye(3), (12, 3, 3))
    loud = np.broadcast_to(1e-6 * np.eye(3), (12, 3, 3))
    sq = guidance.predicted_sigma(d, mean_covs=quiet)["scale"].worst
    sl = guidance.predicted_sigma(d, mean_covs=loud)["scale"].worst
    assert sl / sq == pytest.approx(np.sqrt(1000), rel=1e-6)


def test_mean_covs_of_the_wrong_shape_are_refused():
    with pytest.raises(ValueError, match=r"mean_covs must have shape \(6, 3, 3\)"):
        guidance.next_pose(BOX, mean_covs=np.zeros((5, 3, 3)))


def test_bad_theta_and_noise_are_refused():
    with pytest.raises(ValueError, match="theta must be 9"):
        guidance.next_pose(BOX, theta=np.ones(6))
    with pytest.raises(ValueError, match="noise_sd"):
        guidance.predicted_sigma(BOX, noise_sd=0.0)
    with pytest.raises(ValueError, match="n_per_pose"):
        guidance.predicted_sigma(BOX, n_per_pose=0)


# --------------------------------------------------------------------------- predicted sigma

def test_predicted_sigma_is_the_cramer_rao_bound():
    d = coverage.fibonacci_sphere(20)
    th = guidance.NOMINAL_THETA
    var = guidance.DEFAULT_NOISE_SD**2 / guidance.DEFAULT_N_PER_POSE
    bound = np.sqrt(np.diag(fisher.crlb(th, fisher.ideal_means(th, d), np.broadcast_to(var * np.eye(3), (20, 3, 3)))))
    p = guidance.predicted_sigma(d)
    got = [p["scale"].params[k] / 100 for k in ("sx", "sy", "sz")]
    got += [p["cross-axis"].params[k] / 100 for k in ("sxy", "sxz", "syz")]
    got += [p["bias"].params[k] / 1000 for k in ("bx", "by", "bz")]
    np.testing.assert_allclose(got, bound, rtol=1e-9)


def test_predicted_sigma_halves_with_four_times_the_samples():
    d = coverage.fibonacci_sphere(15)
    a = guidance.predicted_sigma(d, n_per_pose=100)["bias"].worst
    b = guidance.predicted_sigma(d, n_per_pose=400)["bias"].worst
    assert b == pytest.approx(a / 2, rel=1e-9)


def test_predicted_sigma_is_the_same_in_raw_counts():
    d = coverage.fibonacci_sphere(16)
    lsb = 16384.0
    th_counts = np.array([1.02 / lsb, 0.98 / lsb, 1.0 / lsb, 0.003 / lsb, -0.002 / lsb, 0.001 / lsb, 300.0, -120.0, 50.0])
    th_g = np.array([1.02, 0.98, 1.0, 0.003, -0.002, 0.001, 300 / lsb, -120 / lsb, 50 / lsb])
    pc = guidance.predicted_sigma(d, theta=th_counts, noise_sd=0.003 * lsb)
    pg = guidance.predicted_sigma(d, theta=th_g, noise_sd=0.003)
    for group in ("scale", "cross-axis", "bias"):
        assert pc[group].worst == pytest.approx(pg[group].worst, rel=1e-6)
    assert guidance.next_pose(d, theta=th_counts, noise_sd=0.003 * lsb).direction == pytest.approx(
        guidance.next_pose(d, theta=th_g, noise_sd=0.003).direction
    )


def test_box_faces_determine_scale_and_bias_but_not_cross_axis():
    p = guidance.predicted_sigma(BOX)
    assert p["scale"].identifiable and np.isfinite(p["scale"].worst)
    assert p["bias"].identifiable and np.isfinite(p["bias"].worst)
    cross = p["cross-axis"]
    assert not cross.identifiable and cross.worst == np.inf
    assert "box face" in cross.reason and "unknown" in cross.text


def test_eight_directions_determine_nothing_and_say_a_ninth_is_needed():
    p = guidance.predicted_sigma(coverage.fibonacci_sphere(8))
    for g in p.values():
        assert not g.identifiable and "add 1 more" in g.reason


def test_no_rests_yet_is_said_so():
    p = guidance.predicted_sigma(np.zeros((0, 3)))
    assert all(g.reason == "no rests yet" and g.worst == np.inf for g in p.values())


def test_one_hemisphere_leaves_the_vertical_bias_worst_and_notes_why(rng):
    d = uniform_directions(rng, 20)
    d[:, 2] = np.abs(d[:, 2]) + 0.2
    one_side = guidance.predicted_sigma(d)["bias"]
    assert max(one_side.params, key=one_side.params.get) == "bz"
    assert any("-Z pointing up" in n for n in one_side.notes)
    both = guidance.predicted_sigma(np.vstack([d, [0.0, 0.0, -1.0]]))["bias"]
    assert both.params["bz"] < one_side.params["bz"] / 2


def test_groups_report_percent_and_milli_g():
    p = guidance.predicted_sigma(coverage.fibonacci_sphere(20))
    assert [p[g].unit for g in ("scale", "cross-axis", "bias")] == ["%", "%", "mg"]
    assert re.fullmatch(r"bias: \+-[0-9.]+ mg \(worst b[xyz]\)", p["bias"].text)


# --------------------------------------------------------------------------- words

@pytest.mark.parametrize(
    "direction, text",
    [
        ((0, 0, 1), "Lay it flat: +Z up"),
        ((0, 0, -1), "Turn it upside down: -Z up"),
        ((1, 0, 0), "Stand it on its side: +X up"),
        ((-1, 0, 0), "Stand it on its side: -X up"),
        ((0, 1, 0), "Stand it on its side: +Y up"),
        ((0, -1, 0), "Stand it on its side: -Y up"),
    ],
)
def test_the_six_faces_are_named_by_the_axis_that_points_up(direction, text):
    assert guidance.describe_direction(np.array(direction, float)) == text


@pytest.mark.parametrize(
    "direction, text",
    [
        ((-1, 0, 1), "Start lying flat (+Z up), then tilt so +X points 45 degrees down"),
        ((0, 1, 1), "Start lying flat (+Z up), then tilt so +Y points 45 degrees up"),
        ((1, 0, -1), "Start upside down (-Z up), then tilt so +X points 45 degrees up"),
        ((1, 1, 0), "Start on its side with +X up, then tilt so +Y points 45 degrees up"),
        ((1, 1, 1), "Stand it on a corner: +X, +Y and +Z each point 35 degrees up"),
        ((-1, 1, -1), "Stand it on a corner: -X, +Y and -Z each point 35 degrees up"),
    ],
)
def test_diagonals_are_said_as_a_tilt_from_a_face_or_a_corner(direction, text):
    assert guidance.describe_direction(np.array(direction, float)) == text


def test_a_tilt_of_two_axes_names_both_rounded_to_five_degrees():
    up = np.array([np.sin(np.radians(-31)), np.sin(np.radians(14)), 0.0])
    up[2] = -np.sqrt(1 - up @ up)
    assert guidance.describe_direction(up) == (
        "Start upside down (-Z up), then tilt so +X points 30 degrees down and +Y points 15 degrees up"
    )


def test_a_tilt_under_two_and_a_half_degrees_is_still_the_face():
    assert guidance.describe_direction(np.array([np.sin(np.radians(2)), 0, 1.0])) == "Lay it flat: +Z up"


def direction_from_words(text: str) -> np.ndarray:
    """Read a description back into a direction, as a technician following it would hold the board."""
    v = np.full(3, np.nan)
    corner = re.fullmatch(r"Stand it on a corner: ([+-])X, ([+-])Y and ([+-])Z each point 35 degrees up", text)
    if corner:
        return np.array([1.0 if s == "+" else -1.0 for s in corner.groups()]) / np.sqrt(3)
    up = re.search(r"([+-])([XYZ]) up", text)
    dom, sign = AXES.index(up.group(2)), 1.0 if up.group(1) == "+" else -1.0
    v[[i for i in range(3) if i != dom]] = 0.0
    for axis, deg, way in re.findall(r"\+([XYZ]) points (\d+) degrees (up|down)", text):
        v[AXES.index(axis)] = np.sin(np.radians(float(deg))) * (1 if way == "up" else -1)
    v[dom] = sign * np.sqrt(1 - np.sum(v[[i for i in range(3) if i != dom]] ** 2))
    return v


def test_the_words_for_every_easy_rest_lead_back_to_that_rest():
    for d in guidance.simple_directions():
        back = direction_from_words(guidance.describe_direction(d))
        assert np.degrees(np.arccos(np.clip(back @ d, -1, 1))) < 0.5, guidance.describe_direction(d)


def test_the_words_for_any_direction_lead_back_within_five_degrees():
    for d in coverage.fibonacci_sphere(300):
        back = direction_from_words(guidance.describe_direction(d))
        assert np.degrees(np.arccos(np.clip(back @ d, -1, 1))) < 5.0, guidance.describe_direction(d)


def test_axis_elevations_follow_the_up_convention():
    np.testing.assert_allclose(guidance.axis_elevations(np.array([0, 0, 1.0])), [0, 0, 90])
    np.testing.assert_allclose(guidance.axis_elevations(np.array([-1.0, 0, 1.0])), [-45, 0, 45])
