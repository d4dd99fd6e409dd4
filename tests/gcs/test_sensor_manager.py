"""Sensor management (eqs. 11-12) against hand-computed answers."""

import math

import numpy as np
import pytest

from gcs import sensor_manager as sm

CAMERA = sm.CameraGeometry(fov_horizontal_rad=math.radians(40), image_width_px=640,
                           image_height_px=480, max_range_m=250.0)
UAV = np.array([0.0, 0.0, -100.0])
LEVEL_NORTH = (0.0, 0.0, 0.0)


def _always_visible(p_from, p_to):
    return True


def _constant_information(info):
    return lambda p_target_ne, p_uav_ned: np.asarray(info, float)


@pytest.mark.parametrize("scale_m", [1.0, 10.0])
def test_target_graph_matches_hand_computation(scale_m):
    p = np.array([[0.0, 0.0], [3.0, 4.0], [0.0, 10.0]])
    var = np.array([[1.0, 2.0], [3.0, 1.0], [2.0, 2.0]])
    g01 = math.exp(-5.0 / scale_m) / math.sqrt(4**2 + 3**2)  # = exp(-5/s) / 5
    g02 = math.exp(-10.0 / scale_m) / math.sqrt(3**2 + 4**2)
    g12 = math.exp(-math.sqrt(45.0) / scale_m) / math.sqrt(5**2 + 3**2)
    expected = np.array([[0, g01, g02], [g01, 0, g12], [g02, g12, 0]])
    np.testing.assert_allclose(sm.target_graph(p, var, scale_m), expected, rtol=1e-12)


def test_paper_scale_underflows_where_the_length_scale_does_not():
    p = np.array([[0.0, 0.0], [800.0, 0.0]])
    var = np.ones((2, 2))
    assert sm.target_graph(p, var, 1.0)[0, 1] == 0.0
    assert sm.target_graph(p, var, 100.0)[0, 1] == pytest.approx(math.exp(-8.0) / math.sqrt(8.0))


def test_candidate_centres_are_largest_column_sums_with_stable_ties():
    graph = np.array([[0, 1, 2, 0], [1, 0, 3, 0], [2, 3, 0, 0], [0, 0, 0, 0]], float)
    np.testing.assert_array_equal(sm.candidate_centres(graph, 2), [2, 1])
    np.testing.assert_array_equal(sm.candidate_centres(np.zeros((3, 3)), 5), [0, 1, 2])


def test_posterior_trace_is_eq12_factor():
    cov = np.array([np.diag([4.0, 9.0]), [[2.0, 1.0], [1.0, 3.0]]])
    info = np.array([np.diag([1.0, 1.0 / 9.0]), np.zeros((2, 2))])
    expected = [math.log(1 / (1 / 4 + 1) + 1 / (1 / 9 + 1 / 9)), math.log(5.0)]  # 0.8 + 4.5; tr P
    np.testing.assert_allclose(sm.posterior_trace_logs(cov, info), expected, rtol=1e-12)


@pytest.mark.parametrize("frames, expected_trace_a", [(1, 0.8 + 4.5), (2, 1 / 2.25 + 3.0)])
def test_eq12_cost_for_two_targets(frames, expected_trace_a):
    # A ahead within range; B far right (out of range, and out of the image when pointing at A).
    p = np.array([[100.0, 0.0], [100.0, 400.0]])
    cov = np.array([np.diag([4.0, 9.0]), 2.0 * np.eye(2)])
    decision = sm.decide_gimbal_pose(
        [10, 11], p, cov, UAV, LEVEL_NORTH, CAMERA, sm.GimbalLimits(), _always_visible,
        _constant_information(np.diag([1.0, 1.0 / 9.0])),
        sm.SensorManagerConfig(candidate_count=2, frames_per_hold=frames, reachable_centres_only=False),
    )
    chosen = decision.chosen
    assert chosen.centre_target_id == 10
    assert chosen.target_ids == (10,)
    # eq. (12): prod_i tr((P_i^-1 + a_i H'R^-1H)^-1) with a_A = 1, a_B = 0 (tr P_B = 4)
    assert math.exp(chosen.log_cost) == pytest.approx(expected_trace_a * 4.0, rel=1e-12)
    assert chosen.distances_m == pytest.approx((math.hypot(100.0, 100.0),))
    other = decision.ranked[1]
    assert other.target_ids == ()
    assert math.exp(other.log_cost) == pytest.approx(13.0 * 4.0)  # baseline: nothing seen
    assert decision.baseline_log_cost == pytest.approx(math.log(52.0))
    assert chosen.log_cost == pytest.approx(decision.baseline_log_cost - sum(chosen.log_gains))


def test_fov_range_and_line_of_sight_membership():
    targets = {
        0: (150.0, 0.0),    # centre
        1: (150.0, 20.0),   # in the image
        2: (160.0, -20.0),  # in the image but occluded
        3: (150.0, 200.0),  # outside the image (about 53 deg to the right)
        4: (230.0, 0.0),    # in the image but slant range 250.8 m > 250 m
    }
    ids = list(targets)
    p = np.array([targets[i] for i in ids])
    cov = np.array([np.eye(2) * 100.0] * len(ids))
    cov[0] *= 50.0  # make the centre the most valuable target

    def los(p_from, p_to):
        return not np.allclose(p_to[:2], targets[2])

    decision = sm.decide_gimbal_pose(
        ids, p, cov, UAV, LEVEL_NORTH, CAMERA, sm.GimbalLimits(), los,
        _constant_information(np.eye(2)), sm.SensorManagerConfig(candidate_count=5),
    )
    centred_on_0 = next(c for c in decision.ranked if c.centre_target_id == 0)
    assert centred_on_0.target_ids == (0, 1)
    assert centred_on_0.az_body_rad == pytest.approx(0.0, abs=1e-12)
    assert centred_on_0.el_body_rad == pytest.approx(-math.atan2(100.0, 150.0))
    # Level UAV: mount pitch is the elevation and mount yaw the azimuth.
    assert centred_on_0.mount_pitch_rad == pytest.approx(centred_on_0.el_body_rad)
    assert centred_on_0.mount_yaw_rad == pytest.approx(0.0, abs=1e-12)
    # Independent check of the image test: with LOS and range ignored, 2 and 4 are in the image.
    wide = sm.decide_gimbal_pose(
        ids, p, cov, UAV, LEVEL_NORTH,
        sm.CameraGeometry(CAMERA.fov_horizontal_rad, 640, 480, 1e6), sm.GimbalLimits(),
        _always_visible, _constant_information(np.eye(2)),
        sm.SensorManagerConfig(candidate_count=5),
    )
    assert next(c for c in wide.ranked if c.centre_target_id == 0).target_ids == (0, 1, 2, 4)
    costs = [c.log_cost for c in decision.ranked]
    assert costs == sorted(costs)


def test_gimbal_limits_clip_elevation_and_wrap_azimuth():
    limits = sm.GimbalLimits(az_min_rad=-math.pi, az_max_rad=math.pi,
                             el_min_rad=math.radians(-60), el_max_rad=0.0)
    az, el = limits.clip(3 * math.pi / 2, math.radians(-90))
    assert az == pytest.approx(-math.pi / 2)
    assert el == pytest.approx(math.radians(-60))
    wrapped_az = sm.GimbalLimits(0.0, 2 * math.pi).clip(-math.pi / 2, 0.0)[0]
    assert wrapped_az == pytest.approx(3 * math.pi / 2)
    # A target straight below cannot be centred with these limits: the pose keeps the clipped angle.
    decision = sm.decide_gimbal_pose(
        [0], np.array([[0.0, 0.0]]), np.eye(2)[None], UAV, LEVEL_NORTH, CAMERA, limits,
        _always_visible, _constant_information(np.eye(2)),
    )
    assert decision.chosen.el_body_rad == pytest.approx(math.radians(-60))
    assert decision.chosen.target_ids == ()  # 30 deg off axis > 15.3 deg vertical half-FOV


def test_no_targets_gives_no_decision_and_hold_timing():
    assert sm.decide_gimbal_pose([], np.zeros((0, 2)), np.zeros((0, 2, 2)), UAV, LEVEL_NORTH,
                                 CAMERA, sm.GimbalLimits(), _always_visible,
                                 _constant_information(np.eye(2))) is None
    decision = sm.decide_gimbal_pose(
        [4], np.array([[150.0, 0.0]]), np.eye(2)[None], UAV, LEVEL_NORTH, CAMERA, sm.GimbalLimits(),
        _always_visible, _constant_information(np.eye(2)),
    )
    hold = sm.GimbalHold(decision.chosen, decided_at_s=10.0, hold_s=2.0)
    assert not hold.is_due(11.9)
    assert hold.is_due(12.0)


@pytest.mark.parametrize("kwargs", [{"candidate_count": 0}, {"graph_length_scale_m": 0.0},
                                    {"frames_per_hold": 0}, {"hold_s": -1.0}])
def test_config_rejects_bad_values(kwargs):
    with pytest.raises(ValueError):
        sm.SensorManagerConfig(**kwargs)


def test_candidates_come_from_reachable_targets_first():
    # Three targets bunched far away (large column sums) and one alone within camera range: the
    # paper's plain top-n would only offer the far cluster, which the camera cannot reach.
    p = np.array([[100.0, 0.0], [900.0, 900.0], [905.0, 900.0], [900.0, 905.0]])
    cov = np.array([4.0 * np.eye(2)] * 4)
    args = ([1, 2, 3, 4], p, cov, UAV, LEVEL_NORTH, CAMERA, sm.GimbalLimits(), _always_visible,
            _constant_information(np.eye(2)))
    reachable = sm.decide_gimbal_pose(*args, sm.SensorManagerConfig(candidate_count=1))
    assert reachable.chosen.centre_target_id == 1 and reachable.chosen.target_ids == (1,)
    plain = sm.decide_gimbal_pose(
        *args, sm.SensorManagerConfig(candidate_count=1, reachable_centres_only=False))
    assert plain.chosen.centre_target_id in (2, 3, 4) and plain.chosen.target_ids == ()


# ---------------------------------------------------------------- search pattern (addition)
def _camera_640x480_40deg():
    from gcs.sensor_manager import CameraGeometry

    return CameraGeometry(math.radians(40.0), 640, 480, 250.0)


def test_footprint_half_size_is_slant_times_tan_half_vertical_fov():
    from gcs.sensor_manager import footprint_half_size_m

    cam = _camera_640x480_40deg()
    f_px = 320.0 / math.tan(math.radians(20.0))
    assert footprint_half_size_m(100.0, cam) == pytest.approx(100.0 * 240.0 / f_px)


def test_search_aim_point_is_the_estimate_when_the_image_covers_the_uncertainty():
    from gcs.sensor_manager import search_aim_point

    p = np.array([10.0, -20.0])
    cov = np.diag([10.0**2, 5.0**2])  # 2-sigma ellipse 20 x 10 m inside a 30 m footprint
    for step in range(5):
        np.testing.assert_array_equal(search_aim_point(p, cov, 30.0, step), p)


def test_search_aim_points_fill_the_two_sigma_ellipse():
    from gcs.sensor_manager import MAX_SEARCH_POINTS, search_aim_point

    p = np.array([100.0, 50.0])
    sigma_n, sigma_e = 60.0, 30.0
    cov = np.diag([sigma_n**2, sigma_e**2])
    half = 30.0
    n = math.ceil((2 * sigma_n) * (2 * sigma_e) / half**2)  # 8 points
    assert 1 < n < MAX_SEARCH_POINTS
    points = np.array([search_aim_point(p, cov, half, k) for k in range(n)])
    # the pattern repeats with period n and its points are distinct
    np.testing.assert_allclose(search_aim_point(p, cov, half, n), points[0])
    assert len({tuple(np.round(q, 6)) for q in points}) == n
    # every point lies inside the 2-sigma ellipse, and the outermost reaches near its edge
    m = ((points[:, 0] - p[0]) / sigma_n) ** 2 + ((points[:, 1] - p[1]) / sigma_e) ** 2
    assert np.all(m <= 4.0 + 1e-9)
    assert m.max() == pytest.approx(4.0 * (n - 0.5) / n)
    # and they surround the estimate (mean offset small against the ellipse)
    assert np.linalg.norm(points.mean(axis=0) - p) < 0.5 * sigma_e


def _reference_search_aim_point(p, cov, footprint_half_m, step):
    """The numpy implementation the compiled kernel replaced."""
    eig = np.linalg.eigvalsh(0.5 * (cov + cov.T))
    sigma_major, sigma_minor = math.sqrt(max(eig[1], 0.0)), math.sqrt(max(eig[0], 0.0))
    ratio = (2.0 * sigma_major) * (2.0 * sigma_minor) / max(footprint_half_m, 1e-6) ** 2
    n = int(min(sm.MAX_SEARCH_POINTS, max(1, math.ceil(ratio))))
    if n == 1:
        return p
    k = int(step) % n
    r, angle = math.sqrt((k + 0.5) / n), k * math.pi * (3.0 - math.sqrt(5.0))
    try:
        L = np.linalg.cholesky(0.5 * (cov + cov.T))
    except np.linalg.LinAlgError:
        return p
    return p + 2.0 * L @ np.array([r * math.cos(angle), r * math.sin(angle)])


@pytest.mark.parametrize("seed", range(30))
def test_search_aim_point_matches_the_numpy_reference(seed):
    rng = np.random.default_rng(500 + seed)
    p = rng.normal(0.0, 300.0, 2)
    a = rng.normal(size=(2, 2))
    cov = a @ a.T * 10.0 ** rng.uniform(0, 4) + rng.normal(0.0, 1e-3, (2, 2))  # not quite symmetric
    if seed % 5 == 1:
        cov = np.array([[900.0, 1200.0], [1200.0, 900.0]])  # indefinite: no Cholesky factor
    elif seed % 5 == 2:
        cov = np.array([[900.0, 0.0], [0.0, 0.0]])  # singular
    half = rng.uniform(5.0, 80.0)
    step = int(rng.integers(-20, 40))
    aim = sm.search_aim_point(p, cov, half, step)
    np.testing.assert_allclose(aim, _reference_search_aim_point(p, cov, half, step), rtol=1e-13, atol=1e-10)
    assert not np.shares_memory(aim, p)


def test_detection_probability_scales_each_eq12_gain():
    # Addition to the paper: a searched target's gain is weighted by the probability it is there.
    p = np.array([[100.0, 0.0], [100.0, 400.0]])
    cov = np.array([np.diag([4.0, 9.0]), 2.0 * np.eye(2)])
    args = ([10, 11], p, cov, UAV, LEVEL_NORTH, CAMERA, sm.GimbalLimits(), _always_visible,
            _constant_information(np.diag([1.0, 1.0 / 9.0])),
            sm.SensorManagerConfig(candidate_count=2, reachable_centres_only=False))
    full = sm.decide_gimbal_pose(*args).chosen
    quarter = sm.decide_gimbal_pose(*args, detection_probability=np.array([0.25, 1.0])).chosen
    # log tr P_A = log 13, log tr P_A+ = log (0.8 + 4.5)
    assert full.log_gains[0] == pytest.approx(math.log(13.0 / 5.3))
    assert quarter.log_gains[0] == pytest.approx(0.25 * math.log(13.0 / 5.3))
