"""Gimbal rate and angle limits, slewing, stabilized (mount) mode."""

import dataclasses
import math

import pytest

from mission import frames
from vehicle_sim.gimbal import Gimbal, MountMode
from mission.scenario import load_scenario


@pytest.fixture(scope="module")
def cfg():
    return load_scenario().gimbal


def test_starts_looking_down(cfg):
    g = Gimbal(cfg)
    assert (g.az_rad, g.el_rad) == (0.0, -math.pi / 2)


def test_rate_limit_and_arrival(cfg):
    g = Gimbal(cfg, az_rad=0.0, el_rad=-math.pi / 2)
    g.command_body(math.radians(90), math.radians(-30))
    rate = math.radians(cfg.max_rate_dps)
    prev = (g.az_rad, g.el_rad)
    for _ in range(50):  # 1 s at 50 Hz
        az, el = g.step(0.02)
        assert abs(az - prev[0]) <= rate * 0.02 + 1e-12
        assert abs(el - prev[1]) <= rate * 0.02 + 1e-12
        prev = (az, el)
    assert g.az_rad == pytest.approx(rate * 1.0)  # still slewing: 60 deg of 90
    assert g.el_rad == pytest.approx(math.radians(-30))  # 60 deg: arrived
    for _ in range(50):
        g.step(0.02)
    assert g.az_rad == pytest.approx(math.radians(90))


def test_angle_limits(cfg):
    g = Gimbal(cfg)
    g.command_body(0.0, math.radians(30))  # above the horizon: clipped at el_max
    for _ in range(200):
        g.step(0.02)
    assert g.el_rad == pytest.approx(math.radians(cfg.el_max_deg))
    limited = Gimbal(dataclasses.replace(cfg, az_min_deg=-120.0, az_max_deg=120.0))
    limited.command_body(math.radians(170), -0.5)
    for _ in range(300):
        limited.step(0.02)
    assert limited.az_rad == pytest.approx(math.radians(120))


def test_continuous_azimuth_takes_short_way(cfg):
    g = Gimbal(cfg, az_rad=math.radians(170), el_rad=-0.5)
    g.command_body(math.radians(-170), -0.5)
    for _ in range(10):  # 20 deg the short way at 60 deg/s: 1/3 s
        g.step(0.05)
    assert g.az_rad == pytest.approx(math.radians(-170))


def test_limited_azimuth_goes_the_long_way(cfg):
    limited = dataclasses.replace(cfg, az_min_deg=-175.0, az_max_deg=175.0)
    g = Gimbal(limited, az_rad=math.radians(170), el_rad=-0.5)
    g.command_body(math.radians(-170), -0.5)
    g.step(1.0)
    assert g.az_rad == pytest.approx(math.radians(110))


def test_stabilized_mode_tracks_earth_pitch(cfg):
    g = Gimbal(cfg, az_rad=0.0, el_rad=-0.5)
    pitch_cmd, yaw_cmd = math.radians(-40), math.radians(30)
    g.command_mount(pitch_cmd, yaw_cmd)
    assert g.mode is MountMode.STABILIZED
    for roll in (0.0, 0.3, -0.4):
        for _ in range(200):
            g.step(0.02, roll_rad=roll, pitch_rad=0.05)
        # the optical axis, seen in the level frame, has the commanded earth pitch and body yaw
        p, y = frames.body_to_mount_angles(g.az_rad, g.el_rad, roll, 0.05)
        assert p == pytest.approx(pitch_cmd, abs=1e-9)
        assert y == pytest.approx(yaw_cmd, abs=1e-9)


def test_a_three_axis_gimbal_holds_the_commanded_attitude_about_the_horizon(cfg):
    """Whatever the bank, its angles are the command itself: pitch about the horizon, yaw from
    the heading (roll and pitch of the body do not enter)."""
    g = Gimbal(dataclasses.replace(cfg, kind="three_axis"), az_rad=0.0, el_rad=-0.5)
    pitch_cmd, yaw_cmd = math.radians(-40), math.radians(30)
    g.command_mount(pitch_cmd, yaw_cmd)
    for roll in (0.0, 0.3, -0.4):
        for _ in range(200):
            g.step(0.02, roll_rad=roll, pitch_rad=0.05)
        assert (g.az_rad, g.el_rad) == pytest.approx((yaw_cmd, pitch_cmd), abs=1e-12)


def test_a_three_axis_gimbal_keeps_its_limits_and_slew(cfg):
    g = Gimbal(dataclasses.replace(cfg, kind="three_axis", el_min_deg=-60.0), az_rad=0.0, el_rad=-0.5)
    g.command_mount(math.radians(-80), math.radians(90))
    rate = math.radians(cfg.max_rate_dps)
    g.step(0.5, roll_rad=0.4)
    assert g.az_rad == pytest.approx(0.5 * rate)  # slewing at the rate limit
    for _ in range(100):
        g.step(0.02, roll_rad=0.4)
    assert (g.az_rad, g.el_rad) == pytest.approx((math.radians(90), math.radians(-60)))  # clipped
