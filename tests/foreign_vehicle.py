"""A vehicle cooptrack did not write, for the tests (not a test module).

It is written with stock pymavlink message classes and its own arithmetic: it imports nothing of
``vehicle_sim``, ``mission`` or ``gcs``, so a tracker that flies it shows it does not lean on the
simulator. It is deliberately simple and deliberately different from ours:

* a point mass at constant speed and altitude that turns flat (no bank: it reports roll 0) at
  ``turn_rate_dps``, flies to a DO_REPOSITION point and circles it;
* a pan-tilt gimbal that takes DO_MOUNT_CONTROL at once (pitch about the horizon, yaw from the
  nose, as ArduPilot defines them);
* a pinhole camera (its own intrinsics) that detects one scripted target driving along a
  polyline, in its field of view and range, with Gaussian pixel noise from a fixed seed; no
  occlusion model; its detections carry id 7, or none (65535), and it may add Poisson false
  alarms anywhere in the image;
* it streams HEARTBEAT (1 Hz), GLOBAL_POSITION_INT, ATTITUDE and GIMBAL_DEVICE_ATTITUDE_STATUS
  (10 Hz), CAMERA_INFORMATION on MAV_CMD_REQUEST_MESSAGE, and TARGET_DETECTION per frame (10 Hz).

The hand-made map of the tests (:data:`HAND_MAP`) is two crossing streets, one bent street and
three buildings, written as GeoJSON coordinates directly (not exported by cooptrack).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

EARTH_RADIUS_M = 6_378_137.0
ORIGIN = (47.3977, 8.5456, 488.0)  # lat deg, lon deg, ground altitude m (a field near Zurich)


def lat_lon(north_m: float, east_m: float) -> tuple[float, float]:
    """A small offset from ORIGIN as latitude and longitude (spherical Earth: ample for a test)."""
    lat0, lon0, _ = ORIGIN
    lat = lat0 + math.degrees(north_m / EARTH_RADIUS_M)
    lon = lon0 + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return lat, lon


def north_east(lat_deg: float, lon_deg: float) -> tuple[float, float]:
    lat0, lon0, _ = ORIGIN
    return (math.radians(lat_deg - lat0) * EARTH_RADIUS_M,
            math.radians(lon_deg - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0)))


def _ring(points_ne):
    return [[lat_lon(n, e)[1], lat_lon(n, e)[0]] for n, e in points_ne]


HAND_MAP = {
    "type": "FeatureCollection",
    "features": [
        {"type": "Feature", "properties": {"name": "Main Street", "width_m": 12.0},
         "geometry": {"type": "LineString", "coordinates": _ring([(0.0, -300.0), (0.0, 300.0)])}},
        {"type": "Feature", "properties": {"name": "Cross Street", "width_m": 10.0},
         "geometry": {"type": "LineString", "coordinates": _ring([(-250.0, 0.0), (250.0, 0.0)])}},
        {"type": "Feature", "properties": {"name": "Bend", "width_m": 8.0},
         "geometry": {"type": "LineString", "coordinates": _ring([(0.0, 200.0), (150.0, 200.0), (200.0, 120.0)])}},
        {"type": "Feature", "properties": {"height_m": 30.0},
         "geometry": {"type": "Polygon", "coordinates": [_ring([(20, 20), (20, 90), (90, 90), (90, 20), (20, 20)])]}},
        {"type": "Feature", "properties": {"height_m": 45.0},  # an L-shaped block
         "geometry": {"type": "Polygon", "coordinates": [_ring([(-20, 20), (-120, 20), (-120, 60), (-60, 60),
                                                                (-60, 110), (-20, 110), (-20, 20)])]}},
        {"type": "Feature", "properties": {"height_m": 20.0},  # a triangular one
         "geometry": {"type": "Polygon", "coordinates": [_ring([(-30, -30), (-100, -30), (-30, -120), (-30, -30)])]}},
        {"type": "Feature", "properties": {"amenity": "fountain"},  # neither street nor building
         "geometry": {"type": "Point", "coordinates": _ring([(5.0, 5.0)])[0]}},
    ],
}

TARGET_ROUTE_NE = np.array([[0.0, -250.0], [0.0, 200.0], [150.0, 200.0]])
"""The scripted target drives east along Main Street, then north up the Bend."""
TARGET_SPEED_MPS = 5.0


def target_position(t_s: float) -> np.ndarray:
    """(2,) the scripted target at ``t_s`` (it stops at the end of its route)."""
    travelled = TARGET_SPEED_MPS * t_s
    for a, b in zip(TARGET_ROUTE_NE[:-1], TARGET_ROUTE_NE[1:]):
        length = float(np.hypot(*(b - a)))
        if travelled <= length:
            return a + (b - a) * travelled / length
        travelled -= length
    return TARGET_ROUTE_NE[-1].copy()


def target_velocity(t_s: float, dt: float = 0.05) -> np.ndarray:
    return (target_position(t_s + dt) - target_position(max(0.0, t_s - dt))) / (2 * dt if t_s >= dt else dt + t_s)


def cue_document(error_ne_m=(12.0, -9.0)) -> dict:
    """The test's cue of the scripted target (the cue file's JSON), ``error_ne_m`` off."""
    p = target_position(0.0) + np.asarray(error_ne_m)
    lat, lon = lat_lon(*p)
    v = target_velocity(0.0)
    return {"time_s": 0.0, "targets": [{"id": 7, "lat_deg": lat, "lon_deg": lon, "vn_mps": float(v[0]),
                                         "ve_mps": float(v[1]), "sigma_pos_m": 20.0, "sigma_vel_mps": 1.0}]}


@dataclass
class ScriptedVehicle:
    """The vehicle (module docstring). ``mav`` is a pymavlink dialect module with cooptrack's
    TARGET_DETECTION (the only cooptrack message it speaks)."""

    mav: object
    sysid: int = 1
    speed_mps: float = 13.0
    altitude_m: float = 100.0
    turn_rate_dps: float = 12.0
    orbit_radius_m: float = 60.0
    image_w_px: int = 800
    image_h_px: int = 600
    hfov_deg: float = 50.0
    range_m: float = 300.0
    pixel_sigma_px: float = 1.0
    p_ne: np.ndarray = field(default_factory=lambda: np.array([-150.0, -200.0]))
    heading_rad: float = 0.5
    t_s: float = 0.0
    goal_ne: np.ndarray | None = None
    mount_pitch_deg: float = -45.0
    mount_yaw_deg: float = 0.0
    frame: int = 0
    repositions: int = 0
    mount_commands: int = 0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(5))
    reported_id: int = 7
    """The id its detections carry: 7, or 65535 for a detector that names nothing."""
    clutter_per_frame: float = 0.0
    """Mean of the Poisson number of false alarms per frame, anywhere in the image (id 65535)."""
    clutter_rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(6))

    @property
    def f_px(self) -> float:
        return (self.image_w_px / 2) / math.tan(math.radians(self.hfov_deg) / 2)

    # ------------------------------------------------------------ commands in
    def handle(self, msg) -> list:
        """Obey a command; return the COMMAND_ACK (and a requested message)."""
        kind = msg.get_type()
        if kind == "COMMAND_INT" and msg.command == 192:  # MAV_CMD_DO_REPOSITION
            self.goal_ne = np.array(north_east(msg.x * 1e-7, msg.y * 1e-7))
            self.repositions += 1
            return [self._ack(msg.command, 0)]
        if kind == "COMMAND_LONG" and msg.command == 205:  # MAV_CMD_DO_MOUNT_CONTROL
            self.mount_pitch_deg = max(-90.0, min(0.0, msg.param1))
            self.mount_yaw_deg = max(-180.0, min(180.0, msg.param3))
            self.mount_commands += 1
            return [self._ack(msg.command, 0)]
        if kind == "COMMAND_LONG" and msg.command == 512 and int(msg.param1) == 259:  # CAMERA_INFORMATION
            return [self._ack(msg.command, 0), self.camera_information()]
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            return [self._ack(msg.command, 3)]  # MAV_RESULT_UNSUPPORTED
        return []

    def _ack(self, command: int, result: int):
        return self.mav.MAVLink_command_ack_message(command, result, 0, 0, 0, 0)

    def camera_information(self):
        sensor_w_mm = 6.4
        focal_mm = self.f_px * sensor_w_mm / self.image_w_px
        return self.mav.MAVLink_camera_information_message(
            int(self.t_s * 1e3), list(b"Foreign".ljust(32, b"\0")), list(b"pinhole".ljust(32, b"\0")), 1,
            focal_mm, sensor_w_mm, sensor_w_mm * self.image_h_px / self.image_w_px, self.image_w_px,
            self.image_h_px, 0, 0, 0, b"")

    # ------------------------------------------------------------ flight and telemetry out
    def step(self, dt: float) -> list:
        """Fly ``dt`` seconds; return the telemetry and detections of the new instant."""
        self._fly(dt)
        self.t_s += dt
        return self.telemetry() + self.detections()

    def _fly(self, dt: float) -> None:
        desired = self.heading_rad
        if self.goal_ne is not None:
            to_goal = self.goal_ne - self.p_ne
            distance = float(np.hypot(*to_goal))
            bearing = math.atan2(to_goal[1], to_goal[0])
            # far: head for the point; near: fly the circle's tangent (clockwise)
            desired = bearing if distance > 1.5 * self.orbit_radius_m else bearing - math.pi / 2 * min(
                1.0, self.orbit_radius_m / max(distance, 1.0))
        error = (desired - self.heading_rad + math.pi) % (2 * math.pi) - math.pi
        step = math.radians(self.turn_rate_dps) * dt
        self.heading_rad += max(-step, min(step, error))
        self.p_ne = self.p_ne + self.speed_mps * dt * np.array([math.cos(self.heading_rad),
                                                                math.sin(self.heading_rad)])

    def telemetry(self) -> list:
        m, ms = self.mav, int(round(self.t_s * 1e3))
        lat, lon = lat_lon(*self.p_ne)
        vn, ve = self.speed_mps * math.cos(self.heading_rad), self.speed_mps * math.sin(self.heading_rad)
        yaw = (self.heading_rad + math.pi) % (2 * math.pi) - math.pi
        out = [m.MAVLink_global_position_int_message(
                   ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round((ORIGIN[2] + self.altitude_m) * 1e3)),
                   int(round(self.altitude_m * 1e3)), int(round(vn * 100)), int(round(ve * 100)), 0,
                   int(round(math.degrees(yaw) % 360 * 100))),
               m.MAVLink_attitude_message(ms, 0.0, 0.0, yaw, 0.0, 0.0, 0.0),
               m.MAVLink_gimbal_device_attitude_status_message(
                   0, 0, ms, 32, self._gimbal_quaternion(), math.nan, math.nan, math.nan, 0, math.nan, math.nan, 0)]
        if self.frame % 10 == 0:
            out.insert(0, m.MAVLink_heartbeat_message(1, 3, 1 | 128, 15, 4, 3))  # plane, ArduPilot, GUIDED
        return out

    def _gimbal_quaternion(self) -> list[float]:
        """The camera's attitude, roll 0 (a level flat-turning vehicle), pitch about the horizon,
        yaw from the nose (GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME = 32), ZYX Euler to quaternion."""
        pitch, yaw = math.radians(self.mount_pitch_deg), math.radians(self.mount_yaw_deg)
        cp, sp, cy, sy = math.cos(pitch / 2), math.sin(pitch / 2), math.cos(yaw / 2), math.sin(yaw / 2)
        return [cp * cy, -sp * sy, sp * cy, cp * sy]

    def detections(self) -> list:
        """TARGET_DETECTION of the scripted target in this frame, if the camera sees it, and the
        frame's false alarms."""
        self.frame += 1
        pixels = [xy for xy in [self._target_pixel()] if xy is not None]
        ids = [self.reported_id] * len(pixels)
        for _ in range(self.clutter_rng.poisson(self.clutter_per_frame)):
            pixels.append(self.clutter_rng.uniform([-self.image_w_px / 2, -self.image_h_px / 2],
                                                   [self.image_w_px / 2, self.image_h_px / 2]))
            ids.append(65535)
        return [self.mav.MAVLink_target_detection_message(int(round(self.t_s * 1e6)), self.frame, target_id,
                                                            float(x), float(y), 0)
                for target_id, (x, y) in zip(ids, pixels)]

    def _target_pixel(self):
        camera = self._camera_axes()
        rel = np.array([*(target_position(self.t_s) - self.p_ne), self.altitude_m])  # NED, target on the ground
        distance = float(np.linalg.norm(rel))
        right, down, forward = camera @ rel
        if forward <= 0.0 or distance > self.range_m:
            return None
        x_px = self.f_px * right / forward + self.rng.normal(0.0, self.pixel_sigma_px)
        y_px = self.f_px * down / forward + self.rng.normal(0.0, self.pixel_sigma_px)
        if abs(x_px) > self.image_w_px / 2 or abs(y_px) > self.image_h_px / 2:
            return None
        return x_px, y_px

    def _camera_axes(self) -> np.ndarray:
        """Rows: the camera's right, down and optical axes in NED (level vehicle: yaw only)."""
        heading = self.heading_rad + math.radians(self.mount_yaw_deg)
        pitch = math.radians(self.mount_pitch_deg)
        forward = np.array([math.cos(pitch) * math.cos(heading), math.cos(pitch) * math.sin(heading), -math.sin(pitch)])
        right = np.array([-math.sin(heading), math.cos(heading), 0.0])
        down = np.cross(forward, right)
        return np.array([right, down, forward])
