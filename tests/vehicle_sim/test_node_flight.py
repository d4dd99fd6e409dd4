"""VehicleNode flying: guided waypoints, gimbal commands, detections with their telemetry, truth."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mission import frames
from protocol.codec import Codec
from protocol.messages import NO_TARGET
from vehicle_sim.camera import Detection
from vehicle_sim.node import VehicleNode
from vehicle_sim.sim import mount_angles_for_point


def _gcs_heartbeat(mav):
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def _reposition(wire, mav, node, p_ne_m, radius_m):
    lat, lon, _ = node.origin.to_geodetic([p_ne_m[0], p_ne_m[1], 0.0])
    msg = wire.command_int(mav.MAV_CMD_DO_REPOSITION, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, -1.0,
                           float(mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE), radius_m, math.nan,
                           round(lat * 1e7), round(lon * 1e7), 100.0)
    return wire.ack(msg)


def test_reposition_is_flown_and_orbited(wire, mav, node):
    start = node.sim.state.p_ned_m[:2]
    centre = start + np.array([250.0, -200.0])
    assert _reposition(wire, mav, node, centre, 80.0).result == 0
    distances, reported = [], []
    for k in range(1, 901):  # 90 s; a GCS heartbeat every second keeps GUIDED alive
        t = 0.1 * k
        if k % 10 == 0:
            wire.send(_gcs_heartbeat(mav), t)
        out = wire.step(t)
        if t > 60.0:
            distances.append(np.linalg.norm(node.sim.state.p_ned_m[:2] - centre))
            for msg in out:
                if msg.get_type() == "GLOBAL_POSITION_INT":
                    p = node.origin.to_ned(msg.lat / 1e7, msg.lon / 1e7)
                    reported.append(np.linalg.norm(p[:2] - centre))
    assert node.custom_mode == 15  # still GUIDED
    assert np.min(distances) > 75.0 and np.max(distances) < 85.0  # true orbit at 80 m
    assert abs(np.mean(reported) - 80.0) < 10.0  # reported, with GPS error
    hb = [m for m in wire.step(90.1) + wire.step(91.0) if m.get_type() == "HEARTBEAT"]
    assert hb and hb[-1].custom_mode == 15


def test_without_a_ground_station_the_failsafe_loiters(wire, mav, node):
    assert _reposition(wire, mav, node, node.sim.state.p_ned_m[:2] + 300.0, 0.0).result == 0
    modes = [m.custom_mode for k in range(1, 101) for m in wire.step(0.1 * k) if m.get_type() == "HEARTBEAT"]
    assert modes[:5] == [15] * 5 and modes[-1] == 12  # command_timeout_s = 5 s, then LOITER


def _mount_from_status(msg):
    roll, pitch, yaw = frames.quaternion_to_euler(tuple(msg.q))
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)


def test_gimbal_slews_to_the_commanded_angles(wire, mav, node):
    wire.step(0.0)
    ack = wire.ack(wire.command_long(mav.MAV_CMD_DO_MOUNT_CONTROL, -30.0, 0.0, 45.0, 0, 0, 0, 2))
    assert ack.result == 0
    early = [m for m in wire.step(0.5) if m.get_type() == "GIMBAL_DEVICE_ATTITUDE_STATUS"]
    assert abs(_mount_from_status(early[-1])[1] - (-30.0)) > 20.0  # still slewing at 60 deg/s
    out = [m for k in range(6, 41) for m in wire.step(0.1 * k)]
    status = [m for m in out if m.get_type() == "GIMBAL_DEVICE_ATTITUDE_STATUS"][-1]
    mount = [m for m in out if m.get_type() == "MOUNT_STATUS"][-1]
    assert status.flags & mav.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
    roll, pitch, yaw = _mount_from_status(status)
    # the optical axis (the quaternion's pitch and yaw, whatever its roll): reported angles, with
    # gimbal encoder (0.3 deg) and attitude (0.7 deg) errors, in a banked turn
    assert pitch == pytest.approx(-30.0, abs=3.0) and yaw == pytest.approx(45.0, abs=3.0)
    assert mount.pointing_a / 100 == pytest.approx(pitch, abs=0.02)
    assert mount.pointing_c / 100 == pytest.approx(yaw, abs=0.02)
    # the quaternion is the pan-tilt camera's full reported attitude in the vehicle frame: the
    # image rolls with the bank (to float32 on the wire)
    rep = node.last_sample.reported_pose
    expected = frames.rot_z(-rep.yaw_rad) @ frames.rot_ned_from_body(rep.roll_rad, rep.pitch_rad, rep.yaw_rad) \
        @ frames.rot_body_from_gimbal(rep.gimbal_az_rad, rep.gimbal_el_rad)
    np.testing.assert_allclose(frames.rotation_from_quaternion(tuple(status.q)), expected, atol=1e-6)
    assert abs(roll) > 1.0  # degrees: a pan-tilt camera in a bank is not level


def test_detections_follow_the_telemetry_of_their_capture_instant(wire, mav, node):
    """An oracle tracker flies to target 0 and points the camera at it using the truth."""
    detections, position_ms, ordered = [], set(), True
    for k in range(1, 1201):
        t = 0.1 * k
        target = node.truth.positions_ned_at(t)[0]
        if k % 10 == 1:
            _reposition(wire, mav, node, target[:2], 0.0)
        pitch, yaw = mount_angles_for_point(node.sim.state, target)
        wire.send(wire.command_long(mav.MAV_CMD_DO_MOUNT_CONTROL, math.degrees(pitch), 0.0,
                                    math.degrees(yaw), 0, 0, 0, 2), t)
        for msg in wire.step(t):
            if msg.get_type() == "GLOBAL_POSITION_INT":
                position_ms.add(msg.time_boot_ms)
            elif msg.get_type() == "TARGET_DETECTION":
                detections.append(msg)
                ordered &= msg.time_usec // 1000 in position_ms
    assert len(detections) > 50
    assert ordered  # the pose of every capture instant was sent before its detections
    assert {d.target_id for d in detections} <= set(range(1, 6)) and 1 in {d.target_id for d in detections}
    for d in detections:
        assert d.time_usec % 100_000 == 0 and d.frame_number == d.time_usec // 100_000
        assert abs(d.x_px) <= 320 and abs(d.y_px) <= 240


def test_truth_messages(wire, mav, node):
    wire.step(3.0)
    truth = node.truth_messages(3.0)
    kinds = [m.get_type() for m in truth]
    assert kinds == ["TARGET_TRUTH"] * 5 + ["SIM_STATE", "GIMBAL_DEVICE_ATTITUDE_STATUS"]
    positions, velocities = node.truth.state_at(3.0)
    for k, msg in enumerate(truth[:5]):
        assert msg.target_id == k + 1 and msg.time_usec == 3_000_000
        assert (msg.north_m, msg.east_m) == pytest.approx(tuple(positions[k]), abs=1e-3)
        assert (msg.vn, msg.ve) == pytest.approx(tuple(velocities[k]), abs=1e-5)
    sim_state = truth[5]
    p = node.origin.to_ned(sim_state.lat_int / 1e7, sim_state.lon_int / 1e7, sim_state.alt)
    np.testing.assert_allclose(p, node.sim.state.p_ned_m, atol=0.05)
    assert sim_state.yaw == pytest.approx(node.sim.state.yaw_rad, abs=1e-6)
    wire._to_gcs(truth)  # all encodable


def _detector_node(scenario, mav, identity, false_alarms_per_frame):
    camera = dataclasses.replace(scenario.camera, identity=identity, false_alarms_per_frame=false_alarms_per_frame)
    return VehicleNode(2, dataclasses.replace(scenario, camera=camera), 11, mav)


def test_a_detector_without_identities_sends_no_target_ids(scenario, mav):
    """identity = "none": every TARGET_DETECTION, of a target or of clutter, carries 65535."""
    node = _detector_node(scenario, mav, "none", 2.0)
    vehicle, tracker = Codec(node.sysid, 1), Codec(node.sysid, 191)
    received = [m for k in range(1, 31) for out in node.step(0.1 * k)
                for m in tracker.feed(vehicle.encode(out), end_of_packet=True)]
    detections = [m for m in received if m.get_type() == "TARGET_DETECTION"]
    assert 30 <= len(detections) <= 100  # Poisson(2) over 30 frames, plus any target in view
    assert {d.target_id for d in detections} == {NO_TARGET}
    assert all(abs(d.x_px) <= 320 and abs(d.y_px) <= 240 for d in detections)


@pytest.mark.parametrize("identity", ["known", "none"])
def test_the_wire_target_id_of_a_target_and_of_a_false_alarm(scenario, mav, identity):
    node = _detector_node(scenario, mav, identity, 0.0)
    target, clutter = Detection(1.0, 10, 3, 0.0, 0.0), Detection(1.0, 10, None, 5.0, -5.0)
    assert node._wire_target_id(target) == (4 if identity == "known" else NO_TARGET)
    assert node._wire_target_id(clutter) == NO_TARGET
