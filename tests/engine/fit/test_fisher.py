"""The engine's Cramer-Rao bound, and GNLS reaching it."""

import numpy as np
import pytest

from calib_engine.fit.fisher import crlb, ideal_means, information_matrix
from calib_engine.fit.models import theta_to_sb
from calib_engine.fit.solvers import solve
from tests.sim_poses import TRUE_THETA, covs, draw_means, spread_directions


def brute_force_information(theta, directions, mean_covs):
    """Fisher information of theta with every pose's direction (2 angles) as a nuisance parameter.

    Full model ybar_k = b + S^-1 u(az_k, el_k) with Gaussian noise; numerical Jacobian of all
    3K means w.r.t. all 9 + 2K parameters; the information about theta alone is the inverse of
    the theta block of the inverse full information (the Schur complement).
    """
    k = len(directions)
    el = np.arcsin(directions[:, 2])
    az = np.arctan2(directions[:, 1], directions[:, 0])
    p0 = np.r_[theta, az, el]

    def means(p):
        s, b = theta_to_sb(p[:9])
        a, e = p[9 : 9 + k], p[9 + k :]
        u = np.column_stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        return (np.linalg.solve(s, u.T).T + b).ravel()

    jac = np.empty((3 * k, len(p0)))
    for i in range(len(p0)):
        h = 1e-6
        pp, pm = p0.copy(), p0.copy()
        pp[i] += h
        pm[i] -= h
        jac[:, i] = (means(pp) - means(pm)) / (2 * h)
    w = np.zeros((3 * k, 3 * k))
    for j, c in enumerate(mean_covs):
        w[3 * j : 3 * j + 3, 3 * j : 3 * j + 3] = np.linalg.inv(c)
    full = jac.T @ w @ jac
    return np.linalg.inv(np.linalg.inv(full)[:9, :9])


def test_information_matrix_equals_brute_force_fisher_with_nuisance_directions(rng):
    d = spread_directions(14, rng)
    c = covs(14, sd=(3e-3, 5e-3, 8e-3), n=(100, 400, 1000))
    engine = information_matrix(TRUE_THETA, ideal_means(TRUE_THETA, d), c)
    brute = brute_force_information(TRUE_THETA, d, c)
    assert np.allclose(engine, brute, rtol=1e-5, atol=1e-6 * np.abs(brute).max())


def test_crlb_is_refused_for_six_box_faces():
    d = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]] * 2)
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        crlb(TRUE_THETA, ideal_means(TRUE_THETA, d), covs(12))


@pytest.mark.parametrize(
    "sd, n",
    [((4e-3, 4e-3, 4e-3), (200,)), ((3e-3, 3e-3, 12e-3), (50, 500, 120, 300))],
    ids=["equal-noise", "unequal-noise"],
)
def test_gnls_is_unbiased_and_within_15_percent_of_the_cramer_rao_bound(sd, n, rng):
    k, trials = 18, 600
    d = spread_directions(k, rng)
    c = covs(k, sd=sd, n=n)
    bound = np.sqrt(np.diag(crlb(TRUE_THETA, ideal_means(TRUE_THETA, d), c)))
    errors = np.array([solve(draw_means(d, c, rng), c, method="gnls").theta - TRUE_THETA for _ in range(trials)])
    rmse = np.sqrt(np.mean(errors**2, axis=0))
    assert np.all(rmse / bound < 1.15), rmse / bound
    # bias: within 4 standard errors of zero for every parameter
    assert np.all(np.abs(errors.mean(axis=0)) < 4 * bound / np.sqrt(trials))


def test_unweighted_gn_falls_short_of_the_bound_when_noise_is_unequal(rng):
    k, trials = 18, 400
    d = spread_directions(k, rng)
    c = covs(k, sd=(3e-3, 3e-3, 12e-3), n=(20, 2000))
    bound = np.sqrt(np.diag(crlb(TRUE_THETA, ideal_means(TRUE_THETA, d), c)))
    errors = np.array([solve(draw_means(d, c, rng), c, method="gn").theta - TRUE_THETA for _ in range(trials)])
    rmse = np.sqrt(np.mean(errors**2, axis=0))
    assert np.max(rmse / bound) > 1.3
