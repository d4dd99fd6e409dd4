"""The vehicle's telemetry streams: what ArduPlane SITL sends, built from simulator samples.

Two parts, both pure:

* :class:`StreamSchedule`: per-message intervals (SET_MESSAGE_INTERVAL, ``SR0_*`` parameters) and
  which streams are due at a telemetry sample instant. Streams are emitted only at sample instants
  (``k / sim.telemetry_rate_hz``), so no stream is faster than the telemetry rate; a stream with a
  period of N samples is sent at every Nth sample starting at t = 0 (due times advance by the
  interval from the first emission, without drift).
* :class:`TelemetryBuilder`: one pymavlink message per stream from a
  :class:`~vehicle_sim.sim.TelemetrySample`. Everything sent comes from the REPORTED pose
  (navigation errors included); truth goes only to :meth:`TelemetryBuilder.sim_state` (truth log).

Conventions (docs/architecture.md#frames-and-units, #vehicle-conventions): local NED about the
scenario origin; home is the origin on the ground (down = 0), so ``relative_alt`` is ``-down``. The
scenario origin altitude is used as both the ellipsoidal and the mean-sea-level height (no geoid
model: they differ by a constant, which does not matter to a local simulation).

The gimbal is reported twice. GIMBAL_DEVICE_ATTITUDE_STATUS carries the camera's full attitude as
the standard defines it (:mod:`mission.gimbal_attitude`): the quaternion of the gimbal's axes in
the vehicle frame, GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME, built from the reported body attitude
and gimbal angles (:meth:`vehicle_sim.pose.Pose.rot_vehicle_from_gimbal`): a pan-tilt on a banked
aircraft reports the bank as the camera's roll, a three-axis gimbal roll 0. MOUNT_STATUS keeps
ArduPilot's mount convention, earth-frame pitch and body-frame yaw of the optical axis
(:func:`mission.frames.body_to_mount_angles`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from protocol import units
from protocol.units import GeoOrigin
from mission import frames
from mission.gimbal_attitude import vehicle_frame_quaternion
from vehicle_sim.gimbal_manager import Controller
from vehicle_sim.pose import Pose
from mission.scenario import GRAVITY_MPS2, Scenario
from vehicle_sim.sim import TelemetrySample

_EPS_S = 1e-6
UINT16_MAX = 65535
GIMBAL_DEVICE_ID = 1  #: the one gimbal, driven by the autopilot (a "non-MAVLink gimbal", ids 1-6)
SATELLITES_VISIBLE = 12  #: constant; the GPS model has no constellation


@dataclass
class _Stream:
    msg_id: int
    default_interval_s: float | None  #: None: off by default
    interval_s: float | None  #: None: disabled
    next_due_s: float | None = 0.0  #: None: restarted, due at the next sample


class StreamSchedule:
    """Intervals of the periodic messages and their due times (see the module docstring)."""

    def __init__(self, defaults_s: dict[int, float | None], sample_period_s: float) -> None:
        if not sample_period_s > 0.0:
            raise ValueError(f"sample period must be > 0 s, got {sample_period_s}")
        self.sample_period_s = float(sample_period_s)
        self._streams = {i: _Stream(i, d, d) for i, d in defaults_s.items()}

    def __contains__(self, msg_id: int) -> bool:
        return msg_id in self._streams

    @property
    def msg_ids(self) -> list[int]:
        return list(self._streams)

    def interval_s(self, msg_id: int) -> float | None:
        """Current interval (s), None if disabled; KeyError if not a stream."""
        return self._streams[msg_id].interval_s

    def set_interval(self, msg_id: int, interval_s: float | None) -> None:
        """New interval (None disables); the stream restarts at the next sample instant.

        Raises ValueError for an interval shorter than the sample period (cannot be honoured).
        """
        stream = self._streams[msg_id]
        if interval_s is not None and interval_s < self.sample_period_s - _EPS_S:
            raise ValueError(
                f"interval {interval_s:g} s is shorter than the telemetry period {self.sample_period_s:g} s"
            )
        stream.interval_s = interval_s
        stream.next_due_s = None

    def reset(self, msg_id: int) -> None:
        """Back to the default interval."""
        self.set_interval(msg_id, self._streams[msg_id].default_interval_s)

    def due(self, t_s: float) -> list[int]:
        """Streams to send at sample instant ``t_s`` (advances their due times)."""
        out = []
        for stream in self._streams.values():
            if stream.interval_s is None:
                continue
            if stream.next_due_s is not None and t_s + _EPS_S < stream.next_due_s:
                continue
            out.append(stream.msg_id)
            if stream.next_due_s is None:  # restarted: the period counts from this sample
                stream.next_due_s = t_s
            stream.next_due_s += stream.interval_s
            if stream.next_due_s <= t_s + _EPS_S:  # fell behind: no burst
                stream.next_due_s = t_s + stream.interval_s
        return out


def _cdeg_heading(yaw_rad: float) -> int:
    """Heading 0..35999 cdeg."""
    return units.deg_to_cdeg(math.degrees(yaw_rad) % 360.0) % 36000


def _clamp_int(value: float, lo: int, hi: int) -> int:
    """``value`` rounded to the nearest integer (halves to even), clamped to [lo, hi] (lo <= hi)."""
    rounded = round(value)
    return lo if rounded < lo else hi if rounded > hi else int(rounded)


def mount_angles(pose: Pose) -> tuple[float, float]:
    """(earth-frame pitch, body-frame yaw) in rad of a pose's optical axis (ArduPilot mount
    convention), from its gimbal angles on the gimbal's platform (the body, or level)."""
    roll, pitch = pose.platform_roll_pitch_rad
    return frames.body_to_mount_angles(pose.gimbal_az_rad, pose.gimbal_el_rad, roll, pitch)


class TelemetryBuilder:
    """Builds the stream messages of one vehicle (pymavlink message objects, not yet encoded)."""

    def __init__(self, mavlink: ModuleType, scenario: Scenario, origin: GeoOrigin) -> None:
        self.m = mavlink
        self.scenario = scenario
        self.origin = origin
        nav = scenario.navigation
        self.h_acc_mm = units.m_to_mm(math.hypot(nav.gps_markov_sigma_ne_m, nav.gps_white_sigma_ne_m))
        self.v_acc_mm = units.m_to_mm(math.hypot(nav.gps_markov_sigma_d_m, nav.gps_white_sigma_d_m))
        self.vel_acc_mm_s = units.m_to_mm(nav.gps_velocity_sigma_mps)
        # The streams of one sample share its reported pose: its geodetic position and mount
        # angles are kept for the latest pose (poses are immutable, so identity means equal).
        self._geodetic_of: tuple[Pose, tuple[int, int, int, int]] | None = None
        self._mount_of: tuple[Pose, tuple[float, float]] | None = None

    # ---- identity
    def heartbeat(self, custom_mode: int) -> Any:
        m = self.m
        base_mode = (
            m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | m.MAV_MODE_FLAG_GUIDED_ENABLED
            | m.MAV_MODE_FLAG_STABILIZE_ENABLED
            | m.MAV_MODE_FLAG_SAFETY_ARMED
        )
        return m.MAVLink_heartbeat_message(
            m.MAV_TYPE_FIXED_WING, m.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode, int(custom_mode),
            m.MAV_STATE_ACTIVE, 3,
        )

    def sys_status(self, errors_comm: int) -> Any:
        m = self.m
        sensors = (
            m.MAV_SYS_STATUS_SENSOR_3D_GYRO
            | m.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | m.MAV_SYS_STATUS_SENSOR_3D_MAG
            | m.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | m.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
            | m.MAV_SYS_STATUS_SENSOR_GPS
            | m.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | m.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | m.MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | m.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | m.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | m.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
            | m.MAV_SYS_STATUS_AHRS
        )
        # Like ArduPilot: no fence is configured, so GEOFENCE is neither present nor enabled but
        # healthy (not breached). No battery model: voltage UINT16_MAX, current -1 and remaining
        # -1 mean "not sent".
        health = sensors | m.MAV_SYS_STATUS_GEOFENCE
        return m.MAVLink_sys_status_message(
            sensors, sensors, health, 0, UINT16_MAX, -1, -1, 0, _clamp_int(errors_comm, 0, UINT16_MAX),
            0, 0, 0, 0, 0, 0, 0,
        )

    def system_time(self, t_s: float, boot_unix_time_s: float | None) -> Any:
        unix_us = 0 if boot_unix_time_s is None else units.s_to_us(boot_unix_time_s + t_s)
        return self.m.MAVLink_system_time_message(unix_us, self._ms(t_s))

    # ---- navigation (reported)
    @staticmethod
    def _ms(t_s: float) -> int:
        return _clamp_int(t_s * 1000.0, 0, 2**32 - 1)

    def _geodetic(self, pose: Pose) -> tuple[int, int, int, int]:
        """(lat degE7, lon degE7, alt AMSL mm, alt above home mm) of a pose's position."""
        if self._geodetic_of is None or self._geodetic_of[0] is not pose:
            p_ned_m = pose.p_ned_m
            lat, lon, alt = self.origin.to_geodetic(p_ned_m)
            geodetic = units.deg_to_e7(lat), units.deg_to_e7(lon), units.m_to_mm(alt), units.m_to_mm(-p_ned_m[2])
            self._geodetic_of = (pose, geodetic)
        return self._geodetic_of[1]

    def _mount_angles(self, pose: Pose) -> tuple[float, float]:
        """:func:`mount_angles` of a pose."""
        if self._mount_of is None or self._mount_of[0] is not pose:
            self._mount_of = (pose, mount_angles(pose))
        return self._mount_of[1]

    def global_position_int(self, s: TelemetrySample) -> Any:
        pose, v = s.reported_pose, s.reported_velocity_ned_mps
        lat, lon, alt_mm, rel_mm = self._geodetic(pose)
        # cm/s, from Python floats: rounding a numpy scalar costs several times more (same value)
        vn, ve, vd = v.tolist()
        return self.m.MAVLink_global_position_int_message(
            self._ms(s.time_s), lat, lon, alt_mm, rel_mm, _clamp_int(vn * 100.0, -32768, 32767),
            _clamp_int(ve * 100.0, -32768, 32767), _clamp_int(vd * 100.0, -32768, 32767),
            _cdeg_heading(pose.yaw_rad),
        )

    def gps_raw_int(self, s: TelemetrySample) -> Any:
        m = self.m
        pose, v = s.reported_pose, s.reported_velocity_ned_mps
        lat, lon, alt_mm, _ = self._geodetic(pose)
        ground_speed = math.hypot(v[0], v[1])
        # eph/epv (DOP) are not modelled: UINT16_MAX = unknown; h_acc/v_acc are the model's sigmas.
        return m.MAVLink_gps_raw_int_message(
            units.s_to_us(s.time_s), m.GPS_FIX_TYPE_3D_FIX, lat, lon, alt_mm, UINT16_MAX, UINT16_MAX,
            _clamp_int(ground_speed * 100.0, 0, UINT16_MAX - 1),
            _cdeg_heading(math.atan2(v[1], v[0])), SATELLITES_VISIBLE, alt_mm,
            self.h_acc_mm, self.v_acc_mm, self.vel_acc_mm_s, 0, 0,
        )

    def attitude(self, s: TelemetrySample) -> Any:
        pose = s.reported_pose
        # Rates are the true coordinated-turn kinematics (no gyro model): psi' = g tan(phi) / Va.
        yaw_rate = GRAVITY_MPS2 * math.tan(s.true_pose.roll_rad) / max(s.airspeed_mps, 1e-6)
        return self.m.MAVLink_attitude_message(
            self._ms(s.time_s), pose.roll_rad, pose.pitch_rad, pose.yaw_rad, 0.0, 0.0, yaw_rate
        )

    def vfr_hud(self, s: TelemetrySample) -> Any:
        pose, v = s.reported_pose, s.reported_velocity_ned_mps
        _, _, alt_mm, _ = self._geodetic(pose)
        heading_deg = int(math.degrees(pose.yaw_rad) % 360.0) % 360
        # throttle is not modelled: ArduPlane cruise throttle is 45 % by default (TRIM_THROTTLE).
        return self.m.MAVLink_vfr_hud_message(
            s.airspeed_mps, math.hypot(v[0], v[1]), heading_deg, 45, alt_mm / 1000.0, -float(v[2])
        )

    # ---- gimbal
    def gimbal_device_attitude_status(self, t_s: float, pose: Pose) -> Any:
        """The camera's attitude in the vehicle frame (module docstring); delta_yaw is the yaw
        that turns it into the earth frame, the pose's."""
        m = self.m
        q = vehicle_frame_quaternion(pose.rot_vehicle_from_gimbal())
        nan = float("nan")
        return m.MAVLink_gimbal_device_attitude_status_message(
            0, 0, self._ms(t_s), m.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME, list(q),
            nan, nan, nan, 0, float(pose.yaw_rad), nan, GIMBAL_DEVICE_ID,
        )

    def gimbal_manager_status(self, t_s: float, gimbal_device_id: int, primary: Controller,
                              secondary: Controller) -> Any:
        """GIMBAL_MANAGER_STATUS (:mod:`vehicle_sim.gimbal_manager`): who controls the gimbal. The
        flags say what the gimbal holds: pitch about the horizon (PITCH_LOCK), no roll axis
        (ROLL_LOCK, as ArduPilot reports it), yaw in the vehicle frame."""
        m = self.m
        flags = (m.GIMBAL_MANAGER_FLAGS_ROLL_LOCK | m.GIMBAL_MANAGER_FLAGS_PITCH_LOCK
                 | m.GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME)
        return m.MAVLink_gimbal_manager_status_message(
            self._ms(t_s), flags, gimbal_device_id, primary.sysid, primary.compid,
            secondary.sysid, secondary.compid,
        )

    def mount_status(self, pose: Pose) -> Any:
        m = self.m
        pitch, yaw = self._mount_angles(pose)
        cdeg = units.deg_to_cdeg
        return m.MAVLink_mount_status_message(
            0, 0, cdeg(math.degrees(pitch)), 0, cdeg(math.degrees(yaw)), m.MAV_MOUNT_MODE_MAVLINK_TARGETING
        )

    # ---- truth (truth log only)
    def sim_state(self, pose: Pose, velocity_ned_mps: np.ndarray, airspeed_mps: float) -> Any:
        """SIM_STATE (ArduPilot SITL's truth message) of a true pose."""
        q = frames.euler_to_quaternion(pose.roll_rad, pose.pitch_rad, pose.yaw_rad)
        lat, lon, alt = self.origin.to_geodetic(pose.p_ned_m)
        yaw_rate = GRAVITY_MPS2 * math.tan(pose.roll_rad) / max(airspeed_mps, 1e-6)
        vn, ve, vd = (float(c) for c in velocity_ned_mps)
        return self.m.MAVLink_sim_state_message(
            *[float(c) for c in q], pose.roll_rad, pose.pitch_rad, pose.yaw_rad,
            0.0, 0.0, -GRAVITY_MPS2, 0.0, 0.0, yaw_rate, lat, lon, alt, 0.0, 0.0, vn, ve, vd,
            units.deg_to_e7(lat), units.deg_to_e7(lon),
        )
