"""Navigation-sensor error models: what the telemetry reports instead of the truth.

Every error channel is a first-order Gauss-Markov bias b plus white noise w (Beard & McLain 2012,
section 7.5 for GPS; the same form for the AHRS and the gimbal encoders)::

    b[k+1] = a b[k] + sigma_b sqrt(1 - a^2) n[k],  a = exp(-dt / tau),  n ~ N(0, 1)
    reported = true + b + w,                       w ~ N(0, sigma_w^2), redrawn every step

This is the exact discretization of db/dt = -b/tau + noise, so ``sigma_b`` is the steady-state
standard deviation for any dt; the bias starts from its steady-state distribution.  Channels:
GPS north/east/down position, GPS velocity (white only), roll, pitch, yaw, gimbal azimuth and
elevation.  Truth is never modified: :meth:`NavErrors.reported_pose` returns a new pose.
"""

from __future__ import annotations

import math

import numpy as np

from vehicle_sim import physics
from mission.frames import wrap_pi
from vehicle_sim.pose import Pose
from mission.scenario import NavigationConfig

# channel order of the bias / white vectors
_GPS = slice(0, 3)
_ATT = slice(3, 6)
_GIM = slice(6, 8)
N_CHANNELS = 8


_DRAWS_PER_STEP = 2 * N_CHANNELS + 3  # bias drive, white noise, velocity white noise
_STEPS_PER_BLOCK = 250  # normals are drawn for this many steps at once (5 s at 50 Hz)


class NavErrors:
    """Error state of one vehicle's navigation sensors.

    ``rng`` is this model's own stream from construction on: its normals are drawn in blocks of
    many steps (:meth:`drawn_normals`) (the same numbers in the same order as one draw per step), so
    nothing else may draw from it.  :attr:`bias` (8,) is advanced in place.
    """

    def __init__(self, config: NavigationConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        deg = math.radians
        c = config
        self.bias_sigma = np.array(
            [c.gps_markov_sigma_ne_m, c.gps_markov_sigma_ne_m, c.gps_markov_sigma_d_m,
             deg(c.attitude_bias_sigma_deg), deg(c.attitude_bias_sigma_deg), deg(c.heading_bias_sigma_deg),
             deg(c.gimbal_bias_sigma_deg), deg(c.gimbal_bias_sigma_deg)]
        )
        self.white_sigma = np.array(
            [c.gps_white_sigma_ne_m, c.gps_white_sigma_ne_m, c.gps_white_sigma_d_m,
             deg(c.attitude_white_sigma_deg), deg(c.attitude_white_sigma_deg), deg(c.heading_white_sigma_deg),
             deg(c.gimbal_white_sigma_deg), deg(c.gimbal_white_sigma_deg)]
        )
        self.time_constant_s = np.array(
            [c.gps_time_constant_s] * 3 + [c.attitude_time_constant_s] * 3 + [c.gimbal_time_constant_s] * 2
        )
        self.bias = self.bias_sigma * rng.normal(size=N_CHANNELS)
        self._white = self.white_sigma * rng.normal(size=N_CHANNELS)
        self._velocity_white = c.gps_velocity_sigma_mps * rng.normal(size=3)
        self._normals = np.zeros((0, _DRAWS_PER_STEP))  # drawn ahead, one row per step
        self._next_row = 0
        self._row: np.ndarray | None = None  # the latest step's normals (white noise scaled when read)

    def step(self, dt_s: float) -> None:
        """Advance the biases by ``dt_s`` and redraw the white noise (fixed draw count)."""
        normals, row = self.drawn_normals()
        physics.markov_step(self.bias, self.time_constant_s, self.bias_sigma, normals[row], dt_s)
        self.rows_used(row + 1)

    def drawn_normals(self) -> tuple[np.ndarray, int]:
        """The normals drawn ahead, one row per step (bias drive, white noise, velocity noise, in
        that order), and the next unused row; an exhausted block is replaced by the next one."""
        if self._next_row == self._normals.shape[0]:
            self._normals = self._rng.normal(size=(_STEPS_PER_BLOCK, _DRAWS_PER_STEP))
            self._next_row = 0
        return self._normals, self._next_row

    def rows_used(self, next_row: int) -> None:
        """Steps up to row ``next_row`` of :meth:`drawn_normals` were taken (the biases advanced in
        place by :func:`vehicle_sim.physics.markov_step`): the last one is the latest white noise."""
        if next_row > self._next_row:
            self._row = self._normals[next_row - 1]
            self._next_row = next_row

    def _scale_latest_white(self) -> None:
        """Scale the latest step's white-noise normals (done only when the noise is read)."""
        if self._row is not None:
            self._white = self.white_sigma * self._row[N_CHANNELS : 2 * N_CHANNELS]
            self._velocity_white = self.config.gps_velocity_sigma_mps * self._row[2 * N_CHANNELS :]
            self._row = None

    @property
    def white(self) -> np.ndarray:
        """(8,) white noise of the latest step, channels as :attr:`total`."""
        self._scale_latest_white()
        return self._white

    @property
    def velocity_white_mps(self) -> np.ndarray:
        """(3,) GPS velocity white noise of the latest step (m/s)."""
        self._scale_latest_white()
        return self._velocity_white

    @property
    def total(self) -> np.ndarray:
        """(8,) current error: north, east, down (m), roll, pitch, yaw, gimbal az, el (rad)."""
        return self.bias + self.white

    @property
    def position_error_ned_m(self) -> np.ndarray:
        return self.total[_GPS]

    @property
    def attitude_error_rad(self) -> np.ndarray:
        return self.total[_ATT]

    @property
    def gimbal_error_rad(self) -> np.ndarray:
        return self.total[_GIM]

    def reported_pose(self, true_pose: Pose) -> Pose:
        """The pose the telemetry reports: truth plus the current errors (truth untouched).

        The gimbal channels err the angles of the gimbal's kind: a pan-tilt's encoders, or a
        three-axis gimbal's yaw from the heading and pitch about the horizon. A three-axis
        gimbal's roll is reported as held, 0: the body's roll and pitch errors do not enter its
        camera, only the heading error (through the vehicle frame's yaw)."""
        e = self.total.tolist()  # Python floats: the same sums as the array's
        north, east, down = true_pose.p_ned_m.tolist()
        return Pose(
            p_ned_m=np.array([north + e[0], east + e[1], down + e[2]]),
            roll_rad=float(true_pose.roll_rad + e[3]),
            pitch_rad=float(true_pose.pitch_rad + e[4]),
            yaw_rad=wrap_pi(float(true_pose.yaw_rad + e[5])),
            gimbal_az_rad=wrap_pi(float(true_pose.gimbal_az_rad + e[6])),
            gimbal_el_rad=float(true_pose.gimbal_el_rad + e[7]),
            gimbal_kind=true_pose.gimbal_kind,
        )

    def reported_velocity_ned_mps(self, true_velocity_ned_mps: np.ndarray) -> np.ndarray:
        """GPS velocity: truth plus white noise."""
        return np.asarray(true_velocity_ned_mps, float) + self.velocity_white_mps
