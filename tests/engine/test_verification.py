"""Verification: new rests against a calibration's predicted uncertainty (the GUI's Verify step and
`accelcal verify` share calib_engine.verification)."""

from __future__ import annotations

import numpy as np
import pytest

from calib_engine.pipeline import CalibrateOptions, calibrate_recording
from calib_engine.sim.simulate import simulate_recording
from calib_engine.verification import magnitude_jacobian, verify_rests


@pytest.fixture(scope="module")
def calibrated():
    rec, truth = simulate_recording(rate_hz=100.0, rest_s=(2.0, 3.0), motion_s=(1.0, 1.5), seed=7, n_poses=24)
    return calibrate_recording(rec, CalibrateOptions()), truth


def _raw_of(cal, directions, noise_g, rng, scale_error=0.0):
    """Raw readings the calibrated board gives at these gravity directions (inverse of cal), plus noise;
    ``scale_error`` makes the board differ from the calibration by that much in scale."""
    from calib_engine.fit.models import invert

    a = directions * (1.0 + scale_error)
    raw = invert(cal.matrix, cal.offset, a)
    return raw + rng.normal(scale=noise_g, size=raw.shape)


def test_new_rests_of_the_calibrated_board_pass(calibrated):
    cal, _ = calibrated
    rng = np.random.default_rng(3)
    d = rng.normal(size=(8, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    noise = 3e-3 / np.sqrt(200)
    raw = _raw_of(cal, d, noise, rng)
    v = verify_rests(cal, raw, np.repeat(np.eye(3)[None] * noise ** 2, len(raw), axis=0))
    assert v.passed, [c.__dict__ for c in v.checks]
    assert len(v.checks) == 8 and v.max_abs_mg < 5


def test_a_two_percent_scale_error_fails_with_its_residual_in_mg(calibrated):
    cal, _ = calibrated
    rng = np.random.default_rng(4)
    d = rng.normal(size=(4, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    v = verify_rests(cal, _raw_of(cal, d, 0.0, rng, scale_error=0.02))
    assert not v.passed
    np.testing.assert_allclose([c.residual_mg for c in v.checks], 20.0, atol=0.5)


def test_the_magnitude_jacobian_matches_finite_differences(calibrated):
    cal, _ = calibrated
    theta, raw = cal.theta(), np.array([0.3, -0.5, 0.8])
    mag, j_theta, j_raw = magnitude_jacobian(theta, raw)
    eps = 1e-7
    for i in range(9):
        t = theta.copy()
        t[i] += eps
        assert (magnitude_jacobian(t, raw)[0] - mag) / eps == pytest.approx(j_theta[i], rel=1e-4, abs=1e-6)
    for i in range(3):
        r = raw.copy()
        r[i] += eps
        assert (magnitude_jacobian(theta, r)[0] - mag) / eps == pytest.approx(j_raw[i], rel=1e-4, abs=1e-6)


def test_the_limit_grows_with_the_rests_own_noise(calibrated):
    cal, _ = calibrated
    raw = _raw_of(cal, np.array([[0, 0, 1.0]]), 0.0, np.random.default_rng(0))
    quiet = verify_rests(cal, raw, np.eye(3)[None] * 1e-10).checks[0].limit_mg
    noisy = verify_rests(cal, raw, np.eye(3)[None] * 1e-4).checks[0].limit_mg
    assert noisy > quiet > 0


def test_bad_input_is_refused_with_the_reason(calibrated):
    cal, _ = calibrated
    with pytest.raises(ValueError, match="finite"):
        verify_rests(cal, np.array([[np.nan, 0, 1]]))
    with pytest.raises(ValueError, match="covariances"):
        verify_rests(cal, np.zeros((2, 3)) + 1, np.zeros((1, 3, 3)))
