"""Small request/response services of the vehicle (helpers of :mod:`vehicle_sim.node`).

* Missions: the vehicle stores none. MISSION_REQUEST_LIST -> MISSION_COUNT 0 (for the mission type
  asked); an upload (MISSION_COUNT > 0) -> MISSION_ACK NO_SPACE; MISSION_COUNT 0 and
  MISSION_CLEAR_ALL -> ACCEPTED; a request for an item -> INVALID_SEQUENCE. MISSION_ITEM_INT with
  current = 2 is ArduPilot's guided "fly here": the waypoint is flown at WP_LOITER_RAD (altitude
  held) and acknowledged ACCEPTED; current != 2 outside an upload -> DENIED; non-global frames ->
  UNSUPPORTED_FRAME; bad latitude/longitude -> INVALID_PARAM5_X / INVALID_PARAM6_Y.
* TIMESYNC: a request (tc1 = 0) is answered with tc1 = our simulated time in ns and ts1 echoed.
* MAVFTP: every request is NAKed with UnknownCommand (no file server), so ground stations that try
  FTP first (MAVProxy's parameter download) fall back to the PARAM_* protocol at once.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from protocol import units
from vehicle_sim.commands import GLOBAL_FRAMES_AMSL, GLOBAL_FRAMES_RELATIVE, MAX_REPOSITION_DISTANCE_M

if TYPE_CHECKING:  # pragma: no cover
    from vehicle_sim.node import VehicleNode

FTP_OP_NACK = 129
FTP_ERR_UNKNOWN_COMMAND = 7


def _mission_ack(node: VehicleNode, msg: Any, result: int, mission_type: int | None = None) -> Any:
    kind = getattr(msg, "mission_type", 0) if mission_type is None else mission_type
    return node.m.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(), result, kind)


def on_mission_request_list(node: VehicleNode, msg: Any, t_s: float) -> list[Any]:
    return [node.m.MAVLink_mission_count_message(
        msg.get_srcSystem(), msg.get_srcComponent(), 0, getattr(msg, "mission_type", 0)
    )]


def on_mission_count(node: VehicleNode, msg: Any, t_s: float) -> list[Any]:
    m = node.m
    result = m.MAV_MISSION_ACCEPTED if int(msg.count) == 0 else m.MAV_MISSION_NO_SPACE
    return [_mission_ack(node, msg, result)]


def on_mission_clear_all(node: VehicleNode, msg: Any, t_s: float) -> list[Any]:
    return [_mission_ack(node, msg, node.m.MAV_MISSION_ACCEPTED)]


def on_mission_request_item(node: VehicleNode, msg: Any, t_s: float) -> list[Any]:
    return [_mission_ack(node, msg, node.m.MAV_MISSION_INVALID_SEQUENCE)]


def on_mission_item_int(node: VehicleNode, msg: Any, t_s: float) -> list[Any]:
    m = node.m
    if int(msg.current) != 2:  # not a guided request, and no upload is in progress
        return [_mission_ack(node, msg, m.MAV_MISSION_DENIED)]
    if int(msg.frame) not in GLOBAL_FRAMES_RELATIVE | GLOBAL_FRAMES_AMSL:
        return [_mission_ack(node, msg, m.MAV_MISSION_UNSUPPORTED_FRAME)]
    lat_deg, lon_deg = units.e7_to_deg(msg.x), units.e7_to_deg(msg.y)
    if not abs(lat_deg) <= 90.0:
        return [_mission_ack(node, msg, m.MAV_MISSION_INVALID_PARAM5_X)]
    if not abs(lon_deg) <= 180.0:
        return [_mission_ack(node, msg, m.MAV_MISSION_INVALID_PARAM6_Y)]
    target = node.origin.to_ned(lat_deg, lon_deg)
    if float(np.hypot(target[0], target[1])) > MAX_REPOSITION_DISTANCE_M:
        return [_mission_ack(node, msg, m.MAV_MISSION_DENIED)]
    node.fly_to(np.array([target[0], target[1], 0.0]), None, True)
    return [_mission_ack(node, msg, m.MAV_MISSION_ACCEPTED)]


def on_timesync(node: VehicleNode, msg: Any, t_s: float) -> list[Any]:
    if int(msg.tc1) != 0:  # a reply to someone's request, not for us
        node.stats.ignored += 1
        return []
    now_ns = max(0, int(round(max(t_s, node.sim.t_s) * 1e9)))
    return [node.m.MAVLink_timesync_message(now_ns, int(msg.ts1))]


def on_ftp(node: VehicleNode, msg: Any, t_s: float) -> list[Any]:
    """NAK every MAVFTP request with UnknownCommand (we have no file server)."""
    payload = bytes(bytearray(msg.payload))
    if len(payload) < 12:
        raise ValueError("FTP payload shorter than its header")
    seq = (payload[0] | payload[1] << 8) + 1
    reply = bytearray(251)
    reply[0:2] = (seq & 0xFFFF).to_bytes(2, "little")
    reply[2] = payload[2]  # session
    reply[3] = FTP_OP_NACK
    reply[4] = 1  # size
    reply[5] = payload[3]  # req_opcode
    reply[12] = FTP_ERR_UNKNOWN_COMMAND
    node.stats.ftp_refused += 1
    return [node.m.MAVLink_file_transfer_protocol_message(
        0, msg.get_srcSystem(), msg.get_srcComponent(), list(reply)
    )]
