"""MAVLink commands (COMMAND_LONG and COMMAND_INT) understood by the simulated ArduPlane.

Both forms are normalised to a :class:`Command` (p1..p7; for COMMAND_INT p5/p6 are the integer x/y,
p7 is z, and ``frame`` is set). :func:`execute` returns the MAV_RESULT and any messages to send
after the COMMAND_ACK. Results follow ArduPilot (docs/architecture.md#vehicle-conventions):

======================================  ================================================================
MAV_CMD_DO_MOUNT_CONTROL (205)          p1 pitch deg (earth frame), p2 roll deg, p3 yaw deg (body
                                        frame), p7 mount mode. Mode 2 (MAVLINK_TARGETING): ACCEPTED,
                                        angles clipped to the gimbal's limits; the 2-axis gimbal has
                                        no roll (p2 must still be valid). |pitch| > 90, |roll| > 180,
                                        |yaw| > 360 (centidegrees sent by mistake) or NaN: DENIED.
                                        Other mount modes: DENIED (not available on this gimbal).
                                        From a sender without gimbal control while another holds
                                        primary control (gimbal manager, below): DENIED.
MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE     p1/p2 primary sysid/compid, p3/p4 secondary, p7 gimbal
(1001)                                  device id (0 or 1): ACCEPTED, then GIMBAL_MANAGER_STATUS if
                                        the control changed; codes and refusals in
                                        :mod:`vehicle_sim.gimbal_manager`.
MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW      p1 pitch deg (earth frame), p2 yaw deg, p3/p4 rates (NaN),
(1000)                                  p5 GIMBAL_MANAGER_FLAGS (yaw frame), p7 gimbal device id:
                                        ACCEPTED and pointed like DO_MOUNT_CONTROL; from a sender
                                        without control while another holds primary control, or
                                        what :mod:`vehicle_sim.gimbal_manager` refuses: DENIED.
MAV_CMD_DO_REPOSITION (192)             COMMAND_INT only (COMMAND_LONG: UNSUPPORTED, as ArduPilot).
                                        x/y degE7; z altitude: GLOBAL(_INT) frames AMSL, RELATIVE_ALT
                                        and TERRAIN_ALT frames above home (flat ground: the same).
                                        p2 bit 0 (CHANGE_MODE) switches to GUIDED; without it and not
                                        in GUIDED: FAILED (ArduPlane). p3 loiter radius m (0 or NaN:
                                        WP_LOITER_RAD; below the minimum turn radius or negative:
                                        DENIED); p4 = 1 loiters counter-clockwise. Altitude is held at
                                        the scenario altitude (the airframe model has pd' = 0): a
                                        different z is ACCEPTED with a STATUSTEXT warning and counted.
                                        Targets more than 100 km from home are DENIED as implausible.
MAV_CMD_DO_SET_MODE (176)               p1 must have MAV_MODE_FLAG_CUSTOM_MODE_ENABLED; p2 GUIDED (15:
                                        loiter at the current position, as ArduPlane) or LOITER (12):
                                        ACCEPTED; any other mode DENIED (not simulated).
MAV_CMD_COMPONENT_ARM_DISARM (400)      arm: ACCEPTED (always armed, flying); disarm: DENIED (in flight).
MAV_CMD_REQUEST_MESSAGE (512)           p1 message id: AUTOPILOT_VERSION, HOME_POSITION,
                                        CAMERA_INFORMATION, GIMBAL_MANAGER_INFORMATION,
                                        MESSAGE_INTERVAL (p2 = id) and every stream; ACCEPTED then
                                        the message. Unknown ids: DENIED.
MAV_CMD_SET_MESSAGE_INTERVAL (511)      p1 message id, p2 interval us (-1 off, 0 default). Not a
                                        stream, HEARTBEAT, or faster than the telemetry rate: DENIED.
MAV_CMD_GET_MESSAGE_INTERVAL (510)      p1 message id: ACCEPTED then MESSAGE_INTERVAL.
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES  (520, deprecated) ACCEPTED then AUTOPILOT_VERSION.
anything else                           UNSUPPORTED.
======================================  ================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from vehicle_sim.airframe import GuidanceMode
from vehicle_sim.gimbal_manager import NOBODY, Controller, GimbalRequestError, MountTarget

if TYPE_CHECKING:  # pragma: no cover
    from vehicle_sim.node import VehicleNode

PLANE_MODE_LOITER = 12
PLANE_MODE_GUIDED = 15
MAX_REPOSITION_DISTANCE_M = 100_000.0
ALTITUDE_TOLERANCE_M = 1.0

# MAV_FRAME values whose z is above home (ground is flat at home altitude) or AMSL
GLOBAL_FRAMES_RELATIVE = {3, 6, 10, 11}  # GLOBAL_RELATIVE_ALT(_INT), GLOBAL_TERRAIN_ALT(_INT)
GLOBAL_FRAMES_AMSL = {0, 5}  # GLOBAL, GLOBAL_INT


@dataclass(frozen=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT, normalised. ``frame`` is None for COMMAND_LONG; ``source``
    is the sender (the gimbal manager's arbitration needs it)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None
    confirmation: int = 0
    source: Controller = NOBODY

    @classmethod
    def from_long(cls, msg: Any) -> Command:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        return cls(int(msg.command), tuple(float(v) for v in p), None, int(msg.confirmation), _sender(msg))

    @classmethod
    def from_int(cls, msg: Any) -> Command:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
        return cls(int(msg.command), tuple(float(v) for v in p), int(msg.frame), source=_sender(msg))


def _sender(msg: Any) -> Controller:
    return Controller(int(msg.get_srcSystem()), int(msg.get_srcComponent()))


class CommandError(Exception):
    """A command was refused; ``result`` is the MAV_RESULT to acknowledge with."""

    def __init__(self, result: int, reason: str) -> None:
        super().__init__(reason)
        self.result = result


def execute(node: VehicleNode, cmd: Command, t_s: float) -> tuple[int, list[Any]]:
    """Run a command on the node; returns (MAV_RESULT, messages to send after the ACK)."""
    m = node.m
    handlers = {
        m.MAV_CMD_DO_MOUNT_CONTROL: _mount_control,
        m.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE: _gimbal_manager_configure,
        m.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: _gimbal_manager_pitchyaw,
        m.MAV_CMD_DO_REPOSITION: _reposition,
        m.MAV_CMD_DO_SET_MODE: _set_mode,
        m.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
        m.MAV_CMD_REQUEST_MESSAGE: _request_message,
        m.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
        m.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
        m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _autopilot_capabilities,
    }
    handler = handlers.get(cmd.command)
    if handler is None:
        return m.MAV_RESULT_UNSUPPORTED, []
    try:
        return m.MAV_RESULT_ACCEPTED, handler(node, cmd, t_s)
    except CommandError as exc:
        node.last_refusal = f"command {cmd.command}: {exc}"
        return exc.result, []


def _denied(node: VehicleNode, reason: str) -> CommandError:
    return CommandError(node.m.MAV_RESULT_DENIED, reason)


def _mount_control(node: VehicleNode, cmd: Command, t_s: float) -> list[Any]:
    pitch_deg, roll_deg, yaw_deg = cmd.params[0], cmd.params[1], cmd.params[2]
    mode = cmd.params[6]
    if not all(math.isfinite(v) for v in (pitch_deg, roll_deg, yaw_deg, mode)):
        raise _denied(node, "non-finite mount angle or mode")
    if abs(pitch_deg) > 90.0 or abs(roll_deg) > 180.0 or abs(yaw_deg) > 360.0:
        raise _denied(node, f"mount angles out of range: pitch {pitch_deg}, roll {roll_deg}, yaw {yaw_deg}")
    if mode != node.m.MAV_MOUNT_MODE_MAVLINK_TARGETING:
        raise _denied(node, f"mount mode {mode:g} is not available (only 2, MAVLink targeting)")
    _point(node, cmd.source, MountTarget(math.radians(pitch_deg), math.radians(yaw_deg)))
    return []


def _point(node: VehicleNode, sender: Controller, target: MountTarget) -> None:
    """Point the gimbal for ``sender`` if it may (:mod:`vehicle_sim.gimbal_manager`), else DENIED."""
    manager = node.gimbal_manager
    if not manager.may_point(sender):
        node.stats.gimbal_not_in_control += 1
        holder = manager.primary
        raise _denied(node, f"gimbal primary control is held by {holder.sysid}/{holder.compid}, "
                            f"not {sender.sysid}/{sender.compid}")
    node.sim.command_mount(target.pitch_rad, target.yaw_rad)


def _gimbal_request_denied(node: VehicleNode, exc: GimbalRequestError) -> CommandError:
    node.stats.gimbal_bad_requests += 1
    return _denied(node, str(exc))


def _gimbal_manager_configure(node: VehicleNode, cmd: Command, t_s: float) -> list[Any]:
    p = cmd.params
    try:
        changed = node.gimbal_manager.configure(cmd.source, (p[0], p[1], p[2], p[3]), p[6])
    except GimbalRequestError as exc:
        raise _gimbal_request_denied(node, exc) from exc
    # as ArduPilot: a change of control is announced at once, not at the next status
    return [node.gimbal_manager_status(t_s)] if changed else []


def _gimbal_manager_pitchyaw(node: VehicleNode, cmd: Command, t_s: float) -> list[Any]:
    pitch_deg, yaw_deg, pitch_rate, yaw_rate, flags, _, device_id = cmd.params
    try:
        target = node.gimbal_manager.pitchyaw_target(pitch_deg, yaw_deg, pitch_rate, yaw_rate, flags,
                                                     device_id, node.estimated_yaw_rad())
    except GimbalRequestError as exc:
        raise _gimbal_request_denied(node, exc) from exc
    _point(node, cmd.source, target)
    return []


def on_gimbal_manager_set_attitude(node: VehicleNode, msg: Any, t_s: float) -> list[Any]:
    """GIMBAL_MANAGER_SET_ATTITUDE (a message, handled for :mod:`vehicle_sim.node`): pointed like
    DO_GIMBAL_MANAGER_PITCHYAW; with no ACK to answer, what is not obeyed is counted and dropped."""
    rates = (msg.angular_velocity_x, msg.angular_velocity_y, msg.angular_velocity_z)
    try:
        target = node.gimbal_manager.set_attitude_target(tuple(msg.q), rates, msg.flags, msg.gimbal_device_id,
                                                         node.estimated_yaw_rad())
        if target is not None:  # None: every field NaN, no change
            _point(node, _sender(msg), target)
    except GimbalRequestError as exc:
        node.stats.gimbal_bad_requests += 1
        node.stats.gimbal_set_attitude_dropped += 1
        node.last_refusal = f"GIMBAL_MANAGER_SET_ATTITUDE: {exc}"
    except CommandError as exc:  # not in control (counted by _point)
        node.stats.gimbal_set_attitude_dropped += 1
        node.last_refusal = f"GIMBAL_MANAGER_SET_ATTITUDE: {exc}"
    return []


def _reposition(node: VehicleNode, cmd: Command, t_s: float) -> list[Any]:
    m = node.m
    if cmd.frame is None:
        raise CommandError(m.MAV_RESULT_UNSUPPORTED, "DO_REPOSITION is only accepted as COMMAND_INT")
    _, flags, radius_m, direction, x, y, z = cmd.params
    if cmd.frame not in GLOBAL_FRAMES_RELATIVE | GLOBAL_FRAMES_AMSL:
        raise _denied(node, f"frame {cmd.frame} is not a global frame")
    lat_deg, lon_deg = x / 1e7, y / 1e7
    if not (abs(lat_deg) <= 90.0 and abs(lon_deg) <= 180.0):
        raise _denied(node, f"not a position: lat {lat_deg}, lon {lon_deg}")
    target_ned = node.origin.to_ned(lat_deg, lon_deg)
    if float(np.hypot(target_ned[0], target_ned[1])) > MAX_REPOSITION_DISTANCE_M:
        raise _denied(node, "reposition target is more than 100 km from home")
    change_mode = math.isfinite(flags) and int(flags) & m.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    if not change_mode and node.custom_mode != PLANE_MODE_GUIDED:
        raise CommandError(m.MAV_RESULT_FAILED, "not in GUIDED and p2 does not ask to change mode")
    if math.isnan(radius_m) or radius_m == 0.0:
        radius = None
    elif radius_m < node.sim.airframe.config.min_turn_radius_m or not math.isfinite(radius_m):
        raise _denied(node, f"loiter radius {radius_m:g} m is below the minimum turn radius")
    else:
        radius = float(radius_m)
    if math.isfinite(z):
        above_home_m = z if cmd.frame in GLOBAL_FRAMES_RELATIVE else z - node.origin.alt_m
        held_m = -float(node.sim.state.p_ned_m[2])
        if abs(above_home_m - held_m) > ALTITUDE_TOLERANCE_M:
            node.stats.altitude_not_honoured += 1
            node.warn(f"altitude held at {held_m:.0f} m (asked {above_home_m:.0f} m)")
    clockwise = not (math.isfinite(direction) and direction == 1.0)
    node.fly_to(np.array([target_ned[0], target_ned[1], 0.0]), radius, clockwise)
    return []


def _set_mode(node: VehicleNode, cmd: Command, t_s: float) -> list[Any]:
    base_mode, custom_mode = cmd.params[0], cmd.params[1]
    if not (math.isfinite(base_mode) and int(base_mode) & node.m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
        raise _denied(node, "base mode without MAV_MODE_FLAG_CUSTOM_MODE_ENABLED")
    if custom_mode == PLANE_MODE_GUIDED:
        if node.custom_mode != PLANE_MODE_GUIDED:
            node.fly_to(np.array(node.sim.state.p_ned_m), None, True)  # ArduPlane: loiter here
    elif custom_mode == PLANE_MODE_LOITER:
        node.sim.airframe.enter_loiter()
    else:
        raise _denied(node, f"mode {custom_mode:g} is not simulated (GUIDED 15 and LOITER 12 are)")
    return []


def _arm_disarm(node: VehicleNode, cmd: Command, t_s: float) -> list[Any]:
    if cmd.params[0] == 1.0:
        return []  # already armed: ArduPilot acknowledges with ACCEPTED
    raise _denied(node, "cannot disarm: flying")


def _message_id(node: VehicleNode, value: float) -> int:
    if not (math.isfinite(value) and value == int(value) and 0 <= value < 2**24):
        raise _denied(node, f"not a message id: {value}")
    return int(value)


def _request_message(node: VehicleNode, cmd: Command, t_s: float) -> list[Any]:
    msg_id = _message_id(node, cmd.params[0])
    if msg_id == node.m.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
        return _get_message_interval(node, Command(0, (cmd.params[1],) + (0.0,) * 6, None), t_s)
    msg = node.build_message(msg_id, t_s)
    if msg is None:
        raise _denied(node, f"message {msg_id} cannot be requested")
    return [msg]


def _set_message_interval(node: VehicleNode, cmd: Command, t_s: float) -> list[Any]:
    msg_id = _message_id(node, cmd.params[0])
    interval_us = cmd.params[1]
    if msg_id not in node.streams or msg_id == node.m.MAVLINK_MSG_ID_HEARTBEAT:
        raise _denied(node, f"message {msg_id} is not an adjustable stream")
    if not math.isfinite(interval_us):
        raise _denied(node, "interval must be finite")
    try:
        if interval_us == 0.0:
            node.streams.reset(msg_id)
        elif interval_us < 0.0:
            node.streams.set_interval(msg_id, None)
        else:
            node.streams.set_interval(msg_id, interval_us * 1e-6)
    except ValueError as exc:
        raise _denied(node, str(exc)) from exc
    return []


def _get_message_interval(node: VehicleNode, cmd: Command, t_s: float) -> list[Any]:
    msg_id = _message_id(node, cmd.params[0])
    if msg_id > 0xFFFF:  # MESSAGE_INTERVAL.message_id is a uint16
        raise _denied(node, f"message {msg_id} cannot be reported in MESSAGE_INTERVAL")
    if msg_id in node.streams:
        interval = node.streams.interval_s(msg_id)
        interval_us = -1 if interval is None else int(round(interval * 1e6))
    else:
        interval_us = 0  # "not available" in MESSAGE_INTERVAL
    return [node.m.MAVLink_message_interval_message(msg_id, interval_us)]


def _autopilot_capabilities(node: VehicleNode, cmd: Command, t_s: float) -> list[Any]:
    return [node.build_message(node.m.MAVLINK_MSG_ID_AUTOPILOT_VERSION, t_s)]


def plane_mode(mode: GuidanceMode) -> int:
    """ArduPlane custom mode number of a guidance mode."""
    return PLANE_MODE_GUIDED if mode is GuidanceMode.WAYPOINT else PLANE_MODE_LOITER
