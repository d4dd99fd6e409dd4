"""The camera's attitude as GIMBAL_DEVICE_ATTITUDE_STATUS reports it (MAVLink common.xml, message 285).

The message's quaternion ``q`` (w, x, y, z) is the gimbal's full attitude, roll included: it
rotates the gimbal frame (x the optical axis, y right, z down: :mod:`mission.frames`) into a
reference frame that the message's ``flags`` name (common.xml's description of the message and of
GIMBAL_DEVICE_FLAGS):

* ``GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME``: the earth frame (NED, yaw from north, roll and pitch
  about the horizon), so ``R_ned_from_gimbal = R(q)``;
* ``GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME``: the vehicle frame, "earth frame rotated such that
  the x-axis is pointing forward" (yaw from the vehicle's heading, roll and pitch still about the
  horizon), so ``R_ned_from_gimbal = R_z(psi) R(q)`` with psi the vehicle's yaw (the standard's
  ``q_earth = q_delta_yaw * q_vehicle``);
* neither (for backwards compatibility): earth frame if ``GIMBAL_DEVICE_FLAGS_YAW_LOCK`` is set,
  else vehicle frame;
* both: "not allowed" (:class:`AttitudeFrameError`).

This holds for any gimbal: a pan-tilt whose image rolls with the aircraft reports that roll in
``q``; a three-axis gimbal that holds the horizon reports roll 0. Nothing here assumes a mount
model. The camera's axes follow from the gimbal's by ``ROT_GIMBAL_FROM_CAMERA`` (eq. 2).
"""

from __future__ import annotations

import enum
import math

import numpy as np

from mission import frames

GIMBAL_DEVICE_FLAGS_YAW_LOCK = 16
GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME = 32
GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME = 64
"""The GIMBAL_DEVICE_FLAGS bits that name the frame of ``q`` (common.xml; a test checks them
against the generated dialect)."""

QUATERNION_NORM_RANGE = (0.9, 1.1)
"""A received quaternion's norm must lie in this range to be taken as a rotation (it is then
normalised): float32 on the wire leaves it within 1e-7 of 1, so anything further is corrupt."""


class AttitudeFrame(enum.Enum):
    """The reference frame of a reported gimbal quaternion."""

    EARTH = "earth"  #: NED
    VEHICLE = "vehicle"  #: NED rotated by the vehicle's yaw


class AttitudeFrameError(ValueError):
    """The flags of a GIMBAL_DEVICE_ATTITUDE_STATUS name no single frame (both yaw-frame bits)."""


def attitude_frame(flags: int) -> AttitudeFrame:
    """The frame of ``q`` named by GIMBAL_DEVICE_ATTITUDE_STATUS ``flags`` (module docstring)."""
    flags = int(flags)
    in_vehicle = bool(flags & GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME)
    in_earth = bool(flags & GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME)
    if in_vehicle and in_earth:
        raise AttitudeFrameError(f"gimbal flags {flags:#x} set both YAW_IN_VEHICLE_FRAME and YAW_IN_EARTH_FRAME")
    if in_vehicle:
        return AttitudeFrame.VEHICLE
    if in_earth:
        return AttitudeFrame.EARTH
    # backwards compatibility: YAW_LOCK set means earth frame, else vehicle frame
    return AttitudeFrame.EARTH if flags & GIMBAL_DEVICE_FLAGS_YAW_LOCK else AttitudeFrame.VEHICLE


def checked_quaternion(q) -> tuple[float, float, float, float]:
    """A received (w, x, y, z) as a unit quaternion with w >= 0 (the same rotation); ValueError
    unless it has four finite components and a norm in :data:`QUATERNION_NORM_RANGE`."""
    values = tuple(float(c) for c in q)
    if len(values) != 4 or not all(math.isfinite(c) for c in values):
        raise ValueError(f"gimbal quaternion {values} is not four finite numbers")
    norm = math.sqrt(sum(c * c for c in values))
    lo, hi = QUATERNION_NORM_RANGE
    if not lo <= norm <= hi:
        raise ValueError(f"gimbal quaternion {values} (norm {norm:.3g}) is not a rotation")
    sign = 1.0 if values[0] >= 0.0 else -1.0
    w, x, y, z = (sign * c / norm for c in values)
    return w, x, y, z


def rot_ned_from_gimbal(
    q: tuple[float, float, float, float], frame: AttitudeFrame, vehicle_yaw_rad: float
) -> np.ndarray:
    """R_g^i (3, 3): the gimbal's axes in NED from a reported quaternion and its frame:
    ``R(q)`` (earth) or ``R_z(psi) R(q)`` (vehicle); ``vehicle_yaw_rad`` is used in the vehicle
    frame only."""
    rot = frames.rotation_from_quaternion(q)
    if frame is AttitudeFrame.VEHICLE:
        rot = frames.rot_z(vehicle_yaw_rad) @ rot
    return rot


def rot_ned_from_camera(
    q: tuple[float, float, float, float], frame: AttitudeFrame, vehicle_yaw_rad: float
) -> np.ndarray:
    """R_c^i (3, 3): camera axes (eq. 2) to NED, :func:`rot_ned_from_gimbal` times R_c^g."""
    return rot_ned_from_gimbal(q, frame, vehicle_yaw_rad) @ frames.ROT_GIMBAL_FROM_CAMERA


def vehicle_frame_quaternion(rot_vehicle_from_gimbal: np.ndarray) -> tuple[float, float, float, float]:
    """The ``q`` to send with YAW_IN_VEHICLE_FRAME for a gimbal whose axes in the vehicle frame
    (heading-aligned level frame) are ``rot_vehicle_from_gimbal``."""
    return frames.quaternion_from_rotation(rot_vehicle_from_gimbal)
