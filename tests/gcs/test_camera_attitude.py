"""The tracker reads the camera's attitude from GIMBAL_DEVICE_ATTITUDE_STATUS as the standard
defines it (mission.gimbal_attitude): both frames, malformed quaternions counted and dropped, and
geolocation of the same quality with a pan-tilt and with a three-axis gimbal (lockstep runs)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gcs import pose_history
from gcs.tracker import Link, TrackerNode
from mission import frames
from mission.scenario import load_scenario
from protocol import messages
from protocol.codec import Codec
from protocol.dialect import mavlink_module
from tools.lockstep import run_once
from tools.simulated_mission import simulated_tracker_setup

MAV = mavlink_module()
YAW = 0.7
"""The vehicle's yaw in the ATTITUDE the tests send."""


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


def _node(scenario):
    return TrackerNode(simulated_tracker_setup(scenario, 7, 1, messages.CooptrackMode.INDEPENDENT, MAV))


def _from_vehicle(msg):
    """A message as received from the vehicle (sysid 1, component 1): encoded and decoded again."""
    return Codec(255, 190).feed(Codec(1, 1).encode(msg), end_of_packet=True)[0]


def _gimbal_status(q, flags, time_ms=1000):
    return MAV.MAVLink_gimbal_device_attitude_status_message(
        0, 0, time_ms, flags, list(q), math.nan, math.nan, math.nan, 0, math.nan, math.nan, 1)


def _telemetry(node, gimbal_status, roll=0.4):
    """Position and a banked attitude at 1 s, then the gimbal status; returns the pose at 1 s."""
    lat, lon, alt = node.setup.origin.to_geodetic(np.array([10.0, 20.0, -100.0]))
    for msg in (MAV.MAVLink_global_position_int_message(1000, round(lat * 1e7), round(lon * 1e7),
                                                        round(alt * 1e3), 100_000, 1300, 0, 0, 0),
                MAV.MAVLink_attitude_message(1000, roll, 0.05, YAW, 0.0, 0.0, 0.0),
                gimbal_status):
        node.handle(_from_vehicle(msg), Link.VEHICLE, 1.0)
    return node.poses.pose_at(1.0)


@pytest.mark.parametrize("flags, rot_ned_from_gimbal", [
    (MAV.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME, frames.rot_ned_from_body(0.3, -0.6, 0.2 + YAW)),
    (MAV.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME, frames.rot_ned_from_body(0.3, -0.6, 0.2)),
    (MAV.GIMBAL_DEVICE_FLAGS_YAW_LOCK, frames.rot_ned_from_body(0.3, -0.6, 0.2)),  # neither: YAW_LOCK, earth
    (0, frames.rot_ned_from_body(0.3, -0.6, 0.2 + YAW)),  # neither, no YAW_LOCK: vehicle
])
def test_the_tracker_reads_the_camera_in_the_frame_the_flags_name(scenario, flags, rot_ned_from_gimbal):
    node = _node(scenario)
    q = frames.euler_to_quaternion(0.3, -0.6, 0.2)  # roll 0.3: the image's own roll is kept
    pose = _telemetry(node, _gimbal_status(q, flags))
    assert node.counters.rejected_implausible == 0
    # float32 on the wire
    np.testing.assert_allclose(pose.rot_ned_from_camera, rot_ned_from_gimbal @ frames.ROT_GIMBAL_FROM_CAMERA,
                               atol=1e-6)


@pytest.mark.parametrize("q, flags", [
    ((0.0, 0.0, 0.0, 0.0), MAV.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME),
    ((math.nan, 0.0, 0.0, 0.0), MAV.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME),
    ((1.0, math.inf, 0.0, 0.0), MAV.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME),
    ((2.0, 0.0, 0.0, 0.0), MAV.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME),
    ((1.0, 0.0, 0.0, 0.0),  # both frames: "not allowed"
     MAV.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME | MAV.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME),
])
def test_a_malformed_gimbal_status_is_counted_and_dropped(scenario, q, flags):
    node = _node(scenario)
    assert _telemetry(node, _gimbal_status(q, flags)) is None  # no camera attitude: no pose
    assert node.counters.rejected_implausible == 1
    good = frames.euler_to_quaternion(0.0, -0.6, 0.2)
    node.handle(_from_vehicle(_gimbal_status(good, MAV.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME)), Link.VEHICLE, 1.0)
    assert node.poses.pose_at(1.0) is not None  # the next good one is taken


def _errors(scenario, kind, seeds=(1, 2), duration_s=50.0):
    """Independent lockstep runs with a gimbal of ``kind``: the mean own absolute error (m) where
    the UAV observed the target within the last seconds (geolocation, not search), and the mean
    NEES there (2 degrees of freedom)."""
    gimbal = dataclasses.replace(scenario.gimbal, kind=kind)
    records = [run_once(dataclasses.replace(scenario, gimbal=gimbal), seed, "independent", duration_s)
               for seed in seeds]
    return (float(np.mean([r.own_abs_error_m[r.own_seen].mean() for r in records])),
            float(np.mean([np.nanmean(r.own_nees[r.own_seen]) for r in records])))


def _old_reading(monkeypatch):
    """The tracker's former reading: the quaternion's pitch and yaw kept, its roll dropped, and the
    camera rebuilt as a pan-tilt on the reported body (mount_to_body_angles)."""
    new_pose_at = pose_history.PoseHistory.pose_at

    def pose_at(self, time_s):
        pose = new_pose_at(self, time_s)
        if pose is None:
            return None
        q, _ = pose_history._camera_attitude_at(self._camera.bracket(time_s, self._tolerance_s))
        _, pitch, yaw = frames.quaternion_to_euler(q)
        az, el = frames.mount_to_body_angles(pitch, yaw, pose.roll_rad, pose.pitch_rad)
        rot = frames.rot_ned_from_camera(pose.roll_rad, pose.pitch_rad, pose.yaw_rad, az, el)
        return dataclasses.replace(pose, rot_ned_from_camera=rot)

    monkeypatch.setattr(pose_history.PoseHistory, "pose_at", pose_at)


def test_geolocation_is_as_good_with_a_three_axis_gimbal_as_with_a_pan_tilt(scenario, monkeypatch):
    """The same vehicles and seeds with each kind of gimbal: reading the reported attitude as the
    standard defines it, the tracker geolocates as well with either and stays consistent. The old
    reading, right for a pan-tilt only, turns a three-axis camera's image by the bank: its errors
    grow and its NEES leaves the bounds."""
    pan_tilt_m, pan_tilt_nees = _errors(scenario, "pan_tilt")
    three_axis_m, three_axis_nees = _errors(scenario, "three_axis")
    assert pan_tilt_m < 6.0  # the usual level of a tracked target (about 4 m)
    assert three_axis_m < 1.2 * pan_tilt_m
    assert 0.5 < pan_tilt_nees < 3.0 and 0.5 < three_axis_nees < 3.0
    _old_reading(monkeypatch)
    old_m, old_nees = _errors(scenario, "three_axis")
    assert old_m > 2.0 * three_axis_m and old_nees > 3.0 * three_axis_nees


def test_a_gimbal_device_component_s_attitude_is_taken_and_its_heartbeat_is_not():
    """A real gimbal (component 154) reports its own attitude; only the autopilot's heartbeat
    says the vehicle is alive."""
    from gcs.tracker import Link, TrackerNode
    from mission.frames import euler_to_quaternion
    from mission.scenario import load_scenario
    from protocol.codec import Codec
    from protocol.dialect import mavlink_module
    from protocol.messages import CooptrackMode
    from tools.simulated_mission import simulated_tracker_setup

    mav = mavlink_module()
    node = TrackerNode(simulated_tracker_setup(load_scenario(), 7, 1, CooptrackMode.INDEPENDENT, mav))

    def received(msg, compid):
        return Codec(255, 190).feed(Codec(1, compid).encode(msg), end_of_packet=True)[0]

    attitude = mav.MAVLink_gimbal_device_attitude_status_message(
        0, 0, 1000, mav.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME, list(euler_to_quaternion(0.0, -0.7, 0.2)),
        0.0, 0.0, 0.0, 0, 0.0, 0.0, 1)
    node.handle(received(attitude, 154), Link.VEHICLE, 1.0)
    node.handle(received(mav.MAVLink_heartbeat_message(26, 8, 0, 0, 4, 3), 154), Link.VEHICLE, 1.0)
    node.handle(received(attitude, 42), Link.VEHICLE, 1.0)  # a component that is no gimbal: ignored
    assert list(node.poses._camera.times) == [1.0]  # the gimbal's sample, once (not component 42's)
    assert not node.client.vehicle_alive(1.0)
