"""Which messages a keyed vehicle obeys unsigned (helpers of :mod:`vehicle_sim.node`).

With ``cooptrack vehicle --key-file`` the runner's codec signs everything the vehicle sends and
drops frames whose signature does not verify or whose timestamp replays an old one (counted by the
codec, copied into ``NodeStats.link_rejected_signature``). Unsigned frames still reach the node,
which (``require_signed_commands=True``) then obeys only messages whose signature was verified
(``msg.get_signed()``):

* answered unsigned (read-only, nothing in them is secret): PARAM_REQUEST_LIST,
  PARAM_REQUEST_READ, MISSION_REQUEST_LIST, MISSION_REQUEST(_INT), TIMESYNC. An unsigned HEARTBEAT
  registers its sender as a stream peer (the UDP link learns its address, as SITL does) but does
  not postpone the lost-link failsafe (counted in ``gcs_heartbeats_unsigned``): only a signed
  ground station keeps GUIDED alive. So MAVProxy without the key can watch, but not command;
* refused unsigned (no effect, counted in ``unsigned_refused``, one STATUSTEXT per sender system):
  every other message the vehicle acts on - COMMAND_LONG and COMMAND_INT (every command, including
  SET_MESSAGE_INTERVAL and REQUEST_MESSAGE), PARAM_SET, MISSION_ITEM_INT, MISSION_COUNT,
  MISSION_CLEAR_ALL, FILE_TRANSFER_PROTOCOL, REQUEST_DATA_STREAM. The allow-list is of read-only
  messages, so a handler added later is refused unsigned unless it is listed here. The sender still
  gets the answer its protocol waits for, so it stops retrying: COMMAND_ACK DENIED (every command
  gets an ACK, docs/architecture.md#vehicle-conventions), PARAM_VALUE with the value still in force,
  MISSION_ACK DENIED.
"""

from __future__ import annotations

from types import ModuleType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from vehicle_sim.node import VehicleNode


def read_only_ids(m: ModuleType) -> frozenset[int]:
    """Message ids answered without a verified signature."""
    return frozenset({
        m.MAVLINK_MSG_ID_PARAM_REQUEST_LIST, m.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
        m.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, m.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        m.MAVLINK_MSG_ID_MISSION_REQUEST, m.MAVLINK_MSG_ID_TIMESYNC,
    })


def refuse_unsigned(node: VehicleNode, msg: Any, msg_id: int) -> list[Any]:
    """Give an unsigned message that needs a signature no effect; return what its sender expects."""
    from vehicle_sim.node import _param_name

    m, stats = node.m, node.stats
    if msg_id == m.MAVLINK_MSG_ID_HEARTBEAT:
        if int(msg.type) == m.MAV_TYPE_GCS:
            stats.gcs_heartbeats_unsigned += 1  # a watcher: streamed to, not obeyed
        else:
            stats.ignored += 1
        return []
    stats.unsigned_refused += 1
    source = int(msg.get_srcSystem())
    if source not in node.warned_unsigned:
        node.warned_unsigned.add(source)
        node.warn(f"unsigned {msg.get_type()} from {source} refused: sign commands")
    if msg_id in (m.MAVLINK_MSG_ID_COMMAND_LONG, m.MAVLINK_MSG_ID_COMMAND_INT):
        return [m.MAVLink_command_ack_message(int(msg.command), m.MAV_RESULT_DENIED, 0, 0,
                                              msg.get_srcSystem(), msg.get_srcComponent())]
    if msg_id == m.MAVLINK_MSG_ID_PARAM_SET:
        index = node.params.index_of(_param_name(msg.param_id))
        return [] if index is None else [node.param_value_message(index)]
    if msg_id in (m.MAVLINK_MSG_ID_MISSION_ITEM_INT, m.MAVLINK_MSG_ID_MISSION_COUNT,
                  m.MAVLINK_MSG_ID_MISSION_CLEAR_ALL):
        return [m.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                              m.MAV_MISSION_DENIED, getattr(msg, "mission_type", 0))]
    return []
