"""The two gauges of the calibration matrix describe the same calibration, exactly."""

import numpy as np
import pytest

from calib_engine.fit import models


def random_matrix(rng):
    return np.eye(3) + 0.03 * rng.standard_normal((3, 3))


def test_theta_round_trips_through_s_and_b(rng):
    theta = rng.standard_normal(9)
    s, b = models.theta_to_sb(theta)
    assert np.allclose(s, s.T)
    assert np.allclose(models.sb_to_theta(s, b), theta)


def test_symmetric_and_upper_gauges_give_the_same_calibrated_norms(rng):
    m = random_matrix(rng)
    raw = rng.standard_normal((50, 3))
    norms = np.linalg.norm(models.apply(m, 0, raw), axis=1)
    for conv in (models.to_symmetric, models.to_upper):
        assert np.allclose(np.linalg.norm(models.apply(conv(m), 0, raw), axis=1), norms, atol=1e-13)


def test_upper_gauge_is_upper_triangular_with_positive_diagonal(rng):
    u = models.to_upper(random_matrix(rng))
    assert np.allclose(np.tril(u, -1), 0)
    assert np.all(np.diag(u) > 0)


def test_conversions_between_gauges_are_exact_inverses(rng):
    s = models.to_symmetric(random_matrix(rng))
    assert np.allclose(models.to_symmetric(models.to_upper(s)), s, atol=1e-14)


def test_tk_split_recomposes_the_upper_factor(rng):
    u = models.to_upper(random_matrix(rng))
    t, k = models.split_tk(u)
    assert np.allclose(np.diag(t), 1)
    assert np.allclose(models.compose_tk(t, k), u)


def test_invert_undoes_apply(rng):
    m, b = random_matrix(rng), rng.standard_normal(3)
    raw = rng.standard_normal((10, 3))
    assert np.allclose(models.invert(m, b, models.apply(m, b, raw)), raw)


def test_gram_of_a_non_positive_matrix_is_refused():
    with pytest.raises(ValueError, match="positive definite"):
        models.symmetric_from_gram(np.diag([1.0, -1.0, 1.0]))


def test_gauge_jacobian_of_symmetric_is_identity(rng):
    assert np.array_equal(models.gauge_jacobian(rng.standard_normal(9), "symmetric"), np.eye(9))


def test_gauge_jacobian_to_upper_matches_a_direct_difference():
    theta = models.sb_to_theta(np.array([[1.01, 0.004, -0.01], [0.004, 0.98, 0.02], [-0.01, 0.02, 1.03]]), [0.1, -0.2, 0.3])
    jac = models.gauge_jacobian(theta, "upper-triangular")
    h = 1e-6
    tp = theta.copy()
    tp[3] += h
    f = lambda th: models.upper_to_vector(models.to_upper(models.theta_to_sb(th)[0]), th[6:])  # noqa: E731
    assert np.allclose(jac[:, 3], (f(tp) - f(theta)) / h, atol=1e-5)
    assert np.allclose(jac[6:, 6:], np.eye(3))
