"""VehicleNode on the wire, without sockets: identity, streams, parameters, missions, commands."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from mission import frames
from vehicle_sim.initial import initial_conditions
from vehicle_sim.node import VehicleNode

MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_FAILED, MAV_RESULT_UNSUPPORTED = 0, 2, 4, 3


def _types(messages) -> Counter:
    return Counter(msg.get_type() for msg in messages)


def _run(wire, duration_s: float, dt_s: float = 0.1) -> list:
    """Step for ``duration_s`` from the node's current time: instants in (now, now + duration]."""
    start = wire.node.time_s
    out = []
    for k in range(1, int(round(duration_s / dt_s)) + 1):
        out += wire.step(start + k * dt_s)
    return out


# ---------------------------------------------------------------- identity and streams
def test_heartbeat_identifies_an_arduplane(wire, mav):
    out = wire.step(0.0)
    (hb,) = [m for m in out if m.get_type() == "HEARTBEAT"]
    assert hb.get_srcSystem() == 2 and hb.get_srcComponent() == 1
    assert hb.type == mav.MAV_TYPE_FIXED_WING
    assert hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    for flag in (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mav.MAV_MODE_FLAG_GUIDED_ENABLED,
                 mav.MAV_MODE_FLAG_SAFETY_ARMED):
        assert hb.base_mode & flag
    assert hb.custom_mode == 12  # LOITER before the first command
    assert hb.system_status == mav.MAV_STATE_ACTIVE


def test_start_state_is_the_initial_conditions_one(scenario, mav):
    ic = initial_conditions(scenario, 11)
    for sysid in (1, 2):
        node = VehicleNode(sysid, scenario, 11, mav)
        np.testing.assert_array_equal(node.sim.state.p_ned_m, ic.uav_states[sysid - 1].p_ned_m)
        assert node.sim.state.yaw_rad == ic.uav_states[sysid - 1].yaw_rad


def test_stream_rates_over_ten_seconds(wire):
    counts = _types(wire.step(0.0) + _run(wire, 9.95, 0.05))  # instants 0 .. 9.9 s
    for name in ("GLOBAL_POSITION_INT", "ATTITUDE", "GIMBAL_DEVICE_ATTITUDE_STATUS", "MOUNT_STATUS"):
        assert counts[name] == 100, name
    for name in ("HEARTBEAT", "SYS_STATUS", "GPS_RAW_INT", "VFR_HUD", "SYSTEM_TIME"):
        assert counts[name] == 10, name


def test_telemetry_is_reported_not_true(wire, node):
    out = wire.step(0.0)
    (gpi,) = [m for m in out if m.get_type() == "GLOBAL_POSITION_INT"]
    reported = node.origin.to_ned(gpi.lat / 1e7, gpi.lon / 1e7, gpi.alt / 1000.0)
    true = node.sim.state.p_ned_m
    error = np.linalg.norm(reported - true)
    assert 0.01 < error < 30.0  # navigation errors, metres
    assert gpi.time_boot_ms == 0
    assert abs(gpi.relative_alt / 1000.0 - 100.0) < 30.0


def test_set_message_interval_changes_a_stream(wire, mav):
    gpi = mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    wire.step(0.0)
    ack = wire.ack(wire.command_long(mav.MAV_CMD_SET_MESSAGE_INTERVAL, gpi, 500_000))
    assert ack.result == MAV_RESULT_ACCEPTED
    assert _types(_run(wire, 10.0))["GLOBAL_POSITION_INT"] == 20  # 2 Hz
    assert wire.ack(wire.command_long(mav.MAV_CMD_SET_MESSAGE_INTERVAL, gpi, -1)).result == MAV_RESULT_ACCEPTED
    assert _types(_run(wire, 2.0))["GLOBAL_POSITION_INT"] == 0
    assert wire.ack(wire.command_long(mav.MAV_CMD_SET_MESSAGE_INTERVAL, gpi, 0)).result == MAV_RESULT_ACCEPTED
    assert _types(_run(wire, 1.0))["GLOBAL_POSITION_INT"] == 10  # back to the default


@pytest.mark.parametrize("msg_id, interval_us", [(33, 50_000), (0, 500_000), (61000, 100_000), (33, math.nan)])
def test_set_message_interval_refuses_what_it_cannot_do(wire, mav, msg_id, interval_us):
    ack = wire.ack(wire.command_long(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us))
    assert ack.result == MAV_RESULT_DENIED


def test_request_message_answers(wire, mav, node, scenario):
    wire.step(0.0)
    for msg_id, name in ((148, "AUTOPILOT_VERSION"), (242, "HOME_POSITION"), (259, "CAMERA_INFORMATION"),
                         (33, "GLOBAL_POSITION_INT")):
        answers = wire.send(wire.command_long(mav.MAV_CMD_REQUEST_MESSAGE, msg_id))
        assert [a.get_type() for a in answers] == ["COMMAND_ACK", name]
        assert answers[0].result == MAV_RESULT_ACCEPTED
    home = wire.send(wire.command_long(mav.MAV_CMD_REQUEST_MESSAGE, 242))[1]
    assert home.latitude == round(scenario.origin.lat_deg * 1e7)
    assert home.altitude == round(scenario.origin.alt_m * 1000)
    cam = wire.send(wire.command_long(mav.MAV_CMD_REQUEST_MESSAGE, 259))[1]
    assert (cam.resolution_h, cam.resolution_v) == (640, 480)
    f_px = 320.0 / math.tan(math.radians(20.0))
    assert cam.focal_length == pytest.approx(f_px * cam.sensor_size_h / 640, rel=1e-5)
    version = wire.send(wire.command_long(mav.MAV_CMD_REQUEST_MESSAGE, 148))[1]
    assert version.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert wire.ack(wire.command_long(mav.MAV_CMD_REQUEST_MESSAGE, 12345)).result == MAV_RESULT_DENIED


def test_timesync_answers_with_our_time(wire, mav):
    wire.step(2.0)
    (reply,) = wire.send(mav.MAVLink_timesync_message(0, 123456789))
    assert reply.tc1 == 2_000_000_000 and reply.ts1 == 123456789
    assert wire.send(mav.MAVLink_timesync_message(5, 1)) == []  # someone's reply: not for us


# ---------------------------------------------------------------- parameters
def _params(answers) -> dict:
    return {a.param_id: a for a in answers if a.get_type() == "PARAM_VALUE"}


def test_param_list_and_read(wire, mav, scenario):
    listed = _params(wire.send(mav.MAVLink_param_request_list_message(2, 1)))
    assert {"SYSID_THISMAV", "AIRSPEED_CRUISE", "WP_LOITER_RAD", "SR0_POSITION"} <= set(listed)
    count = len(listed)
    assert sorted(p.param_index for p in listed.values()) == list(range(count))
    assert all(p.param_count == count and p.param_type == mav.MAV_PARAM_TYPE_REAL32 for p in listed.values())
    assert listed["SYSID_THISMAV"].param_value == 2.0
    (by_name,) = wire.send(mav.MAVLink_param_request_read_message(2, 1, b"WP_LOITER_RAD", -1))
    assert by_name.param_value == scenario.uavs.loiter_radius_m
    (by_index,) = wire.send(mav.MAVLink_param_request_read_message(2, 1, b"", by_name.param_index))
    assert by_index.param_id == "WP_LOITER_RAD"
    assert wire.send(mav.MAVLink_param_request_read_message(2, 1, b"NO_SUCH_PARAM", -1)) == []


@pytest.mark.parametrize("name, value", [
    ("WP_LOITER_RAD", 20.0),      # below 1.2 x the 24.6 m minimum turn radius
    ("WP_LOITER_RAD", math.nan),
    ("AIRSPEED_CRUISE", 100.0),   # out of range
    ("SYSID_THISMAV", 7.0),       # read-only
    ("SR0_POSITION", 50.0),       # faster than the telemetry rate
])
def test_param_set_out_of_range_keeps_the_value(wire, mav, name, value):
    before = _params(wire.send(mav.MAVLink_param_request_read_message(2, 1, name.encode(), -1)))[name]
    answers = wire.send(mav.MAVLink_param_set_message(2, 1, name.encode(), value, mav.MAV_PARAM_TYPE_REAL32))
    assert _params(answers)[name].param_value == before.param_value
    assert "STATUSTEXT" in _types(answers)
    assert wire.node.stats.params_refused == 1


def test_param_set_has_an_effect(wire, mav, node):
    def set_param(name, value):
        answers = wire.send(mav.MAVLink_param_set_message(2, 1, name.encode(), value, mav.MAV_PARAM_TYPE_REAL32))
        assert _params(answers)[name].param_value == value

    wire.step(0.0)
    set_param("WP_LOITER_RAD", 150.0)
    assert node.sim.airframe.radius_m == 150.0  # the start loiter follows
    set_param("AIRSPEED_CRUISE", 16.0)
    assert node.sim.state.airspeed_mps == 16.0
    set_param("SIM_GIMBAL_RATE", 30.0)
    assert node.sim.gimbal.max_rate_rps == pytest.approx(math.radians(30.0))
    set_param("SR0_EXTRA1", 5.0)
    assert _types(_run(wire, 10.0))["ATTITUDE"] == 50
    assert node.stats.params_set == 4


# ---------------------------------------------------------------- missions
@pytest.mark.parametrize("mission_type", [0, 1, 2])
def test_mission_list_is_empty(wire, mav, mission_type):
    (count,) = wire.send(mav.MAVLink_mission_request_list_message(2, 1, mission_type))
    assert count.get_type() == "MISSION_COUNT"
    assert count.count == 0 and count.mission_type == mission_type
    assert (count.target_system, count.target_component) == (255, 190)


def test_mission_upload_is_refused_truthfully(wire, mav):
    (ack,) = wire.send(mav.MAVLink_mission_count_message(2, 1, 3, 0))
    assert ack.type == mav.MAV_MISSION_NO_SPACE
    (ack,) = wire.send(mav.MAVLink_mission_clear_all_message(2, 1, 0))
    assert ack.type == mav.MAV_MISSION_ACCEPTED


def test_guided_mission_item_is_a_waypoint(wire, mav, node):
    lat, lon, _ = node.origin.to_geodetic([200.0, -150.0, 0.0])
    item = mav.MAVLink_mission_item_int_message(
        2, 1, 0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT, 2, 1,
        0, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), 100.0, 0)
    (ack,) = wire.send(item)
    assert ack.get_type() == "MISSION_ACK" and ack.type == mav.MAV_MISSION_ACCEPTED
    np.testing.assert_allclose(node.sim.airframe.center_ned_m[:2], [200.0, -150.0], atol=0.05)
    assert node.custom_mode == 15


# ---------------------------------------------------------------- commands
def test_mount_control_accepted_and_denied(wire, mav):
    cmd = mav.MAV_CMD_DO_MOUNT_CONTROL
    assert wire.ack(wire.command_long(cmd, -45, 0, 30, 0, 0, 0, 2)).result == MAV_RESULT_ACCEPTED
    assert wire.ack(wire.command_long(cmd, -4500, 0, 30, 0, 0, 0, 2)).result == MAV_RESULT_DENIED  # cdeg
    assert wire.ack(wire.command_long(cmd, -45, 200, 30, 0, 0, 0, 2)).result == MAV_RESULT_DENIED
    assert wire.ack(wire.command_long(cmd, -45, 0, 3000, 0, 0, 0, 2)).result == MAV_RESULT_DENIED
    assert wire.ack(wire.command_long(cmd, math.nan, 0, 0, 0, 0, 0, 2)).result == MAV_RESULT_DENIED
    assert wire.ack(wire.command_long(cmd, -45, 0, 0, 0, 0, 0, 4)).result == MAV_RESULT_DENIED  # GPS point
    ack = wire.ack(wire.command_long(cmd, -45, 0, 30, 0, 0, 0, 2))
    assert (ack.command, ack.target_system, ack.target_component) == (cmd, 255, 190)


def test_reposition_acks(wire, mav, node):
    lat, lon, _ = node.origin.to_geodetic([100.0, 100.0, 0.0])
    x, y = round(lat * 1e7), round(lon * 1e7)
    rel = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    cmd = mav.MAV_CMD_DO_REPOSITION
    assert wire.ack(wire.command_int(cmd, rel, -1, 0, 0, math.nan, x, y, 100.0)).result == MAV_RESULT_FAILED
    assert wire.ack(wire.command_int(cmd, rel, -1, 1, 10.0, math.nan, x, y, 100.0)).result == MAV_RESULT_DENIED
    assert wire.ack(wire.command_int(cmd, mav.MAV_FRAME_LOCAL_NED, -1, 1, 0, 0, x, y, 100.0)).result == MAV_RESULT_DENIED
    assert wire.ack(wire.command_long(cmd, -1, 1, 0, 0, lat, lon, 100.0)).result == MAV_RESULT_UNSUPPORTED
    assert node.custom_mode == 12
    assert wire.ack(wire.command_int(cmd, rel, -1, 1, 80.0, 0, x, y, 100.0)).result == MAV_RESULT_ACCEPTED
    assert node.custom_mode == 15 and node.sim.airframe.radius_m == 80.0
    amsl = node.origin.alt_m + 100.0
    assert wire.ack(wire.command_int(cmd, mav.MAV_FRAME_GLOBAL_INT, -1, 0, 0, 0, x, y, amsl)).result == MAV_RESULT_ACCEPTED
    assert node.stats.altitude_not_honoured == 0
    answers = wire.send(wire.command_int(cmd, rel, -1, 1, 0, 0, x, y, amsl))  # AMSL sent as relative
    assert _types(answers) == Counter({"COMMAND_ACK": 1, "STATUSTEXT": 1})
    assert node.stats.altitude_not_honoured == 1


@pytest.mark.parametrize("base, custom, result, mode", [
    (1, 15, MAV_RESULT_ACCEPTED, 15), (1, 12, MAV_RESULT_ACCEPTED, 12),
    (1, 10, MAV_RESULT_DENIED, 12), (0, 15, MAV_RESULT_DENIED, 12),
])
def test_set_mode(wire, mav, node, base, custom, result, mode):
    assert wire.ack(wire.command_long(mav.MAV_CMD_DO_SET_MODE, base, custom)).result == result
    assert node.custom_mode == mode
    hb = [m for m in wire.step(0.0) if m.get_type() == "HEARTBEAT"][0]
    assert hb.custom_mode == mode


def test_arm_disarm_and_unknown(wire, mav, node):
    assert wire.ack(wire.command_long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == MAV_RESULT_ACCEPTED
    assert wire.ack(wire.command_long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)).result == MAV_RESULT_DENIED
    assert wire.ack(wire.command_long(mav.MAV_CMD_NAV_TAKEOFF)).result == MAV_RESULT_UNSUPPORTED
    assert wire.ack(wire.command_long(31999)).result == MAV_RESULT_UNSUPPORTED
    s = node.stats
    assert (s.commands_accepted, s.commands_denied, s.commands_unsupported) == (1, 1, 2)


def test_commands_for_someone_else_are_ignored(wire, mav, node):
    assert wire.send(wire.command_long(mav.MAV_CMD_DO_MOUNT_CONTROL, -45, 0, 0, 0, 0, 0, 2, target=7)) == []
    other_component = mav.MAVLink_command_long_message(2, 100, mav.MAV_CMD_DO_MOUNT_CONTROL, 0, -45, 0, 0, 0, 0, 0, 2)
    assert wire.send(other_component) == []
    assert node.stats.not_for_us == 2
    broadcast = mav.MAVLink_command_long_message(0, 0, mav.MAV_CMD_DO_MOUNT_CONTROL, 0, -45, 0, 0, 0, 0, 0, 2)
    assert wire.ack(broadcast).result == MAV_RESULT_ACCEPTED


def test_ftp_is_refused_so_ground_stations_fall_back(wire, mav, node):
    payload = [7, 0, 0, 4, 0, 0, 0, 0, 0, 0, 0, 0] + [0] * 239  # seq 7, OpenFileRO
    (reply,) = wire.send(mav.MAVLink_file_transfer_protocol_message(0, 2, 1, payload))
    assert list(reply.payload[:6]) == [8, 0, 0, 129, 1, 4] and reply.payload[12] == 7
    assert (reply.target_system, reply.target_component) == (255, 190)
    assert wire.send(mav.MAVLink_request_data_stream_message(2, 1, 0, 4, 1)) == []
    assert node.stats.data_stream_requests_ignored == 1


@pytest.mark.parametrize("value", [12.345, -0.125, 0.5, 1.5, -2.5, 400.0, -500.0, 0.0])
def test_stream_rounding_of_python_floats_is_that_of_numpy_scalars(value):
    # TelemetryBuilder rounds velocity components as Python floats (v.tolist()), not numpy scalars
    from vehicle_sim.streams import _clamp_int

    v = np.array([value])
    assert _clamp_int(v.tolist()[0] * 100.0, -32768, 32767) == _clamp_int(v[0] * 100.0, -32768, 32767)


@pytest.mark.parametrize("lo, hi", [(-32768, 32767), (0, 65534), (0, 2**32 - 1), (5, 5)])
def test_stream_clamp_is_min_max_of_the_rounded_value(lo, hi):
    from vehicle_sim.streams import _clamp_int

    values = [0.0, -0.0, 0.5, 1.5, -2.5, 12.345, 4.0, 5.0, 6.0, 1e12, -1e12, 32767.5, -32768.5, 65534.4,
              2.0**32, 7, -3, 10**20, np.float64(2.5), np.float64(-40000.0), np.float32(1.5)]
    for value in values:
        expected = int(min(max(round(value), lo), hi))
        got = _clamp_int(value, lo, hi)
        assert got == expected and type(got) is int
    for bad in (float("nan"), float("inf"), -float("inf")):
        with pytest.raises((ValueError, OverflowError)) as old:
            int(min(max(round(bad), lo), hi))
        with pytest.raises(old.type):
            _clamp_int(bad, lo, hi)


def _stream_message_by_comparisons(node, msg_id, sample):
    """The former dispatch of VehicleNode.stream_message: one comparison per stream."""
    b, m = node.builder, node.m
    if msg_id == m.MAVLINK_MSG_ID_HEARTBEAT:
        from vehicle_sim import commands
        return b.heartbeat(commands.plane_mode(sample.mode))
    if msg_id == m.MAVLINK_MSG_ID_SYS_STATUS:
        return b.sys_status(node.stats.comm_errors)
    if msg_id == m.MAVLINK_MSG_ID_SYSTEM_TIME:
        return b.system_time(sample.time_s, node.boot_unix_time_s)
    if msg_id == m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
        return b.global_position_int(sample)
    if msg_id == m.MAVLINK_MSG_ID_GPS_RAW_INT:
        return b.gps_raw_int(sample)
    if msg_id == m.MAVLINK_MSG_ID_ATTITUDE:
        return b.attitude(sample)
    if msg_id == m.MAVLINK_MSG_ID_VFR_HUD:
        return b.vfr_hud(sample)
    if msg_id == m.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS:
        return b.gimbal_device_attitude_status(sample.time_s, sample.reported_pose)
    if msg_id == m.MAVLINK_MSG_ID_MOUNT_STATUS:
        return b.mount_status(sample.reported_pose)
    raise KeyError(f"no stream for message {msg_id}")


def test_stream_messages_are_the_former_dispatch_byte_for_byte(wire, node, mav):
    from protocol.codec import Codec

    node.boot_unix_time_s = 1.7e9
    _run(wire, 3.0)
    node.stats.malformed += 3  # SYS_STATUS errors_comm
    ours, theirs = Codec(node.sysid, 1), Codec(node.sysid, 1)
    for _ in range(3):
        _run(wire, 0.7)
        for msg_id in node.streams.msg_ids:
            if msg_id == mav.MAVLINK_MSG_ID_GIMBAL_MANAGER_STATUS:
                continue  # added after that dispatch (tests/vehicle_sim/test_gimbal_manager_node.py)
            got = node.stream_message(msg_id, node.last_sample)
            expected = _stream_message_by_comparisons(node, msg_id, node.last_sample)
            assert ours.encode(got) == theirs.encode(expected), msg_id
    with pytest.raises(KeyError, match="no stream for message 42"):
        node.stream_message(42, node.last_sample)


def _vehicle_frame_rotation(status):
    """R(q) of a GIMBAL_DEVICE_ATTITUDE_STATUS (vehicle frame: needs R_z(yaw) for NED)."""
    return frames.rotation_from_quaternion(tuple(status.q))


def test_the_gimbal_quaternion_is_the_pan_tilt_cameras_full_reported_attitude(node, mav):
    """R_z(yaw) R(q) is R_b^i R_g^b of the reported pose to 1e-12 before float32 on the wire,
    in a bank, with the gimbal well off the body axes."""
    from mission.gimbal_attitude import vehicle_frame_quaternion
    from vehicle_sim.pose import Pose

    rng = np.random.default_rng(5)
    for _ in range(200):
        roll, pitch = rng.uniform(-0.6, 0.6), rng.uniform(-0.3, 0.3)
        yaw, az, el = rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi), rng.uniform(-1.5, 0.0)
        pose = Pose(np.zeros(3), roll, pitch, yaw, az, el)
        q = vehicle_frame_quaternion(pose.rot_vehicle_from_gimbal())
        np.testing.assert_allclose(
            frames.rot_z(yaw) @ frames.rotation_from_quaternion(q),
            frames.rot_ned_from_body(roll, pitch, yaw) @ frames.rot_body_from_gimbal(az, el), atol=1e-12)
    status = node.builder.gimbal_device_attitude_status(1.0, pose)
    assert status.flags == mav.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
    np.testing.assert_allclose(frames.rot_z(yaw) @ _vehicle_frame_rotation(status),
                               pose.rot_ned_from_camera() @ frames.ROT_GIMBAL_FROM_CAMERA.T, atol=1e-6)
    assert status.delta_yaw == pytest.approx(yaw, abs=1e-6)


def test_a_three_axis_gimbal_reports_roll_zero_in_a_bank(node):
    from vehicle_sim.pose import Pose

    pose = Pose(np.zeros(3), 0.5, 0.1, 2.0, math.radians(25.0), math.radians(-40.0), "three_axis")
    roll, pitch, yaw = frames.quaternion_to_euler(tuple(node.builder.gimbal_device_attitude_status(1.0, pose).q))
    assert (roll, pitch, yaw) == pytest.approx((0.0, math.radians(-40.0), math.radians(25.0)), abs=1e-6)
    mount = node.builder.mount_status(pose)  # MOUNT_STATUS: the same optical axis, ArduPilot's way
    assert (mount.pointing_a, mount.pointing_c) == (-4000, 2500)
