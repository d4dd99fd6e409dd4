"""The vehicle as a MAVLink gimbal manager (gimbal protocol v2), on the wire: discovery as a ground
station does it, control and its arbitration, pointing through the same gimbal model as
DO_MOUNT_CONTROL, and bad requests refused and counted."""

from __future__ import annotations

import math

import pytest

from protocol.codec import Codec
from mission import frames
from vehicle_sim.gimbal_manager import Controller
from vehicle_sim.node import VehicleNode

MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED = 0, 2
GCS = (255, 190)  # the Wire's ground station
TRACKER = (2, 191)  # another controller: the tracker of vehicle 2
NAN = math.nan
YAW_LOCK, YAW_IN_VEHICLE_FRAME, YAW_IN_EARTH_FRAME = 16, 32, 64


def _of_type(messages, name):
    return [m for m in messages if m.get_type() == name]


def _send_from(wire, msg, sender):
    """``msg`` from another component than the Wire's ground station; returns the node's answers."""
    (received,) = Codec(200, 1).feed(Codec(*sender).encode(msg), end_of_packet=True)
    return wire.node.handle(received, wire.node.time_s)


def _ack_from(wire, msg, sender):
    (ack,) = _of_type(_send_from(wire, msg, sender), "COMMAND_ACK")
    return ack


def _configure(wire, p1, p2, p3=-1, p4=-1, device=0):
    return wire.command_long(wire.m.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, p1, p2, p3, p4, 0, 0, device)


def _pitchyaw(wire, pitch_deg, yaw_deg, flags=YAW_IN_VEHICLE_FRAME, rates=(NAN, NAN), device=0):
    return wire.command_long(wire.m.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, pitch_deg, yaw_deg, *rates, flags, 0,
                             device)


def _mount(wire, pitch_deg, yaw_deg):
    return wire.command_long(wire.m.MAV_CMD_DO_MOUNT_CONTROL, pitch_deg, 0, yaw_deg, 0, 0, 0, 2)


def _set_attitude(wire, q, flags=YAW_IN_VEHICLE_FRAME, rates=(NAN, NAN, NAN), device=0):
    return wire.m.MAVLink_gimbal_manager_set_attitude_message(wire.node.sysid, 1, flags, device, list(q), *rates)


def _commanded(node):
    """The gimbal's (earth-frame pitch, body-frame yaw) command, rad."""
    return node.sim.gimbal._cmd_a, node.sim.gimbal._cmd_b


def _reported_mount_angles(status):
    _, pitch, yaw = frames.quaternion_to_euler(tuple(status.q))
    return pitch, yaw


# ---------------------------------------------------------------- discovery (QGroundControl, MAVSDK)
def test_discovery_finds_one_gimbal_with_the_scenario_limits(wire, mav, scenario):
    wire.step(0.0)
    answers = wire.send(wire.command_long(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_GIMBAL_MANAGER_INFORMATION))
    assert [a.get_type() for a in answers] == ["COMMAND_ACK", "GIMBAL_MANAGER_INFORMATION"]
    assert answers[0].result == MAV_RESULT_ACCEPTED
    info = answers[1]
    g = scenario.gimbal
    assert info.gimbal_device_id != 0
    assert (info.pitch_min, info.pitch_max) == pytest.approx((math.radians(g.el_min_deg), math.radians(g.el_max_deg)))
    assert (info.yaw_min, info.yaw_max) == pytest.approx((math.radians(g.az_min_deg), math.radians(g.az_max_deg)))
    assert (info.roll_min, info.roll_max) == (0.0, 0.0)
    for cap in ("HAS_PITCH_AXIS", "HAS_YAW_AXIS", "HAS_PITCH_LOCK", "HAS_YAW_FOLLOW", "SUPPORTS_INFINITE_YAW"):
        assert info.cap_flags & getattr(mav, f"GIMBAL_MANAGER_CAP_FLAGS_{cap}"), cap
    assert not info.cap_flags & mav.GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_LOCK  # earth-frame yaw is not held
    streamed = wire.step(0.0) + [m for k in range(1, 11) for m in wire.step(k * 0.1)]
    (status,) = _of_type(streamed, "GIMBAL_MANAGER_STATUS")  # 1 Hz
    attitudes = _of_type(streamed, "GIMBAL_DEVICE_ATTITUDE_STATUS")
    assert attitudes and {a.gimbal_device_id for a in attitudes} == {info.gimbal_device_id}
    assert status.gimbal_device_id == info.gimbal_device_id
    assert (status.primary_control_sysid, status.primary_control_compid) == (0, 0)
    assert status.flags & mav.GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME


def test_gimbal_manager_status_rate_is_settable(wire, mav):
    status_id = mav.MAVLINK_MSG_ID_GIMBAL_MANAGER_STATUS
    wire.step(0.0)
    assert wire.ack(wire.command_long(mav.MAV_CMD_SET_MESSAGE_INTERVAL, status_id, 200_000)).result == MAV_RESULT_ACCEPTED
    streamed = [m for k in range(1, 101) for m in wire.step(k * 0.1)]
    assert len(_of_type(streamed, "GIMBAL_MANAGER_STATUS")) == 50  # 5 Hz for 10 s


# ---------------------------------------------------------------- control
def test_configure_names_the_controllers_and_announces_the_change(wire, mav, node):
    answers = wire.send(_configure(wire, -2, -2))  # "myself"
    assert answers[0].get_type() == "COMMAND_ACK" and answers[0].result == MAV_RESULT_ACCEPTED
    (status,) = _of_type(answers, "GIMBAL_MANAGER_STATUS")
    assert (status.primary_control_sysid, status.primary_control_compid) == GCS
    answers = wire.send(_configure(wire, -1, -1, 7, 8))  # primary unchanged, secondary 7/8
    (status,) = _of_type(answers, "GIMBAL_MANAGER_STATUS")
    assert (status.primary_control_sysid, status.primary_control_compid) == GCS
    assert (status.secondary_control_sysid, status.secondary_control_compid) == (7, 8)
    assert _of_type(wire.send(_configure(wire, -1, -1, 7, 8)), "GIMBAL_MANAGER_STATUS") == []  # no change


def test_a_controller_without_control_is_refused_while_another_holds_it(wire, mav, node):
    wire.step(0.0)
    assert wire.ack(_configure(wire, -2, -2)).result == MAV_RESULT_ACCEPTED
    assert wire.ack(_pitchyaw(wire, -40.0, 10.0)).result == MAV_RESULT_ACCEPTED
    held = _commanded(node)
    assert _ack_from(wire, _pitchyaw(wire, -10.0, 90.0), TRACKER).result == MAV_RESULT_DENIED
    assert _ack_from(wire, _mount(wire, -10.0, 90.0), TRACKER).result == MAV_RESULT_DENIED
    assert _send_from(wire, _set_attitude(wire, frames.euler_to_quaternion(0.0, -0.2, 1.5)), TRACKER) == []
    assert _commanded(node) == held
    assert node.stats.gimbal_not_in_control == 3 and node.stats.gimbal_set_attitude_dropped == 1
    assert "255/190" in node.last_refusal
    assert wire.ack(_mount(wire, -20.0, 0.0)).result == MAV_RESULT_ACCEPTED  # the holder still may


def test_release_gives_control_back_and_only_the_holder_releases(wire, mav, node):
    assert wire.ack(_configure(wire, -2, -2)).result == MAV_RESULT_ACCEPTED
    assert _ack_from(wire, _configure(wire, -3, -3), TRACKER).result == MAV_RESULT_ACCEPTED  # not the holder
    assert node.gimbal_manager.primary == Controller(*GCS)
    (status,) = _of_type(wire.send(_configure(wire, -3, -3)), "GIMBAL_MANAGER_STATUS")
    assert (status.primary_control_sysid, status.primary_control_compid) == (0, 0)
    assert _ack_from(wire, _pitchyaw(wire, -30.0, 0.0), TRACKER).result == MAV_RESULT_ACCEPTED
    assert _commanded(node) == pytest.approx((math.radians(-30.0), 0.0))


def test_the_secondary_controller_may_point(wire, mav, node):
    assert wire.ack(_configure(wire, -2, -2, *TRACKER)).result == MAV_RESULT_ACCEPTED
    assert _ack_from(wire, _pitchyaw(wire, -25.0, 5.0), TRACKER).result == MAV_RESULT_ACCEPTED
    assert _commanded(node) == pytest.approx((math.radians(-25.0), math.radians(5.0)))


# ---------------------------------------------------------------- pointing
def test_pitchyaw_drives_the_gimbal_exactly_as_the_mount_command(wire, scenario, mav):
    """Same angles, one vehicle by DO_MOUNT_CONTROL and its twin by PITCHYAW: the same limits and
    slew, so the same gimbal, to the last bit (pitch +20 is above the gimbal's horizon limit)."""
    by_mount, by_pitchyaw = wire, type(wire)(VehicleNode(2, scenario, 11, mav))
    for wire in (by_mount, by_pitchyaw):
        wire.step(0.0)
    for t_s, pitch, yaw in ((0.0, -30.0, 120.0), (3.0, 20.0, -45.0)):
        assert by_mount.ack(_mount(by_mount, pitch, yaw)).result == MAV_RESULT_ACCEPTED
        assert by_pitchyaw.ack(_pitchyaw(by_pitchyaw, pitch, yaw)).result == MAV_RESULT_ACCEPTED
        for k in range(1, 31):
            a, b = by_mount.step(t_s + k * 0.1), by_pitchyaw.step(t_s + k * 0.1)
            gimbal_a, gimbal_b = by_mount.node.sim.gimbal, by_pitchyaw.node.sim.gimbal
            assert (gimbal_a.az_rad, gimbal_a.el_rad) == (gimbal_b.az_rad, gimbal_b.el_rad)
            assert [m.get_type() for m in a] == [m.get_type() for m in b]
    assert by_pitchyaw.node.sim.gimbal.el_rad <= math.radians(scenario.gimbal.el_max_deg)


def test_pitchyaw_slews_at_the_rate_limit_and_the_reported_attitude_converges(wire, mav, node, scenario):
    wire.step(0.0)
    assert wire.ack(_configure(wire, -2, -2)).result == MAV_RESULT_ACCEPTED
    assert wire.ack(_pitchyaw(wire, -35.0, 60.0)).result == MAV_RESULT_ACCEPTED
    max_step = math.radians(scenario.gimbal.max_rate_dps) * 0.1
    previous = (node.sim.gimbal.az_rad, node.sim.gimbal.el_rad)
    statuses = []
    for k in range(1, 41):  # 4 s
        statuses += _of_type(wire.step(k * 0.1), "GIMBAL_DEVICE_ATTITUDE_STATUS")
        now = (node.sim.gimbal.az_rad, node.sim.gimbal.el_rad)
        assert abs(frames.wrap_pi(now[0] - previous[0])) <= max_step + 1e-9
        assert abs(now[1] - previous[1]) <= max_step + 1e-9
        previous = now
    pitch, yaw = _reported_mount_angles(statuses[-1])
    assert math.degrees(pitch) == pytest.approx(-35.0, abs=3.0)  # within the navigation errors
    assert math.degrees(yaw) == pytest.approx(60.0, abs=3.0)
    first_pitch, _ = _reported_mount_angles(statuses[0])
    assert abs(math.degrees(first_pitch) + 35.0) > 10.0  # it had to slew there


def test_earth_frame_yaw_is_converted_with_the_vehicle_yaw_of_the_instant(wire, mav, node):
    wire.step(0.0)
    vehicle_yaw = node.estimated_yaw_rad()
    assert vehicle_yaw == node.last_sample.reported_pose.yaw_rad
    for flags in (YAW_IN_EARTH_FRAME, YAW_LOCK, YAW_LOCK | YAW_IN_EARTH_FRAME):
        assert wire.ack(_pitchyaw(wire, -30.0, 90.0, flags)).result == MAV_RESULT_ACCEPTED
        assert _commanded(node) == pytest.approx((math.radians(-30.0), frames.wrap_pi(math.pi / 2 - vehicle_yaw)))
    assert wire.ack(_pitchyaw(wire, -30.0, 90.0, YAW_LOCK | YAW_IN_VEHICLE_FRAME)).result == MAV_RESULT_ACCEPTED
    assert _commanded(node) == pytest.approx((math.radians(-30.0), math.pi / 2))  # the frame flag wins


def test_set_attitude_points_as_pitchyaw(wire, mav, node):
    wire.step(0.0)
    q = frames.euler_to_quaternion(0.0, math.radians(-50.0), math.radians(-20.0))
    assert wire.send(_set_attitude(wire, q)) == []  # a message: no answer
    assert _commanded(node) == pytest.approx((math.radians(-50.0), math.radians(-20.0)))
    assert wire.send(_set_attitude(wire, [NAN] * 4)) == []  # every field NaN: no change
    assert _commanded(node) == pytest.approx((math.radians(-50.0), math.radians(-20.0)))
    assert node.stats.gimbal_set_attitude_dropped == 0


# ---------------------------------------------------------------- bad requests
@pytest.mark.parametrize("pitch, yaw, rates, flags, device, reason", [
    (NAN, 10.0, (NAN, NAN), YAW_IN_VEHICLE_FRAME, 0, "both be given"),
    (-10.0, math.inf, (NAN, NAN), YAW_IN_VEHICLE_FRAME, 0, "both be given"),
    (-9000.0, 10.0, (NAN, NAN), YAW_IN_VEHICLE_FRAME, 0, "out of range"),  # centidegrees
    (-10.0, 400.0, (NAN, NAN), YAW_IN_VEHICLE_FRAME, 0, "out of range"),
    (-10.0, 10.0, (5.0, NAN), YAW_IN_VEHICLE_FRAME, 0, "rate"),
    (-10.0, 10.0, (NAN, NAN), NAN, 0, "flags"),
    (-10.0, 10.0, (NAN, NAN), -1, 0, "flags"),
    (-10.0, 10.0, (NAN, NAN), 1, 0, "RETRACT"),
    (-10.0, 10.0, (NAN, NAN), YAW_IN_VEHICLE_FRAME | YAW_IN_EARTH_FRAME, 0, "both the vehicle and the earth"),
    (-10.0, 10.0, (NAN, NAN), YAW_IN_VEHICLE_FRAME, 5, "no gimbal device 5"),
    (-10.0, 10.0, (NAN, NAN), YAW_IN_VEHICLE_FRAME, NAN, "device"),
])
def test_bad_pitchyaw_is_denied_counted_and_changes_nothing(wire, mav, node, pitch, yaw, rates, flags, device, reason):
    wire.step(0.0)
    before = _commanded(node)
    assert wire.ack(_pitchyaw(wire, pitch, yaw, flags, rates, device)).result == MAV_RESULT_DENIED
    assert node.stats.gimbal_bad_requests == 1 and node.stats.commands_denied == 1
    assert reason in node.last_refusal
    assert _commanded(node) == before


@pytest.mark.parametrize("params", [
    (-2, 5, -1, -1), (300, 1, -1, -1), (1.5, 1, -1, -1), (NAN, NAN, -1, -1), (5, 0, -1, -1),
    (-1, -1, -4, -4), (-1, -1, math.inf, 1),
])
def test_bad_configure_is_denied_and_leaves_the_control(wire, mav, node, params):
    assert wire.ack(_configure(wire, -2, -2)).result == MAV_RESULT_ACCEPTED
    before = (node.gimbal_manager.primary, node.gimbal_manager.secondary)
    answers = wire.send(_configure(wire, *params))
    assert [a.get_type() for a in answers] == ["COMMAND_ACK"] and answers[0].result == MAV_RESULT_DENIED
    assert (node.gimbal_manager.primary, node.gimbal_manager.secondary) == before
    assert node.stats.gimbal_bad_requests == 1


@pytest.mark.parametrize("q, rates", [
    ([0.0, 0.0, 0.0, 0.0], (NAN, NAN, NAN)),
    ([1.0, NAN, 0.0, 0.0], (NAN, NAN, NAN)),
    ([2.0, 0.0, 0.0, 0.0], (NAN, NAN, NAN)),
    ([math.inf, 0.0, 0.0, 0.0], (NAN, NAN, NAN)),
    ([1.0, 0.0, 0.0, 0.0], (0.0, 0.1, NAN)),
    ([NAN] * 4, (0.0, 0.1, 0.0)),
])
def test_bad_set_attitude_is_dropped_and_counted(wire, mav, node, q, rates):
    wire.step(0.0)
    before = _commanded(node)
    assert wire.send(_set_attitude(wire, q, rates=rates)) == []
    assert node.stats.gimbal_set_attitude_dropped == 1 and node.stats.gimbal_bad_requests == 1
    assert node.stats.handler_errors == 0 and node.stats.malformed == 0
    assert _commanded(node) == before
