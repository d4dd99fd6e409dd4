"""The clairvoyant coverage bound (bench/coverage_bound.py, bench/bound_planner.py): its pieces
against answers worked out by hand or by brute force, and a short run against the tracker."""

import math
from itertools import product

import numpy as np
import pytest

from bench.bound_planner import (
    PlannerConfig, best_new, candidate_axes, choose_aim, choose_team_centres, popcount, rollout,
)
from bench.coverage_bound import bound_coverage, fly_bound, main, no_buildings, tracker_coverage
from mission import frames
from vehicle_sim.camera import Camera
from vehicle_sim.initial import uav_start_state, vehicle_rng
from vehicle_sim.pose import Pose
from mission.scenario import load_scenario
from vehicle_sim.sim import VehicleSim
from vehicle_sim.targets import TargetTruth
from vehicle_sim.world import City


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


def _angles_deg(axis, directions):
    return np.degrees(np.arccos(np.clip(directions @ axis, -1.0, 1.0)))


def test_candidate_axes_are_equidistant_from_their_targets():
    rng = np.random.default_rng(7)
    d = rng.normal([0.3, 0.2, 1.0], 0.2, (4, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    axes = candidate_axes(d)
    assert axes.shape == (4 + 6 + 4, 3)
    np.testing.assert_allclose(np.linalg.norm(axes, axis=1), 1.0)
    np.testing.assert_allclose(axes[:4], d)
    pair = _angles_deg(axes[4], d[[0, 1]])  # (0, 1): the first pair
    assert pair[0] == pytest.approx(pair[1])
    for axis, members in zip(axes[10:], [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]):
        angles = _angles_deg(axis, d[list(members)])
        np.testing.assert_allclose(angles, angles[0], atol=1e-9)
        assert angles[0] < 45.0  # the near circumcentre, not its antipode


def test_popcount_and_best_new():
    assert popcount(np.array([0, 1, 0b1011, 0b11111])).tolist() == [0, 1, 3, 5]
    masks = np.array([[0b001, 0b011, 0b110]])
    new, held = best_new(masks, np.array([0b010]))
    # adds 1, 1, 1 target: the tie goes to the axis holding the most (0b011 or 0b110: the first)
    assert new.tolist() == [1] and held.tolist() == [0b011]
    new, held = best_new(masks, np.array([0b001]))
    assert new.tolist() == [2] and held.tolist() == [0b110]


def _pixel(target, pose, f_px):
    return frames.project_to_pixel(target, pose.p_ned_m, f_px, pose.roll_rad, pose.pitch_rad, pose.yaw_rad,
                                   pose.gimbal_az_rad, pose.gimbal_el_rad)


def _in_image(target, pose, camera):
    pixel = _pixel(target, pose, camera.f_px)
    return pixel is not None and abs(pixel[0]) <= camera.half_width_px and abs(pixel[1]) <= camera.half_height_px


@pytest.mark.parametrize("held_other, expected", [(0b000, 0b011), (0b011, 0b100)])
def test_aim_frames_the_most_targets_nobody_else_sees(scenario, held_other, expected):
    # Level UAV 100 m up; two targets 25 m apart ahead (13 deg apart from the UAV), one behind.
    camera = Camera(scenario.camera)
    pose = Pose(np.array([0.0, 0.0, -100.0]), 0.0, 0.0, 0.0, 0.0, -math.pi / 2)
    targets = np.array([[50.0, 0.0, 0.0], [50.0, 25.0, 0.0], [-80.0, -60.0, 0.0]])
    aim = choose_aim(camera, None, pose, 0.0, (-math.pi / 2, 0.0), math.radians(60.0), targets, held_other)
    assert aim.holds == expected and aim.new == expected & ~held_other
    # independently: put the gimbal where the command leads and project with the pinhole of eq. (1)
    az, el = frames.mount_to_body_angles(aim.mount_pitch_rad, aim.mount_yaw_rad, 0.0, 0.0)
    there = Pose(pose.p_ned_m, 0.0, 0.0, 0.0, az, el)
    assert [_in_image(t, there, camera) for t in targets] == [bool(expected >> k & 1) for k in range(3)]


def test_aim_with_nothing_in_range_turns_to_the_nearest_free_target(scenario):
    camera = Camera(scenario.camera)
    pose = Pose(np.array([0.0, 0.0, -100.0]), 0.0, 0.0, 0.0, 0.0, -math.pi / 2)
    targets = np.array([[0.0, 400.0, 0.0], [-300.0, 0.0, 0.0], [0.0, -500.0, 0.0]])  # all beyond 250 m
    aim = choose_aim(camera, None, pose, 0.0, (-math.pi / 2, 0.0), 1.0, targets, held_other=0b010)
    assert aim.holds == 0 and aim.mount_yaw_rad == pytest.approx(math.pi / 2)  # east, to target 0


def test_team_centres_match_a_brute_force_only_after_alternating():
    # Two UAVs, two candidates each, two horizon samples, one axis per sample (holds as bit masks):
    # UAV A can hold target 0 or target 1; UAV B target 0 or nothing. Best team: A on 1, B on 0.
    holds_a = np.array([[[0b01], [0b01]], [[0b10], [0b10]]])
    holds_b = np.array([[[0b01], [0b01]], [[0b00], [0b00]]])
    ends = [np.zeros((2, 2)), np.zeros((2, 2))]
    targets_end = np.zeros((2, 2))
    brute = max(product(range(2), range(2)),
                key=lambda ab: popcount(holds_a[ab[0], :, 0] | holds_b[ab[1], :, 0]).sum())
    assert brute == (1, 0)
    chosen, held = choose_team_centres([holds_a, holds_b], ends, targets_end, 3, 0.0)
    assert tuple(chosen) == brute and [h.tolist() for h in held] == [[0b10, 0b10], [0b01, 0b01]]
    once, _ = choose_team_centres([holds_a, holds_b], ends, targets_end, 1, 0.0)
    assert tuple(once) == (0, 0)  # one round: both on target 0


def test_an_idle_uav_heads_for_the_nearest_target_nobody_holds():
    holds = np.zeros((3, 2, 1), np.int64)
    ends = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 300.0]])
    targets_end = np.array([[90.0, 0.0], [0.0, 290.0]])
    chosen, _ = choose_team_centres([holds], [ends], targets_end, 1, 1e-4)
    assert chosen == [1]


def test_rollout_flies_like_the_simulator(scenario):
    city = City(scenario.city)
    truth = TargetTruth(city, scenario.targets, 1)
    sim = VehicleSim(scenario, city, truth, uav_start_state(scenario, city, 1, 0), vehicle_rng(1, 0))
    centre = sim.state.p_ned_m + np.array([-150.0, 80.0, 0.0])  # behind and to the side: a turn first
    config = PlannerConfig(horizon_s=10.0, horizon_sample_s=1.0)
    predicted = rollout(sim.airframe.to_vector(), centre[None, :2], scenario.uavs.loiter_radius_m, config)[0]
    flown = []
    for i in range(1, 101):
        if i % 20 == 1:
            sim.command_waypoint(centre, scenario.uavs.loiter_radius_m)  # renewed, as the bench does
        sim.step(0.1 * i)
        if i % 10 == 0:
            flown.append(sim.state.p_ned_m[:2])
    np.testing.assert_allclose(predicted, np.array(flown), atol=2.0)  # 0.1 s steps against 0.02 s


def test_no_buildings_keeps_the_roads(scenario):
    open_city = no_buildings(scenario)
    assert City(open_city.city).n_buildings == 0 and City(scenario.city).n_buildings > 0
    assert open_city.city.size_m == scenario.city.size_m and open_city.targets == scenario.targets


def test_a_short_run_is_deterministic_and_beats_the_tracker(scenario):
    a, b = fly_bound(scenario, 4, 20.0), fly_bound(scenario, 4, 20.0)
    np.testing.assert_array_equal(a.own_seen, b.own_seen)
    assert a.own_seen.shape == (2, 40, 5)
    bound = bound_coverage(scenario, 4, 20.0)
    assert set(bound) == {"team", "per_uav", "team_holds_0_1_2_3plus"}
    assert sum(bound["team_holds_0_1_2_3plus"]) == pytest.approx(1.0)
    assert bound["team"] >= max(bound["per_uav"])
    assert bound["team"] >= tracker_coverage(scenario, 4, 20.0)["team"]  # 23 % against 5 % when written


def test_command_line_prints_a_table_and_refuses_a_bad_scenario(capsys, tmp_path):
    assert main(["--seeds", "4", "--duration", "3", "--processes", "1"]) == 0
    out = capsys.readouterr().out
    assert "clairvoyant bound" in out and out.count("\n| 4 |") == 1 and "| mean |" in out
    bad = tmp_path / "bad.toml"
    bad.write_text("[city]\n")
    assert main(["--scenario", str(bad)]) == 2
    assert "bad.toml" in capsys.readouterr().err
