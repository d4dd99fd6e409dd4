"""Re-detection of a searched target (gcs.redetection) against an independent mixture update."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from gcs.redetection import detection_posterior

H = np.hstack([np.eye(2), np.zeros((2, 2))])


def _kalman_component(mean4, cov4, fix, C):
    """filterpy's linear Kalman update of one Gaussian term: (mean, cov, log likelihood)."""
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.x, kf.P, kf.H, kf.R = np.array(mean4, float), np.array(cov4, float), H, np.array(C, float)
    kf.update(np.array(fix, float))
    return kf.x.copy(), kf.P.copy(), kf.log_likelihood


def _mixture(terms):
    """Moment match of [(weight, mean, cov), ...]."""
    w = np.array([t[0] for t in terms])
    w = w / w.sum()
    x = np.array([t[1] for t in terms])
    mean = w @ x
    cov = sum(wi * (t[2] + np.outer(xi - mean, xi - mean)) for wi, xi, t in zip(w, x, terms))
    return mean, cov


def test_posterior_matches_a_component_by_component_kalman_update():
    points = np.array([[0.0, 0.0], [0.0, 40.0], [30.0, 0.0]])
    velocities = np.array([[0.0, 5.0], [0.0, -5.0], [5.0, 0.0]])
    weights = np.array([0.5, 0.3, 0.2])
    fix, C = np.array([2.0, 8.0]), np.array([[16.0, 3.0], [3.0, 25.0]])
    sp, sv = 5.0, 0.5
    diffuse = (0.1, np.array([10.0, 10.0, 0.0, 0.0]), np.diag([900.0, 900.0, 12.5, 12.5]))
    mean, cov = detection_posterior(points, velocities, weights, fix, C, sp, sv, diffuse=diffuse)
    terms = []
    for p, v, w in zip(points, velocities, weights):
        m, P, ll = _kalman_component(np.concatenate([p, v]), np.diag([sp**2] * 2 + [sv**2] * 2), fix, C)
        terms.append((0.9 * w * np.exp(ll), m, P))
    m, P, ll = _kalman_component(diffuse[1], diffuse[2], fix, C)
    terms.append((0.1 * np.exp(ll), m, P))
    expected_mean, expected_cov = _mixture(terms)
    np.testing.assert_allclose(mean, expected_mean, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(cov, expected_cov, rtol=1e-9, atol=1e-9)


def test_the_nearest_street_wins_and_gives_its_velocity():
    points = np.array([[0.0, 0.0], [0.0, 125.0]])
    velocities = np.array([[0.0, 5.0], [5.0, 0.0]])
    mean, cov = detection_posterior(points, velocities, np.array([0.5, 0.5]), np.array([1.0, 122.0]),
                                    np.eye(2) * 9.0, 5.0, 0.5)
    np.testing.assert_allclose(mean[2:], [5.0, 0.0], atol=1e-6)
    assert np.sqrt(np.diag(cov)[:2]).max() < 3.0  # the fix (3 m) and the street (5 m) combined
    assert np.sqrt(np.diag(cov)[2:]).max() == pytest.approx(0.5, abs=1e-3)


def test_opposite_directions_at_the_fix_leave_the_velocity_uncertain():
    points = np.array([[0.0, 50.0], [0.0, 50.0]])
    velocities = np.array([[0.0, 5.0], [0.0, -5.0]])
    mean, cov = detection_posterior(points, velocities, np.array([0.5, 0.5]), np.array([0.0, 50.0]),
                                    np.eye(2) * 9.0, 5.0, 0.5)
    assert mean[3] == pytest.approx(0.0, abs=1e-9)
    assert cov[3, 3] == pytest.approx(25.0 + 0.25)


def test_a_detection_no_hypothesis_explains_has_no_posterior():
    points = np.array([[0.0, 0.0], [0.0, 10.0]])
    velocities = np.zeros((2, 2))
    fix = np.array([0.0, 200.0])
    assert detection_posterior(points, velocities, np.array([0.5, 0.5]), fix, np.eye(2) * 9.0, 5.0, 0.5) is None
    assert detection_posterior(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), fix, np.eye(2), 5.0, 0.5) is None
