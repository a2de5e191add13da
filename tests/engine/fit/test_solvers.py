"""The three solvers: Jacobian, convergence, published results, reported uncertainty."""

import numpy as np
import pytest

from calib_engine.fit.fisher import ideal_means, information_matrix
from calib_engine.fit import solvers
from calib_engine.fit.models import free_index, sb_to_theta, theta_to_sb
from calib_engine.fit.residuals import (
    evaluate,
    jacobian,
    normal_equations,
    residual_variances,
    residuals,
    residuals_and_jacobian,
    variances_at,
)
from calib_engine.fit.solvers import METHODS, ellipsoid_fit, solve
from tests.sim_poses import TRUE_THETA, covs, draw_means, spread_directions

# hassan2020/PROVENANCE.md: LM (and GN, identical to 9 digits) on the 24-pose Innalabs set.
PAPER_B = np.array([8.532240217593794e-04, -5.181945094812548e-03, 1.355429934560954e-02])
PAPER_S = np.array([
    [1.007516546325410, -7.742453453974131e-03, 2.654482949930700e-02],
    [-7.742453453974131e-03, 0.9969083367564701, 1.774606878513853e-03],
    [2.654482949930700e-02, 1.774606878513853e-03, 0.9933325355310924],
])


def test_analytic_jacobian_matches_finite_differences(rng):
    means = draw_means(spread_directions(15, rng), covs(15), rng)
    theta = TRUE_THETA + 0.01 * rng.standard_normal(9)
    _, jac, _ = residuals_and_jacobian(theta, means)
    fd = np.empty_like(jac)
    for i in range(9):
        h = 1e-7
        tp, tm = theta.copy(), theta.copy()
        tp[i] += h
        tm[i] -= h
        fd[:, i] = (residuals(tp, means) - residuals(tm, means)) / (2 * h)
    assert np.allclose(jac, fd, atol=1e-8)


def test_residual_variance_matches_monte_carlo_of_the_mean(rng):
    d = spread_directions(3, rng)
    c = covs(3, sd=(1e-2, 2e-2, 5e-3), n=(1,))
    draws = np.array([residuals(TRUE_THETA, draw_means(d, c, rng)) for _ in range(4000)])
    predicted = residual_variances(TRUE_THETA, ideal_means(TRUE_THETA, d), c)
    assert np.allclose(draws.var(axis=0), predicted, rtol=0.1)


@pytest.mark.parametrize("method", METHODS)
def test_every_solver_recovers_noise_free_parameters(method, rng):
    means = draw_means(spread_directions(20, rng), covs(20) * 1e-12, rng)
    result = solve(means, covs(20), method=method)
    assert result.converged
    assert np.allclose(result.theta, TRUE_THETA, atol=1e-7)


@pytest.mark.parametrize("method", ["gn", "lm"])
def test_gn_and_lm_reproduce_the_papers_published_result(method, realdata):
    means = np.loadtxt(realdata / "hassan2020/innalabs_24pose_means_g.csv", delimiter=",", skiprows=1)
    result = solve(means, method=method)
    s, b = theta_to_sb(result.theta)
    assert np.abs(s - PAPER_S).max() < 1e-7
    assert np.abs(b - PAPER_B).max() < 1e-7


def test_paper_data_residual_drops_from_15_mg_to_below_half_a_mg(realdata):
    means = np.loadtxt(realdata / "hassan2020/innalabs_24pose_means_g.csv", delimiter=",", skiprows=1)
    before = np.sqrt(np.mean((np.linalg.norm(means, axis=1) - 1) ** 2))
    after = solve(means, method="lm").rms
    assert before == pytest.approx(1.55e-2, rel=0.02)
    assert after == pytest.approx(4.3e-4, rel=0.02)


@pytest.mark.parametrize("method", METHODS)
def test_solver_results_do_not_depend_on_input_units(method, rng):
    d = spread_directions(20, rng)
    c = covs(20)
    means_g = draw_means(d, c, rng)
    lsb = 16384.0
    r_g = solve(means_g, c, method=method)
    r_counts = solve(means_g * lsb + 512, c * lsb**2, method=method)
    s_g, b_g = theta_to_sb(r_g.theta)
    s_c, b_c = theta_to_sb(r_counts.theta)
    assert np.allclose(s_c * lsb, s_g, rtol=1e-9)
    assert np.allclose((b_c - 512) / lsb, b_g, atol=1e-11)
    assert np.allclose(r_counts.sigma[6:] / lsb, r_g.sigma[6:], rtol=1e-6)


def test_lm_converges_from_identity_far_from_the_answer(rng):
    means = draw_means(spread_directions(20, rng), covs(20), rng) * 1.3 + 0.4
    result = solve(means, covs(20), method="lm", init=sb_to_theta(np.eye(3), np.zeros(3)))
    reference = solve(means, covs(20), method="gn")
    assert result.converged
    assert np.allclose(result.theta, reference.theta, atol=1e-9)


def test_history_is_the_cost_per_accepted_iteration_and_never_increases_for_lm(rng):
    means = draw_means(spread_directions(20, rng), covs(20), rng)
    result = solve(means, covs(20), method="lm", init=sb_to_theta(np.eye(3) * 0.9, np.zeros(3)))
    h = np.array(result.history)
    assert len(h) >= 2
    assert np.all(np.diff(h) <= 1e-18)


def test_convergence_is_not_declared_after_the_first_improving_step(rng):
    means = draw_means(spread_directions(20, rng), covs(20), rng)
    result = solve(means, covs(20), method="gn", init=sb_to_theta(np.eye(3) * 0.8, np.ones(3) * 0.1))
    assert result.iterations >= 3
    assert np.allclose(result.theta, solve(means, covs(20), method="lm").theta, atol=1e-9)


def test_ellipsoid_fit_is_exact_on_noise_free_means(rng):
    means = draw_means(spread_directions(12, rng), covs(12) * 1e-14, rng)
    theta = ellipsoid_fit(means)
    assert np.allclose(theta, TRUE_THETA, atol=1e-6)


def test_ellipsoid_fit_reports_failure_on_a_plane_of_directions():
    ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    means = np.column_stack([np.cos(ang), np.sin(ang), np.zeros(12)])
    assert ellipsoid_fit(means) is None


def test_fewer_than_nine_poses_are_refused(rng):
    with pytest.raises(ValueError, match="at least 9"):
        solve(draw_means(spread_directions(8, rng), covs(8), rng))


def test_unknown_solver_name_is_refused(rng):
    with pytest.raises(ValueError, match="choose one of"):
        solve(np.ones((10, 3)), method="newton")


def test_gnls_covariance_is_inflated_by_chi2_dof_when_the_fit_is_worse_than_the_noise(rng):
    d = spread_directions(30, rng)
    c = covs(30)
    means = draw_means(d, c * 25, rng)  # true noise 5x what the covariances claim
    result = solve(means, c, method="gnls")
    honest = solve(means, c * 25, method="gnls")
    assert result.chi2_dof == pytest.approx(25, rel=0.5)
    assert np.allclose(result.sigma / honest.sigma, np.sqrt(result.chi2_dof / 25), rtol=0.05)


def test_gnls_covariance_is_the_uninflated_inverse_fisher_information_when_the_fit_is_better_than_the_noise(rng):
    d = spread_directions(30, rng)
    c = covs(30)
    means = draw_means(d, c / 25, rng)  # better than claimed: chi2/dof < 1, no inflation
    result = solve(means, c, method="gnls")
    assert result.chi2_dof < 0.5
    assert np.allclose(result.cov, np.linalg.inv(information_matrix(result.theta, means, c)), rtol=1e-6)


@pytest.mark.parametrize("method", METHODS)
def test_without_pose_covariances_sigma_comes_from_the_fit_scatter_whatever_the_units(method, rng):
    means_g = draw_means(spread_directions(20, rng), covs(20), rng)
    lsb = 16384.0
    r_g = solve(means_g, None, method=method)
    r_counts = solve(means_g * lsb, None, method=method)
    r_gn = solve(means_g, None, method="gn")
    assert np.allclose(r_counts.sigma[:6] * lsb, r_g.sigma[:6], rtol=1e-6)
    assert np.allclose(r_g.sigma, r_gn.sigma, rtol=0.05)


@pytest.mark.parametrize("weighting", ["pose covariances", "given weights", "none"])
@pytest.mark.parametrize("model", ["symmetric", "diagonal"])
def test_normal_equations_hold_jtwj_the_right_hand_side_and_the_cost(weighting, model, rng):
    means = draw_means(spread_directions(15, rng), covs(15), rng)
    theta = TRUE_THETA + 0.01 * rng.standard_normal(9)
    if model == "diagonal":
        theta[3:6] = 0.0
    ev = evaluate(theta, means)
    free = free_index(model)
    given = rng.uniform(0.5, 2.0, 15)
    m, w = normal_equations(ev, free, covs(15) if weighting == "pose covariances" else None,
                            given if weighting == "given weights" else None)
    jac = jacobian(ev, free)
    want_w = {"pose covariances": 1.0 / variances_at(ev, covs(15)), "given weights": given, "none": np.ones(15)}[weighting]
    n = len(free)
    assert m.shape == (n + 1, n + 1)
    assert np.allclose(m[:n, :n], (jac.T * want_w) @ jac, rtol=1e-12, atol=0)
    assert np.allclose(m[:n, n], -(jac.T * want_w) @ ev.r, rtol=1e-10, atol=1e-15)
    assert m[n, n] == pytest.approx(ev.r @ (want_w * ev.r), rel=1e-12)
    assert (w is None) if weighting == "none" else np.allclose(w, want_w, rtol=1e-13, atol=0)


@pytest.mark.parametrize("method", METHODS)
def test_the_result_is_the_minimum_to_1e_12_a_further_step_would_not_move_it(method, rng):
    c = covs(30)
    means = draw_means(spread_directions(30, rng), c, rng)
    result = solve(means, c, method=method)
    ev = evaluate(result.theta, means)
    m, _ = normal_equations(ev, free_index("symmetric"), c if method == "gnls" else None)
    step = np.linalg.solve(m[:9, :9], m[:9, 9])  # the Gauss-Newton step (re-weighted, for gnls)
    assert np.linalg.norm(step) <= 1e-12 * np.linalg.norm(result.theta)


def test_on_very_noisy_rests_the_fit_still_stops_near_the_minimum():
    # pose means with 0.1 g of noise: Gauss-Newton steps shrink slowly there, so the hand-over to
    # the polish must come late enough (at 1e-5 of theta this case stops 1.05e-5 away)
    rng = np.random.default_rng(36)
    k = int(rng.integers(10, 40))
    d = rng.normal(size=(k, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    c = np.broadcast_to(np.eye(3) * 0.1**2, (k, 3, 3)).copy()
    means = d + rng.normal(0, 0.1, (k, 3))
    result = solve(means, c, method="lm")
    m, _ = normal_equations(evaluate(result.theta, means), free_index("symmetric"), None)
    step = np.linalg.solve(m[:9, :9], m[:9, 9])
    assert result.converged and np.linalg.norm(step) <= 2e-6 * np.linalg.norm(result.theta)


def test_a_last_polish_step_below_1e_12_needs_no_new_jacobian(rng, monkeypatch):
    c = covs(50)
    means = draw_means(spread_directions(50, rng), c, rng)
    counts = {"evaluate": 0, "normal_equations": 0}

    def counted(name, fn):
        def call(*args, **kwargs):
            counts[name] += 1
            return fn(*args, **kwargs)
        return call

    monkeypatch.setattr(solvers, "evaluate", counted("evaluate", solvers.evaluate))
    monkeypatch.setattr(solvers, "normal_equations", counted("normal_equations", solvers.normal_equations))
    result = solve(means, c, method="gnls")
    assert "polish" in result.message
    assert counts["normal_equations"] == counts["evaluate"] - 1  # every point linearised but the last
    monkeypatch.undo()
    assert np.allclose(result.cov, np.linalg.inv(information_matrix(result.theta, means, c)) * max(1.0, result.chi2_dof),
                       rtol=1e-9)
