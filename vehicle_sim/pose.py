"""Pose of a UAV and its gimbal: what the camera model and the telemetry need.

Angles follow :mod:`mission.frames`: roll/pitch/yaw of the body in NED (eq. 6) and the gimbal's
body-relative azimuth/elevation (``el < 0`` looks down).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mission import frames


@dataclass(frozen=True, eq=False)
class Pose:
    """UAV position and attitude plus gimbal angles, at one instant.

    p_ned_m: (3,) NED position (m); roll_rad, pitch_rad, yaw_rad: body attitude (rad);
    gimbal_az_rad, gimbal_el_rad: body-relative gimbal angles (rad).
    """

    p_ned_m: np.ndarray
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    gimbal_az_rad: float
    gimbal_el_rad: float

    def __post_init__(self) -> None:
        p = np.array(self.p_ned_m, dtype=float).reshape(3)
        p.setflags(write=False)
        object.__setattr__(self, "p_ned_m", p)

    def rot_ned_from_camera(self) -> np.ndarray:
        """R_b^i R_g^b R_c^g, the chain of eq. (5)."""
        return frames.rot_ned_from_camera(
            self.roll_rad, self.pitch_rad, self.yaw_rad, self.gimbal_az_rad, self.gimbal_el_rad
        )

    def optical_axis_ned(self) -> np.ndarray:
        """Unit optical axis in NED."""
        return self.rot_ned_from_camera()[:, 2]
