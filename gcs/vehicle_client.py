"""The tracker's side of the vehicle link: guided waypoints, gimbal commands, liveness.

Sans-IO: methods take the tracker's time (the vehicle's simulated time, extrapolated by the
runner while the vehicle is silent) and return MAVLink messages to send to the vehicle.

* Waypoints are MAV_CMD_DO_REPOSITION in COMMAND_INT (x/y degE7, z altitude above home, p2 bit 0
  MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, p3 loiter radius), gimbal poses MAV_CMD_DO_MOUNT_CONTROL in
  COMMAND_LONG (p1 pitch deg earth frame, p3 yaw deg body frame, p7 MAV_MOUNT_MODE_MAVLINK_TARGETING),
  docs/architecture.md#vehicle-conventions; or, with ``gimbal_protocol`` v2,
  MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW in COMMAND_LONG (p1 pitch deg earth frame, p2 yaw deg vehicle
  frame, p3/p4 rates NaN, p5 GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME, p7 the gimbal device),
  preceded by MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE (p1/p2 -2: primary control to ourselves, p3/p4 -1:
  secondary unchanged) while nobody holds primary control. In both, no gimbal command is sent while
  another component holds control (:mod:`gcs.gimbal_control`).
* One command of each kind is in flight at a time; a newer one replaces it. Without a COMMAND_ACK
  within ``ack_timeout_s`` it is sent again (``confirmation`` counts the retries, as the MAVLink
  command protocol asks) up to ``max_retries`` times. DENIED, FAILED and UNSUPPORTED are final.
* The vehicle is alive while its HEARTBEAT (from component 1 of our sysid) keeps coming; after
  ``heartbeat_timeout_s`` without one the client reports it lost and sends no more commands.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

from gcs.gimbal_control import GimbalArbiter, GimbalProtocol
from protocol.units import GeoOrigin

logger = logging.getLogger(__name__)

MAV_CMD_DO_REPOSITION = 192
MAV_CMD_DO_MOUNT_CONTROL = 205
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW = 1000
MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE = 1001
GIMBAL_COMMANDS = (MAV_CMD_DO_MOUNT_CONTROL, MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE)
GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME = 32
CONTROL_SELF, CONTROL_UNCHANGED = -2.0, -1.0  # DO_GIMBAL_MANAGER_CONFIGURE codes
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_DO_REPOSITION_FLAGS_CHANGE_MODE = 1
MAV_MOUNT_MODE_MAVLINK_TARGETING = 2
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
MAV_RESULT_IN_PROGRESS = 5
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_COMP_ID_ONBOARD_COMPUTER = 191  #: the tracker's component


@dataclass
class CommandStats:
    """What happened to the commands sent to the vehicle."""

    sent: int = 0
    retries: int = 0
    accepted: int = 0
    refused: int = 0
    timed_out: int = 0


@dataclass
class _Pending:
    message: Any
    sent_at_s: float
    retries: int = 0


@dataclass
class VehicleClient:
    """Commands one vehicle (``vehicle_sysid``, component 1) and watches its heartbeat.

    The client speaks as (``vehicle_sysid``, ``own_compid``), the identity the gimbal manager
    knows it by.
    """

    mavlink: Any  # the generated dialect module (MAVLink_*_message classes)
    vehicle_sysid: int
    origin: GeoOrigin
    ack_timeout_s: float = 0.5
    max_retries: int = 3
    heartbeat_timeout_s: float = 3.0
    gimbal_protocol: GimbalProtocol = GimbalProtocol.MOUNT
    own_compid: int = MAV_COMP_ID_ONBOARD_COMPUTER
    stats: CommandStats = field(default_factory=CommandStats)
    gimbal: GimbalArbiter = field(init=False)
    _pending: dict[int, _Pending] = field(default_factory=dict)
    _last_heartbeat_s: float | None = None
    _lost_reported: bool = False

    def __post_init__(self) -> None:
        self.gimbal = GimbalArbiter(self.gimbal_protocol, (self.vehicle_sysid, self.own_compid),
                                    self.vehicle_sysid)

    # -- liveness ------------------------------------------------------------------------------
    def on_heartbeat(self, time_s: float) -> None:
        if self._lost_reported:
            logger.warning("vehicle %d is back", self.vehicle_sysid)
        self._last_heartbeat_s = time_s
        self._lost_reported = False

    def vehicle_alive(self, time_s: float) -> bool:
        return (
            self._last_heartbeat_s is not None
            and time_s - self._last_heartbeat_s <= self.heartbeat_timeout_s
        )

    # -- commands ------------------------------------------------------------------------------
    def reposition(self, time_s: float, p_ned_m, altitude_m: float, loiter_radius_m: float) -> list:
        """Fly to a local NED point at ``altitude_m`` above home and loiter there (guided)."""
        lat_deg, lon_deg, _ = self.origin.to_geodetic([p_ned_m[0], p_ned_m[1], 0.0])
        message = self.mavlink.MAVLink_command_int_message(
            self.vehicle_sysid,
            MAV_COMP_ID_AUTOPILOT1,
            MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            MAV_CMD_DO_REPOSITION,
            0,
            0,
            -1.0,  # p1 ground speed: default
            float(MAV_DO_REPOSITION_FLAGS_CHANGE_MODE),
            float(loiter_radius_m),
            float("nan"),  # p4 yaw: unchanged
            int(round(lat_deg * 1e7)),
            int(round(lon_deg * 1e7)),
            float(altitude_m),
        )
        return self._submit(time_s, MAV_CMD_DO_REPOSITION, message)

    def point_mount(self, time_s: float, pitch_deg: float, yaw_deg: float) -> list:
        """Point the gimbal: pitch in the earth frame, yaw in the body frame (degrees); nothing
        while the vehicle refuses our pointing (:mod:`gcs.gimbal_control`)."""
        if not self.gimbal.may_point():
            return []
        if self.gimbal_protocol is GimbalProtocol.MOUNT:
            return self._submit(time_s, MAV_CMD_DO_MOUNT_CONTROL, self._mount_message(pitch_deg, yaw_deg, confirmation=0))
        out = []
        if self.gimbal.must_take_control() and MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE not in self._pending:
            out += self._submit(time_s, MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, self._take_control_message())
        return out + self._submit(time_s, MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, self._pitchyaw_message(pitch_deg, yaw_deg))

    def request_message(self, time_s: float, message_id: int) -> list:
        """Ask the vehicle to send one message (MAV_CMD_REQUEST_MESSAGE, p1 its id)."""
        message = self._command_long(MAV_CMD_REQUEST_MESSAGE, float(message_id), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        return self._submit(time_s, MAV_CMD_REQUEST_MESSAGE, message)

    def _take_control_message(self) -> Any:
        return self._command_long(MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE, CONTROL_SELF, CONTROL_SELF,
                                  CONTROL_UNCHANGED, CONTROL_UNCHANGED, 0.0, 0.0, float(self.gimbal.gimbal_device_id))

    def _pitchyaw_message(self, pitch_deg: float, yaw_deg: float) -> Any:
        nan = float("nan")  # rates: unset
        return self._command_long(MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, float(pitch_deg), float(yaw_deg), nan, nan,
                                  float(GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME), 0.0,
                                  float(self.gimbal.gimbal_device_id))

    def _command_long(self, command: int, *params: float) -> Any:
        return self.mavlink.MAVLink_command_long_message(self.vehicle_sysid, MAV_COMP_ID_AUTOPILOT1, command, 0, *params)

    def on_gimbal_manager_status(self, msg: Any) -> None:
        """GIMBAL_MANAGER_STATUS from the vehicle: who controls the gimbal now."""
        self.gimbal.on_status(msg)

    def _mount_message(self, pitch_deg: float, yaw_deg: float, confirmation: int) -> Any:
        return self.mavlink.MAVLink_command_long_message(
            self.vehicle_sysid,
            MAV_COMP_ID_AUTOPILOT1,
            MAV_CMD_DO_MOUNT_CONTROL,
            confirmation,
            float(pitch_deg),
            0.0,
            float(yaw_deg),
            0.0,
            0.0,
            0.0,
            float(MAV_MOUNT_MODE_MAVLINK_TARGETING),
        )

    def _submit(self, time_s: float, command_id: int, message: Any) -> list:
        if not self.vehicle_alive(time_s):
            return []
        self._pending[command_id] = _Pending(message, time_s)
        self.stats.sent += 1
        return [message]

    def on_command_ack(self, ack: Any) -> None:
        """A COMMAND_ACK from the vehicle; one addressed to another component (a ground station's
        answer: the vehicle streams to every peer) is not ours."""
        target = (getattr(ack, "target_system", 0), getattr(ack, "target_component", 0))
        if target != (0, 0) and target != (self.vehicle_sysid, self.own_compid):
            return
        pending = self._pending.get(ack.command)
        if pending is None or ack.result == MAV_RESULT_IN_PROGRESS:
            return
        del self._pending[ack.command]
        if ack.result == MAV_RESULT_ACCEPTED:
            self.stats.accepted += 1
            return
        self.stats.refused += 1
        if ack.result == MAV_RESULT_DENIED and ack.command in GIMBAL_COMMANDS:
            self.gimbal.on_denied(ack.command)  # logged there, once per change
            return
        logger.warning("vehicle %d refused command %d: result %d", self.vehicle_sysid, ack.command, ack.result)

    def tick(self, time_s: float) -> list:
        """Resend commands whose ACK is overdue; report a vehicle that went silent."""
        if not self.vehicle_alive(time_s):
            if self._last_heartbeat_s is not None and not self._lost_reported:
                logger.error("vehicle %d lost: no heartbeat for %.1f s",
                             self.vehicle_sysid, time_s - self._last_heartbeat_s)
                self._lost_reported = True
            self._pending.clear()
            return []
        out = []
        for command_id, pending in list(self._pending.items()):
            if time_s - pending.sent_at_s < self.ack_timeout_s:
                continue
            if pending.retries >= self.max_retries:
                del self._pending[command_id]
                self.stats.timed_out += 1
                continue
            pending.retries += 1
            pending.sent_at_s = time_s
            if hasattr(pending.message, "confirmation"):
                pending.message.confirmation = pending.retries
            self.stats.retries += 1
            out.append(pending.message)
        return out
