"""A pose's statistics: the mean's covariance is honest when samples are correlated."""

import numpy as np
import pytest

from calib_engine.poses import Pose, pose_from_samples, poses_from_means, stack


def ar1(n, phi, rng):
    e = rng.standard_normal((n, 3))
    x = np.empty_like(e)
    x[0] = e[0]
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


def test_white_samples_use_c_over_n(rng):
    x = rng.standard_normal((2000, 3)) * 1e-3
    p = pose_from_samples(np.arange(2000) / 100, x)
    assert not p.correlated
    assert np.allclose(p.mean_cov, np.cov(x, rowvar=False) / 2000)


def test_correlated_samples_use_the_batch_means_covariance(rng):
    x = ar1(5000, 0.95, rng) * 1e-3  # effective sample size about 5000 / 39
    p = pose_from_samples(np.arange(5000) / 100, x)
    assert p.correlated
    naive = np.trace(p.cov) / p.n
    assert np.trace(p.mean_cov) > 5 * naive


def test_batch_means_covariance_matches_the_true_variance_of_the_mean(rng):
    n, phi = 4000, 0.9
    estimates = [np.trace(pose_from_samples(np.arange(n), ar1(n, phi, rng)).mean_cov) for _ in range(30)]
    true_var = 3 * (1 / (1 - phi**2)) * (1 + phi) / (1 - phi) / n  # long-run variance of AR(1) / n, 3 axes
    assert np.mean(estimates) == pytest.approx(true_var, rel=0.3)


def test_pose_keeps_times_indices_count_and_temperature(rng):
    t = np.arange(300) / 100
    p = pose_from_samples(t, rng.standard_normal((300, 3)), 100, 250, temp=np.full(300, 31.5))
    assert (p.i_start, p.i_end, p.n) == (100, 250, 150)
    assert p.t_start == pytest.approx(1.0) and p.t_end == pytest.approx(2.49)
    assert p.temp == pytest.approx(31.5)


def test_a_pose_of_one_sample_is_refused_naming_the_range(rng):
    with pytest.raises(ValueError, match="samples 5..6"):
        pose_from_samples(np.arange(10), rng.standard_normal((10, 3)), 5, 6)


def test_pose_round_trips_through_its_dict(rng):
    p = pose_from_samples(np.arange(200) / 100, rng.standard_normal((200, 3)))
    q = Pose.from_dict(p.to_dict())
    assert np.allclose(q.mean, p.mean) and np.allclose(q.mean_cov, p.mean_cov) and q.n == p.n


def test_stack_leaves_out_disabled_poses():
    poses = poses_from_means(np.eye(3))
    poses[1].enabled = False
    means, covs = stack(poses)
    assert means.shape == (2, 3) and covs.shape == (2, 3, 3)
