"""The vehicle's static information and its parameter set (helpers of :mod:`vehicle_sim.node`).

* Default stream intervals, grouped like ArduPilot's ``SR0_*`` stream-rate parameters (Hz):

  ==============  ==========================================================  ===================
  parameter       messages                                                    default
  ==============  ==========================================================  ===================
  SR0_POSITION    GLOBAL_POSITION_INT, GIMBAL_DEVICE_ATTITUDE_STATUS,         telemetry rate (10)
                  MOUNT_STATUS (the pose a tracker needs at each capture)
  SR0_EXTRA1      ATTITUDE                                                    telemetry rate (10)
  SR0_EXT_STAT    SYS_STATUS, GPS_RAW_INT                                     1
  SR0_EXTRA2      VFR_HUD                                                     1
  SR0_EXTRA3      SYSTEM_TIME, GIMBAL_MANAGER_STATUS                          1
  ==============  ==========================================================  ===================

  HEARTBEAT is always 1 Hz. Setting an SR0 parameter sets every message of its group; a later
  SET_MESSAGE_INTERVAL overrides one message (as in ArduPilot). 0 Hz disables the group.
  GIMBAL_MANAGER_STATUS is also sent at once when the control changes (as ArduPilot does), and
  ground stations that want it faster set its interval (QGroundControl does).
* Requested messages: AUTOPILOT_VERSION, HOME_POSITION (the scenario origin on the ground),
  CAMERA_INFORMATION, GIMBAL_MANAGER_INFORMATION and the latest value of any stream.
* GIMBAL_MANAGER_INFORMATION (gimbal protocol v2, :mod:`vehicle_sim.gimbal_manager`): device id
  :data:`vehicle_sim.streams.GIMBAL_DEVICE_ID`, the ``[gimbal]`` limits in rad (pitch = elevation,
  yaw = azimuth, both body-relative; no roll), and the capabilities: pitch and yaw axes, pitch
  held about the horizon (HAS_PITCH_LOCK), yaw following the vehicle (HAS_YAW_FOLLOW), and
  SUPPORTS_INFINITE_YAW when the azimuth range is a full turn. Not HAS_YAW_LOCK: an earth-frame yaw
  is converted once, not held.
* CAMERA_INFORMATION: the scenario's pinhole camera, with a documented sensor: a 1/3-inch sensor,
  4.8 mm wide (the common size for small EO gimbal cameras), square pixels; the focal length in mm
  is ``f_px * 4.8 mm / W`` with ``f_px = (W/2) / tan(FOV/2)`` (6.6 mm for the default 640 px, 40 deg).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from protocol import units
from mission.frames import focal_length_px
from vehicle_sim.params import ParamSpec, ParamTable
from mission.scenario import AIRSPEED_RANGE_MPS, GIMBAL_RATE_RANGE_DPS, GRAVITY_MPS2

if TYPE_CHECKING:  # pragma: no cover
    from vehicle_sim.node import VehicleNode

SENSOR_WIDTH_MM = 4.8  #: 1/3-inch sensor
FLIGHT_SW_VERSION = (0, 1, 0)  #: cooptrack's own version (this is not ArduPilot firmware)
LOITER_MARGIN = 1.2  #: loiter radius >= 1.2 x minimum turn radius (the scenario's rule)


def _padded(text: str, length: int) -> list[int]:
    data = text.encode("ascii")[:length]
    return list(data) + [0] * (length - len(data))


class NodeInfo:
    """Stream groups and requestable messages of one node."""

    def __init__(self, node: VehicleNode) -> None:
        self.node = node
        m = node.m
        self.groups: dict[str, tuple[int, ...]] = {
            "SR0_POSITION": (m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, m.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS,
                             m.MAVLINK_MSG_ID_MOUNT_STATUS),
            "SR0_EXTRA1": (m.MAVLINK_MSG_ID_ATTITUDE,),
            "SR0_EXT_STAT": (m.MAVLINK_MSG_ID_SYS_STATUS, m.MAVLINK_MSG_ID_GPS_RAW_INT),
            "SR0_EXTRA2": (m.MAVLINK_MSG_ID_VFR_HUD,),
            "SR0_EXTRA3": (m.MAVLINK_MSG_ID_SYSTEM_TIME, m.MAVLINK_MSG_ID_GIMBAL_MANAGER_STATUS),
        }
        rate = node.scenario.sim.telemetry_rate_hz
        self.default_rates_hz = {
            "SR0_POSITION": rate, "SR0_EXTRA1": rate,
            "SR0_EXT_STAT": min(1.0, rate), "SR0_EXTRA2": min(1.0, rate), "SR0_EXTRA3": min(1.0, rate),
        }

    def default_intervals_s(self) -> dict[int, float | None]:
        rate = self.node.scenario.sim.telemetry_rate_hz
        out: dict[int, float | None] = {self.node.m.MAVLINK_MSG_ID_HEARTBEAT: max(1.0, 1.0 / rate)}
        for group, ids in self.groups.items():
            for msg_id in ids:
                out[msg_id] = 1.0 / self.default_rates_hz[group]
        return out

    def set_group_rate(self, group: str, rate_hz: float) -> None:
        node = self.node
        for msg_id in self.groups[group]:
            node.streams.set_interval(msg_id, None if rate_hz == 0.0 else 1.0 / rate_hz)

    # ---- requested messages
    def build(self, msg_id: int, t_s: float) -> Any | None:
        node, m = self.node, self.node.m
        if msg_id == m.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self.autopilot_version()
        if msg_id == m.MAVLINK_MSG_ID_HOME_POSITION:
            return self.home_position(t_s)
        if msg_id == m.MAVLINK_MSG_ID_CAMERA_INFORMATION:
            return self.camera_information(t_s)
        if msg_id == m.MAVLINK_MSG_ID_GIMBAL_MANAGER_INFORMATION:
            return self.gimbal_manager_information(t_s)
        if msg_id in node.streams and node.last_sample is not None:
            return node.stream_message(msg_id, node.last_sample)
        return None

    def autopilot_version(self) -> Any:
        m = self.node.m
        capabilities = (
            m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | m.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | m.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        )
        major, minor, patch = FLIGHT_SW_VERSION
        version = (major << 24) | (minor << 16) | (patch << 8) | m.FIRMWARE_VERSION_TYPE_DEV
        return m.MAVLink_autopilot_version_message(
            capabilities, version, 0, 0, 0, _padded("cooptrak", 8), [0] * 8, [0] * 8, 0, 0,
            self.node.sysid, [0] * 18,
        )

    def home_position(self, t_s: float) -> Any:
        o = self.node.origin
        return self.node.m.MAVLink_home_position_message(
            units.deg_to_e7(o.lat_deg), units.deg_to_e7(o.lon_deg), units.m_to_mm(o.alt_m),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, units.s_to_us(max(0.0, t_s)),
        )

    def camera_information(self, t_s: float) -> Any:
        cam = self.node.scenario.camera
        f_px = focal_length_px(cam.image_width_px, math.radians(cam.fov_deg))
        mm_per_px = SENSOR_WIDTH_MM / cam.image_width_px
        return self.node.m.MAVLink_camera_information_message(
            int(round(max(0.0, t_s) * 1000.0)), _padded("cooptrack", 32), _padded("simulated pinhole", 32),
            0, f_px * mm_per_px, SENSOR_WIDTH_MM, cam.image_height_px * mm_per_px,
            cam.image_width_px, cam.image_height_px, 0, 0, 0, b"", 1, 1,
        )

    def gimbal_manager_information(self, t_s: float) -> Any:
        m, node = self.node.m, self.node
        g = node.sim.gimbal
        cap_flags = (m.GIMBAL_MANAGER_CAP_FLAGS_HAS_PITCH_AXIS | m.GIMBAL_MANAGER_CAP_FLAGS_HAS_PITCH_LOCK
                     | m.GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_AXIS | m.GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_FOLLOW)
        if g.continuous_az:
            cap_flags |= m.GIMBAL_MANAGER_CAP_FLAGS_SUPPORTS_INFINITE_YAW
        return m.MAVLink_gimbal_manager_information_message(
            int(round(max(0.0, t_s) * 1000.0)), cap_flags, node.gimbal_manager.gimbal_device_id,
            0.0, 0.0, g.el_min_rad, g.el_max_rad, g.az_min_rad, g.az_max_rad,
        )


def build_params(node: VehicleNode) -> ParamTable:
    """The parameter table of a node, wired to its effects."""
    sim, sc, info = node.sim, node.scenario, node.info
    bank_rad = math.radians(sc.uavs.max_bank_deg)

    def min_turn_radius_m(airspeed_mps: float) -> float:
        return airspeed_mps**2 / (GRAVITY_MPS2 * math.tan(bank_rad))

    def check_airspeed(v: float) -> str | None:
        need = LOITER_MARGIN * min_turn_radius_m(v)
        if sim.airframe.config.loiter_radius_m < need:
            return f"{v:g} m/s needs WP_LOITER_RAD >= {need:.1f} m"
        if sim.airframe.radius_m < min_turn_radius_m(v):
            return f"{v:g} m/s cannot hold the current {sim.airframe.radius_m:g} m orbit"
        return None

    def check_radius(r: float) -> str | None:
        need = LOITER_MARGIN * min_turn_radius_m(sim.airframe.config.airspeed_mps)
        return None if r >= need else f"{r:g} m is below 1.2 x the minimum turn radius ({need:.1f} m)"

    g = sc.gimbal
    rate = sc.sim.telemetry_rate_hz
    specs = [
        ParamSpec("SYSID_THISMAV", "", float(node.sysid), float(node.sysid), float(node.sysid),
                  "MAVLink system id (read-only: set on the command line)"),
        ParamSpec("AIRSPEED_CRUISE", "m/s", sc.uavs.airspeed_mps, *AIRSPEED_RANGE_MPS,
                  "cruise airspeed, held constant", apply=sim.airframe.set_airspeed, check=check_airspeed),
        ParamSpec("WP_LOITER_RAD", "m", sc.uavs.loiter_radius_m, 1.0, 32767.0,
                  "default loiter radius (reposition with p3 = 0, LOITER, failsafe)",
                  apply=node.set_default_loiter_radius, check=check_radius),
        ParamSpec("ROLL_LIMIT_DEG", "deg", sc.uavs.max_bank_deg, sc.uavs.max_bank_deg, sc.uavs.max_bank_deg,
                  "bank limit (read-only: fixed by the scenario)"),
        ParamSpec("SIM_GIMBAL_RATE", "deg/s", g.max_rate_dps, *GIMBAL_RATE_RANGE_DPS,
                  "gimbal slew rate limit per axis", apply=sim.gimbal.set_max_rate_dps),
        ParamSpec("MNT1_PITCH_MIN", "deg", g.el_min_deg, g.el_min_deg, g.el_min_deg, "gimbal limit (read-only)"),
        ParamSpec("MNT1_PITCH_MAX", "deg", g.el_max_deg, g.el_max_deg, g.el_max_deg, "gimbal limit (read-only)"),
        ParamSpec("MNT1_YAW_MIN", "deg", g.az_min_deg, g.az_min_deg, g.az_min_deg, "gimbal limit (read-only)"),
        ParamSpec("MNT1_YAW_MAX", "deg", g.az_max_deg, g.az_max_deg, g.az_max_deg, "gimbal limit (read-only)"),
    ]
    for group, default_hz in info.default_rates_hz.items():
        specs.append(ParamSpec(
            group, "Hz", default_hz, 0.0, rate, f"stream rate of {group[4:]} messages (0 = off)",
            apply=lambda hz, group=group: info.set_group_rate(group, hz),
        ))
    return ParamTable(specs)
