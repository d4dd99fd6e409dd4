"""Pose look-up at a detection's capture time, and the camera's attitude read from the gimbal's
quaternion as the standard defines it (mission.gimbal_attitude)."""

import math

import numpy as np
import pytest

from gcs.pose_history import PoseHistory
from mission import frames
from mission.gimbal_attitude import AttitudeFrame

PAN_TILT_Q = frames.euler_to_quaternion(0.0, math.radians(-45), 0.2)
"""A camera 45 degrees below the horizon, 0.2 rad right of the heading (vehicle frame)."""


def _filled(n=11, dt=0.1):
    history = PoseHistory()
    for i in range(n):
        t = i * dt
        history.add_position(t, [13.0 * t, 0.0, -100.0], [13.0, 0.0, 0.0])
        # yaw crosses +-pi between samples to exercise wrap-around interpolation
        history.add_attitude(t, 0.1, 0.0, math.pi - 0.05 + 0.1 * t)
        history.add_camera_attitude(t, PAN_TILT_Q, AttitudeFrame.VEHICLE)
    return history


def test_interpolates_position_and_wraps_angles():
    history = _filled()
    pose = history.pose_at(0.55)
    np.testing.assert_allclose(pose.p_ned_m, [13.0 * 0.55, 0.0, -100.0])
    expected_yaw = frames.wrap_pi(math.pi - 0.05 + 0.055)
    assert pose.yaw_rad == pytest.approx(expected_yaw)


def test_a_vehicle_frame_attitude_is_turned_by_the_reported_yaw():
    pose = _filled().pose_at(0.3)
    yaw = frames.wrap_pi(math.pi - 0.05 + 0.03)
    expected = frames.rot_z(yaw) @ frames.rotation_from_quaternion(PAN_TILT_Q) @ frames.ROT_GIMBAL_FROM_CAMERA
    np.testing.assert_allclose(pose.rot_ned_from_camera, expected, atol=1e-12)
    # the optical axis: 45 degrees down, 0.2 rad right of the heading, whatever the body's roll
    axis = pose.rot_ned_from_camera[:, 2]
    assert math.asin(axis[2]) == pytest.approx(math.radians(45))
    assert frames.wrap_pi(math.atan2(axis[1], axis[0]) - yaw) == pytest.approx(0.2)


def test_an_earth_frame_attitude_is_taken_as_it_is():
    history = _filled()
    q_earth = frames.euler_to_quaternion(0.1, -0.6, 2.0)
    history.add_camera_attitude(1.1, q_earth, AttitudeFrame.EARTH)
    history.add_position(1.1, [14.3, 0.0, -100.0], [13.0, 0.0, 0.0])
    history.add_attitude(1.1, 0.1, 0.0, 0.3)
    expected = frames.rot_ned_from_body(0.1, -0.6, 2.0) @ frames.ROT_GIMBAL_FROM_CAMERA
    np.testing.assert_allclose(history.pose_at(1.1).rot_ned_from_camera, expected, atol=1e-12)


def test_the_camera_attitude_is_interpolated_on_the_sphere():
    history = PoseHistory()
    q0, q1 = frames.euler_to_quaternion(0.0, -0.5, 0.2), frames.euler_to_quaternion(0.0, -0.7, 0.4)
    for t, q in ((0.0, q0), (0.1, tuple(-c for c in q1))):  # -q1: the same rotation, other hemisphere
        history.add_position(t, [0.0, 0.0, -100.0], [0.0, 0.0, 0.0])
        history.add_attitude(t, 0.0, 0.0, 0.0)
        history.add_camera_attitude(t, q, AttitudeFrame.EARTH)
    halfway = history.pose_at(0.05).rot_ned_from_camera
    # one axis, one angle: halfway along is the rotation by half the angle, to second order
    expected = frames.rot_ned_from_body(0.0, -0.6, 0.3) @ frames.ROT_GIMBAL_FROM_CAMERA
    np.testing.assert_allclose(halfway, expected, atol=1e-2)
    assert np.allclose(halfway @ halfway.T, np.eye(3), atol=1e-12)


def test_samples_in_different_frames_are_not_mixed():
    history = PoseHistory()
    q_vehicle, q_earth = frames.euler_to_quaternion(0.0, -0.5, 0.0), frames.euler_to_quaternion(0.0, -0.5, 1.0)
    for t, q, frame in ((0.0, q_vehicle, AttitudeFrame.VEHICLE), (0.1, q_earth, AttitudeFrame.EARTH)):
        history.add_position(t, [0.0, 0.0, -100.0], [0.0, 0.0, 0.0])
        history.add_attitude(t, 0.0, 0.0, 1.0)
        history.add_camera_attitude(t, q, frame)
    # both say the same thing (vehicle yaw 1.0): the nearer sample is taken, either way the same
    for t in (0.02, 0.08):
        np.testing.assert_allclose(history.pose_at(t).rot_ned_from_camera,
                                   frames.rot_ned_from_body(0.0, -0.5, 1.0) @ frames.ROT_GIMBAL_FROM_CAMERA,
                                   atol=1e-12)


def test_a_three_axis_camera_on_a_banked_aircraft_is_read_right_and_the_old_reading_was_wrong():
    """A three-axis gimbal holds the horizon: in a 30 degree bank it reports roll 0 (vehicle
    frame). Read as the standard says, an off-centre pixel's ray is right to 1e-9; the old reading
    (pitch and yaw kept, the camera rebuilt as a pan-tilt on the banked body) rotates it about
    the optical axis by about the bank."""
    roll, pitch, yaw = math.radians(30.0), math.radians(2.0), 0.8
    cam_pitch, cam_yaw = math.radians(-40.0), math.radians(25.0)  # about the horizon, from the heading
    q = frames.euler_to_quaternion(0.0, cam_pitch, cam_yaw)
    true_rot = frames.rot_ned_from_camera(0.0, 0.0, yaw, cam_yaw, cam_pitch)  # the level chain
    history = PoseHistory()
    history.add_position(0.0, [0.0, 0.0, -100.0], [13.0, 0.0, 0.0])
    history.add_attitude(0.0, roll, pitch, yaw)
    history.add_camera_attitude(0.0, q, AttitudeFrame.VEHICLE)
    pose = history.pose_at(0.0)
    pixel = frames.los_camera_from_pixel(250.0, 180.0, 879.0)  # near a corner of the image
    true_ray = true_rot @ pixel
    assert np.linalg.norm(pose.rot_ned_from_camera @ pixel - true_ray) < 1e-9
    # the old reading: Euler pitch and yaw only, then the pan-tilt model on the banked body
    _, old_pitch, old_yaw = frames.quaternion_to_euler(q)
    az, el = frames.mount_to_body_angles(old_pitch, old_yaw, roll, pitch)
    old_rot = frames.rot_ned_from_camera(roll, pitch, yaw, az, el)
    np.testing.assert_allclose(old_rot[:, 2], true_rot[:, 2], atol=1e-12)  # the optical axis agrees
    image_roll = math.atan2(np.dot(old_rot[:, 0], true_rot[:, 1]), np.dot(old_rot[:, 0], true_rot[:, 0]))
    assert abs(math.degrees(image_roll)) == pytest.approx(30.0, abs=2.0)  # the image rolled by ~ the bank
    ray_error_deg = math.degrees(math.acos(min(1.0, np.dot(old_rot @ pixel, true_ray))))
    assert ray_error_deg > 8.0  # 19 degrees off centre, rotated by ~31 degrees: 10 degrees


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
        series = [history._position, history._attitude, history._camera]
        adders = (lambda t: history.add_position(t, [0, 0, -100], [0, 0, 0]),
                  lambda t: history.add_attitude(t, 0.0, 0.0, 0.0),
                  lambda t: history.add_camera_attitude(t, (1.0, 0.0, 0.0, 0.0), AttitudeFrame.VEHICLE))
        for k in rng.permutation(3)[: rng.integers(0, 4)]:  # some series, maybe none, filled
            for t in np.sort(rng.uniform(0.0, 10.0, rng.integers(1, 5))).tolist():
                adders[k](t)
        latest = [s.latest_time for s in series]  # the reference: every series, then the minimum
        expected = None if any(t is None for t in latest) else min(latest)
        assert history.latest_time_s == expected
