"""Typed, validated views of the cooptrack messages, in local NED metres and seconds.

Each class is a frozen dataclass that validates on construction (finite values, ranges,
covariance shape and symmetry) and converts to and from the generated pymavlink message::

    est = TargetEstimate(time_s=12.5, target_id=3, p_ne_m=[10, -4], v_ne_mps=[1, 0], cov=P)
    frame = codec.encode(est.to_mavlink(origin))
    same = TargetEstimate.from_mavlink(received_msg, origin)     # or from_mavlink(msg, origin)

Errors follow the h11 split: constructing an invalid message locally raises
:class:`MessageError`; a received message with implausible content makes ``from_mavlink`` raise
:class:`RemoteMessageError` (a subclass), which the tracker counts and drops. Positions cross
the wire as WGS-84 degE7 (1 cm resolution) about the :class:`~protocol.units.GeoOrigin`;
floats cross as float32. Array fields are read-only numpy arrays; compare with numpy, not ``==``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np

from protocol import units
from protocol.dialect import mavlink_module
from protocol.units import GeoOrigin
from protocol.validation import (
    COVARIANCE_OK,
    MessageError,
    RemoteMessageError,
    all_within_float32,
    check_covariance,
    check_float,
    check_int,
    check_time,
    check_vector,
    cov_to_upper,
    estimate_arrays,
    frozen,
    received_estimate_fault,
    upper_to_cov,
    upper_values,
)

NO_TARGET = 65535  #: "no target" in target id fields
MAX_TARGET_ID = 65534
MAX_GIMBAL_TARGETS = 16
MAX_BID_TARGETS = 16
MAX_PATH_OPTIONS = 8  #: ranked path targets in one PATH_OPTIONS


class CooptrackMode(enum.IntEnum):
    """COOPTRACK_MODE: the paper's Method 1 (independent) and Method 2 (cooperative), and the
    custody method (beyond the paper, :mod:`gcs.custody`)."""

    INDEPENDENT = 0
    COOPERATIVE = 1
    CUSTODY = 2


class GimbalControl(enum.IntEnum):
    """COOPTRACK_GIMBAL_CONTROL: how a tracker points its gimbal, and whether the vehicle lets it."""

    MOUNT = 0  #: MAV_CMD_DO_MOUNT_CONTROL, not refused
    WAITING = 1  #: gimbal protocol v2, no GIMBAL_MANAGER_STATUS yet
    IN_CONTROL = 2  #: gimbal protocol v2, primary control held (or being taken while free)
    REFUSED = 3  #: another component holds primary control, or the vehicle refused our pointing


class EstimateFlags(enum.IntFlag):
    """COOPTRACK_ESTIMATE_FLAGS bitmask of a TARGET_ESTIMATE."""

    NONE = 0
    OWN_OBSERVATION = 1
    FUSED = 2
    COASTING = 4
    LOST = 8


_ESTIMATE_FLAGS = tuple(EstimateFlags(bits) for bits in range(16))
"""Every EstimateFlags value by its bits: indexing is cheaper than the IntFlag constructor."""


class _Typed:
    """Shared from_mavlink plumbing: convert MessageError on decode to RemoteMessageError."""

    MSG_ID: ClassVar[int]

    @classmethod
    def from_mavlink(cls, msg: Any, origin: GeoOrigin | None = None) -> Any:
        """Typed message from a received pymavlink message; raises RemoteMessageError."""
        if msg.get_msgId() != cls.MSG_ID:
            raise RemoteMessageError(f"{msg.get_type()} is not a {cls.__name__}")
        try:
            return cls._from_fields(msg, origin)
        except RemoteMessageError:
            raise
        except (MessageError, ValueError, TypeError) as exc:
            raise RemoteMessageError(f"implausible {msg.get_type()}: {exc}") from exc

    @classmethod
    def _from_fields(cls, msg: Any, origin: GeoOrigin | None) -> Any:
        raise NotImplementedError

    @classmethod
    def _unchecked(cls, **fields: Any) -> Any:
        """A message of fields checked already (arrays read-only), without the constructor's
        checks: what it would make of them, given in the order of the dataclass fields."""
        message = object.__new__(cls)
        vars(message).update(fields)
        return message


def _need(origin: GeoOrigin | None) -> GeoOrigin:
    if origin is None:
        raise MessageError("this message carries WGS-84 positions: pass the scenario GeoOrigin")
    return origin


def _target(value: Any, name: str, allow_none: bool = False) -> int:
    return check_int(value, name, 0, NO_TARGET if allow_none else MAX_TARGET_ID)


# ------------------------------------------------------------------ messages
@dataclass(frozen=True, eq=False)
class TargetDetection(_Typed):
    """TARGET_DETECTION: one target in one camera frame; pixels from the image centre.

    ``target_id`` is NO_TARGET when the detector does not know which target it saw (a detector
    that gives boxes, not names, or a false alarm).
    """

    MSG_ID: ClassVar[int] = 61000
    time_s: float  #: capture time, vehicle time since boot (s)
    frame_number: int
    target_id: int  #: NO_TARGET for unknown
    x_px: float  #: camera x (right)
    y_px: float  #: camera y (down)
    camera_id: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", check_time(self.time_s, "time_s"))
        object.__setattr__(self, "frame_number", check_int(self.frame_number, "frame_number", 0, 2**32 - 1))
        # NO_TARGET (65535): a detection without identity (gcs.unnamed_detections)
        object.__setattr__(self, "target_id", _target(self.target_id, "target_id", allow_none=True))
        object.__setattr__(self, "x_px", check_float(self.x_px, "x_px"))
        object.__setattr__(self, "y_px", check_float(self.y_px, "y_px"))
        object.__setattr__(self, "camera_id", check_int(self.camera_id, "camera_id", 0, 255))

    def to_mavlink(self, origin: GeoOrigin | None = None) -> Any:
        return mavlink_module().MAVLink_target_detection_message(
            units.s_to_us(self.time_s), self.frame_number, self.target_id, self.x_px, self.y_px, self.camera_id
        )

    @classmethod
    def _from_fields(cls, m: Any, origin: GeoOrigin | None) -> TargetDetection:
        return cls(units.us_to_s(m.time_usec), m.frame_number, m.target_id, m.x_px, m.y_px, m.camera_id)


@dataclass(frozen=True, eq=False, init=False)
class TargetEstimate(_Typed):
    """TARGET_ESTIMATE: position/velocity estimate and covariance of [n, e, vn, ve].

    ``last_observed_s`` is None if the sender never observed the target itself (0 on the wire;
    an observation at exactly t = 0 is sent as 1 us so it stays "observed"). ``target_id`` is the
    team's label of the track, ``track_id`` the sender's own number for it (0: not given).
    """

    MSG_ID: ClassVar[int] = 61001
    time_s: float
    target_id: int
    p_ne_m: np.ndarray  #: (2,) north, east about the origin, ground level
    v_ne_mps: np.ndarray  #: (2,) velocity north, east
    cov: np.ndarray  #: (4, 4) covariance of [n, e, vn, ve]: m^2, m^2/s, m^2/s^2
    last_observed_s: float | None = None
    flags: EstimateFlags = EstimateFlags.NONE
    track_id: int = 0

    def __init__(self, time_s: float, target_id: int, p_ne_m: Any, v_ne_mps: Any, cov: Any,
                 last_observed_s: float | None = None, flags: EstimateFlags | int = EstimateFlags.NONE,
                 track_id: int = 0) -> None:
        """Checks every field, in order, and keeps the checked values (arrays as read-only
        float64 copies); raises MessageError. Written out, with the dataclass's field order and
        defaults (the tests compare them): a generated ``__init__`` would first set every field
        unchecked, one frozen ``__setattr__`` at a time."""
        time_s = check_time(time_s, "time_s")
        target_id = _target(target_id, "target_id")
        arrays = estimate_arrays(p_ne_m, v_ne_mps, cov)  # float64 arrays: one check
        if arrays is None:  # anything else converts, or fails, check by check
            arrays = (check_vector(p_ne_m, "p_ne_m", 2), check_vector(v_ne_mps, "v_ne_mps", 2), check_covariance(cov))
        vars(self).update(
            time_s=time_s, target_id=target_id, p_ne_m=arrays[0], v_ne_mps=arrays[1], cov=arrays[2],
            last_observed_s=None if last_observed_s is None else check_time(last_observed_s, "last_observed_s"),
            flags=_ESTIMATE_FLAGS[check_int(int(flags), "flags", 0, 15)],
            track_id=check_int(track_id, "track_id", 0, 65535),
        )

    def to_mavlink(self, origin: GeoOrigin | None = None) -> Any:
        lat, lon = _need(origin).ne_to_e7(self.p_ne_m)
        last = 0 if self.last_observed_s is None else max(1, units.s_to_us(self.last_observed_s))
        vn, ve = self.v_ne_mps.tolist()
        return mavlink_module().MAVLink_target_estimate_message(
            units.s_to_us(self.time_s), last, self.target_id, lat, lon, vn, ve, cov_to_upper(self.cov),
            int(self.flags), self.track_id,
        )

    @classmethod
    def _from_fields(cls, m: Any, origin: GeoOrigin | None) -> TargetEstimate:
        """The fields converted in the constructor's order of arguments, then checked: the
        arrays by one compiled check (:func:`~protocol.validation.received_estimate_fault`),
        which sends anything it refuses, or any unusual type, through the constructor's own
        checks and their errors; the scalars as the constructor checks them, in its order."""
        last = None if m.last_observed_usec == 0 else units.us_to_s(m.last_observed_usec)
        time_s, target_id = units.us_to_s(m.time_usec), m.target_id
        p_ne, vn, ve = _need(origin).e7_to_ne(m.lat, m.lon), m.vn, m.ve
        upper, flags = upper_values(m.covariance), _ESTIMATE_FLAGS[m.flags & 15]
        v_ne, cov = np.empty(2), np.empty((4, 4))
        if (type(vn) is not float or type(ve) is not float or type(m.covariance) is not list
                or received_estimate_fault(p_ne, vn, ve, upper, v_ne, cov) != COVARIANCE_OK):
            return cls(time_s, target_id, p_ne, [vn, ve], upper_to_cov(upper), last, flags, m.track_id)
        return cls._unchecked(
            time_s=check_time(time_s, "time_s"), target_id=_target(target_id, "target_id"),
            p_ne_m=frozen(p_ne), v_ne_mps=frozen(v_ne), cov=frozen(cov),
            last_observed_s=None if last is None else check_time(last, "last_observed_s"), flags=flags,
            track_id=check_int(m.track_id, "track_id", 0, 65535),
        )


@dataclass(frozen=True, eq=False, init=False)
class PathClaim(_Typed):
    """PATH_CLAIM: ranked path target choice for one decision epoch (eq. 13 value)."""

    MSG_ID: ClassVar[int] = 61002
    time_s: float
    epoch: int
    target_id: int  #: NO_TARGET for none
    cost: float  #: eq. (13) path value, larger is better
    rank: int  #: 0 = sender's best choice
    second_target_id: int
    waypoint_ne_m: np.ndarray  #: (2,) planned waypoint, north/east about the origin

    def __init__(self, time_s: float, epoch: int, target_id: int, cost: float, rank: int, second_target_id: int,
                 waypoint_ne_m: Any) -> None:
        """Checks every field, in order, and keeps the checked values; raises MessageError.
        Written out for the reason :class:`TargetEstimate`'s is."""
        vars(self).update(
            time_s=check_time(time_s, "time_s"), epoch=check_int(epoch, "epoch", 0, 2**32 - 1),
            target_id=_target(target_id, "target_id", True), cost=check_float(cost, "cost"),
            rank=check_int(rank, "rank", 0, 255),
            second_target_id=_target(second_target_id, "second_target_id", True),
            waypoint_ne_m=check_vector(waypoint_ne_m, "waypoint_ne_m", 2),
        )

    def to_mavlink(self, origin: GeoOrigin | None = None) -> Any:
        lat, lon = _need(origin).ne_to_e7(self.waypoint_ne_m)
        return mavlink_module().MAVLink_path_claim_message(
            units.s_to_us(self.time_s), self.epoch, self.target_id, self.cost, self.rank,
            self.second_target_id, lat, lon,
        )

    @classmethod
    def _from_fields(cls, m: Any, origin: GeoOrigin | None) -> PathClaim:
        """The fields converted in the constructor's order of arguments, then checked as it
        checks them; the waypoint, a new array of two floats, needs no copy."""
        time_s, epoch, target_id, cost, rank, second = (
            units.us_to_s(m.time_usec), m.epoch, m.target_id, m.cost, m.rank, m.second_target_id)
        waypoint = _need(origin).e7_to_ne(m.waypoint_lat, m.waypoint_lon)
        if not all_within_float32(waypoint.tolist()):  # checked last: the constructor's error
            return cls(time_s, epoch, target_id, cost, rank, second, waypoint)
        return cls._unchecked(
            time_s=check_time(time_s, "time_s"), epoch=check_int(epoch, "epoch", 0, 2**32 - 1),
            target_id=_target(target_id, "target_id", True), cost=check_float(cost, "cost"),
            rank=check_int(rank, "rank", 0, 255), second_target_id=_target(second, "second_target_id", True),
            waypoint_ne_m=frozen(waypoint),
        )


@dataclass(frozen=True, eq=False)
class PathOptions(_Typed):
    """PATH_OPTIONS: a decision epoch's ranked path targets and their eq. (13) values in one
    message (Algorithm 2's bids), with the best option's second target and waypoint. Every option
    is a target: an entry of NO_TARGET makes the whole message implausible (where a PATH_CLAIM of
    no target is skipped). A target listed twice is held as two PATH_CLAIMs of it would be."""

    MSG_ID: ClassVar[int] = 61008
    time_s: float
    epoch: int
    target_ids: tuple[int, ...]  #: best first, 1 to MAX_PATH_OPTIONS
    values: tuple[float, ...]  #: eq. (13) path value of each, larger is better
    second_target_id: int  #: of the best option's path; NO_TARGET for none
    waypoint_ne_m: np.ndarray  #: (2,) the best option's planned waypoint, north/east about the origin

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", check_time(self.time_s, "time_s"))
        object.__setattr__(self, "epoch", check_int(self.epoch, "epoch", 0, 2**32 - 1))
        ids = tuple(_target(t, "target_ids[]") for t in self.target_ids)
        values = tuple(check_float(v, "values[]") for v in self.values)
        if len(ids) != len(values) or not 1 <= len(ids) <= MAX_PATH_OPTIONS:
            raise MessageError(f"target_ids and values need equal length, 1 to {MAX_PATH_OPTIONS}")
        object.__setattr__(self, "target_ids", ids)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "second_target_id", _target(self.second_target_id, "second_target_id", True))
        object.__setattr__(self, "waypoint_ne_m", check_vector(self.waypoint_ne_m, "waypoint_ne_m", 2))

    def to_mavlink(self, origin: GeoOrigin | None = None) -> Any:
        lat, lon = _need(origin).ne_to_e7(self.waypoint_ne_m)
        pad = MAX_PATH_OPTIONS - len(self.target_ids)
        return mavlink_module().MAVLink_path_options_message(
            units.s_to_us(self.time_s), self.epoch, len(self.target_ids),
            list(self.target_ids) + [NO_TARGET] * pad, list(self.values) + [0.0] * pad,
            self.second_target_id, lat, lon,
        )

    @classmethod
    def _from_fields(cls, m: Any, origin: GeoOrigin | None) -> PathOptions:
        n = m.option_count
        if n > MAX_PATH_OPTIONS:
            raise RemoteMessageError(f"option_count {n} > {MAX_PATH_OPTIONS}")
        return cls(units.us_to_s(m.time_usec), m.epoch, tuple(m.target_ids[:n]), tuple(m.values[:n]),
                   m.second_target_id, _need(origin).e7_to_ne(m.waypoint_lat, m.waypoint_lon))


@dataclass(frozen=True, eq=False)
class GimbalClaim(_Typed):
    """GIMBAL_CLAIM: chosen gimbal pose (eq. 12 cost) and the targets it covers."""

    MSG_ID: ClassVar[int] = 61003
    time_s: float
    epoch: int
    cost: float  #: eq. (12) cost, smaller is better
    centre_target_id: int  #: NO_TARGET for none
    pitch_deg: float  #: earth frame, -90..90
    yaw_deg: float  #: body frame, -360..360
    target_ids: tuple[int, ...] = ()
    distances_m: tuple[float, ...] = ()  #: sender's distance to each of target_ids

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", check_time(self.time_s, "time_s"))
        object.__setattr__(self, "epoch", check_int(self.epoch, "epoch", 0, 2**32 - 1))
        object.__setattr__(self, "cost", check_float(self.cost, "cost"))
        object.__setattr__(self, "centre_target_id", _target(self.centre_target_id, "centre_target_id", True))
        object.__setattr__(self, "pitch_deg", check_float(self.pitch_deg, "pitch_deg", -90.0, 90.0))
        object.__setattr__(self, "yaw_deg", check_float(self.yaw_deg, "yaw_deg", -360.0, 360.0))
        ids = tuple(_target(t, "target_ids[]") for t in self.target_ids)
        dists = tuple(check_float(d, "distances_m[]", 0.0) for d in self.distances_m)
        if len(ids) != len(dists) or len(ids) > MAX_GIMBAL_TARGETS:
            raise MessageError(f"target_ids and distances_m need equal length <= {MAX_GIMBAL_TARGETS}")
        object.__setattr__(self, "target_ids", ids)
        object.__setattr__(self, "distances_m", dists)

    def to_mavlink(self, origin: GeoOrigin | None = None) -> Any:
        pad = MAX_GIMBAL_TARGETS - len(self.target_ids)
        return mavlink_module().MAVLink_gimbal_claim_message(
            units.s_to_us(self.time_s), self.epoch, self.cost, self.centre_target_id,
            self.pitch_deg, self.yaw_deg, len(self.target_ids),
            list(self.target_ids) + [NO_TARGET] * pad, list(self.distances_m) + [0.0] * pad,
        )

    @classmethod
    def _from_fields(cls, m: Any, origin: GeoOrigin | None) -> GimbalClaim:
        n = m.target_count
        if n > MAX_GIMBAL_TARGETS:
            raise RemoteMessageError(f"target_count {n} > {MAX_GIMBAL_TARGETS}")
        return cls(
            units.us_to_s(m.time_usec), m.epoch, m.cost, m.centre_target_id, m.pitch_deg, m.yaw_deg,
            tuple(m.target_ids[:n]), tuple(m.distances_m[:n]),
        )


@dataclass(frozen=True, eq=False)
class TrackerStatus(_Typed):
    """TRACKER_STATUS: tracker mode, health and link counters."""

    MSG_ID: ClassVar[int] = 61004
    time_s: float
    mode: CooptrackMode
    packets_received: int = 0
    rejected_signature: int = 0
    rejected_malformed: int = 0
    rejected_implausible: int = 0
    estimates_fused: int = 0
    path_conflicts: int = 0
    gimbal_conflicts: int = 0
    targets_tracked: int = 0
    path_target_id: int = NO_TARGET
    vehicle_ok: bool = False
    gimbal_control: GimbalControl = GimbalControl.MOUNT
    gimbal_commands_refused: int = 0

    _COUNTERS: ClassVar[tuple[str, ...]] = (
        "packets_received", "rejected_signature", "rejected_malformed", "rejected_implausible",
        "estimates_fused", "path_conflicts", "gimbal_conflicts",
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", check_time(self.time_s, "time_s"))
        try:
            object.__setattr__(self, "mode", CooptrackMode(self.mode))
        except ValueError as exc:
            raise MessageError(f"mode must be a CooptrackMode, got {self.mode!r}") from exc
        for name in self._COUNTERS:  # counters saturate at the uint32 limit rather than wrap
            object.__setattr__(self, name, min(check_int(getattr(self, name), name, 0, 2**63), 2**32 - 1))
        object.__setattr__(self, "targets_tracked", check_int(self.targets_tracked, "targets_tracked", 0, 65535))
        object.__setattr__(self, "path_target_id", _target(self.path_target_id, "path_target_id", True))
        object.__setattr__(self, "vehicle_ok", bool(self.vehicle_ok))
        try:
            object.__setattr__(self, "gimbal_control", GimbalControl(self.gimbal_control))
        except ValueError as exc:
            raise MessageError(f"gimbal_control must be a GimbalControl, got {self.gimbal_control!r}") from exc
        refused = check_int(self.gimbal_commands_refused, "gimbal_commands_refused", 0, 2**63)
        object.__setattr__(self, "gimbal_commands_refused", min(refused, 2**32 - 1))

    def to_mavlink(self, origin: GeoOrigin | None = None) -> Any:
        return mavlink_module().MAVLink_tracker_status_message(
            units.s_to_us(self.time_s), int(self.mode), *(getattr(self, n) for n in self._COUNTERS),
            self.targets_tracked, self.path_target_id, int(self.vehicle_ok), int(self.gimbal_control),
            self.gimbal_commands_refused,
        )

    @classmethod
    def _from_fields(cls, m: Any, origin: GeoOrigin | None) -> TrackerStatus:
        if m.vehicle_ok > 1:
            raise RemoteMessageError(f"vehicle_ok must be 0 or 1, got {m.vehicle_ok}")
        # the gimbal fields are extensions: zero (MOUNT, none refused) from an older sender
        return cls(
            units.us_to_s(m.time_usec), m.mode, *(getattr(m, n) for n in cls._COUNTERS),
            m.targets_tracked, m.path_target_id, bool(m.vehicle_ok), m.gimbal_control,
            m.gimbal_commands_refused,
        )


@dataclass(frozen=True, eq=False)
class TargetTruth(_Typed):
    """TARGET_TRUTH: true target state from the simulator (evaluation logs only)."""

    MSG_ID: ClassVar[int] = 61005
    time_s: float
    target_id: int
    p_ne_m: np.ndarray  #: (2,) north, east about the origin
    v_ne_mps: np.ndarray  #: (2,)

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", check_time(self.time_s, "time_s"))
        object.__setattr__(self, "target_id", _target(self.target_id, "target_id"))
        object.__setattr__(self, "p_ne_m", check_vector(self.p_ne_m, "p_ne_m", 2))
        object.__setattr__(self, "v_ne_mps", check_vector(self.v_ne_mps, "v_ne_mps", 2))

    def to_mavlink(self, origin: GeoOrigin | None = None) -> Any:
        lat, lon = _need(origin).ne_to_e7(self.p_ne_m)
        return mavlink_module().MAVLink_target_truth_message(
            units.s_to_us(self.time_s), self.target_id, lat, lon, float(self.p_ne_m[0]),
            float(self.p_ne_m[1]), float(self.v_ne_mps[0]), float(self.v_ne_mps[1]),
        )

    @classmethod
    def _from_fields(cls, m: Any, origin: GeoOrigin | None) -> TargetTruth:
        # north_m/east_m are authoritative (no dependence on the receiver's origin).
        return cls(units.us_to_s(m.time_usec), m.target_id, [m.north_m, m.east_m], [m.vn, m.ve])


@dataclass(frozen=True, eq=False)
class CustodyBid(_Typed):
    """CUSTODY_BID: a tracker's bid (s, smaller is better) for keeping each of up to 16 targets in
    view (the custody method, :mod:`gcs.custody`)."""

    MSG_ID: ClassVar[int] = 61007
    time_s: float
    target_ids: tuple[int, ...] = ()
    bids_s: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "time_s", check_time(self.time_s, "time_s"))
        ids = tuple(_target(t, "target_ids[]") for t in self.target_ids)
        bids = tuple(check_float(b, "bids_s[]") for b in self.bids_s)
        if len(ids) != len(bids) or len(ids) > MAX_BID_TARGETS:
            raise MessageError(f"target_ids and bids_s need equal length <= {MAX_BID_TARGETS}")
        if len(set(ids)) != len(ids):
            raise MessageError(f"target_ids {ids} repeat a target")
        object.__setattr__(self, "target_ids", ids)
        object.__setattr__(self, "bids_s", bids)

    def to_mavlink(self, origin: GeoOrigin | None = None) -> Any:
        pad = MAX_BID_TARGETS - len(self.target_ids)
        return mavlink_module().MAVLink_custody_bid_message(
            units.s_to_us(self.time_s), len(self.target_ids),
            list(self.target_ids) + [NO_TARGET] * pad, list(self.bids_s) + [0.0] * pad,
        )

    @classmethod
    def _from_fields(cls, m: Any, origin: GeoOrigin | None) -> CustodyBid:
        n = m.target_count
        if n > MAX_BID_TARGETS:
            raise RemoteMessageError(f"target_count {n} > {MAX_BID_TARGETS}")
        return cls(units.us_to_s(m.time_usec), tuple(m.target_ids[:n]), tuple(m.bids_s[:n]))


TYPED_MESSAGES: dict[int, type] = {
    cls.MSG_ID: cls
    for cls in (TargetDetection, TargetEstimate, PathClaim, PathOptions, GimbalClaim, TrackerStatus,
                TargetTruth, CustodyBid)
}


def from_mavlink(msg: Any, origin: GeoOrigin | None = None) -> Any | None:
    """Typed view of a received cooptrack message, or None for any other message.

    Raises :class:`RemoteMessageError` if the content is implausible.
    """
    cls = TYPED_MESSAGES.get(msg.get_msgId())
    return None if cls is None else cls.from_mavlink(msg, origin)


def field_names(cls: type) -> list[str]:
    """Dataclass field names of a typed message (for generic logging and tests)."""
    return [f.name for f in fields(cls)]
