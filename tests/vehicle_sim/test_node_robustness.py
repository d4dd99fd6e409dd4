"""Hostile input never raises out of VehicleNode.handle/step; it is counted and dropped."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.codec import Codec
from vehicle_sim.node import VehicleNode

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=32)
INT32 = st.integers(-(2**31), 2**31 - 1)
COMMANDS = st.sampled_from([176, 192, 205, 400, 510, 511, 512, 520, 0, 65535, 31000])
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def hostile_node(scenario, mav):
    node = VehicleNode(1, scenario, 3, mav)
    node.step(0.0)
    return node


def _encodable(node, answers):
    codec = Codec(node.sysid, 1)
    for msg in answers:
        codec.encode(msg)


@SETTINGS
@given(command=COMMANDS, params=st.lists(ANY_FLOAT, min_size=7, max_size=7))
def test_command_long_with_any_params_is_acked(hostile_node, mav, command, params):
    msg = mav.MAVLink_command_long_message(1, 1, command, 0, *params)
    answers = hostile_node.handle(msg, 1.0)
    acks = [a for a in answers if a.get_msgId() == mav.MAVLINK_MSG_ID_COMMAND_ACK]
    assert len(acks) == 1 and acks[0].command == command
    _encodable(hostile_node, answers)
    assert hostile_node.stats.handler_errors == 0


@SETTINGS
@given(command=COMMANDS, frame=st.integers(0, 255), params=st.lists(ANY_FLOAT, min_size=4, max_size=4),
       x=INT32, y=INT32, z=ANY_FLOAT)
def test_command_int_with_any_fields_is_acked(hostile_node, mav, command, frame, params, x, y, z):
    msg = mav.MAVLink_command_int_message(1, 1, frame, command, 0, 0, *params, x, y, z)
    answers = hostile_node.handle(msg, 1.0)
    assert [a.get_type() for a in answers].count("COMMAND_ACK") == 1
    _encodable(hostile_node, answers)
    assert hostile_node.stats.handler_errors == 0


@SETTINGS
@given(name=st.binary(max_size=16), value=ANY_FLOAT, index=st.integers(-32768, 32767))
def test_param_messages_with_any_fields(hostile_node, mav, name, value, index):
    for msg in (mav.MAVLink_param_set_message(1, 1, name, value, 9),
                mav.MAVLink_param_request_read_message(1, 1, name, index)):
        _encodable(hostile_node, hostile_node.handle(msg, 1.0))
    assert hostile_node.stats.handler_errors == 0
    for i in range(len(hostile_node.params)):
        assert math.isfinite(hostile_node.params.value(i))


@SETTINGS
@given(frame=st.integers(0, 255), current=st.integers(0, 255), x=INT32, y=INT32, z=ANY_FLOAT,
       mission_type=st.integers(0, 255))
def test_mission_messages_with_any_fields(hostile_node, mav, frame, current, x, y, z, mission_type):
    for msg in (mav.MAVLink_mission_item_int_message(1, 1, 0, frame, 16, current, 1, 0, 0, 0, 0, x, y, z, mission_type),
                mav.MAVLink_mission_request_list_message(1, 1, mission_type),
                mav.MAVLink_mission_count_message(1, 1, x & 0xFFFF, mission_type)):
        _encodable(hostile_node, hostile_node.handle(msg, 1.0))
    assert hostile_node.stats.handler_errors == 0


def _ground_station_frames(mav) -> list[bytes]:
    """Encoded requests a ground station (255:190) sends, to hide among random bytes."""
    gcs = Codec(255, 190)
    return [gcs.encode(msg) for msg in (
        mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
        mav.MAVLink_param_request_list_message(1, 1),
        mav.MAVLink_mission_request_list_message(1, 1, 0),
        mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                         mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0),
    )]


@SETTINGS
@given(prefix=st.binary(max_size=300), frame_index=st.integers(0, 4), suffix=st.binary(max_size=300))
def test_garbage_bytes_through_the_codec(hostile_node, mav, prefix, frame_index, suffix):
    """Random bytes, alone (index 4) or around a real frame (which the codec usually still finds,
    so the node's handlers run): whatever the codec decodes is handled without an error."""
    frames = _ground_station_frames(mav) + [b""]
    data = prefix + frames[frame_index] + suffix
    decoded = Codec(200, 1).feed(data, end_of_packet=True)
    if frame_index < 4 and not prefix and not suffix:
        assert len(decoded) == 1  # the frame alone is decoded: the handlers are reached
    for msg in decoded:
        _encodable(hostile_node, hostile_node.handle(msg, 1.0))
    hostile_node.step(hostile_node.time_s + 0.1)
    assert hostile_node.stats.handler_errors == 0


@pytest.mark.parametrize("thing", [None, 42, "HEARTBEAT", b"\xfd\x00", object(), [1, 2]])
def test_non_messages_are_counted_as_malformed(scenario, mav, thing):
    node = VehicleNode(1, scenario, 3, mav)
    assert node.handle(thing, 0.0) == []
    assert node.stats.malformed == 1


def test_ftp_with_a_short_payload_is_malformed(scenario, mav):
    node = VehicleNode(1, scenario, 3, mav)
    msg = mav.MAVLink_file_transfer_protocol_message(0, 1, 1, [0] * 251)
    msg.payload = [1, 2, 3]  # as a hostile decoder might deliver it
    assert node.handle(msg, 0.0) == [] and node.stats.malformed == 1


@pytest.mark.parametrize("t", [math.nan, math.inf, -1.0, "soon", None])
def test_bad_step_times_do_not_raise(scenario, mav, t):
    node = VehicleNode(1, scenario, 3, mav)
    node.step(1.0)
    assert node.step(t) == []
    assert node.time_s == pytest.approx(1.0)
    assert node.stats.bad_step_times == 1 and node.stats.handler_errors == 0
