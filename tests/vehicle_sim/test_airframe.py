"""Airframe kinematics (eq. 7 + coordinated turn) and orbit guidance."""

import dataclasses
import math

import numpy as np
import pytest

from vehicle_sim.airframe import Airframe, AirframeState, GuidanceMode, orbit_roll_command, step_kinematics
from mission.scenario import GRAVITY_MPS2, load_scenario


@pytest.fixture(scope="module")
def uav():
    return load_scenario().uavs


def _start(yaw=0.0, p=(0.0, 0.0, -100.0)):
    return AirframeState(p_ned_m=np.array(p), yaw_rad=yaw, airspeed_mps=13.0)


def test_straight_flight_is_eq7(uav):
    s = _start(yaw=0.3)
    for _ in range(100):
        s = step_kinematics(s, 0.0, 0.02, uav)
    np.testing.assert_allclose(s.p_ned_m, [26 * math.cos(0.3), 26 * math.sin(0.3), -100.0], atol=1e-9)


def test_turn_radius_at_bank_limit(uav):
    s = _start()
    track = []
    for k in range(3000):  # command far beyond the limit: it must saturate
        s = step_kinematics(s, 10.0, 0.02, uav)
        if k > 500:
            track.append(s.p_ned_m[:2].copy())
        assert abs(s.roll_rad) <= math.radians(uav.max_bank_deg) + 1e-12
    track = np.array(track)
    centre = 0.5 * (track.max(0) + track.min(0))
    radius = np.linalg.norm(track - centre, axis=1)
    expected = 13.0**2 / (GRAVITY_MPS2 * math.tan(math.radians(35.0)))
    np.testing.assert_allclose(radius, expected, rtol=2e-3)
    assert uav.min_turn_radius_m == pytest.approx(expected)
    assert np.all(s.p_ned_m[2] == -100.0)


def test_speed_is_constant(uav):
    s = _start()
    rng = np.random.default_rng(0)
    prev = s.p_ned_m
    for _ in range(500):
        s = step_kinematics(s, rng.uniform(-1, 1), 0.02, uav)
        # chord of an arc: |dp| = 2 R sin(dpsi/2) <= Va dt, equal to first order
        assert np.linalg.norm(s.p_ned_m - prev) == pytest.approx(13.0 * 0.02, rel=1e-4)
        assert s.airspeed_mps == 13.0 and s.p_ned_m[2] == -100.0
        prev = s.p_ned_m
    np.testing.assert_allclose(np.linalg.norm(s.velocity_ned_mps), 13.0)


def test_roll_first_order(uav):
    s = _start()
    s = step_kinematics(s, 0.2, uav.roll_time_constant_s, uav)
    assert s.roll_rad == pytest.approx(0.2 * (1 - math.exp(-1)))


def _fly(af, seconds, dt=0.02):
    out = []
    for _ in range(int(round(seconds / dt))):
        af.step(dt)
        out.append(af.state.p_ned_m.copy())
    return np.array(out)


@pytest.mark.parametrize("start_p,yaw", [((600.0, -300.0, -100.0), 2.0), ((0.0, 30.0, -100.0), -1.0)])
def test_loiter_converges_to_radius(uav, start_p, yaw):
    af = Airframe(uav, _start(yaw=yaw, p=start_p))
    centre = np.array([100.0, 50.0, -100.0])
    track = []
    for k in range(int(150 / 0.02)):
        if k % 5 == 0:
            af.command_waypoint(centre)  # the tracker re-commands at 10 Hz
        af.step(0.02)
        track.append(af.state.p_ned_m.copy())
    assert af.mode is GuidanceMode.WAYPOINT
    last = np.array(track[-int(40 / 0.02):])  # > one orbit (2 pi 100 / 13 = 48 s ... most of one)
    dist = np.linalg.norm(last[:, :2] - centre[:2], axis=1)
    np.testing.assert_allclose(dist, uav.loiter_radius_m, atol=2.0)
    # clockwise seen from above: the bearing from the centre increases
    bearing = np.unwrap(np.arctan2(last[:, 1] - centre[1], last[:, 0] - centre[0]))
    assert np.all(np.diff(bearing) > 0)


def test_custom_radius_and_too_small_radius(uav):
    af = Airframe(uav, _start())
    af.command_waypoint(np.array([0.0, 300.0, -100.0]), loiter_radius_m=60.0)
    for k in range(int(120 / 0.02)):
        if k % 5 == 0:
            af.command_waypoint(np.array([0.0, 300.0, -100.0]), loiter_radius_m=60.0)
        af.step(0.02)
    assert np.linalg.norm(af.state.p_ned_m[:2] - [0.0, 300.0]) == pytest.approx(60.0, abs=2.0)
    with pytest.raises(ValueError, match="minimum turn radius"):
        af.command_waypoint(np.zeros(3), loiter_radius_m=10.0)


def test_failsafe_loiter_after_timeout(uav):
    af = Airframe(uav, _start(yaw=0.0))
    target = np.array([2000.0, 0.0, -100.0])  # far away: it flies straight north
    af.command_waypoint(target)
    _fly(af, uav.command_timeout_s - 0.1)
    assert af.mode is GuidanceMode.WAYPOINT
    _fly(af, 0.2)
    assert af.mode is GuidanceMode.FAILSAFE_LOITER
    where = af.center_ned_m.copy()
    assert where[0] == pytest.approx(13.0 * uav.command_timeout_s, abs=0.5)
    track = _fly(af, 120.0)
    dist = np.linalg.norm(track[-2000:, :2] - where[:2], axis=1)
    np.testing.assert_allclose(dist, uav.loiter_radius_m, atol=2.0)
    af.command_waypoint(target)  # a new command ends the failsafe
    assert af.mode is GuidanceMode.WAYPOINT


def test_failsafe_before_first_command(uav):
    af = Airframe(uav, _start(p=(100.0, 100.0, -100.0)))
    track = _fly(af, 100.0)
    assert af.mode is GuidanceMode.FAILSAFE_LOITER
    dist = np.linalg.norm(track[-1500:, :2] - [100.0, 100.0], axis=1)
    np.testing.assert_allclose(dist, uav.loiter_radius_m, atol=2.0)


def test_state_is_frozen():
    s = _start()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.yaw_rad = 1.0
    with pytest.raises(ValueError):
        s.p_ned_m[0] = 5.0


@pytest.mark.parametrize("clockwise", [True, False])
def test_float_state_loop_is_the_array_functions_bit_for_bit(uav, clockwise):
    """Airframe steps plain floats; it must give exactly step_kinematics of orbit_roll_command."""
    rng = np.random.default_rng(11)
    start = _start(yaw=float(rng.uniform(-math.pi, math.pi)), p=(350.0, -120.0, -100.0))
    af = Airframe(uav, start)
    af.command_waypoint(np.array([-40.0, 75.0, -100.0]), 60.0, clockwise)
    reference = start
    for _ in range(2000):
        dt = float(rng.choice([0.02, 0.02 + 1e-17, rng.uniform(0.001, 0.1)]))
        af.keep_alive()  # no lost-link failsafe: the reference orbits the same centre
        cmd = orbit_roll_command(reference, af.center_ned_m, af.radius_m, af.clockwise, uav)
        assert af.roll_command_rad() == cmd
        reference = step_kinematics(reference, cmd, dt, uav)
        af.step(dt)
        got = af.state
        np.testing.assert_array_equal(got.p_ned_m, reference.p_ned_m)
        assert (got.yaw_rad, got.roll_rad, got.pitch_rad) == (reference.yaw_rad, reference.roll_rad, reference.pitch_rad)


def test_velocity_is_the_airspeed_times_the_unit_heading_bit_for_bit():
    rng = np.random.default_rng(9)
    for airspeed, yaw in [*zip(rng.uniform(0.1, 40.0, 200), rng.uniform(-4.0, 4.0, 200)), (13.0, 0.0),
                          (13.0, math.pi), (1e-300, 1.0), (np.float64(13.0), np.float64(-2.0))]:
        state = AirframeState(np.zeros(3), yaw_rad=yaw, airspeed_mps=airspeed)
        expected = airspeed * np.array([math.cos(yaw), math.sin(yaw), 0.0])
        got = state.velocity_ned_mps
        np.testing.assert_array_equal(got, expected)
        assert np.signbit(got).tolist() == np.signbit(expected).tolist() and got.dtype == np.float64


def test_float_accessors_are_the_state_ones_bit_for_bit(uav):
    start = AirframeState(np.array([np.float64(12.25), 7, -100.0]), np.float64(0.7), airspeed_mps=13)
    af = Airframe(uav, start)
    af.command_waypoint(np.array([-40.0, 75.0, -100.0]))
    for k in range(300):
        if k == 150:
            af.set_airspeed(15.5)
        state = af.state
        np.testing.assert_array_equal(af.position_ned_m(), state.p_ned_m)
        np.testing.assert_array_equal(af.velocity_ned_mps(), state.velocity_ned_mps)
        assert (af.yaw_rad, af.airspeed_mps) == (state.yaw_rad, state.airspeed_mps)
        assert af.position_ned_m().flags.writeable and af.position_ned_m() is not af.position_ned_m()
        af.step(0.02)
