"""Whether the tracker may point its vehicle's gimbal: gimbal protocol v2 arbitration, tracker side.

The vehicle is a MAVLink gimbal manager (:mod:`vehicle_sim.gimbal_manager`,
https://mavlink.io/en/services/gimbal_v2.html): while a ground station holds *primary control*
of the gimbal, it refuses everyone else's pointing. The tracker learns who is in control from
GIMBAL_MANAGER_STATUS (streamed by the vehicle, and sent at once when the control changes) and
from a MAV_RESULT_DENIED answer to one of its gimbal commands. It never fights for control:

* it points only while nobody else holds primary control (free, its own, or it is the secondary
  controller) and no gimbal command was DENIED since the last status;
* after a refusal it sends no pointing command until a status shows the control free or its own
  again; each refusal is counted, and each change of state is logged once.

The two ways of pointing (``cooptrack tracker --gimbal-protocol``):

* ``mount`` (the default): MAV_CMD_DO_MOUNT_CONTROL from the start, as before the vehicle had a
  gimbal manager (a vehicle that sends no GIMBAL_MANAGER_STATUS is pointed as always);
* ``v2``: waits for the first GIMBAL_MANAGER_STATUS; while nobody holds primary control it takes
  it with MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE (-2: itself), then points with
  MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW (:mod:`gcs.vehicle_client`).

:meth:`GimbalArbiter.state` is what TRACKER_STATUS reports (``gimbal_control``, with
``gimbal_commands_refused``).
"""

from __future__ import annotations

import enum
import logging
from dataclasses import dataclass

from protocol.messages import GimbalControl

logger = logging.getLogger(__name__)

NOBODY = (0, 0)


class GimbalProtocol(enum.Enum):
    """How the tracker points its gimbal."""

    MOUNT = "mount"  #: MAV_CMD_DO_MOUNT_CONTROL (deprecated in common.xml, kept as the default)
    V2 = "v2"  #: the gimbal manager's MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE and _PITCHYAW


@dataclass
class GimbalArbiter:
    """The tracker's knowledge of the gimbal's control; ``own`` is the tracker's (sysid, compid)."""

    protocol: GimbalProtocol
    own: tuple[int, int]
    vehicle_sysid: int
    primary: tuple[int, int] | None = None  #: from the latest GIMBAL_MANAGER_STATUS; None: none yet
    secondary: tuple[int, int] = NOBODY
    gimbal_device_id: int = 0  #: the manager's device (0, "all", until a status names it)
    denied_since_status: bool = False
    commands_refused: int = 0
    _logged_state: GimbalControl | None = None

    def state(self) -> GimbalControl:
        """What TRACKER_STATUS reports; see :class:`protocol.messages.GimbalControl`."""
        if self.denied_since_status or not self._control_allowed():
            return GimbalControl.REFUSED
        if self.protocol is GimbalProtocol.MOUNT:
            return GimbalControl.MOUNT
        return GimbalControl.WAITING if self.primary is None else GimbalControl.IN_CONTROL

    def may_point(self) -> bool:
        return self.state() in (GimbalControl.MOUNT, GimbalControl.IN_CONTROL)

    def must_take_control(self) -> bool:
        """v2: nobody holds primary control, so the tracker takes it before pointing."""
        return self.protocol is GimbalProtocol.V2 and self.primary == NOBODY

    def _control_allowed(self) -> bool:
        return self.primary in (None, NOBODY, self.own) or self.secondary == self.own

    # ---- what the vehicle says
    def on_status(self, msg) -> None:
        """A GIMBAL_MANAGER_STATUS from the vehicle."""
        self.primary = (int(msg.primary_control_sysid), int(msg.primary_control_compid))
        self.secondary = (int(msg.secondary_control_sysid), int(msg.secondary_control_compid))
        self.gimbal_device_id = int(msg.gimbal_device_id)
        self.denied_since_status = False
        self._log_change()

    def on_denied(self, command: int) -> None:
        """The vehicle answered one of the gimbal commands with MAV_RESULT_DENIED."""
        self.commands_refused += 1
        self.denied_since_status = True
        self._log_change(f" (command {command} DENIED)")

    def _log_change(self, detail: str = "") -> None:
        state = self.state()
        if state is self._logged_state:
            return
        self._logged_state = state
        if state is GimbalControl.REFUSED:
            holder = "unknown" if self.primary is None else f"{self.primary[0]}/{self.primary[1]}"
            logger.warning("vehicle %d refuses our gimbal pointing%s; primary control: %s; not pointing "
                           "until the control is free or ours", self.vehicle_sysid, detail, holder)
        else:
            logger.info("vehicle %d: gimbal control %s", self.vehicle_sysid, state.name.lower())
