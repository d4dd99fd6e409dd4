"""The composed pure vehicle: time grid, events, truth vs reported, reproducibility."""

import dataclasses
import math

import numpy as np
import pytest

from vehicle_sim.airframe import GuidanceMode
from vehicle_sim.initial import initial_conditions, vehicle_rng
from mission.scenario import load_scenario
from vehicle_sim.sim import VehicleSim, mount_angles_for_point
from vehicle_sim.targets import TargetTruth
from vehicle_sim.world import City

SEED = 7


@pytest.fixture(scope="module")
def world():
    s = load_scenario()
    city = City(s.city)
    return s, city, TargetTruth(city, s.targets, SEED), initial_conditions(s, SEED, city)


def _vehicle(world, uav=0):
    s, city, truth, ic = world
    return VehicleSim(s, city, truth, ic.uav_states[uav], vehicle_rng(SEED, uav))


def _chase(v, truth, t_end, dt, target=0, events=None):
    t = 0.0
    events = [] if events is None else events
    while t < t_end - 1e-9:
        t = min(t + dt, t_end)
        p = np.append(truth.state_at(t)[0][target], 0.0)
        v.command_waypoint(p)
        v.command_mount(*mount_angles_for_point(v.state, p))
        events.append(v.step(t))
    return events


def _flatten(events):
    tel = [x for e in events for x in e.telemetry]
    frames = [x for e in events for x in e.frames]
    return tel, frames


def test_rates_and_grid(world):
    v = _vehicle(world)
    tel, frames = _flatten([v.step(10.0)])
    assert len(tel) == 101 and len(frames) == 101  # t = 0, 0.1, ..., 10
    np.testing.assert_allclose([x.time_s for x in tel], np.arange(101) / 10.0)
    assert [f.frame_number for f in frames] == list(range(101))
    assert v.t_s == pytest.approx(10.0)
    assert v.step(10.005).telemetry == ()  # no grid instant passed
    assert tel[-1].mode is GuidanceMode.FAILSAFE_LOITER


def test_step_pattern_does_not_matter(world):
    s, city, truth, ic = world
    a, b = _vehicle(world), _vehicle(world)
    tel_a, fr_a = _flatten([a.step(t) for t in np.arange(0.0, 20.0001, 0.1)])
    tel_b, fr_b = _flatten([b.step(t) for t in np.arange(0.0, 20.0001, 0.7)] + [b.step(20.0)])
    assert len(tel_a) == len(tel_b)
    for x, y in zip(tel_a, tel_b):
        np.testing.assert_allclose(x.true_pose.p_ned_m, y.true_pose.p_ned_m, atol=1e-9)
        np.testing.assert_array_equal(x.reported_pose.p_ned_m, y.reported_pose.p_ned_m)
    assert [d for f in fr_a for d in f.detections] == [d for f in fr_b for d in f.detections]


def test_chasing_a_target_sees_it_with_true_pose(world):
    s, city, truth, ic = world
    v = _vehicle(world)
    tel, frames = _flatten(_chase(v, truth, 60.0, 0.1))
    dets = [(f, d) for f in frames for d in f.detections]
    assert len(dets) > 50
    for f, d in dets:
        pos = np.append(truth.state_at(d.capture_time_s)[0][d.target_id], 0.0)
        x, y, _ = v.camera.project(f.true_pose, pos[None])
        assert math.hypot(d.x_px - x[0], d.y_px - y[0]) < 6.0 * s.camera.pixel_noise_px
    # reported pose differs from truth by the navigation errors, metres not kilometres
    err = np.array([t.reported_pose.p_ned_m - t.true_pose.p_ned_m for t in tel])
    assert 0.01 < np.abs(err).mean() < 20.0
    for t in tel:  # altitude held, speed constant
        assert t.true_pose.p_ned_m[2] == -100.0
        assert np.linalg.norm(t.true_velocity_ned_mps) == pytest.approx(13.0)


def test_nav_errors_do_not_depend_on_commands(world):
    s, city, truth, ic = world
    chased, idle = _vehicle(world), _vehicle(world)
    tel_a, _ = _flatten(_chase(chased, truth, 10.0, 0.1, target=1))
    tel_b, _ = _flatten([idle.step(10.0)])
    assert len(tel_a) == len(tel_b) == 101  # the same samples, 0 to 10 s at 10 Hz: zip compares them all
    for x, y in zip(tel_a, tel_b):
        np.testing.assert_allclose(
            x.reported_pose.p_ned_m - x.true_pose.p_ned_m,
            y.reported_pose.p_ned_m - y.true_pose.p_ned_m,
            atol=1e-12,
        )


def test_gimbal_follows_mount_command(world):
    v = _vehicle(world)
    v.command_mount(math.radians(-45.0), math.radians(90.0))
    tel, _ = _flatten([v.step(5.0)])
    from mission.frames import body_to_mount_angles

    p = tel[-1].true_pose
    pitch, yaw = body_to_mount_angles(p.gimbal_az_rad, p.gimbal_el_rad, p.roll_rad, p.pitch_rad)
    assert math.degrees(pitch) == pytest.approx(-45.0, abs=0.5)
    assert math.degrees(yaw) == pytest.approx(90.0, abs=0.5)


@pytest.mark.slow
def test_a_built_vehicle_compiles_nothing_while_it_flies_and_detects():
    """In a fresh interpreter (in this one, other tests have compiled signatures already)."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    probe = Path(__file__).with_name("_warmup_probe.py")
    result = subprocess.run([sys.executable, str(probe)], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert json.loads(result.stdout.splitlines()[-1]) == {}


def test_false_alarms_leave_the_other_random_streams_as_they_were(world):
    """Clutter has its own generator: the target detections and the reported poses of a run with
    false alarms are those of the run without, bit for bit, and only the clutter is added."""
    s, city, truth, ic = world
    cluttered = dataclasses.replace(s, camera=dataclasses.replace(s.camera, false_alarms_per_frame=2.0))
    plain = _chase(_vehicle(world), truth, 5.0, 0.1)
    noisy = _chase(VehicleSim(cluttered, city, truth, ic.uav_states[0], vehicle_rng(SEED, 0)), truth, 5.0, 0.1)
    plain_frames = [f for e in plain for f in e.frames]
    noisy_frames = [f for e in noisy for f in e.frames]
    assert len(plain_frames) == len(noisy_frames) == 51  # frames 0 to 50
    alarms = 0
    for a, b in zip(plain_frames, noisy_frames):
        targets = [d for d in b.detections if d.target_id is not None]
        assert targets == list(a.detections)
        assert b.detections[:len(targets)] == a.detections  # the targets first
        assert b.reported_pose.p_ned_m.tobytes() == a.reported_pose.p_ned_m.tobytes()
        alarms += len(b.detections) - len(targets)
    assert 62 <= alarms <= 142  # Poisson(2) over 51 frames: 102 +- 10


def test_the_detector_streams_are_those_of_the_two_stream_split():
    """rng.spawn(3)'s first two children are rng.spawn(2)'s: adding the clutter stream shifted nothing."""
    two, three = vehicle_rng(SEED, 1).spawn(2), vehicle_rng(SEED, 1).spawn(3)
    for a, b in zip(two, three):
        assert a.random(8).tobytes() == b.random(8).tobytes()
