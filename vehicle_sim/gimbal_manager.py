"""The vehicle's gimbal manager (MAVLink gimbal protocol v2): who may point the gimbal, and where to.

The gimbal protocol v2 (https://mavlink.io/en/services/gimbal_v2.html; the messages and commands
are in common.xml) puts a *gimbal manager* between the ground stations and a gimbal device.
ArduPilot 4.3+ and PX4 are the manager of a gimbal they drive themselves (a "non-MAVLink gimbal",
device id 1-6), and so is this vehicle for its one gimbal (device id
:data:`vehicle_sim.streams.GIMBAL_DEVICE_ID`). This module holds the manager's state and reads its
requests; it is pure (no messages, no node). :mod:`vehicle_sim.commands` and
:mod:`vehicle_sim.node` wire it to the wire, and every accepted pointing goes to the same gimbal
model as MAV_CMD_DO_MOUNT_CONTROL (``VehicleSim.command_mount``), so the limits and the slew are
the same.

**Control** (MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE: p1/p2 primary sysid/compid, p3/p4 secondary).
Each pair is a MAVLink component (sysid and compid 1-255), or one of the spec's codes, given in
both params of the pair: 0 nobody, -1 leave unchanged, -2 the sender itself, -3 nobody if the
sender is the one in control (else unchanged). A pair that mixes a code with an id, or is out of
range or not an integer, is refused. Anyone may configure, as in ArduPilot: a ground station takes
control from the tracker by naming itself primary; a polite client (the tracker) does not take
control from someone else.

**Pointing** (DO_GIMBAL_MANAGER_PITCHYAW, GIMBAL_MANAGER_SET_ATTITUDE, and DO_MOUNT_CONTROL) is
accepted from anyone while nobody holds primary control (as ArduPilot, so a vehicle nobody
configured behaves as before the manager existed), and otherwise only from the primary or the
secondary controller (the latest request wins). Angles:

* pitch is always in the earth frame (about the horizon, positive up), as ArduPilot's;
* yaw is in the vehicle frame with GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME, in the earth frame
  (from North) with GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME; with neither, GIMBAL_MANAGER_FLAGS_YAW_LOCK
  means earth frame (the spec's rule for older senders). Both frame flags at once are refused. The
  gimbal holds yaw in the vehicle frame only: an earth-frame yaw is converted once, with the
  vehicle's yaw estimate at the instant of the request, and then turns with the vehicle (so
  GIMBAL_MANAGER_INFORMATION does not claim HAS_YAW_LOCK);
* |pitch| <= 90 deg and |yaw| <= 360 deg, the range DO_MOUNT_CONTROL accepts; within it the
  gimbal model clips to its own limits (``[gimbal]`` of the scenario), as for the mount command;
* rates (DO_GIMBAL_MANAGER_PITCHYAW p3/p4, SET_ATTITUDE angular velocities) must be NaN: the gimbal
  slews at its fixed rate (SIM_GIMBAL_RATE) and has no rate control; RETRACT and NEUTRAL are not
  available. Both angles are needed (NaN angles, "unset", are refused), except that a
  SET_ATTITUDE with every field NaN changes nothing.

Every refusal is a :class:`GimbalRequestError` whose message says what to fix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mission.frames import quaternion_to_euler, wrap_pi

GIMBAL_MANAGER_FLAGS_RETRACT = 1
GIMBAL_MANAGER_FLAGS_NEUTRAL = 2
GIMBAL_MANAGER_FLAGS_YAW_LOCK = 16
GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME = 32
GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME = 64

KEEP, SENDER, RELEASE = -1, -2, -3
"""The spec's codes in a DO_GIMBAL_MANAGER_CONFIGURE pair (0 is "nobody")."""

MAX_PITCH_DEG = 90.0
MAX_YAW_DEG = 360.0
QUATERNION_NORM_TOLERANCE = 0.1


@dataclass(frozen=True)
class Controller:
    """A MAVLink component that controls the gimbal; (0, 0) is nobody."""

    sysid: int
    compid: int


NOBODY = Controller(0, 0)


@dataclass(frozen=True)
class MountTarget:
    """Where to point, in DO_MOUNT_CONTROL's convention: earth-frame pitch, body-frame yaw (rad)."""

    pitch_rad: float
    yaw_rad: float


class GimbalRequestError(ValueError):
    """A gimbal request the manager refuses (MAV_RESULT_DENIED); the message says why."""


class GimbalManager:
    """Primary and secondary control of the one gimbal; see the module docstring."""

    def __init__(self, gimbal_device_id: int) -> None:
        self.gimbal_device_id = int(gimbal_device_id)
        self.primary = NOBODY
        self.secondary = NOBODY

    # ---- control
    def may_point(self, sender: Controller) -> bool:
        """Whether a pointing request from ``sender`` is obeyed."""
        return self.primary == NOBODY or sender in (self.primary, self.secondary)

    def configure(self, sender: Controller, params: tuple[float, float, float, float],
                  device_id: float) -> bool:
        """DO_GIMBAL_MANAGER_CONFIGURE p1-p4 and p7; returns whether the control changed."""
        self.check_device(device_id)
        primary = self._controller_after(self.primary, params[0], params[1], sender, "primary")
        secondary = self._controller_after(self.secondary, params[2], params[3], sender, "secondary")
        changed = (primary, secondary) != (self.primary, self.secondary)
        self.primary, self.secondary = primary, secondary
        return changed

    @staticmethod
    def _controller_after(current: Controller, sysid_param: float, compid_param: float,
                          sender: Controller, role: str) -> Controller:
        """The controller of one role after a configure pair (sysid param, compid param)."""
        sysid, compid = _integer(sysid_param, f"{role} sysid"), _integer(compid_param, f"{role} compid")
        if sysid < 0 or compid < 0:
            if sysid != compid or sysid not in (KEEP, SENDER, RELEASE):
                raise GimbalRequestError(f"{role} control ({sysid}, {compid}): a code (-1, -2 or -3) "
                                         f"goes in both the sysid and the compid")
            if sysid == KEEP:
                return current
            if sysid == SENDER:
                return sender
            return NOBODY if current == sender else current  # RELEASE: only by the one in control
        if (sysid, compid) == (0, 0):
            return NOBODY
        if not (1 <= sysid <= 255 and 1 <= compid <= 255):
            raise GimbalRequestError(f"{role} control ({sysid}, {compid}) is not a MAVLink component "
                                     f"(sysid and compid 1-255, or 0, 0 for nobody)")
        return Controller(sysid, compid)

    def check_device(self, device_id: float) -> None:
        """A gimbal device id must be 0 (all gimbals) or ours."""
        device = _integer(device_id, "gimbal device id")
        if device not in (0, self.gimbal_device_id):
            raise GimbalRequestError(f"no gimbal device {device} (this vehicle has device "
                                     f"{self.gimbal_device_id}; 0 addresses all)")

    # ---- pointing
    def pitchyaw_target(self, pitch_deg: float, yaw_deg: float, pitch_rate_dps: float,
                        yaw_rate_dps: float, flags: float, device_id: float,
                        vehicle_yaw_rad: float) -> MountTarget:
        """DO_GIMBAL_MANAGER_PITCHYAW p1-p5 and p7 as a mount target."""
        self.check_device(device_id)
        earth_yaw = _yaw_in_earth_frame(flags)
        _check_no_rates(pitch_rate_dps, yaw_rate_dps)
        if not (math.isfinite(pitch_deg) and math.isfinite(yaw_deg)):
            raise GimbalRequestError(f"pitch {pitch_deg} and yaw {yaw_deg} deg must both be given "
                                     f"(finite): unset angles are not supported")
        if abs(pitch_deg) > MAX_PITCH_DEG or abs(yaw_deg) > MAX_YAW_DEG:
            raise GimbalRequestError(f"pitch {pitch_deg:g} / yaw {yaw_deg:g} deg out of range "
                                     f"(|pitch| <= 90, |yaw| <= 360)")
        return _mount_target(math.radians(pitch_deg), math.radians(yaw_deg), earth_yaw, vehicle_yaw_rad)

    def set_attitude_target(self, q: tuple[float, float, float, float], angular_velocity_rps: tuple[float, ...],
                            flags: float, device_id: float, vehicle_yaw_rad: float) -> MountTarget | None:
        """GIMBAL_MANAGER_SET_ATTITUDE as a mount target; None when every field is NaN (no change).

        The quaternion (w, x, y, z) is in GIMBAL_DEVICE_ATTITUDE_STATUS's convention: its pitch
        about the horizon, its yaw in the frame the flags say; its roll is ignored (no roll axis).
        """
        self.check_device(device_id)
        earth_yaw = _yaw_in_earth_frame(flags)
        q = tuple(float(c) for c in q)
        if all(math.isnan(c) for c in q + tuple(angular_velocity_rps)):
            return None
        _check_no_rates(*angular_velocity_rps)
        norm = math.sqrt(sum(c * c for c in q)) if all(math.isfinite(c) for c in q) else math.nan
        if not abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE:
            raise GimbalRequestError(f"quaternion {q} is not a unit quaternion")
        _, pitch_rad, yaw_rad = quaternion_to_euler(q)
        return _mount_target(pitch_rad, yaw_rad, earth_yaw, vehicle_yaw_rad)


def _integer(value: float, name: str) -> int:
    if not (math.isfinite(value) and value == int(value)):
        raise GimbalRequestError(f"{name} {value} is not an integer")
    return int(value)


def _yaw_in_earth_frame(flags: float) -> bool:
    """Whether GIMBAL_MANAGER_FLAGS put the yaw in the earth frame (see the module docstring)."""
    bits = _integer(flags, "gimbal manager flags")
    if not 0 <= bits < 2**32:
        raise GimbalRequestError(f"gimbal manager flags {bits} are not a uint32 bitmask")
    if bits & (GIMBAL_MANAGER_FLAGS_RETRACT | GIMBAL_MANAGER_FLAGS_NEUTRAL):
        raise GimbalRequestError("RETRACT and NEUTRAL are not available on this gimbal")
    vehicle = bool(bits & GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME)
    earth = bool(bits & GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME)
    if vehicle and earth:
        raise GimbalRequestError("yaw cannot be in both the vehicle and the earth frame")
    return earth or (not vehicle and bool(bits & GIMBAL_MANAGER_FLAGS_YAW_LOCK))


def _check_no_rates(*rates: float) -> None:
    if not all(math.isnan(r) for r in rates):
        raise GimbalRequestError(f"rates {rates} must be NaN: the gimbal slews at SIM_GIMBAL_RATE "
                                 f"and has no rate control")


def _mount_target(pitch_rad: float, yaw_rad: float, earth_yaw: bool, vehicle_yaw_rad: float) -> MountTarget:
    """Earth-frame yaw becomes body-frame yaw with the vehicle's yaw at this instant."""
    return MountTarget(pitch_rad, wrap_pi(yaw_rad - vehicle_yaw_rad) if earth_yaw else yaw_rad)
