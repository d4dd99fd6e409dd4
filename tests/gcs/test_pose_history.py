"""Pose look-up at a detection's capture time."""

import math

import numpy as np
import pytest

from gcs.pose_history import PoseHistory
from mission import frames


def _filled(n=11, dt=0.1):
    history = PoseHistory()
    for i in range(n):
        t = i * dt
        history.add_position(t, [13.0 * t, 0.0, -100.0], [13.0, 0.0, 0.0])
        # yaw crosses +-pi between samples to exercise wrap-around interpolation
        history.add_attitude(t, 0.1, 0.0, math.pi - 0.05 + 0.1 * t)
        history.add_mount(t, math.radians(-45), 0.2)
    return history


def test_interpolates_position_and_wraps_angles():
    history = _filled()
    pose = history.pose_at(0.55)
    np.testing.assert_allclose(pose.p_ned_m, [13.0 * 0.55, 0.0, -100.0])
    expected_yaw = frames.wrap_pi(math.pi - 0.05 + 0.055)
    assert pose.yaw_rad == pytest.approx(expected_yaw)


def test_gimbal_is_converted_to_body_angles():
    pose = _filled().pose_at(0.3)
    az, el = frames.mount_to_body_angles(math.radians(-45), 0.2, 0.1, 0.0)
    assert (pose.gimbal_az_rad, pose.gimbal_el_rad) == pytest.approx((az, el))


def test_outside_coverage_is_none():
    history = _filled()
    assert history.pose_at(5.0) is None
    assert history.pose_at(-1.0) is None
    assert history.pose_at(1.05) is not None  # within tolerance of the last sample


def test_incomplete_history_has_no_pose():
    history = PoseHistory()
    history.add_position(0.0, [0, 0, -100], [0, 0, 0])
    assert history.latest_time_s is None
    assert history.pose_at(0.0) is None


def test_out_of_order_samples_are_dropped():
    history = _filled()
    assert history.add_position(0.25, [999.0, 0, 0], [0, 0, 0]) is False
    assert history.pose_at(0.25).p_ned_m[0] == pytest.approx(13.0 * 0.25)


def test_latest_time_is_the_earliest_of_the_series_latest_samples():
    rng = np.random.default_rng(2)
    for _ in range(200):
        history = PoseHistory()
        series = [history._position, history._attitude, history._mount]
        adders = (lambda t: history.add_position(t, [0, 0, -100], [0, 0, 0]),
                  lambda t: history.add_attitude(t, 0.0, 0.0, 0.0),
                  lambda t: history.add_mount(t, 0.0, 0.0))
        for k in rng.permutation(3)[: rng.integers(0, 4)]:  # some series, maybe none, filled
            for t in np.sort(rng.uniform(0.0, 10.0, rng.integers(1, 5))).tolist():
                adders[k](t)
        latest = [s.latest_time for s in series]  # the reference: every series, then the minimum
        expected = None if any(t is None for t in latest) else min(latest)
        assert history.latest_time_s == expected
