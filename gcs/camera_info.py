"""The camera as the vehicle describes it: CAMERA_INFORMATION (common.xml, message 259).

A tracker asks its vehicle for CAMERA_INFORMATION (MAV_CMD_REQUEST_MESSAGE) and takes its
intrinsics from the answer: the image size and the focal length in pixels,
``f_px = focal_length_mm * resolution_h / sensor_size_h_mm`` (square pixels), from which the
horizontal field of view follows, ``2 atan(W / (2 f_px))``. Until an answer arrives (and with a
vehicle that never answers) it uses the camera of its configuration. The detection range is not
part of the message: it stays the configured one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

MAV_CMD_REQUEST_MESSAGE = 512
MAVLINK_MSG_ID_CAMERA_INFORMATION = 259

MIN_FOV_RAD = math.radians(1.0)
MAX_FOV_RAD = math.radians(170.0)
MAX_RESOLUTION_PX = 65535  # the message's uint16


@dataclass(frozen=True)
class CameraIntrinsics:
    """A pinhole camera: image size (px) and focal length (px)."""

    image_width_px: int
    image_height_px: int
    f_px: float

    @property
    def fov_horizontal_rad(self) -> float:
        return 2.0 * math.atan(0.5 * self.image_width_px / self.f_px)

    @classmethod
    def from_mavlink(cls, msg: Any) -> CameraIntrinsics:
        """The intrinsics of a CAMERA_INFORMATION; ValueError for values no camera has."""
        width, height = int(msg.resolution_h), int(msg.resolution_v)
        focal_mm, sensor_mm = float(msg.focal_length), float(msg.sensor_size_h)
        if not (0 < width <= MAX_RESOLUTION_PX and 0 < height <= MAX_RESOLUTION_PX):
            raise ValueError(f"camera resolution {width} x {height} px is not an image")
        if not (math.isfinite(focal_mm) and focal_mm > 0.0 and math.isfinite(sensor_mm) and sensor_mm > 0.0):
            raise ValueError(f"camera focal length {focal_mm} mm or sensor width {sensor_mm} mm is not a lens")
        camera = cls(width, height, focal_mm * width / sensor_mm)
        if not MIN_FOV_RAD <= camera.fov_horizontal_rad <= MAX_FOV_RAD:
            raise ValueError(f"camera field of view {math.degrees(camera.fov_horizontal_rad):.2f} deg is not "
                             f"within {math.degrees(MIN_FOV_RAD):g}-{math.degrees(MAX_FOV_RAD):g} deg")
        return camera


class CameraQuery:
    """When to ask the vehicle for CAMERA_INFORMATION: at once, then every ``period_s`` until it
    answers, at most ``max_requests`` times (a vehicle without a camera service then keeps the
    configured camera)."""

    def __init__(self, period_s: float = 2.0, max_requests: int = 5) -> None:
        self.period_s = period_s
        self.max_requests = max_requests
        self.requests = 0
        self.camera: CameraIntrinsics | None = None  # the vehicle's answer, once it came
        self._next_s = -math.inf

    def given_up(self, now_s: float) -> bool:
        """True once: when the last request has gone a period unanswered."""
        if self.camera is None and self.requests >= self.max_requests and now_s >= self._next_s:
            self._next_s = math.inf
            return True
        return False

    def due(self, now_s: float) -> bool:
        """Whether to ask now (and count the request)."""
        if self.camera is not None or self.requests >= self.max_requests or now_s < self._next_s:
            return False
        self.requests += 1
        self._next_s = now_s + self.period_s
        return True
