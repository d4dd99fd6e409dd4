"""What MAVProxy's map shows of a live run: the logic of the ``cooptrack_targets`` module.

``module load cooptrack_targets`` loads the thin shim ``cooptrack_targets.py`` (top level of the
package, so MAVProxy finds it on ``sys.path``); the shim feeds this module the frames MAVProxy
receives and draws the :class:`Polygon` and :class:`Label` shapes it returns with the map
module's slipmap objects. Everything here is plain Python and numpy, tested without a display.

What reaches MAVProxy (``cooptrack run --gcs-out``, ``cooptrack tracker --gcs-out``) and what it
becomes on the map:

- **Each target's estimate with its uncertainty ellipse**, one per tracker: TARGET_ESTIMATE
  (cooptrack.xml) from component 191 of each UAV's system id carries the position and the 4x4
  covariance of [n, e, vn, ve]; the ellipse is the :data:`ELLIPSE_PROBABILITY` (95 %) contour of
  the 2x2 position block (:func:`ellipse_ne_m`). The trackers send ADSB_VEHICLE beside it
  (:mod:`gcs.adsb_tracks`), which MAVProxy's ``adsb`` module and QGroundControl draw as traffic
  but which has no field for an uncertainty.
- **The truth**, when a truth stream reaches MAVProxy (``cooptrack run --gcs-out ... --gcs-truth``,
  or a truth tlog played back): TARGET_TRUTH, a small diamond per target.
- **Each UAV's camera footprint**: the four corner rays of its image, from the pose its vehicle
  reports (GLOBAL_POSITION_INT, ATTITUDE, GIMBAL_DEVICE_ATTITUDE_STATUS), meet the flat ground
  (:func:`camera_footprint_ne_m`).

**Decoding.** MAVProxy decodes with its own dialect (``--dialect``, ``all`` by default), which
does not hold the cooptrack messages unless ``cooptrack dialect`` installed it: without it they
arrive as ``UNKNOWN_61001`` with the raw frame and no sender. So every frame is decoded again here
with cooptrack's own codec (:class:`protocol.codec.Codec`, a passive receiver: signed frames are
taken without a key), with or without the dialect. A frame that does not decode, or whose content
is implausible (a non-finite angle, a covariance that is not one), is counted in ``dropped`` and
ignored; nothing raises into MAVProxy.

Shapes older than ``timeout_s`` (wall seconds, the caller's clock) are no longer returned, so a
stopped tracker's ellipses leave the map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from protocol import messages
from protocol.codec import Codec
from protocol.units import GeoOrigin
# the only imports of frame maths in this module (eqs. 1-6; docs/architecture.md#frames-and-units)
from mission.frames import focal_length_px, ground_intersection, los_camera_from_pixel
from mission.gimbal_attitude import AttitudeFrame, attitude_frame, checked_quaternion, rot_ned_from_camera

ELLIPSE_PROBABILITY = 0.95
"""Probability inside the drawn ellipse of a 2-D Gaussian position."""
ELLIPSE_POINTS = 36
TRUTH_MARK_M = 4.0
"""Half-diagonal of the diamond drawn at a target's true position, m."""
DEFAULT_TIMEOUT_S = 5.0
LAYER = "CooptrackTargets"
MAV_COMP_ID_AUTOPILOT1 = 1

WANTED_TYPES = frozenset({
    "GLOBAL_POSITION_INT", "ATTITUDE", "GIMBAL_DEVICE_ATTITUDE_STATUS", "TARGET_ESTIMATE", "TARGET_TRUTH",
    f"UNKNOWN_{messages.TargetEstimate.MSG_ID}", f"UNKNOWN_{messages.TargetTruth.MSG_ID}",
})
"""The MAVProxy message types (decoded or not by its dialect) that carry anything drawn here."""

PALETTE = ((0, 200, 255), (255, 160, 0), (120, 255, 80), (255, 80, 200), (180, 140, 255), (255, 255, 80))
"""RGB colour of UAV ``sysid`` (its ellipses and footprint): ``PALETTE[(sysid - 1) % len]``."""
TRUTH_COLOUR = (255, 255, 255)


@dataclass(frozen=True)
class CameraView:
    """What the footprint needs of a camera: horizontal field of view (rad), image size (px) and
    the range (m) beyond which nothing is detected."""

    fov_rad: float
    width_px: int
    height_px: int
    range_m: float

    @classmethod
    def of_scenario(cls, scenario) -> CameraView:
        """The camera of a :class:`mission.scenario.Scenario`."""
        cam = scenario.camera
        return cls(math.radians(cam.fov_deg), cam.image_width_px, cam.image_height_px, cam.range_m)


@dataclass(frozen=True)
class Polygon:
    """A closed polygon (first point repeated last): ``points`` (lat deg, lon deg)."""

    key: str
    points: tuple[tuple[float, float], ...]
    colour: tuple[int, int, int]


@dataclass(frozen=True)
class Label:
    key: str
    point: tuple[float, float]  #: (lat deg, lon deg)
    text: str
    colour: tuple[int, int, int]


# ---------------------------------------------------------------------------- geometry
def ellipse_ne_m(cov_ne_m2: np.ndarray, probability: float = ELLIPSE_PROBABILITY,
                 points: int = ELLIPSE_POINTS) -> np.ndarray:
    """(points + 1, 2) north/east offsets (m) of the ``probability`` contour of N(0, P), closed.

    For a 2-D Gaussian the squared Mahalanobis radius is chi-square with 2 degrees of freedom,
    whose CDF is ``1 - exp(-k^2 / 2)``: the contour is ``k = sqrt(-2 ln(1 - probability))``
    (2.45 sigma for 95 %). With ``P = V diag(lambda) V'``, its points are
    ``k V diag(sqrt(lambda)) [cos t, sin t]'``.
    """
    if not 0.0 < probability < 1.0:
        raise ValueError(f"probability must be in (0, 1), got {probability}")
    cov = np.asarray(cov_ne_m2, float).reshape(2, 2)
    lam, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    k = math.sqrt(-2.0 * math.log(1.0 - probability))
    t = np.linspace(0.0, 2.0 * math.pi, points + 1)  # the last point is the first again
    circle = np.stack([np.cos(t), np.sin(t)])
    return (vecs @ (k * np.sqrt(np.maximum(lam, 0.0))[:, None] * circle)).T


def camera_footprint_ne_m(height_m: float, rot_ned_from_cam: np.ndarray, camera: CameraView) -> np.ndarray:
    """(5, 2) north/east (m, about the point below the UAV) of the camera's ground footprint, closed.

    ``rot_ned_from_cam`` (3, 3) is the camera's attitude as its gimbal reports it
    (:func:`mission.gimbal_attitude.rot_ned_from_camera`); the image corners ``(+-W/2, +-H/2)``
    give the rays ``R_c^i l_c`` (eqs. 3-5), which meet the flat ground (down = 0) where the camera looks at it. A corner ray that misses the
    ground, or meets it beyond the camera's range, ends at that range (projected to the ground):
    the footprint shows where a target can be detected.
    """
    f_px = focal_length_px(camera.width_px, camera.fov_rad)
    rot = np.asarray(rot_ned_from_cam, float)
    p_uav = np.array([0.0, 0.0, -float(height_m)])
    half_w, half_h = 0.5 * camera.width_px, 0.5 * camera.height_px
    corners = []
    for x_px, y_px in ((-half_w, -half_h), (half_w, -half_h), (half_w, half_h), (-half_w, half_h)):
        los = rot @ los_camera_from_pixel(x_px, y_px, f_px)
        ground = ground_intersection(p_uav, los)
        if ground is None or np.linalg.norm(ground - p_uav) > camera.range_m:
            ground = p_uav + camera.range_m * los
        corners.append(ground[:2])
    return np.array(corners + corners[:1])


def _geodetic_points(origin: GeoOrigin, offsets_ne_m: np.ndarray) -> tuple[tuple[float, float], ...]:
    """(lat, lon) degrees of north/east offsets (m) on the ground about ``origin``."""
    return tuple(origin.to_geodetic(p)[:2] for p in np.asarray(offsets_ne_m, float))


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


# ---------------------------------------------------------------------------- state
@dataclass
class UavState:
    """The latest pose a vehicle reported, and when each part arrived (caller's seconds)."""

    lat_deg: float | None = None
    lon_deg: float | None = None
    ground_alt_m: float = 0.0  #: altitude of the ground below the UAV (alt - relative_alt)
    height_m: float = 0.0  #: above the ground (relative_alt)
    position_at_s: float = -math.inf
    attitude: tuple[float, float, float] | None = None  #: roll, pitch, yaw (rad)
    #: GIMBAL_DEVICE_ATTITUDE_STATUS's unit quaternion and the frame its flags name
    camera: tuple[tuple[float, float, float, float], AttitudeFrame] | None = None


@dataclass
class _Estimate:
    lat_deg: float
    lon_deg: float
    cov_ne_m2: np.ndarray
    received_s: float


@dataclass
class TargetPicture:
    """The latest of everything drawn; :meth:`on_frame` takes frames, :meth:`shapes` draws."""

    camera: CameraView
    timeout_s: float = DEFAULT_TIMEOUT_S
    uavs: dict[int, UavState] = field(default_factory=dict)
    estimates: dict[tuple[int, int], _Estimate] = field(default_factory=dict)  #: (sysid, target id)
    truth: dict[int, tuple[float, float, float]] = field(default_factory=dict)  #: target: lat, lon, received
    dropped: int = 0  #: frames not decoded, or with implausible content
    _codec: Codec = field(default_factory=lambda: Codec(255, 190), repr=False)

    def on_frame(self, frame: bytes, now_s: float) -> None:
        """Take one raw MAVLink 2 frame received at ``now_s``; anything wrong with it is counted."""
        decoded = self._codec.feed(bytes(frame), end_of_packet=True)
        if not decoded:
            self.dropped += 1
            return
        for msg in decoded:
            try:
                self._take(msg, now_s)
            except (ValueError, TypeError, AttributeError):  # messages.MessageError is a ValueError
                self.dropped += 1

    def _take(self, msg, now_s: float) -> None:
        kind, sysid = msg.get_type(), msg.get_srcSystem()
        if kind == "TARGET_ESTIMATE":
            self._take_estimate(msg, sysid, now_s)
        elif kind == "TARGET_TRUTH":
            lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
            GeoOrigin(lat, lon)  # raises ValueError if it is not a position
            self.truth[msg.target_id] = (lat, lon, now_s)
        elif msg.get_srcComponent() == MAV_COMP_ID_AUTOPILOT1 and kind in WANTED_TYPES:
            self._take_pose(kind, msg, self.uavs.setdefault(sysid, UavState()), now_s)

    def _take_estimate(self, msg, sysid: int, now_s: float) -> None:
        # its own position as the origin: the estimate is checked (finite, a covariance) and
        # its north/east offsets are about itself
        here = GeoOrigin(msg.lat * 1e-7, msg.lon * 1e-7)
        estimate = messages.TargetEstimate.from_mavlink(msg, here)
        self.estimates[(sysid, estimate.target_id)] = _Estimate(
            here.lat_deg, here.lon_deg, estimate.cov[:2, :2].copy(), now_s)

    def _take_pose(self, kind: str, msg, uav: UavState, now_s: float) -> None:
        if kind == "GLOBAL_POSITION_INT":
            lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
            GeoOrigin(lat, lon)  # raises ValueError if it is not a position
            uav.lat_deg, uav.lon_deg = lat, lon
            uav.height_m = msg.relative_alt * 1e-3
            uav.ground_alt_m = (msg.alt - msg.relative_alt) * 1e-3
            uav.position_at_s = now_s
        elif kind == "ATTITUDE":
            angles = (float(msg.roll), float(msg.pitch), float(msg.yaw))
            if not _finite(*angles):
                raise ValueError(f"attitude {angles} is not finite")
            uav.attitude = angles
        elif kind == "GIMBAL_DEVICE_ATTITUDE_STATUS":
            # ValueError if not a rotation or the flags name no frame
            uav.camera = (checked_quaternion(msg.q), attitude_frame(msg.flags))

    # ------------------------------------------------------------------ drawing
    def shapes(self, now_s: float) -> list[Polygon | Label]:
        """Everything fresh at ``now_s``: footprints, ellipses, the best estimate's label per
        target, the truth."""
        fresh = now_s - self.timeout_s
        out: list[Polygon | Label] = []
        for sysid, uav in sorted(self.uavs.items()):
            if uav.position_at_s >= fresh and (footprint := self._footprint(sysid, uav)) is not None:
                out.append(footprint)
        best: dict[int, tuple[float, _Estimate]] = {}
        for (sysid, target_id), est in sorted(self.estimates.items()):
            if est.received_s < fresh:
                continue
            here = GeoOrigin(est.lat_deg, est.lon_deg)
            out.append(Polygon(f"cooptrack:ellipse:{sysid}:{target_id}",
                               _geodetic_points(here, ellipse_ne_m(est.cov_ne_m2)), colour_of(sysid)))
            size = float(np.linalg.det(est.cov_ne_m2))
            if target_id not in best or size < best[target_id][0]:
                best[target_id] = (size, est)
        for target_id, (_, est) in sorted(best.items()):
            out.append(Label(f"cooptrack:label:{target_id}", (est.lat_deg, est.lon_deg), f"TGT{target_id}",
                             TRUTH_COLOUR))
        for target_id, (lat, lon, received_s) in sorted(self.truth.items()):
            if received_s >= fresh:
                out.append(Polygon(f"cooptrack:truth:{target_id}", _truth_mark(lat, lon), TRUTH_COLOUR))
        return out

    def _footprint(self, sysid: int, uav: UavState) -> Polygon | None:
        if uav.attitude is None or uav.camera is None or uav.height_m <= 0.0:
            return None
        q, frame = uav.camera
        rot = rot_ned_from_camera(q, frame, uav.attitude[2])  # the vehicle frame takes the yaw
        corners = camera_footprint_ne_m(uav.height_m, rot, self.camera)
        below = GeoOrigin(uav.lat_deg, uav.lon_deg, uav.ground_alt_m)
        return Polygon(f"cooptrack:footprint:{sysid}", _geodetic_points(below, corners), colour_of(sysid))

    def summary(self) -> str:
        """One line for the module's ``status`` command."""
        return (f"cooptrack_targets: {len(self.uavs)} UAVs, {len(self.estimates)} estimates "
                f"(tracker, target), {len(self.truth)} true targets, {self.dropped} frames dropped")


def colour_of(sysid: int) -> tuple[int, int, int]:
    """The colour of UAV ``sysid`` (:data:`PALETTE`)."""
    return PALETTE[(sysid - 1) % len(PALETTE)]


def _truth_mark(lat_deg: float, lon_deg: float) -> tuple[tuple[float, float], ...]:
    d = TRUTH_MARK_M
    diamond = np.array([[d, 0.0], [0.0, d], [-d, 0.0], [0.0, -d], [d, 0.0]])
    return _geodetic_points(GeoOrigin(lat_deg, lon_deg), diamond)


def removed_keys(drawn: set[str], shapes: list[Polygon | Label]) -> set[str]:
    """The keys drawn before that are not among ``shapes``: to be removed from the map."""
    return drawn - {s.key for s in shapes}
