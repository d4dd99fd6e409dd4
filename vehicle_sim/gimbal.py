"""Two-axis gimbal: azimuth/elevation with angle and rate limits, of one of two kinds.

The kind (``[gimbal] kind``, :class:`mission.scenario.GimbalConfig`) says what the two angles are
measured from:

* ``pan_tilt``: azimuth ``az`` about the body z axis, then elevation ``el`` (the chain of eq. 5,
  :func:`mission.frames.rot_body_from_gimbal`); the image rolls and pitches with the aircraft.
* ``three_axis``: the gimbal holds the horizon (its roll axis cancels the aircraft's roll): ``az``
  is the yaw from the vehicle's heading in the horizontal plane and ``el`` the pitch about the
  horizon, with roll 0. It is the pan-tilt chain on a platform kept level at the vehicle's heading,
  so :class:`vehicle_sim.pose.Pose` builds its camera from the same rotations with the platform's
  roll and pitch 0.

The gimbal slews each axis toward its target at no more than ``max_rate_dps`` and never leaves
``[az_min, az_max]`` x ``[el_min, el_max]`` (targets outside are clipped).  An azimuth range of a full
turn (360 deg) is continuous: the azimuth slews the short way round and is wrapped to [-pi, pi).

Command modes (:class:`MountMode`):

* ``BODY``: the target angles are body-relative (az, el) as given;
* ``STABILIZED``: MAV_CMD_DO_MOUNT_CONTROL semantics, earth-frame pitch and body-frame yaw; the
  pan-tilt's body-relative target is recomputed every step from the current roll and pitch with
  :func:`mission.frames.mount_to_body_angles` (a three-axis gimbal's is the command itself: the
  same conversion with roll and pitch 0).

The angles reported are the true ones; encoder errors are added in :mod:`vehicle_sim.navigation`.
The slew is compiled, in :mod:`vehicle_sim.physics`.
"""

from __future__ import annotations

import enum
import math

import numpy as np

from vehicle_sim import physics
from mission.frames import wrap_pi
from mission.scenario import GimbalConfig


class MountMode(enum.Enum):
    BODY = "body"
    STABILIZED = "stabilized"


class Gimbal:
    """Gimbal state (az_rad, el_rad: the true angles of its kind) and its commanded target."""

    def __init__(self, config: GimbalConfig, az_rad: float = 0.0, el_rad: float | None = None) -> None:
        self.config = config
        self.kind = config.kind
        self.az_min_rad = math.radians(config.az_min_deg)
        self.az_max_rad = math.radians(config.az_max_deg)
        self.el_min_rad = math.radians(config.el_min_deg)
        self.el_max_rad = math.radians(config.el_max_deg)
        self.continuous_az = config.az_max_deg - config.az_min_deg >= 360.0 - 1e-9
        self.max_rate_rps = math.radians(config.max_rate_dps)
        self.az_rad = self._clip_az(az_rad)
        self.el_rad = self._clip_el(self.el_min_rad if el_rad is None else el_rad)
        self.mode = MountMode.BODY
        self._cmd_a = self.az_rad  # BODY: az; STABILIZED: earth-frame pitch
        self._cmd_b = self.el_rad  # BODY: el; STABILIZED: body-frame yaw

    def _clip_az(self, az: float) -> float:
        if self.continuous_az:
            return wrap_pi(az)
        return min(max(az, self.az_min_rad), self.az_max_rad)

    def _clip_el(self, el: float) -> float:
        return min(max(el, self.el_min_rad), self.el_max_rad)

    def set_max_rate_dps(self, rate_dps: float) -> None:
        """Change the per-axis slew rate limit (deg/s, > 0)."""
        if not rate_dps > 0.0:
            raise ValueError(f"gimbal rate must be > 0 deg/s, got {rate_dps}")
        self.max_rate_rps = math.radians(rate_dps)

    def command_body(self, az_rad: float, el_rad: float) -> None:
        """Point at (az, el) of the gimbal's kind (body-relative for a pan-tilt)."""
        self.mode = MountMode.BODY
        self._cmd_a, self._cmd_b = float(az_rad), float(el_rad)

    def command_mount(self, pitch_rad: float, yaw_rad: float) -> None:
        """Point at earth-frame pitch (below the horizon is negative) and body-frame yaw."""
        self.mode = MountMode.STABILIZED
        self._cmd_a, self._cmd_b = float(pitch_rad), float(yaw_rad)

    def target_angles_rad(self, roll_rad: float, pitch_rad: float) -> tuple[float, float]:
        """(az, el) the gimbal is slewing to, after the angle limits."""
        return physics.gimbal_target(self.to_vector(), roll_rad, pitch_rad)

    def step(self, dt_s: float, roll_rad: float = 0.0, pitch_rad: float = 0.0) -> tuple[float, float]:
        """Slew for ``dt_s`` seconds given the body roll and pitch; returns true (az, el) in rad."""
        vector = self.to_vector()
        physics.gimbal_step(vector, dt_s, roll_rad, pitch_rad)
        self.from_vector(vector)
        return self.az_rad, self.el_rad

    def to_vector(self) -> np.ndarray:
        """Angles, command and limits as the float vector of :mod:`vehicle_sim.physics`."""
        return np.array([
            self.az_rad, self.el_rad, 1.0 if self.mode is MountMode.STABILIZED else 0.0,
            self._cmd_a, self._cmd_b, self.az_min_rad, self.az_max_rad, self.el_min_rad,
            self.el_max_rad, 1.0 if self.continuous_az else 0.0, self.max_rate_rps,
            1.0 if self.kind == "three_axis" else 0.0,
        ])

    def from_vector(self, vector: np.ndarray) -> None:
        """Take the angles from a vector of :meth:`to_vector` advanced by :mod:`vehicle_sim.physics`."""
        self.az_rad, self.el_rad = float(vector[physics.AZ_RAD]), float(vector[physics.EL_RAD])
