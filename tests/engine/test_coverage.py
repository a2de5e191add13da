"""Coverage of the sphere: equal-area regions, the score, the 2D map, mesh faces, direction analysis."""

import numpy as np
import pytest

from calib_engine import coverage as cov

BOX = np.vstack([np.eye(3), -np.eye(3)])


def uniform_directions(rng: np.random.Generator, n: int) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1)[:, None]


def jitter(d: np.ndarray, rng: np.random.Generator, deg: float) -> np.ndarray:
    out = d + rng.normal(scale=np.radians(deg) / np.sqrt(2), size=d.shape)
    return out / np.linalg.norm(out, axis=1)[:, None]


# --------------------------------------------------------------------------- regions

def test_there_are_one_hundred_regions_of_exactly_equal_area():
    areas = cov.region_areas()
    assert len(areas) == cov.N_REGIONS == 100
    np.testing.assert_allclose(areas, 4 * np.pi / 100, rtol=1e-12)


def test_region_of_puts_equal_shares_of_uniform_points_in_every_region():
    # 400,000 Fibonacci-lattice points: each region should receive 4000, up to its perimeter
    counts = cov.coverage_counts(cov.fibonacci_sphere(400_000))
    assert counts.sum() == 400_000
    assert np.abs(counts - 4000).max() <= 20  # 0.5 %


def test_region_of_puts_equal_shares_of_random_points_in_every_region(rng):
    counts = cov.coverage_counts(uniform_directions(rng, 200_000))
    expected = 2000
    chi2 = np.sum((counts - expected) ** 2 / expected)
    assert chi2 < 99 + 4 * np.sqrt(2 * 99)  # 99 dof, 4 sigma


def test_zone_boundaries_are_motioncals_latitudes():
    assert np.degrees(cov.CAP_LAT) == pytest.approx(78.52, abs=0.005)
    assert np.degrees(cov.BAND_LAT) == pytest.approx(42.84, abs=0.005)


def test_each_region_centre_lies_in_its_own_region():
    np.testing.assert_array_equal(cov.region_of(cov.region_centres()), np.arange(100))


def test_region_centres_are_unit_vectors_and_the_caps_are_the_poles():
    c = cov.region_centres()
    np.testing.assert_allclose(np.linalg.norm(c, axis=1), 1.0)
    np.testing.assert_allclose(c[0], [0, 0, 1])
    np.testing.assert_allclose(c[99], [0, 0, -1])


def test_south_centres_mirror_the_north_centres_in_longitude():
    # MotionCal's table of centres gets the longitudes of regions 84-98 wrong; here the south
    # temperate band is the north one reflected through the equator
    c = cov.region_centres()
    mirrored = c[1:16] * [1, 1, -1]
    np.testing.assert_allclose(c[84:99], mirrored, atol=1e-12)
    np.testing.assert_allclose(c[50:84], c[16:50] * [1, 1, -1], atol=1e-12)


def test_region_of_ignores_the_length_of_a_direction():
    d = cov.fibonacci_sphere(500)
    np.testing.assert_array_equal(cov.region_of(d), cov.region_of(d * 9.81))


def test_poles_and_the_equator_get_their_regions():
    assert cov.region_of(np.array([[0, 0, 1.0], [0, 0, -1.0]])).tolist() == [0, 99]
    # the equator goes north (the +Z disc of the map), longitude 0 on +X starts each band
    assert cov.region_of(np.array([1.0, 0, 0])).tolist() == [16]
    assert cov.region_of(np.array([1.0, 0, -1e-9])).tolist() == [50]
    assert cov.region_of(np.array([0, 1.0, 0])).tolist() == [16 + 34 // 4]


def test_a_zero_direction_is_refused_naming_its_row():
    with pytest.raises(ValueError, match="direction 2"):
        cov.region_of(np.array([[1, 0, 0], [0, 1, 0], [0, 0, 0.0]]))


def test_a_wrong_shape_is_refused():
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        cov.region_of(np.ones((4, 2)))


def test_counts_add_up_to_the_number_of_rests(rng):
    d = uniform_directions(rng, 37)
    counts = cov.coverage_counts(d)
    assert counts.shape == (100,) and counts.sum() == 37
    assert cov.coverage_counts(np.zeros((0, 3))).sum() == 0


# --------------------------------------------------------------------------- score

def test_score_is_zero_without_rests():
    assert cov.coverage_score(np.zeros((0, 3))) == 0.0


def test_score_of_one_rest_is_the_area_of_its_cap():
    expected = (1 - np.cos(np.radians(cov.COVER_RADIUS_DEG))) / 2
    assert cov.coverage_score(np.array([[0.3, -0.2, 0.9]])) == pytest.approx(expected, abs=0.004)


def test_score_of_the_six_box_faces_is_their_six_caps():
    expected = 6 * (1 - np.cos(np.radians(cov.COVER_RADIUS_DEG))) / 2  # 0.543
    assert cov.coverage_score(BOX) == pytest.approx(expected, abs=0.005)


def test_score_reaches_one_with_twenty_well_spread_rests():
    assert cov.coverage_score(cov.fibonacci_sphere(20)) == 1.0


def test_adding_a_rest_never_lowers_the_score(rng):
    d = uniform_directions(rng, 25)
    scores = [cov.coverage_score(d[:k]) for k in range(26)]
    assert all(b >= a for a, b in zip(scores, scores[1:]))
    assert scores[-1] > scores[1]


def test_region_fill_averages_to_the_score(rng):
    d = uniform_directions(rng, 9)
    fill = cov.region_coverage(d)
    assert fill.min() >= 0 and fill.max() <= 1
    assert fill.mean() == pytest.approx(cov.coverage_score(d), abs=0.005)


def test_nearest_angle_is_zero_at_a_rest_and_infinite_without_rests():
    near = cov.region_nearest_angle(np.array([[0, 0, 1.0]]))
    assert near[0] == pytest.approx(0.0, abs=1e-6)
    assert near[99] == pytest.approx(180.0)
    assert np.all(np.isinf(cov.region_nearest_angle(np.zeros((0, 3)))))


def test_summary_says_poses_of_target_and_coverage_in_percent():
    s = cov.summarize(BOX, target=12)
    assert s.text == "poses: 6 / 12, coverage 54 %"
    assert s.n_poses == 6 and s.counts.sum() == 6 and s.fill.shape == (100,)


def test_summary_refuses_a_target_below_one():
    with pytest.raises(ValueError, match="target"):
        cov.summarize(BOX, target=0)


# --------------------------------------------------------------------------- 2D map

def test_map_puts_the_poles_at_the_disc_centres_and_the_equator_on_the_rims():
    o = cov.MAP_DISC_OFFSET
    xy = cov.project_equal_area(np.array([[0, 0, 1.0], [0, 0, -1.0]]))
    np.testing.assert_allclose(xy, [[-o, 0], [o, 0]], atol=1e-12)
    eq = cov.project_equal_area(np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0]]))
    np.testing.assert_allclose(eq, [[1 - o, 0], [-o, 1], [-1 - o, 0]], atol=1e-12)


def test_map_shows_plus_x_right_and_plus_y_up_on_both_discs():
    up_tilted = cov.project_equal_area(np.array([[0.3, 0.2, 0.9], [0.3, 0.2, -0.9]]))
    o = cov.MAP_DISC_OFFSET
    assert up_tilted[0, 0] > -o and up_tilted[0, 1] > 0
    assert up_tilted[1, 0] > o and up_tilted[1, 1] > 0


def test_every_region_covers_the_same_area_on_the_map():
    def shoelace(p):
        x, y = p[:, 0], p[:, 1]
        return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))

    areas = np.array([shoelace(p) for p in cov.region_outlines(step_deg=0.25)])
    # map areas are sphere areas / 2: pi / 50 per region; polygon chords lose a little
    np.testing.assert_allclose(areas, np.pi / 50, rtol=2e-3)


def test_projection_preserves_area_for_uniform_points(rng):
    # equal area: the fraction of uniform points within map radius rho of a pole is rho^2 / 2
    xy = cov.project_equal_area(uniform_directions(rng, 100_000))
    r = np.hypot(xy[:, 0] + cov.MAP_DISC_OFFSET, xy[:, 1])
    for rho in (0.3, 0.6, 0.9):
        assert np.mean(r < rho) == pytest.approx(rho**2 / 2, abs=0.005)


def test_region_outlines_are_closed_and_stay_in_their_disc():
    o = cov.MAP_DISC_OFFSET
    for i, p in enumerate(cov.region_outlines()):
        np.testing.assert_allclose(p[0], p[-1], atol=1e-12)
        centre = -o if i < 50 else o
        assert np.all(np.hypot(p[:, 0] - centre, p[:, 1]) <= 1 + 1e-9)


def test_region_outlines_in_3d_lie_on_the_unit_sphere():
    for p in cov.region_outlines_3d():
        np.testing.assert_allclose(np.linalg.norm(p, axis=1), 1.0)


def test_unprojecting_the_map_returns_the_direction():
    d = cov.fibonacci_sphere(1000)
    np.testing.assert_allclose(cov.unproject_equal_area(cov.project_equal_area(d)), d, atol=1e-12)


def test_unprojecting_outside_the_discs_gives_nan():
    assert np.all(np.isnan(cov.unproject_equal_area(np.array([[0.0, 0.0], [-1.1, 1.5]]))))


def test_axis_markers_are_where_the_axes_project():
    marks = cov.map_axis_markers()
    np.testing.assert_allclose(marks["+Z"], cov.project_equal_area(np.array([0, 0, 1.0]))[0])
    np.testing.assert_allclose(marks["+Y (N)"], cov.project_equal_area(np.array([0, 1.0, 0]))[0])
    np.testing.assert_allclose(marks["-X (S)"], cov.project_equal_area(np.array([-1.0, 0, -1e-15]))[0], atol=1e-9)


# --------------------------------------------------------------------------- 3D mesh

def lat_lon_mesh(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere like pyqtgraph's MeshData.sphere: vertex rings and two triangles per cell."""
    lat = np.linspace(-np.pi / 2, np.pi / 2, rows + 1)
    lon = np.linspace(0, 2 * np.pi, cols, endpoint=False)
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    verts = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], -1).reshape(-1, 3)
    faces = []
    for r in range(rows):
        for c in range(cols):
            a, b = r * cols + c, r * cols + (c + 1) % cols
            faces += [(a, b, a + cols), (b, b + cols, a + cols)]
    return verts, np.array(faces)


def test_each_mesh_face_gets_the_region_of_its_centroid():
    verts, faces = lat_lon_mesh(40, 80)
    regions = cov.face_regions(verts, faces)
    np.testing.assert_array_equal(regions, cov.region_of(verts[faces].mean(axis=1)))
    assert set(regions.tolist()) == set(range(100))


def test_mesh_faces_with_bad_indices_are_refused():
    verts, faces = lat_lon_mesh(4, 8)
    with pytest.raises(ValueError, match="face indices"):
        cov.face_regions(verts, faces + len(verts))


# --------------------------------------------------------------------------- direction analysis

def test_rests_a_few_degrees_apart_count_as_one_direction(rng):
    d = jitter(np.repeat([[0, 0, 1.0]], 5, axis=0), rng, 2.0)
    assert cov.distinct_directions(d) == 1


def test_rests_twenty_degrees_apart_count_as_two():
    a = np.radians(20)
    assert cov.distinct_directions(np.array([[0, 0, 1.0], [np.sin(a), 0, np.cos(a)]])) == 2


def test_jittered_box_faces_are_six_directions(rng):
    d = jitter(np.repeat(BOX, 3, axis=0), rng, 0.5)  # put down again on each face, a degree or so off
    labels, centres = cov.merge_directions(d)
    assert len(centres) == 6
    assert len(set(labels[::3].tolist())) == 6


def test_scatter_eigenvalues_are_a_third_each_for_spread_rests():
    np.testing.assert_allclose(cov.scatter_eigenvalues(cov.fibonacci_sphere(200)), 1 / 3, atol=0.01)


def test_scatter_has_a_zero_eigenvalue_when_rests_lie_in_one_plane():
    a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    w = cov.scatter_eigenvalues(np.stack([np.cos(a), np.zeros_like(a), np.sin(a)], 1))
    assert w.sum() == pytest.approx(1.0)
    assert w[0] >= w[1] >= w[2] and w[2] == pytest.approx(0.0, abs=1e-12)


def test_upper_hemisphere_rests_miss_only_minus_z(rng):
    d = uniform_directions(rng, 40)
    d[:, 2] = np.abs(d[:, 2])
    hemi = cov.hemisphere_coverage(d)
    assert hemi == {"+x": True, "-x": True, "+y": True, "-y": True, "+z": True, "-z": False}


def test_jittered_box_faces_are_detected_as_box_faces_only(rng):
    assert cov.only_box_faces(jitter(np.repeat(BOX, 2, axis=0), rng, 3.0))


def test_one_tilted_rest_ends_box_faces_only():
    assert not cov.only_box_faces(np.vstack([BOX, [1.0, 1.0, 0.0]]))
    assert not cov.only_box_faces(np.zeros((0, 3)))


def test_analysis_of_box_faces_says_cross_axis_cannot_be_determined():
    a = cov.analyse_directions(BOX)
    assert a.box_faces_only and a.distinct == 6
    assert any("cross-axis" in p for p in a.problems)
    assert any("at least 9" in p for p in a.problems)


def test_analysis_of_well_spread_rests_finds_no_problem():
    a = cov.analyse_directions(cov.fibonacci_sphere(20))
    assert a.problems == [] and a.missing_half_axes == []


def test_analysis_of_one_hemisphere_names_the_missing_axis(rng):
    d = uniform_directions(rng, 30)
    d[:, 2] = np.abs(d[:, 2]) + 0.1
    a = cov.analyse_directions(d)
    assert a.missing_half_axes == ["-z"]
    assert any("-Z pointing up" in p for p in a.problems)


def test_analysis_of_rests_in_one_plane_says_so():
    a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    problems = cov.analyse_directions(np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], 1)).problems
    assert any("one plane" in p for p in problems)
