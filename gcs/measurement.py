"""Line-of-sight measurements and their noise, for the geolocation EKF (paper section II-B).

Source: the paper's eqs. (3)-(5) and (10); Beard & McLain, *Small Unmanned Aircraft*, ch. 13
(docs/architecture.md#measurement-noise).

A detection at pixel ``(eps_x, eps_y)`` taken from the vehicle's *reported* pose gives the unit line
of sight in NED, ``l_i = R_b^i R_g^b R_c^g l_c`` (eqs. 3-5, computed by :mod:`mission.frames`).
The EKF's measurement is the UAV's own position,

    z = p_u = [pn, pe, 0] - L l_i + n,      n ~ N(0, R),

and the noise ``n`` carries both the GPS error of ``p_u`` and the angle error of ``l_i`` seen at
range ``L``. To first order an angle error ``delta`` (rad, perpendicular to ``l``) moves the
predicted UAV position by ``L delta``, so

    R = sigma_gps^2 I_3 + (L sigma_theta)^2 (I_3 - l l^T)                        (3, 3) m^2

with ``sigma_theta^2 = (sigma_px / f)^2 + sigma_att^2 + sigma_gimbal^2``:

* pixel noise ``sigma_px`` (per image axis) is an angle ``sigma_px / f`` at the image centre
  (smaller off-centre, so this is an upper bound);
* an attitude error that is a small rotation vector with ``sigma_att`` on each axis moves ``l`` by
  ``delta x l``, whose covariance is ``sigma_att^2 (I - l l^T)``: each perpendicular direction
  gets the full ``sigma_att^2``;
* gimbal azimuth (about body z) and elevation errors move ``l`` by at most ``sigma_gimbal`` in two
  perpendicular directions; taking ``sigma_gimbal^2`` on both is again an upper bound.

Errors that are biases rather than white noise (attitude and gimbal alignment) are correlated from
frame to frame; a white-noise filter then needs ``sigma_theta`` inflated to stay consistent. The
inflation is a tuning choice of the caller (:class:`AngleNoise`, ``bias_inflation``).

All functions are pure; angles are radians, distances metres.
"""

from __future__ import annotations

import functools
import math

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from protocol.validation import is_positive_definite_3x3
from mission.frames import los_camera_from_pixel

if TYPE_CHECKING:
    from gcs.pose_history import ReportedPose


class GeometryError(ValueError):
    """The line of sight does not meet the ground (at or above the horizon)."""


TUNED_BIAS_TAU_S = 2.5
"""Effective correlation time (s) of the bias errors for :meth:`AngleNoise.for_correlation_time`.

Tuned so that the position NEES of a loitering UAV tracking a 5 m/s target, with the default
scenario's error levels and ``FilterConfig()``'s sigma_accel 0.5 m/s^2, is centred in its 95 %
band at 5 and 10 Hz (tests/gcs/test_estimation.py). It is about the filter's memory: a bias that
lasts longer than that is seen as a fresh error each memory length.
"""

MIN_DEPRESSION_SIN = 1e-3
"""Smallest sin(depression angle) accepted for a flat-ground fix (about 0.06 deg below horizon)."""


@dataclass(frozen=True)
class AngleNoise:
    """Noise model of one detection's line of sight and of the UAV position reported with it.

    Every error is white noise (independent per frame) plus a bias (constant or slowly wandering,
    hence correlated from frame to frame). Fields, 1-sigma:

        sigma_px: detector pixel noise per image axis, px (white).
        sigma_attitude_white_rad, sigma_attitude_bias_rad: attitude error per axis, rad.
        sigma_gimbal_white_rad, sigma_gimbal_bias_rad: gimbal azimuth/elevation error, rad.
        sigma_gps_white_ne_m, sigma_gps_white_d_m, sigma_gps_bias_ne_m, sigma_gps_bias_d_m: UAV
            position error per north/east axis and down, m.
        bias_inflation: factor k >= 1 on the bias variances.

    Defaults follow ``mission/scenarios/default.toml`` [navigation] (attitude: the RMS over
    roll, pitch and yaw), with no inflation.

    A white-noise filter that sees the same bias in every frame believes it averages away; it does
    not. Treating a correlated error of variance s^2 and correlation time tau as white noise of
    the same low-frequency power gives variance 2 s^2 tau / dt per frame at frame interval dt, so
    ``k = 2 tau_eff / dt``. For a bias that outlives the filter's memory, tau_eff is a tuning
    constant: :data:`TUNED_BIAS_TAU_S`, set against NEES (``tests/gcs/test_estimation.py``); k
    scales with the frame rate so the information per second stays the same.
    """

    sigma_px: float = 1.0
    sigma_attitude_white_rad: float = math.radians(0.24)
    sigma_attitude_bias_rad: float = math.radians(1.03)
    sigma_gimbal_white_rad: float = math.radians(0.1)
    sigma_gimbal_bias_rad: float = math.radians(0.3)
    sigma_gps_white_ne_m: float = 0.21
    sigma_gps_white_d_m: float = 0.4
    sigma_gps_bias_ne_m: float = 2.1
    sigma_gps_bias_d_m: float = 4.0
    bias_inflation: float = 1.0

    def __post_init__(self) -> None:
        for name in (
            "sigma_px",
            "sigma_attitude_white_rad",
            "sigma_attitude_bias_rad",
            "sigma_gimbal_white_rad",
            "sigma_gimbal_bias_rad",
            "sigma_gps_white_ne_m",
            "sigma_gps_white_d_m",
            "sigma_gps_bias_ne_m",
            "sigma_gps_bias_d_m",
        ):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not self.bias_inflation >= 1.0:
            raise ValueError(f"bias_inflation must be >= 1, got {self.bias_inflation}")

    @classmethod
    def for_correlation_time(
        cls, tau_eff_s: float, frame_interval_s: float, **sigmas: float
    ) -> AngleNoise:
        """The model with ``bias_inflation = max(1, 2 tau_eff / dt)`` (see the class doc)."""
        k = max(1.0, 2.0 * tau_eff_s / frame_interval_s)
        return cls(bias_inflation=k, **sigmas)

    def single_frame(self) -> AngleNoise:
        """The model of one frame taken alone: the bias variances not inflated."""
        return self._single_frame

    @functools.cached_property
    def _single_frame(self) -> AngleNoise:
        # kept on the (immutable) model: every detection asks for it, and building a dataclass
        # with its checks costs more than the rest of the measurement's noise model
        return replace(self, bias_inflation=1.0)

    def sigma_theta_rad(self, f_px: float) -> float:
        """Line-of-sight angle error sigma_theta (rad) for focal length ``f_px``, bias inflated."""
        k = self.bias_inflation
        return combined_angle_sigma(
            self.sigma_px,
            f_px,
            math.sqrt(self.sigma_attitude_white_rad**2 + k * self.sigma_attitude_bias_rad**2),
            math.sqrt(self.sigma_gimbal_white_rad**2 + k * self.sigma_gimbal_bias_rad**2),
        )

    @property
    def sigma_gps_ned_m(self) -> np.ndarray:
        """UAV position error (3,) m per N, E, D axis used in R, bias inflated."""
        k = self.bias_inflation
        ne = math.sqrt(self.sigma_gps_white_ne_m**2 + k * self.sigma_gps_bias_ne_m**2)
        d = math.sqrt(self.sigma_gps_white_d_m**2 + k * self.sigma_gps_bias_d_m**2)
        return np.array([ne, ne, d])


@dataclass(frozen=True)
class LosMeasurement:
    """One geolocation measurement for the EKF update (eq. 10).

    Fields:
        t_s: capture time of the frame, s (vehicle time).
        los_ned: unit line of sight l_i in NED, (3,).
        p_uav_ned_m: the UAV position reported at capture time, z in eq. (10), (3,) m.
        v_uav_ned_mps: the UAV velocity reported at capture time, (3,) m/s (used to predict the
            range L up to the capture time).
        R: measurement noise covariance of z, (3, 3) m^2, for a filter that has seen earlier
            frames (bias variances inflated, :class:`AngleNoise`).
        R_single: the covariance of this frame's error taken alone (bias variances not
            inflated): what a fix from this one frame is worth, for a filter with no earlier
            frame sharing its bias (a first fix, a re-detection). Default: ``R``.
    Arrays are copied and made read-only.
    """

    t_s: float
    los_ned: np.ndarray
    p_uav_ned_m: np.ndarray
    v_uav_ned_mps: np.ndarray
    R: np.ndarray
    R_single: np.ndarray | None = None

    def __post_init__(self) -> None:
        los = _frozen(self.los_ned, (3,), "los_ned")
        if abs(math.hypot(*los.tolist()) - 1.0) > 1e-6:
            raise ValueError(f"los_ned must be a unit vector, norm is {np.linalg.norm(los)}")
        object.__setattr__(self, "los_ned", los)
        object.__setattr__(self, "p_uav_ned_m", _frozen(self.p_uav_ned_m, (3,), "p_uav_ned_m"))
        object.__setattr__(
            self, "v_uav_ned_mps", _frozen(self.v_uav_ned_mps, (3,), "v_uav_ned_mps")
        )
        for name in ("R", "R_single"):
            value = getattr(self, name)
            cov = _frozen(self.R if value is None else value, (3, 3), name)
            if not _is_spd(cov):
                raise ValueError(f"{name} must be symmetric positive definite")
            object.__setattr__(self, name, cov)


def _frozen(a, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.array(a, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    # Python floats: numpy's reductions cost more than the check itself on a few values
    if not all(map(math.isfinite, arr.ravel().tolist())):
        raise ValueError(f"{name} must be finite")
    arr.setflags(write=False)
    return arr


def _is_spd(a: np.ndarray) -> bool:
    """Whether a finite 3x3 matrix is symmetric (to 1e-9 of its largest entry, at least 1e-9)
    and positive definite (:func:`protocol.validation.is_positive_definite_3x3`: every
    detection builds two, and ``np.linalg.cholesky`` costs more than the rest of the check;
    ``tests/gcs/test_measurement.py`` compares them)."""
    flat = a.ravel().tolist()
    largest = max(map(abs, flat))
    if max(abs(flat[1] - flat[3]), abs(flat[2] - flat[6]), abs(flat[5] - flat[7])) > 1e-9 * max(1.0, largest):
        return False
    return is_positive_definite_3x3(flat)


def combined_angle_sigma(
    sigma_px: float, f_px: float, sigma_attitude_rad: float, sigma_gimbal_rad: float
) -> float:
    """sigma_theta^2 = (sigma_px / f)^2 + sigma_att^2 + sigma_gimbal^2 (rad); see module doc."""
    if f_px <= 0.0:
        raise ValueError(f"focal length must be > 0 px, got {f_px}")
    return math.sqrt((sigma_px / f_px) ** 2 + sigma_attitude_rad**2 + sigma_gimbal_rad**2)


def flat_ground_range(p_uav_ned_m: np.ndarray, los_ned: np.ndarray) -> float:
    """Range L (m) along ``los_ned`` from the UAV to flat ground (down = 0): L = -p_d / l_d.

    Raises GeometryError if the line of sight is at or above the horizon.
    """
    l_d = float(los_ned[2])
    if l_d < MIN_DEPRESSION_SIN:
        raise GeometryError(f"line of sight does not meet the ground (l_d = {l_d:.4f})")
    return -float(p_uav_ned_m[2]) / l_d


def measurement_covariance(
    los_ned: np.ndarray, range_m: float, sigma_theta_rad: float, sigma_gps_m
) -> np.ndarray:
    """R = sigma_gps^2 I + (L sigma_theta)^2 (I - l l^T), (3, 3) m^2; see module doc.

    ``sigma_gps_m`` is a scalar (every axis) or (3,) per N, E, D axis (then diag(sigma^2)).
    """
    l0, l1, l2 = np.asarray(los_ned, float).tolist()
    gps_var = np.asarray(sigma_gps_m, float) ** 2
    if gps_var.shape != (3,):  # one sigma for every axis (broadcast_to costs more than R itself)
        gps_var = np.broadcast_to(gps_var, (3,))
    g0, g1, g2 = gps_var.tolist()
    angle_var = (range_m * sigma_theta_rad) ** 2
    # R = s_gps^2 I + (L s_theta)^2 (I - l l'), entry by entry in Python floats: the roundings
    # of diag(s_gps^2) + angle_var * (eye(3) - outer(l, l)) in numpy, without building four
    # small arrays (every detection builds two R; tests/gcs/test_measurement.py compares them)
    r01 = 0.0 + angle_var * (0.0 - l0 * l1)
    r02 = 0.0 + angle_var * (0.0 - l0 * l2)
    r12 = 0.0 + angle_var * (0.0 - l1 * l2)
    return np.array([
        [g0 + angle_var * (1.0 - l0 * l0), r01, r02],
        [r01, g1 + angle_var * (1.0 - l1 * l1), r12],
        [r02, r12, g2 + angle_var * (1.0 - l2 * l2)],
    ])


def los_measurement(
    t_s: float,
    x_px: float,
    y_px: float,
    f_px: float,
    pose: ReportedPose,
    noise: AngleNoise,
    range_m: float | None = None,
    max_range_m: float = 1000.0,
) -> LosMeasurement:
    """The EKF measurement for a detection at pixel (x_px, y_px) from the reported ``pose``.

    ``pose`` is the vehicle's *reported* pose at capture time (any object with the fields of
    :class:`gcs.pose_history.ReportedPose`). ``range_m`` is the range used to scale the angle
    noise in R; by default the flat-ground range of the ray, clipped to ``max_range_m`` (the
    filter's own L could be passed instead).

    Raises GeometryError if the ray misses the ground and no ``range_m`` is given.
    """
    # eqs. (3)-(5): l_i = R_c^i l_c, R_c^i the camera's reported attitude (R_b^i R_g^b R_c^g
    # for a pan-tilt; gcs.pose_history reads it from GIMBAL_DEVICE_ATTITUDE_STATUS)
    los = pose.rot_ned_from_camera @ los_camera_from_pixel(x_px, y_px, f_px)
    p_uav = np.asarray(pose.p_ned_m, float)
    if range_m is None:
        range_m = min(flat_ground_range(p_uav, los), max_range_m)
    R = measurement_covariance(los, range_m, noise.sigma_theta_rad(f_px), noise.sigma_gps_ned_m)
    single = noise.single_frame()
    R_single = measurement_covariance(los, range_m, single.sigma_theta_rad(f_px), single.sigma_gps_ned_m)
    return LosMeasurement(
        t_s=t_s, los_ned=los, p_uav_ned_m=p_uav, v_uav_ned_mps=pose.v_ned_mps, R=R,
        R_single=R_single,
    )


def ground_fix_jacobian(los_ned: np.ndarray) -> np.ndarray:
    """G (2, 3): how measurement noise n moves a flat-ground fix, delta p_ne = G n.

    From z = p_t - L l + n with the down row giving L: p_ne = z_ne + (-z_d / l_d) l_ne, so a noise
    ``n`` shifts the fix by ``-n_ne + (l_ne / l_d) n_d``.
    """
    l = np.asarray(los_ned, float)
    if l[2] < MIN_DEPRESSION_SIN:
        raise GeometryError(f"line of sight does not meet the ground (l_d = {l[2]:.4f})")
    return np.hstack([-np.eye(2), (l[:2] / l[2])[:, None]])


def ground_fix(measurement: LosMeasurement, single_frame: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Single-frame flat-ground geolocation (eq. 5 with L = -p_d / l_d) and its covariance.

    Returns (p_ne (2,) m, cov (2, 2) m^2) with cov = G R G^T (:func:`ground_fix_jacobian`);
    with ``single_frame``, R is the frame's own ``R_single`` (a fix that starts a filter).
    Raises GeometryError if the ray misses the ground.
    """
    l = measurement.los_ned
    p_uav = measurement.p_uav_ned_m
    # eq. (5): p_k = p_u + L l, L from flat ground
    p_target = p_uav + flat_ground_range(p_uav, l) * l
    G = ground_fix_jacobian(l)
    R = measurement.R_single if single_frame else measurement.R
    return p_target[:2].copy(), G @ R @ G.T


def ground_fix_covariance(
    p_target_ned: np.ndarray,
    p_uav_ned: np.ndarray,
    sigma_theta_rad: float,
    sigma_gps_m,
) -> np.ndarray:
    """North/east covariance (2, 2) m^2 of one flat-ground fix of a target seen from a UAV.

    For the sensor manager's information gain (eq. 12). With L the slant range, epsilon the
    depression angle of the line of sight and h the horizontal unit vector towards the target:

    * cross-range (perpendicular to h): sigma^2 = (L sigma_theta)^2 + sigma_gps^2;
    * down-range (along h): sigma^2 = (L sigma_theta / sin epsilon)^2 + sigma_gps^2
      (1 + 1 / tan^2 epsilon) -- the angle error is stretched by the grazing ray and a vertical
      GPS error slides the fix along the ground.

    (those closed forms hold for a scalar ``sigma_gps_m``; a (3,) N, E, D value is accepted too).
    Computed as G R G^T with R at the true line of sight (the same model the EKF uses).
    ``p_target_ned`` may be (2,) (on the ground) or (3,). Raises GeometryError if the target is
    not below the UAV's horizon.
    """
    p_t = np.zeros(3)
    p_t[: len(p_target_ned)] = np.asarray(p_target_ned, float)[:3]
    rel = p_t - np.asarray(p_uav_ned, float)
    range_m = float(np.linalg.norm(rel))
    if range_m <= 0.0:
        raise GeometryError("target and UAV coincide")
    los = rel / range_m
    G = ground_fix_jacobian(los)
    # cov = G R G', R = s_gps^2 I + (L s_theta)^2 (I - l l')
    return G @ measurement_covariance(los, range_m, sigma_theta_rad, sigma_gps_m) @ G.T
