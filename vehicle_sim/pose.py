"""Pose of a UAV and its gimbal: what the camera model and the telemetry need.

Angles follow :mod:`mission.frames`: roll/pitch/yaw of the body in NED (eq. 6) and the gimbal's
azimuth/elevation (``el < 0`` looks down), measured as the gimbal's kind says
(:mod:`vehicle_sim.gimbal`): about the body (``pan_tilt``) or about the level frame at the
vehicle's heading (``three_axis``). The camera's rotation of either kind is built here, and only
here: the chain of eq. (5) on the gimbal's *platform*, the body or a level one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mission import frames
from mission.scenario import GimbalKind


@dataclass(frozen=True, eq=False)
class Pose:
    """UAV position and attitude plus gimbal angles, at one instant.

    p_ned_m: (3,) NED position (m); roll_rad, pitch_rad, yaw_rad: body attitude (rad);
    gimbal_az_rad, gimbal_el_rad: gimbal angles (rad) of ``gimbal_kind`` ("pan_tilt": about the
    body; "three_axis": yaw from the heading and pitch about the horizon).
    """

    p_ned_m: np.ndarray
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    gimbal_az_rad: float
    gimbal_el_rad: float
    gimbal_kind: GimbalKind = "pan_tilt"

    def __post_init__(self) -> None:
        p = np.array(self.p_ned_m, dtype=float).reshape(3)
        p.setflags(write=False)
        object.__setattr__(self, "p_ned_m", p)

    @property
    def platform_roll_pitch_rad(self) -> tuple[float, float]:
        """Roll and pitch (rad) of what the gimbal's two axes turn on: the body's for a pan-tilt,
        0 for a three-axis gimbal (its own roll axis holds the horizon)."""
        if self.gimbal_kind == "three_axis":
            return 0.0, 0.0
        return self.roll_rad, self.pitch_rad

    def rot_ned_from_camera(self) -> np.ndarray:
        """R_b^i R_g^b R_c^g, the chain of eq. (5), with the platform's roll and pitch."""
        roll, pitch = self.platform_roll_pitch_rad
        return frames.rot_ned_from_camera(roll, pitch, self.yaw_rad, self.gimbal_az_rad, self.gimbal_el_rad)

    def rot_vehicle_from_gimbal(self) -> np.ndarray:
        """The gimbal's axes in MAVLink's vehicle frame (NED rotated by the yaw):
        R_b^i(roll, pitch, 0) R_g^b of the platform's roll and pitch; GIMBAL_DEVICE_ATTITUDE_STATUS
        sends its quaternion (:mod:`mission.gimbal_attitude`)."""
        roll, pitch = self.platform_roll_pitch_rad
        return frames.rot_ned_from_body(roll, pitch, 0.0) @ frames.rot_body_from_gimbal(
            self.gimbal_az_rad, self.gimbal_el_rad)

    def optical_axis_ned(self) -> np.ndarray:
        """Unit optical axis in NED."""
        return self.rot_ned_from_camera()[:, 2]
