"""Tracks as ADSB_VEHICLE (gcs.adsb_tracks): the address, the callsign and every field on the wire."""

import math

import numpy as np
import pytest

from gcs.adsb_tracks import (
    ICAO_TARGET_BLOCK, MAX_TARGET_ID, TrackReport, adsb_vehicle, callsign, course_cdeg, icao_address,
    target_id_of_icao, tslc_s,
)
from protocol.codec import Codec
from protocol.dialect import mavlink_module
from protocol.units import GeoOrigin

MAV = mavlink_module()
ORIGIN = GeoOrigin(47.3977, 8.5456, 488.0)
MAVPROXY_SYNTHETIC = range(0xB00000, 0xB30000)  # MAVProxy's adsb module: its weather and birds
VALID = (MAV.ADSB_FLAGS_VALID_COORDS | MAV.ADSB_FLAGS_VALID_ALTITUDE | MAV.ADSB_FLAGS_VALID_VELOCITY
         | MAV.ADSB_FLAGS_VALID_CALLSIGN | MAV.ADSB_FLAGS_SIMULATED)


def _wire(msg):
    """The message as a ground station receives it."""
    (decoded,) = Codec(255, 190).feed(Codec(1, 191).encode(msg), end_of_packet=True)
    return decoded


@pytest.mark.parametrize("target_id", [0, 1, 7, MAX_TARGET_ID])
def test_the_address_is_in_the_unallocated_block_and_gives_the_target_back(target_id):
    icao = icao_address(target_id)
    assert 0xB00000 <= icao <= 0xBFFFFF and icao not in MAVPROXY_SYNTHETIC
    assert icao == ICAO_TARGET_BLOCK + target_id
    assert target_id_of_icao(icao) == target_id


def test_other_addresses_are_no_target():
    assert target_id_of_icao(0xA12345) is None  # a US aircraft
    assert target_id_of_icao(ICAO_TARGET_BLOCK + MAX_TARGET_ID + 1) is None


@pytest.mark.parametrize("target_id", [-1, MAX_TARGET_ID + 1])
def test_an_id_outside_the_dialect_has_no_address(target_id):
    with pytest.raises(ValueError, match="target id"):
        icao_address(target_id)
    with pytest.raises(ValueError, match="target id"):
        callsign(target_id)


def test_the_longest_callsign_fits_and_crosses_the_wire():
    report = TrackReport(MAX_TARGET_ID, np.zeros(2), np.zeros(2), None)
    assert callsign(MAX_TARGET_ID) == b"TGT65534"  # 8 characters and the null of char[9]
    assert _wire(adsb_vehicle(MAV, ORIGIN, report)).callsign == "TGT65534"


def test_every_field_of_a_moving_target():
    p, v = np.array([120.0, -340.0]), np.array([-3.0, 4.0])
    msg = _wire(adsb_vehicle(MAV, ORIGIN, TrackReport(3, p, v, 2.7)))
    assert (msg.lat, msg.lon) == ORIGIN.ne_to_e7(p)
    assert msg.ICAO_address == 0xBF0003 and msg.callsign == "TGT3"
    assert msg.altitude_type == MAV.ADSB_ALTITUDE_TYPE_GEOMETRIC and msg.altitude == 488_000  # the ground, mm
    expected_course = math.degrees(math.atan2(4.0, -3.0)) % 360.0  # 126.87 deg: south-east
    assert msg.heading == round(expected_course * 100)
    assert msg.hor_velocity == 500 and msg.ver_velocity == 0  # 5 m/s on the ground
    assert msg.emitter_type == MAV.ADSB_EMITTER_TYPE_SERVICE_SURFACE
    assert msg.tslc == 2 and msg.squawk == 0
    assert msg.flags == VALID | MAV.ADSB_FLAGS_VALID_HEADING


def test_a_standing_target_has_no_course():
    msg = adsb_vehicle(MAV, ORIGIN, TrackReport(1, np.zeros(2), np.array([0.01, 0.0]), 0.0))
    assert msg.flags == VALID and msg.heading == 0


@pytest.mark.parametrize(("v_ne", "cdeg"), [((1.0, 0.0), 0), ((0.0, 1.0), 9000), ((-1.0, 0.0), 18000),
                                            ((0.0, -1.0), 27000), ((1.0, -1e-9), 0)])
def test_course_is_clockwise_from_north_below_a_full_turn(v_ne, cdeg):
    assert course_cdeg(np.array(v_ne)) == cdeg


@pytest.mark.parametrize(("since_s", "tslc"), [(None, 255), (math.inf, 255), (0.4, 0), (3.9, 3), (1e6, 255)])
def test_time_since_last_contact(since_s, tslc):
    assert tslc_s(since_s) == tslc


def test_a_position_beyond_the_wire_is_refused():
    with pytest.raises(ValueError):
        adsb_vehicle(MAV, ORIGIN, TrackReport(1, np.array([np.nan, 0.0]), np.zeros(2), None))
