"""Camera and target detector (paper section II-A, eqs. 1-4).

A target k at NED point p_k is *visible* from a pose when

* it projects in front of the camera inside the image: |x| <= W/2 and |y| <= H/2, with the pinhole
  projection of :func:`vehicle_sim.frames.project_to_pixel` (pixels from the image centre,
  f = (W/2) / tan(FOV/2), FOV horizontal);
* its slant range ||p_k - p_u|| is at most ``range_m``;
* the segment from the camera to the target passes through no building (:class:`~vehicle_sim.world.City`).

Each frame, every visible target is detected independently with ``detection_probability`` and its
pixel coordinates get independent Gaussian noise of ``pixel_noise_px`` per axis; a noisy pixel that
falls off the image is dropped.  Detections use the TRUE pose; navigation errors belong in the
reported telemetry.  Every frame draws the same number of random numbers whatever is visible, so two
methods run with the same seed see the same detector luck.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from vehicle_sim import frames
from vehicle_sim.pose import Pose
from vehicle_sim.scenario import CameraConfig
from vehicle_sim.world import City


@dataclass(frozen=True)
class Detection:
    """One detected target in one frame: capture_time_s (s), frame_number, target_id (index into
    the truth), x_px / y_px (pixels from the image centre, x right, y down)."""

    capture_time_s: float
    frame_number: int
    target_id: int
    x_px: float
    y_px: float


@dataclass(frozen=True, eq=False)
class Visibility:
    """Noise-free visibility of K targets: pixel coordinates (K,) (NaN behind the camera), slant
    range_m (K,), and (K,) bool masks in_image, in_range, in_sight, visible (all three)."""

    x_px: np.ndarray
    y_px: np.ndarray
    range_m: np.ndarray
    in_image: np.ndarray
    in_range: np.ndarray
    in_sight: np.ndarray
    visible: np.ndarray


class Camera:
    """Pinhole camera with the detector of the module docstring."""

    def __init__(self, config: CameraConfig) -> None:
        self.config = config
        self.f_px = frames.focal_length_px(config.image_width_px, math.radians(config.fov_deg))
        self.half_width_px = 0.5 * config.image_width_px
        self.half_height_px = 0.5 * config.image_height_px

    @property
    def vertical_fov_rad(self) -> float:
        return 2.0 * math.atan(self.half_height_px / self.f_px)

    def frame_time_s(self, frame_number: int) -> float:
        """Capture time of frame n: n / frame_rate (frame 0 at t = 0)."""
        return frame_number / self.config.frame_rate_hz

    def project(self, pose: Pose, p_targets_ned_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorized pinhole projection: (x_px, y_px, depth_m), each (K,); NaN pixels behind."""
        x, y, depth, _, _, _ = self._project(pose, _as_points(p_targets_ned_m))
        return x, y, depth

    def _project(self, pose: Pose, p_targets_ned_m: np.ndarray) -> tuple[np.ndarray, ...]:
        """:func:`_project_targets` of (K, 3) C-contiguous float64 target positions seen from ``pose``."""
        return _project_targets(
            p_targets_ned_m, pose.p_ned_m, pose.rot_ned_from_camera(),
            self.f_px, self.half_width_px, self.half_height_px, self.config.range_m,
        )

    def in_image(self, x_px: np.ndarray, y_px: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return (np.abs(x_px) <= self.half_width_px) & (np.abs(y_px) <= self.half_height_px)

    def visibility(self, pose: Pose, p_targets_ned_m: np.ndarray, city: City | None) -> Visibility:
        """Which targets the pose would see (no noise, no detection luck). ``city=None``: no buildings."""
        p = _as_points(p_targets_ned_m)
        x, y, _, range_m, in_image, in_range = self._project(pose, p)
        in_sight = np.ones(p.shape[0], dtype=bool)
        candidates = in_image & in_range
        if city is not None and candidates.any():
            in_sight[candidates] = city.line_of_sight_many(pose.p_ned_m, p[candidates])
        return Visibility(x, y, range_m, in_image, in_range, in_sight, candidates & in_sight)

    def detect(
        self,
        pose: Pose,
        p_targets_ned_m: np.ndarray,
        city: City | None,
        rng: np.random.Generator,
        capture_time_s: float,
        frame_number: int,
    ) -> tuple[Detection, ...]:
        """Detections of one frame taken from the TRUE ``pose`` at ``capture_time_s``."""
        vis = self.visibility(pose, p_targets_ned_m, city)
        k = vis.visible.size
        luck = rng.random(k)  # fixed draw count per frame (common random numbers)
        unit_noise = rng.normal(0.0, 1.0, (k, 2))
        sigma_px = self.config.pixel_noise_px
        detections = []
        for i in np.flatnonzero(vis.visible & (luck < self.config.detection_probability)):
            x_noisy = float(vis.x_px[i]) + float(unit_noise[i, 0]) * sigma_px
            y_noisy = float(vis.y_px[i]) + float(unit_noise[i, 1]) * sigma_px
            if abs(x_noisy) <= self.half_width_px and abs(y_noisy) <= self.half_height_px:  # in_image
                detections.append(Detection(float(capture_time_s), int(frame_number), int(i), x_noisy, y_noisy))
        return tuple(detections)


def _as_points(p_ned_m: np.ndarray) -> np.ndarray:
    """One point (3,) or K points (K, 3) as a (K, 3) C-contiguous float64 array (the layout
    :func:`_project_targets` is compiled for; copied only when needed)."""
    p = np.asarray(p_ned_m, dtype=np.float64, order="C")
    return p.reshape(1, 3) if p.ndim == 1 else p


@numba.njit(cache=True)
def _project_targets(
    p_targets_ned_m: np.ndarray,
    p_uav_ned_m: np.ndarray,
    rot_ned_from_camera: np.ndarray,
    f_px: float,
    half_width_px: float,
    half_height_px: float,
    max_range_m: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pinhole projection of K targets, with the image and range tests (eqs. 1-2).

    The target in camera axes is c = R^T (p_k - p_u), R = ``rot_ned_from_camera`` (3, 3) (eq. 5),
    computed as the rows (p_k - p_u) @ R (one BLAS product, as numpy computes it); its depth is
    c_z and, in front of the camera (c_z > 1e-9 m), its pixel (x, y) = f (c_x, c_y) / c_z, else NaN.
    The slant range is ||p_k - p_u||; in_image is |x| <= W/2 and |y| <= H/2, in_range is
    range <= ``max_range_m``.

    p_targets_ned_m: (K, 3), p_uav_ned_m: (3,), metres; f_px and the half sizes in pixels.
    Returns x_px, y_px, depth_m, range_m (K,) and the (K,) bool masks in_image, in_range.
    """
    rel_ned = p_targets_ned_m - p_uav_ned_m  # (K, 3)
    rel_cam = rel_ned @ rot_ned_from_camera  # rows: R^T (p_k - p_u)
    n = rel_ned.shape[0]
    x_px, y_px = np.full(n, np.nan), np.full(n, np.nan)
    depth_m, range_m = rel_cam[:, 2].copy(), np.empty(n)
    in_image, in_range = np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_)
    for k in range(n):
        if depth_m[k] > 1e-9:  # in front of the camera
            x_px[k] = f_px * rel_cam[k, 0] / depth_m[k]
            y_px[k] = f_px * rel_cam[k, 1] / depth_m[k]
            in_image[k] = abs(x_px[k]) <= half_width_px and abs(y_px[k]) <= half_height_px
        dn, de, dd = rel_ned[k, 0], rel_ned[k, 1], rel_ned[k, 2]
        range_m[k] = math.sqrt(dn * dn + de * de + dd * dd)  # np.linalg.norm's order of additions
        in_range[k] = range_m[k] <= max_range_m
    return x_px, y_px, depth_m, range_m, in_image, in_range
