"""Line-of-sight measurement, its noise R and the flat-ground fix covariance."""

import math
from dataclasses import replace

import numpy as np
import pytest

from gcs.measurement import (
    AngleNoise,
    GeometryError,
    LosMeasurement,
    combined_angle_sigma,
    flat_ground_range,
    ground_fix,
    ground_fix_covariance,
    los_measurement,
    measurement_covariance,
)
import gcs.measurement as measurement_module
from gcs.pose_history import ReportedPose
from mission import frames

F_PX = frames.focal_length_px(640, math.radians(40.0))


def _pose(p_uav, p_target, roll=0.05, pitch=0.02, yaw=0.7):
    az, el = frames.gimbal_angles_for_target(p_target, p_uav, roll, pitch, yaw)
    return ReportedPose.from_gimbal_angles(0.0, np.asarray(p_uav, float), np.array([13.0, 0.0, 0.0]),
                        roll, pitch, yaw, az, el)


def test_los_points_at_target_in_noise_free_geometry():
    p_uav = np.array([10.0, -40.0, -100.0])
    p_target = np.array([130.0, 60.0, 0.0])
    roll, pitch, yaw = 0.05, 0.02, 0.7
    az, el = frames.gimbal_angles_for_target(p_target + np.array([8.0, -5.0, 0.0]), p_uav, roll, pitch, yaw)
    pose = ReportedPose.from_gimbal_angles(0.0, p_uav, np.zeros(3), roll, pitch, yaw, az, el)  # off centre
    x_px, y_px, _ = frames.project_to_pixel(p_target, p_uav, F_PX, roll, pitch, yaw, az, el)
    assert abs(x_px) > 1.0 and abs(y_px) > 1.0
    m = los_measurement(2.5, x_px, y_px, F_PX, pose, AngleNoise())
    rel = p_target - p_uav
    np.testing.assert_allclose(m.los_ned, rel / np.linalg.norm(rel), atol=1e-12)
    assert flat_ground_range(m.p_uav_ned_m, m.los_ned) == pytest.approx(np.linalg.norm(rel))
    p_fix, _ = ground_fix(m)
    np.testing.assert_allclose(p_fix, p_target[:2], atol=1e-9)


def test_combined_angle_sigma_adds_variances():
    assert combined_angle_sigma(2.0, 1000.0, 0.003, 0.004) == pytest.approx(
        math.sqrt(0.002**2 + 0.003**2 + 0.004**2))
    noise = AngleNoise(sigma_px=0.0, sigma_attitude_white_rad=0.001, sigma_attitude_bias_rad=0.002,
                       sigma_gimbal_white_rad=0.0, sigma_gimbal_bias_rad=0.0, bias_inflation=4.0)
    assert noise.sigma_theta_rad(F_PX) == pytest.approx(math.sqrt(0.001**2 + 4 * 0.002**2))
    with pytest.raises(ValueError):
        AngleNoise(bias_inflation=0.5)
    assert AngleNoise.for_correlation_time(2.0, 0.1).bias_inflation == pytest.approx(40.0)


def test_R_is_gps_along_los_and_angle_across():
    l = np.array([0.6, 0.0, 0.8])
    R = measurement_covariance(l, 200.0, 0.01, 2.0)
    assert l @ R @ l == pytest.approx(4.0)  # along the LOS only GPS
    across = np.array([0.8, 0.0, -0.6])
    assert across @ R @ across == pytest.approx(4.0 + (200.0 * 0.01) ** 2)
    np.testing.assert_allclose(measurement_covariance(l, 200.0, 0.0, [1.0, 2.0, 3.0]),
                               np.diag([1.0, 4.0, 9.0]))


@pytest.mark.parametrize("horizontal_m,bearing", [(150.0, 0.3), (60.0, -2.0), (240.0, 1.9)])
def test_ground_fix_covariance_closed_form(horizontal_m, bearing):
    h = np.array([math.cos(bearing), math.sin(bearing)])
    p_uav = np.array([5.0, 7.0, -100.0])
    p_target = p_uav[:2] + horizontal_m * h
    sig_t, sig_g = math.radians(1.0), 2.0
    cov = ground_fix_covariance(p_target, p_uav, sig_t, sig_g)
    L = math.hypot(horizontal_m, 100.0)
    eps = math.atan2(100.0, horizontal_m)
    cross = np.array([-h[1], h[0]])
    assert cross @ cov @ cross == pytest.approx((L * sig_t) ** 2 + sig_g**2)
    assert h @ cov @ h == pytest.approx(
        (L * sig_t / math.sin(eps)) ** 2 + sig_g**2 * (1.0 + 1.0 / math.tan(eps) ** 2))
    assert cross @ cov @ h == pytest.approx(0.0, abs=1e-9)


def test_ground_fix_covariance_against_monte_carlo():
    # Independent answer: perturb the true LOS by small rotations and the UAV position, intersect.
    rng = np.random.default_rng(7)
    p_uav = np.array([0.0, 0.0, -100.0])
    p_target = np.array([180.0, 40.0, 0.0])
    sig_t, sig_g = 0.01, 1.5
    l = (p_target - p_uav) / np.linalg.norm(p_target - p_uav)
    fixes = []
    for _ in range(20000):
        rot = rng.normal(0.0, sig_t, 3)
        lp = l + np.cross(rot, l)
        lp /= np.linalg.norm(lp)
        pu = p_uav + rng.normal(0.0, sig_g, 3)
        fixes.append(frames.ground_intersection(pu, lp)[:2])
    empirical = np.cov(np.array(fixes).T)
    cov = ground_fix_covariance(p_target, p_uav, sig_t, sig_g)
    np.testing.assert_allclose(empirical, cov, rtol=0.06, atol=0.06 * np.abs(cov).max())


def test_geometry_errors():
    with pytest.raises(GeometryError):
        flat_ground_range(np.array([0.0, 0.0, -100.0]), np.array([1.0, 0.0, 0.0]))
    with pytest.raises(GeometryError):
        ground_fix_covariance(np.array([0.0, 0.0, -200.0]), np.array([0.0, 0.0, -100.0]), 0.01, 1.0)


def test_los_measurement_validates():
    good = dict(t_s=0.0, los_ned=[0.0, 0.6, 0.8], p_uav_ned_m=[0, 0, -100], v_uav_ned_mps=[0, 0, 0],
                R=np.eye(3))
    m = LosMeasurement(**good)
    with pytest.raises(ValueError):
        m.R[0, 0] = 2.0  # read-only
    with pytest.raises(ValueError, match="unit"):
        LosMeasurement(**{**good, "los_ned": [0.0, 1.0, 1.0]})
    with pytest.raises(ValueError, match="positive definite"):
        LosMeasurement(**{**good, "R": -np.eye(3)})
    with pytest.raises(ValueError, match="shape"):
        LosMeasurement(**{**good, "p_uav_ned_m": [0.0, 0.0]})


def _spd_by_numpy(a: np.ndarray) -> bool:
    """The test _is_spd replaces: numpy's asymmetry bound and Cholesky factorisation."""
    if np.abs(a - a.T).max() > 1e-9 * max(1.0, np.abs(a).max()):
        return False
    try:
        np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        return False
    return True


def test_closed_form_spd_test_agrees_with_numpy_cholesky():
    rng = np.random.default_rng(3)
    cases = [np.eye(3), -np.eye(3), np.zeros((3, 3)), np.diag([1.0, 1.0, 0.0]), np.diag([1.0, -1e-12, 1.0]),
             np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
             np.array([[4.0, 1.0, 0.0], [1.0 + 1e-6, 3.0, 0.0], [0.0, 0.0, 1.0]])]  # asymmetric
    for _ in range(3000):
        a = rng.normal(size=(3, 3)) * rng.choice([1e-3, 1.0, 1e3])
        kind = rng.integers(3)
        if kind == 0:
            a = a @ a.T  # positive (semi-)definite
        elif kind == 1:
            a = a + a.T  # symmetric, often indefinite
        elif rng.random() < 0.5:
            a = a @ a.T + rng.normal(size=(3, 3)) * 1e-8  # slightly asymmetric
        cases.append(a)
    for a in cases:
        assert measurement_module._is_spd(a) == _spd_by_numpy(a), a
    assert sum(map(_spd_by_numpy, cases)) > 1000  # both outcomes well represented


def test_a_single_frame_is_weighted_without_the_bias_inflation():
    p_uav, p_target = np.array([0.0, 0.0, -100.0]), np.array([150.0, 40.0, 0.0])
    pose = _pose(p_uav, p_target)
    inflated = AngleNoise.for_correlation_time(2.5, 0.1)
    m = los_measurement(0.0, 0.0, 0.0, F_PX, pose, inflated)
    single = los_measurement(0.0, 0.0, 0.0, F_PX, pose, AngleNoise())
    np.testing.assert_allclose(m.R_single, single.R)  # the same model with k = 1
    np.testing.assert_allclose(m.R, los_measurement(0.0, 0.0, 0.0, F_PX, pose, inflated).R)
    assert np.all(np.linalg.eigvalsh(m.R - m.R_single) > 0.0)
    _, cov = ground_fix(m)
    _, cov_single = ground_fix(m, single_frame=True)
    assert np.trace(cov_single) < np.trace(cov) / 10.0
    # a measurement built without R_single uses R for both
    bare = LosMeasurement(0.0, m.los_ned, m.p_uav_ned_m, m.v_uav_ned_mps, m.R)
    np.testing.assert_array_equal(bare.R_single, bare.R)


@pytest.mark.parametrize("sigma_gps", [2.0, [0.3, 0.4, 5.0]])
@pytest.mark.parametrize("seed", range(10))
def test_measurement_covariance_has_the_bits_of_the_array_formula(seed, sigma_gps):
    rng = np.random.default_rng(seed)
    l = rng.normal(size=3)
    l /= np.linalg.norm(l)
    if seed == 0:
        l = np.array([0.0, 0.6, 0.8])  # zero products: the signs of zero must match too
    range_m, sigma_theta = float(rng.uniform(10.0, 900.0)), float(rng.uniform(1e-3, 0.05))
    gps_var = np.broadcast_to(np.asarray(sigma_gps, float) ** 2, (3,))
    expected = np.diag(gps_var) + (range_m * sigma_theta) ** 2 * (np.eye(3) - np.outer(l, l))
    assert measurement_covariance(l, range_m, sigma_theta, sigma_gps).tobytes() == expected.tobytes()


def test_the_single_frame_model_is_kept_and_equal_to_a_fresh_one():
    noise = AngleNoise(bias_inflation=4.0)
    assert noise.single_frame() is noise.single_frame()
    assert noise.single_frame() == replace(noise, bias_inflation=1.0)
