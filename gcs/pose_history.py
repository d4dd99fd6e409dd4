"""The vehicle's reported pose over the last seconds, looked up at a detection's capture time.

A detection is geolocated with the pose the vehicle *reported* at the instant the frame was
captured, not the latest one (it matters: a 13 m/s UAV moves 1.3 m in 0.1 s and turns several
degrees).
Position, attitude and gimbal angles arrive in separate telemetry messages, each with its own
timestamp (vehicle time since boot); each series is kept apart and interpolated linearly, angles
on the circle.  A query outside the span covered by all three series (beyond a small tolerance)
returns None: the caller keeps the detection until the telemetry catches up, or drops it.
"""

from __future__ import annotations

import bisect

from collections import deque
from dataclasses import dataclass

import numpy as np

from mission.frames import mount_to_body_angles, wrap_pi


@dataclass(frozen=True)
class ReportedPose:
    """The vehicle's pose as reported in telemetry at ``time_s`` (NED metres, radians)."""

    time_s: float
    p_ned_m: np.ndarray  # (3,)
    v_ned_mps: np.ndarray  # (3,)
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    gimbal_az_rad: float  # body frame
    gimbal_el_rad: float  # body frame, < 0 below the horizon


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

    def at(self, time_s: float, tolerance_s: float, angular: tuple[bool, ...]) -> tuple | None:
        if not self.times:
            return None
        times = self.times
        if time_s <= times[0]:
            return self.values[0] if times[0] - time_s <= tolerance_s else None
        if time_s >= times[-1]:
            return self.values[-1] if time_s - times[-1] <= tolerance_s else None
        i = bisect.bisect_right(times, time_s)
        t0, t1 = times[i - 1], times[i]
        v0, v1 = self.values[i - 1], self.values[i]
        w = (time_s - t0) / (t1 - t0)
        return tuple(
            wrap_pi(a + w * wrap_pi(b - a)) if is_angle else a + w * (b - a)
            for a, b, is_angle in zip(v0, v1, angular)
        )

    @property
    def latest_time(self) -> float | None:
        return self.times[-1] if self.times else None


class PoseHistory:
    """Reported position, attitude and gimbal samples, interpolated at any recent time."""

    def __init__(self, max_samples: int = 200, tolerance_s: float = 0.15):
        self._position = _Series(max_samples)
        self._attitude = _Series(max_samples)
        self._mount = _Series(max_samples)
        self._tolerance_s = tolerance_s

    def add_position(self, time_s: float, p_ned_m, v_ned_mps) -> bool:
        """A GLOBAL_POSITION_INT sample, already converted to local NED."""
        return self._position.add(time_s, tuple(map(float, p_ned_m)) + tuple(map(float, v_ned_mps)))

    def add_attitude(self, time_s: float, roll_rad: float, pitch_rad: float, yaw_rad: float) -> bool:
        """An ATTITUDE sample."""
        return self._attitude.add(time_s, (roll_rad, pitch_rad, yaw_rad))

    def add_mount(self, time_s: float, mount_pitch_rad: float, mount_yaw_rad: float) -> bool:
        """A gimbal sample: pitch in the earth frame, yaw in the body frame (as MAVLink reports)."""
        return self._mount.add(time_s, (mount_pitch_rad, mount_yaw_rad))

    @property
    def latest_time_s(self) -> float | None:
        """Latest time at which every series has a sample (None until all three have one)."""
        position, attitude, mount = self._position.times, self._attitude.times, self._mount.times
        if not (position and attitude and mount):
            return None
        return min(position[-1], attitude[-1], mount[-1])

    def pose_at(self, time_s: float) -> ReportedPose | None:
        """The reported pose at ``time_s``, or None where the telemetry does not cover it."""
        tol = self._tolerance_s
        position = self._position.at(time_s, tol, (False,) * 6)
        attitude = self._attitude.at(time_s, tol, (True,) * 3)
        mount = self._mount.at(time_s, tol, (True, True))
        if position is None or attitude is None or mount is None:
            return None
        roll, pitch, yaw = attitude
        az, el = mount_to_body_angles(mount[0], mount[1], roll, pitch)
        return ReportedPose(
            time_s=time_s,
            p_ned_m=np.array(position[:3]),
            v_ned_mps=np.array(position[3:]),
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=yaw,
            gimbal_az_rad=az,
            gimbal_el_rad=el,
        )

    def latest(self) -> ReportedPose | None:
        t = self.latest_time_s
        return None if t is None else self.pose_at(t)


