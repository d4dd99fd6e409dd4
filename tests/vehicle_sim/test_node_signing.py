"""A vehicle with ``require_signed_commands`` obeys only verified-signed commands, still serves
read-only requests unsigned, and counts what it refused (vehicle_sim.signed_commands)."""

from __future__ import annotations

import math
from typing import Any

import pytest

from protocol.codec import Codec
from protocol.signing import SigningConfig
from vehicle_sim.node import VehicleNode

KEY = bytes(range(32))
WRONG_KEY = bytes(range(1, 33))
GCS = (255, 190)
SYSID = 2


class Clock:
    """Signing timestamp source (10 us ticks), advanced by each call so every frame is fresh."""

    def __init__(self) -> None:
        self.ticks = 300_000_000_000

    def __call__(self) -> int:
        self.ticks += 1
        return self.ticks


class SignedLink:
    """A keyed vehicle node behind the codec ``cooptrack vehicle --key-file`` uses, and three
    senders: signed with the key, unsigned, and signed with the wrong key."""

    def __init__(self, node: VehicleNode) -> None:
        clock = Clock()
        self.node = node
        self.rx = Codec(node.sysid, 1, SigningConfig(KEY, 0, clock, require_signed=False))
        self.tx = Codec(node.sysid, 1, SigningConfig(KEY, 0, clock, require_signed=False))
        self.gcs_rx = Codec(*GCS, SigningConfig(KEY, 0, clock, require_signed=True))
        self.senders = {
            "signed": Codec(*GCS, SigningConfig(KEY, 1, clock)),
            "unsigned": Codec(*GCS),
            "wrong_key": Codec(*GCS, SigningConfig(WRONG_KEY, 2, clock)),
        }

    def send(self, msg: Any, how: str = "signed", t_s: float | None = None) -> list[Any]:
        received = self.rx.feed(self.senders[how].encode(msg), end_of_packet=True)
        answers = []
        for m in received:
            answers += self.node.handle(m, self.node.time_s if t_s is None else t_s)
        data = b"".join(self.tx.encode(a) for a in answers)
        decoded = self.gcs_rx.feed(data, end_of_packet=True)
        assert len(decoded) == len(answers)  # every answer is signed with the key
        return decoded


@pytest.fixture
def keyed(scenario, mav) -> SignedLink:
    node = VehicleNode(SYSID, scenario, 5, mav, require_signed_commands=True)
    node.step(0.0)
    return SignedLink(node)


def _reposition(mav, node, north_m=250.0, east_m=-200.0):
    lat, lon, _ = node.origin.to_geodetic([north_m, east_m, 0.0])
    return mav.MAVLink_command_int_message(
        node.sysid, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_DO_REPOSITION, 0, 0, -1.0,
        float(mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE), 80.0, math.nan, round(lat * 1e7), round(lon * 1e7), 100.0)


def _kinds(answers):
    return [a.get_type() for a in answers]


def test_unsigned_command_has_no_effect_and_is_denied(keyed, mav):
    node = keyed.node
    answers = keyed.send(_reposition(mav, node), "unsigned")
    assert _kinds(answers) == ["COMMAND_ACK", "STATUSTEXT"]
    assert answers[0].result == mav.MAV_RESULT_DENIED and answers[0].command == mav.MAV_CMD_DO_REPOSITION
    assert b"unsigned COMMAND_INT from 255 refused" in answers[1].text.encode()
    assert node.custom_mode == 12 and node.stats.waypoints == 0  # still LOITER, no waypoint
    assert node.stats.unsigned_refused == 1 and node.stats.commands_accepted == 0


def test_signed_command_is_obeyed(keyed, mav):
    node = keyed.node
    (ack,) = keyed.send(_reposition(mav, node), "signed")
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    assert node.custom_mode == 15 and node.stats.waypoints == 1 and node.stats.unsigned_refused == 0


def test_wrongly_signed_command_never_reaches_the_node(keyed, mav):
    node = keyed.node
    assert keyed.send(_reposition(mav, node), "wrong_key") == []
    assert keyed.rx.stats.rejected_signature == 1
    assert node.stats.waypoints == 0 and node.stats.messages_handled == 0


def test_replayed_signed_command_is_dropped(keyed, mav):
    frame = keyed.senders["signed"].encode(mav.MAVLink_command_long_message(
        SYSID, 1, mav.MAV_CMD_DO_MOUNT_CONTROL, 0, -45, 0, 30, 0, 0, 0, 2))
    assert len(keyed.rx.feed(frame, end_of_packet=True)) == 1
    assert keyed.rx.feed(frame, end_of_packet=True) == []
    assert keyed.rx.stats.rejected_replay == 1


def test_unsigned_param_set_keeps_the_value_in_force(keyed, mav):
    node = keyed.node
    before = node.params.value(node.params.index_of("WP_LOITER_RAD"))
    answers = keyed.send(mav.MAVLink_param_set_message(SYSID, 1, b"WP_LOITER_RAD", 150.0, 9), "unsigned")
    values = [a for a in answers if a.get_type() == "PARAM_VALUE"]
    assert len(values) == 1 and values[0].param_value == pytest.approx(before)
    assert node.params.value(node.params.index_of("WP_LOITER_RAD")) == pytest.approx(before)
    (value,) = keyed.send(mav.MAVLink_param_set_message(SYSID, 1, b"WP_LOITER_RAD", 150.0, 9), "signed")
    assert value.param_value == pytest.approx(150.0)


@pytest.mark.parametrize("make", [
    lambda m: m.MAVLink_mission_item_int_message(SYSID, 1, 0, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                                 m.MAV_CMD_NAV_WAYPOINT, 2, 1, 0, 0, 0, 0, 473977420,
                                                 85455940, 100.0, 0),
    lambda m: m.MAVLink_mission_count_message(SYSID, 1, 3, 0),
    lambda m: m.MAVLink_mission_clear_all_message(SYSID, 1, 0),
])
def test_unsigned_mission_writes_are_denied(keyed, mav, make):
    answers = keyed.send(make(mav), "unsigned")
    acks = [a for a in answers if a.get_type() == "MISSION_ACK"]
    assert len(acks) == 1 and acks[0].type == mav.MAV_MISSION_DENIED
    assert keyed.node.stats.waypoints == 0 and keyed.node.stats.unsigned_refused == 1


def test_set_message_interval_unsigned_is_refused(keyed, mav):
    node = keyed.node
    cmd = mav.MAVLink_command_long_message(SYSID, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                           mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, -1, 0, 0, 0, 0, 0)
    assert keyed.send(cmd, "unsigned")[0].result == mav.MAV_RESULT_DENIED
    positions = [m for m in node.step(1.0) if m.get_type() == "GLOBAL_POSITION_INT"]
    assert positions  # the stream was not switched off


def test_read_only_requests_are_served_unsigned(keyed, mav):
    params = keyed.send(mav.MAVLink_param_request_list_message(SYSID, 1), "unsigned")
    assert len(params) == len(keyed.node.params) and set(_kinds(params)) == {"PARAM_VALUE"}
    (one,) = keyed.send(mav.MAVLink_param_request_read_message(SYSID, 1, b"SYSID_THISMAV", -1), "unsigned")
    assert one.param_value == SYSID
    (count,) = keyed.send(mav.MAVLink_mission_request_list_message(SYSID, 1, 0), "unsigned")
    assert count.get_type() == "MISSION_COUNT" and count.count == 0
    (sync,) = keyed.send(mav.MAVLink_timesync_message(0, 123), "unsigned")
    assert sync.ts1 == 123
    assert keyed.node.stats.unsigned_refused == 0


def test_unsigned_gcs_heartbeat_does_not_keep_guided_alive(keyed, mav):
    node = keyed.node
    keyed.send(_reposition(mav, node), "signed")
    heartbeat = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    for k in range(1, 101):  # 10 s with an unsigned GCS heartbeat every second
        if k % 10 == 0:
            keyed.send(heartbeat, "unsigned", t_s=0.1 * k)
        node.step(0.1 * k)
    assert node.custom_mode == 12  # command_timeout_s = 5 s: the lost-link failsafe loitered
    assert node.stats.gcs_heartbeats_unsigned == 10 and node.stats.gcs_heartbeats == 0
    assert node.stats.unsigned_refused == 0  # a watcher is not an attacker


def test_signed_gcs_heartbeat_keeps_guided_alive(keyed, mav):
    node = keyed.node
    keyed.send(_reposition(mav, node), "signed")
    heartbeat = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    for k in range(1, 101):
        if k % 10 == 0:
            keyed.send(heartbeat, "signed", t_s=0.1 * k)
        node.step(0.1 * k)
    assert node.custom_mode == 15 and node.stats.gcs_heartbeats == 10


def test_one_statustext_per_sender_and_counted_in_sys_status(keyed, mav):
    node = keyed.node
    texts = 0
    for _ in range(5):
        answers = keyed.send(mav.MAVLink_command_long_message(SYSID, 1, mav.MAV_CMD_DO_MOUNT_CONTROL, 0,
                                                              -45, 0, 30, 0, 0, 0, 2), "unsigned")
        texts += _kinds(answers).count("STATUSTEXT")
    assert texts == 1 and node.stats.unsigned_refused == 5
    node.stats.link_rejected_signature = 3  # what the runner copies from its codec
    status = [m for m in node.step(2.0) if m.get_type() == "SYS_STATUS"]
    assert status and status[-1].errors_comm == 8


def test_without_the_policy_unsigned_commands_are_obeyed(scenario, mav):
    node = VehicleNode(SYSID, scenario, 5, mav)
    node.step(0.0)
    (ack,) = SignedLink(node).send(_reposition(mav, node), "unsigned")
    assert ack.result == mav.MAV_RESULT_ACCEPTED and node.custom_mode == 15
