"""A tracker's fused tracks as ADS-B traffic, for a ground station's map.

QGroundControl draws every ADSB_VEHICLE it receives as traffic, and so does MAVProxy's ``adsb``
module; a tracker that publishes each of its targets as one (common.xml, message 246) shows them
on a stock ground station. One message per target:

========================  ===========================================================================
ADSB_VEHICLE field        value
========================  ===========================================================================
``ICAO_address``          :func:`icao_address`: ``0xBF0000 + target_id``
``lat``, ``lon``          the estimate, degE7 (:meth:`protocol.units.GeoOrigin.ne_to_e7`)
``altitude_type``         ``ADSB_ALTITUDE_TYPE_GEOMETRIC``: the targets drive on the ground, whose
                          height is the scenario origin's (docs/architecture.md#frames-and-units)
``altitude``              that ground height, mm
``heading``               course over ground from the estimated velocity, cdeg in [0, 36000)
``hor_velocity``          estimated ground speed, cm/s (at most 65535)
``ver_velocity``          0: ground targets
``callsign``              ``TGT<id>`` (:func:`callsign`), at most 8 characters and a null
``emitter_type``          ``ADSB_EMITTER_TYPE_SERVICE_SURFACE``: a surface vehicle
``tslc``                  seconds since the team last observed the target (0 to 255; 255 never)
``flags``                 ``VALID_COORDS | VALID_ALTITUDE | VALID_VELOCITY | VALID_CALLSIGN | SIMULATED``, and
                          ``VALID_HEADING`` unless the target stands still (no course then)
``squawk``                0 (no squawk: ``VALID_SQUAWK`` is not set)
========================  ===========================================================================

**The ICAO address.** ICAO Annex 10, Volume III, chapter 9 gives every State a block of the 24-bit
addresses; the block 0xB00000-0xBFFFFF is allocated to no State (kept for future use), so no
real aircraft transmits an address in it. MAVProxy's ``adsb`` module gives 0xB00000-0xB2FFFF its
own meaning (synthetic weather and birds), so the targets take the top of the block: ``0xBF0000 +
target_id`` for the target ids 0 to 65534 of the cooptrack dialect. Every tracker publishes a
target under the same address (one target, one icon on the map); a ground station that keys
traffic by address alone (QGroundControl) shows whichever tracker reported last.

ADSB_VEHICLE carries no uncertainty. The tracker sends the same tracks as TARGET_ESTIMATE
(cooptrack.xml, with the covariance) beside them; :mod:`tools.mavproxy_targets` draws its ellipse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from protocol import units
from protocol.messages import MAX_TARGET_ID
from protocol.units import GeoOrigin

ICAO_TARGET_BLOCK = 0xBF0000
"""The first ICAO address of the targets (see the module docstring)."""
CALLSIGN_PREFIX = "TGT"
STANDING_SPEED_MPS = 0.1
"""Below this estimated speed (m/s) a target has no course: VALID_HEADING is not set."""
NEVER_OBSERVED_TSLC_S = 255
"""``tslc`` (uint8, s) of a target nobody has observed, and the most any report says."""


def icao_address(target_id: int) -> int:
    """The 24-bit ICAO address of a target: ``0xBF0000 + target_id`` (module docstring)."""
    if not 0 <= target_id <= MAX_TARGET_ID:
        raise ValueError(f"target id must be 0 to {MAX_TARGET_ID}, got {target_id}")
    return ICAO_TARGET_BLOCK + target_id


def target_id_of_icao(icao: int) -> int | None:
    """The target id behind an address of :func:`icao_address`, or None for any other address."""
    target_id = icao - ICAO_TARGET_BLOCK
    return target_id if 0 <= target_id <= MAX_TARGET_ID else None


def callsign(target_id: int) -> bytes:
    """``TGT<id>`` as ASCII bytes (8 characters at most: pymavlink pads char[9] with nulls)."""
    icao_address(target_id)  # the same range check
    return f"{CALLSIGN_PREFIX}{target_id}".encode("ascii")


@dataclass(frozen=True)
class TrackReport:
    """One fused track as the tracker knows it.

    ``p_ne_m`` (2,) north/east about the scenario origin, on the ground; ``v_ne_mps`` (2,);
    ``since_observed_s``: seconds since the team last observed the target (None: never).
    """

    target_id: int
    p_ne_m: np.ndarray
    v_ne_mps: np.ndarray
    since_observed_s: float | None


def course_cdeg(v_ne_mps: np.ndarray) -> int:
    """Course over ground of a velocity, centidegrees clockwise from north in [0, 36000)."""
    course_deg = math.degrees(math.atan2(float(v_ne_mps[1]), float(v_ne_mps[0]))) % 360.0
    return units.deg_to_cdeg(course_deg) % 36000


def tslc_s(since_observed_s: float | None) -> int:
    """The ``tslc`` field: whole seconds since the last observation, 0 to 255 (255: never)."""
    if since_observed_s is None or not math.isfinite(since_observed_s):
        return NEVER_OBSERVED_TSLC_S
    return min(NEVER_OBSERVED_TSLC_S, max(0, int(since_observed_s)))


def adsb_vehicle(mav: Any, origin: GeoOrigin, report: TrackReport) -> Any:
    """The ADSB_VEHICLE message of one track (the module docstring's table); ``mav``: the
    generated dialect module. Raises ValueError for a position or id that cannot be sent."""
    lat_e7, lon_e7 = origin.ne_to_e7(np.asarray(report.p_ne_m, float))
    speed_mps = math.hypot(float(report.v_ne_mps[0]), float(report.v_ne_mps[1]))
    # SIMULATED: an estimate of a ground target, never an aircraft a collision-avoidance system
    # relaying ADS-B traffic should act on
    flags = (mav.ADSB_FLAGS_VALID_COORDS | mav.ADSB_FLAGS_VALID_ALTITUDE
             | mav.ADSB_FLAGS_VALID_VELOCITY | mav.ADSB_FLAGS_VALID_CALLSIGN | mav.ADSB_FLAGS_SIMULATED)
    heading = 0
    if speed_mps >= STANDING_SPEED_MPS:
        flags |= mav.ADSB_FLAGS_VALID_HEADING
        heading = course_cdeg(report.v_ne_mps)
    return mav.MAVLink_adsb_vehicle_message(
        icao_address(report.target_id), lat_e7, lon_e7, mav.ADSB_ALTITUDE_TYPE_GEOMETRIC,
        units.m_to_mm(origin.alt_m), heading, min(65535, round(speed_mps * 100.0)), 0,
        callsign(report.target_id), mav.ADSB_EMITTER_TYPE_SERVICE_SURFACE,
        tslc_s(report.since_observed_s), flags, 0,
    )
