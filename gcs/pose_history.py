"""The vehicle's reported pose over the last seconds, looked up at a detection's capture time.

A detection is geolocated with the pose the vehicle *reported* at the instant the frame was
captured, not the latest one (it matters: a 13 m/s UAV moves 1.3 m in 0.1 s and turns several
degrees).
Position, attitude and the camera's attitude arrive in separate telemetry messages, each with its
own timestamp (vehicle time since boot); each series is kept apart and interpolated linearly,
angles on the circle, the camera's quaternion by normalised linear interpolation. A query outside
the span covered by all three series (beyond a small tolerance) returns None: the caller keeps the
detection until the telemetry catches up, or drops it.

The camera's attitude is GIMBAL_DEVICE_ATTITUDE_STATUS's quaternion in the frame its flags name
(:mod:`mission.gimbal_attitude`), read as the standard defines it, whatever the gimbal: the camera's
NED rotation is R(q), or R_z(psi) R(q) in the vehicle frame with psi the reported yaw at the same
instant. The body's roll and pitch do not enter it; the tracker's planning uses them.
"""

from __future__ import annotations

import bisect
import math

from collections import deque
from dataclasses import dataclass

import numpy as np

from mission import frames
from mission.frames import wrap_pi
from mission.gimbal_attitude import AttitudeFrame, rot_ned_from_camera


@dataclass(frozen=True)
class ReportedPose:
    """The vehicle's pose as reported in telemetry at ``time_s`` (NED metres, radians).

    ``rot_ned_from_camera`` (3, 3): the camera's axes (eq. 2) in NED, as the gimbal reported
    them; roll, pitch and yaw are the body's (ATTITUDE).
    """

    time_s: float
    p_ned_m: np.ndarray  # (3,)
    v_ned_mps: np.ndarray  # (3,)
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rot_ned_from_camera: np.ndarray  # (3, 3)

    @classmethod
    def from_gimbal_angles(cls, time_s: float, p_ned_m, v_ned_mps, roll_rad: float, pitch_rad: float,
                           yaw_rad: float, az_rad: float, el_rad: float) -> ReportedPose:
        """The pose of a pan-tilt camera at body-relative (az, el): R_b^i R_g^b R_c^g (eq. 5)."""
        rot = frames.rot_ned_from_camera(roll_rad, pitch_rad, yaw_rad, az_rad, el_rad)
        return cls(time_s, np.asarray(p_ned_m, float), np.asarray(v_ned_mps, float), roll_rad, pitch_rad,
                   yaw_rad, rot)


class _Series:
    """Time-ordered samples of a vector, bounded in length; out-of-order samples are dropped."""

    def __init__(self, max_samples: int):
        self.times: deque[float] = deque(maxlen=max_samples)
        self.values: deque[tuple[float, ...]] = deque(maxlen=max_samples)

    def add(self, time_s: float, value: tuple[float, ...]) -> bool:
        if self.times and time_s <= self.times[-1]:
            if time_s == self.times[-1]:
                self.values[-1] = value
                return True
            return False
        self.times.append(time_s)
        self.values.append(value)
        return True

    def bracket(self, time_s: float, tolerance_s: float) -> tuple[tuple, tuple, float | None] | None:
        """(v0, v1, w): the samples before and after ``time_s`` and the weight of v1 (linear
        interpolation is v0 + w (v1 - v0)); at or beyond an end within ``tolerance_s``, that end's
        sample twice with w None; None where the series does not cover ``time_s``."""
        if not self.times:
            return None
        times = self.times
        if time_s <= times[0]:
            return (self.values[0], self.values[0], None) if times[0] - time_s <= tolerance_s else None
        if time_s >= times[-1]:
            return (self.values[-1], self.values[-1], None) if time_s - times[-1] <= tolerance_s else None
        i = bisect.bisect_right(times, time_s)
        t0, t1 = times[i - 1], times[i]
        return self.values[i - 1], self.values[i], (time_s - t0) / (t1 - t0)

    def at(self, time_s: float, tolerance_s: float, angular: tuple[bool, ...]) -> tuple | None:
        """The value at ``time_s``, linear between samples (angles on the circle), or None."""
        found = self.bracket(time_s, tolerance_s)
        if found is None:
            return None
        v0, v1, w = found
        if w is None:
            return v0
        return tuple(
            wrap_pi(a + w * wrap_pi(b - a)) if is_angle else a + w * (b - a)
            for a, b, is_angle in zip(v0, v1, angular)
        )

    @property
    def latest_time(self) -> float | None:
        return self.times[-1] if self.times else None


def _camera_attitude_at(found: tuple[tuple, tuple, float | None]) -> tuple[tuple[float, ...], AttitudeFrame]:
    """(q, frame) between two camera samples (w, x, y, z, earth: 1.0 or 0.0) of :meth:`_Series.bracket`:
    q = normalise((1 - w) q0 + w q1), q1 taken in q0's hemisphere (the same rotation); samples in
    different frames are not mixed: the nearer one is taken."""
    v0, v1, w = found
    if w is not None and v0[4] != v1[4]:
        v0, w = (v0 if w < 0.5 else v1), None
    frame = AttitudeFrame.EARTH if v0[4] == 1.0 else AttitudeFrame.VEHICLE
    if w is None:
        return v0[:4], frame
    sign = 1.0 if sum(a * b for a, b in zip(v0[:4], v1[:4])) >= 0.0 else -1.0
    q = [(1.0 - w) * a + w * sign * b for a, b in zip(v0[:4], v1[:4])]
    norm = math.sqrt(sum(c * c for c in q))
    return tuple(c / norm for c in q), frame


class PoseHistory:
    """Reported position, attitude and camera-attitude samples, interpolated at any recent time."""

    def __init__(self, max_samples: int = 200, tolerance_s: float = 0.15):
        self._position = _Series(max_samples)
        self._attitude = _Series(max_samples)
        self._camera = _Series(max_samples)
        self._tolerance_s = tolerance_s

    def add_position(self, time_s: float, p_ned_m, v_ned_mps) -> bool:
        """A GLOBAL_POSITION_INT sample, already converted to local NED."""
        return self._position.add(time_s, tuple(map(float, p_ned_m)) + tuple(map(float, v_ned_mps)))

    def add_attitude(self, time_s: float, roll_rad: float, pitch_rad: float, yaw_rad: float) -> bool:
        """An ATTITUDE sample."""
        return self._attitude.add(time_s, (roll_rad, pitch_rad, yaw_rad))

    def add_camera_attitude(self, time_s: float, q: tuple[float, float, float, float],
                            frame: AttitudeFrame) -> bool:
        """A GIMBAL_DEVICE_ATTITUDE_STATUS sample: its unit quaternion (w, x, y, z) and the frame
        its flags name (:func:`mission.gimbal_attitude.attitude_frame`)."""
        earth = 1.0 if frame is AttitudeFrame.EARTH else 0.0
        return self._camera.add(time_s, tuple(float(c) for c in q) + (earth,))

    @property
    def latest_time_s(self) -> float | None:
        """Latest time at which every series has a sample (None until all three have one)."""
        position, attitude, camera = self._position.times, self._attitude.times, self._camera.times
        if not (position and attitude and camera):
            return None
        return min(position[-1], attitude[-1], camera[-1])

    def pose_at(self, time_s: float) -> ReportedPose | None:
        """The reported pose at ``time_s``, or None where the telemetry does not cover it."""
        tol = self._tolerance_s
        position = self._position.at(time_s, tol, (False,) * 6)
        attitude = self._attitude.at(time_s, tol, (True,) * 3)
        camera = self._camera.bracket(time_s, tol)
        if position is None or attitude is None or camera is None:
            return None
        roll, pitch, yaw = attitude
        q, frame = _camera_attitude_at(camera)
        return ReportedPose(
            time_s=time_s,
            p_ned_m=np.array(position[:3]),
            v_ned_mps=np.array(position[3:]),
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=yaw,
            rot_ned_from_camera=rot_ned_from_camera(q, frame, yaw),  # R(q), or R_z(yaw) R(q)
        )

    def latest(self) -> ReportedPose | None:
        t = self.latest_time_s
        return None if t is None else self.pose_at(t)


