"""The camera's attitude as GIMBAL_DEVICE_ATTITUDE_STATUS reports it: the frame its flags name,
the checks on a received quaternion, the rotation in NED (common.xml, message 285)."""

import math

import numpy as np
import pytest

from mission import frames
from mission import gimbal_attitude as ga
from mission.gimbal_attitude import AttitudeFrame, AttitudeFrameError
from protocol.dialect import mavlink_module


def test_the_flag_values_are_the_dialects():
    m = mavlink_module()
    assert ga.GIMBAL_DEVICE_FLAGS_YAW_LOCK == m.GIMBAL_DEVICE_FLAGS_YAW_LOCK
    assert ga.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME == m.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
    assert ga.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME == m.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME


@pytest.mark.parametrize("flags, frame", [
    (32, AttitudeFrame.VEHICLE),
    (64, AttitudeFrame.EARTH),
    (32 | 16, AttitudeFrame.VEHICLE),  # the new flags win over YAW_LOCK
    (64 | 4 | 8, AttitudeFrame.EARTH),
    (0, AttitudeFrame.VEHICLE),  # neither: backwards compatibility, YAW_LOCK clear
    (4 | 8, AttitudeFrame.VEHICLE),
    (16, AttitudeFrame.EARTH),  # neither: YAW_LOCK set
])
def test_the_flags_name_the_frame(flags, frame):
    assert ga.attitude_frame(flags) is frame


def test_both_frames_at_once_are_not_allowed():
    with pytest.raises(AttitudeFrameError, match="both"):
        ga.attitude_frame(32 | 64)
    assert issubclass(AttitudeFrameError, ValueError)  # the tracker counts and drops ValueErrors


@pytest.mark.parametrize("q", [
    (0.0, 0.0, 0.0, 0.0), (float("nan"), 0.0, 0.0, 0.0), (1.0, float("inf"), 0.0, 0.0),
    (2.0, 0.0, 0.0, 0.0), (0.5, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0),
])
def test_a_malformed_quaternion_is_refused(q):
    with pytest.raises(ValueError):
        ga.checked_quaternion(q)


def test_a_received_quaternion_is_normalised_into_the_w_positive_hemisphere():
    q = frames.euler_to_quaternion(0.2, -0.5, 2.9)
    got = ga.checked_quaternion([-1.05 * c for c in q])
    assert got[0] >= 0.0 and math.sqrt(sum(c * c for c in got)) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(frames.rotation_from_quaternion(got), frames.rot_ned_from_body(0.2, -0.5, 2.9),
                               atol=1e-12)


def test_the_vehicle_frame_is_turned_by_the_vehicle_yaw_and_the_earth_frame_is_not():
    q = frames.euler_to_quaternion(0.1, -0.6, 0.4)
    vehicle = ga.rot_ned_from_gimbal(q, AttitudeFrame.VEHICLE, 1.2)
    np.testing.assert_allclose(vehicle, frames.rot_ned_from_body(0.1, -0.6, 1.6), atol=1e-12)  # yaws add
    earth = ga.rot_ned_from_gimbal(q, AttitudeFrame.EARTH, 1.2)
    np.testing.assert_allclose(earth, frames.rot_ned_from_body(0.1, -0.6, 0.4), atol=1e-12)
    np.testing.assert_allclose(ga.rot_ned_from_camera(q, AttitudeFrame.EARTH, 1.2),
                               earth @ frames.ROT_GIMBAL_FROM_CAMERA, atol=1e-15)


def test_the_vehicle_frame_quaternion_inverts_the_reading():
    rng = np.random.default_rng(3)
    for roll, pitch, yaw in rng.uniform(-3.0, 3.0, (100, 3)):
        rot = frames.rot_ned_from_body(roll, pitch, yaw)
        q = ga.vehicle_frame_quaternion(rot)
        np.testing.assert_allclose(ga.rot_ned_from_gimbal(q, AttitudeFrame.VEHICLE, 0.0), rot, atol=1e-12)
