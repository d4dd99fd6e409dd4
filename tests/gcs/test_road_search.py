"""Road-constrained hypotheses (gcs.road_search) against hand-computed answers; the view
geometry they use is tested on its own in test_search_view.py."""

import math

import numpy as np
import pytest

from gcs import road_search as rs
from gcs import search_view as sv
from gcs.pose_history import ReportedPose
from gcs.sensor_manager import CameraGeometry
from mission.scenario import load_scenario
from vehicle_sim.world import City

CAMERA = CameraGeometry(math.radians(40), 640, 480, 250.0)


def _plus_network():
    """A '+' of four 100 m arms around node 0 at the origin: 1 north, 2 east, 3 south, 4 west."""
    nodes = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0], [-100.0, 0.0], [0.0, -100.0]])
    return rs.RoadNetwork(nodes, [(1, 2, 3, 4), (0,), (0,), (0,), (0,)])


def _one(net, a, b, s, u, config=None, k=1, target=0):
    """A set holding a single hypothesis of ``target`` (of ``k`` targets)."""
    hyp = rs.RoadHypotheses(net, k, config or rs.RoadSearchConfig(speed_factors=(1.0,)))
    hyp._append([target], [a], [b], [s], [u], [0], [1.0])
    hyp.active[target] = True
    return hyp


def test_propagation_moves_along_the_segment():
    hyp = _one(_plus_network(), 3, 0, 20.0, 5.0)  # heading north from the south arm, 80 m to go
    hyp.propagate(4.0)
    np.testing.assert_allclose(hyp.positions(), [[-60.0, 0.0]])
    np.testing.assert_allclose(hyp.velocities(), [[5.0, 0.0]])


def test_branching_at_an_intersection_splits_the_weight_equally():
    hyp = _one(_plus_network(), 3, 0, 90.0, 5.0)  # 10 m short of the centre
    hyp.propagate(4.0)  # 20 m: 10 m past the centre on each way out but back south
    order = np.argsort(hyp.b)
    np.testing.assert_array_equal(hyp.b[order], [1, 2, 4])
    np.testing.assert_allclose(hyp.w, [1 / 3] * 3)
    np.testing.assert_allclose(hyp.positions()[order], [[10.0, 0.0], [0.0, 10.0], [0.0, -10.0]])


def test_a_dead_end_turns_back():
    hyp = _one(_plus_network(), 0, 1, 95.0, 5.0)  # 5 m from the north end
    hyp.propagate(2.0)
    assert (hyp.a[0], hyp.b[0]) == (1, 0)
    np.testing.assert_allclose(hyp.positions(), [[95.0, 0.0]])


def test_propagation_in_the_city_keeps_every_hypothesis_on_a_road():
    city = City(load_scenario().city)
    net = rs.RoadNetwork.from_graph(city.roads)
    config = rs.RoadSearchConfig(max_hypotheses=64)
    hyp = rs.RoadHypotheses(net, 2, config)
    hyp.seed(0, np.array([10.0, 60.0, 5.0, 0.0]), np.diag([400.0, 400.0, 1.0, 1.0]), 5.0)
    hyp.seed(1, np.array([-300.0, 250.0, 0.0, 0.0]), np.diag([900.0, 900.0, 25.0, 25.0]), 5.0)
    for _ in range(600):  # 60 s
        hyp.propagate(0.1)
        assert np.all(city.is_on_road(hyp.positions()))
        assert np.all(np.bincount(hyp.target) <= 64)
        np.testing.assert_allclose(np.bincount(hyp.target, hyp.w), [1.0, 1.0])


def test_seeding_follows_the_gaussian_onto_the_nearest_roads():
    city = City(load_scenario().city)
    net = rs.RoadNetwork.from_graph(city.roads)
    hyp = rs.RoadHypotheses(net, 1, rs.RoadSearchConfig())
    # 3 m off the street north = 0 at east = 60 m, heading east at 5 m/s, well known
    hyp.seed(0, np.array([3.0, 60.0, 0.0, 5.0]), np.diag([9.0, 9.0, 0.04, 0.04]), 5.0)
    p, v = hyp.positions(), hyp.velocities()
    assert np.all(np.abs(p[:, 0]) < 1e-9)  # on the street
    assert abs(hyp.w @ p[:, 1] - 60.0) < 3.0
    np.testing.assert_allclose(hyp.w @ v, [0.0, 5.0], atol=0.1)


def test_negative_information_reduces_the_weight_in_view_only():
    config = rs.RoadSearchConfig(speed_factors=(1.0,), detection_probability=0.9)
    hyp = rs.RoadHypotheses(_plus_network(), 1, config)
    hyp._append([0, 0], [3, 0], [0, 2], [50.0, 50.0], [5.0, 5.0], [0, 0], [0.5, 0.5])
    hyp.active[0] = True
    # A UAV 100 m up over (-50, 0) looking straight down sees the south arm's hypothesis only.
    pose = ReportedPose.from_gimbal_angles(0.0, np.array([-50.0, 0.0, -100.0]), np.zeros(3), 0.0, 0.0, 0.0,
                        0.0, -math.pi / 2)
    in_view = sv.camera_view_mask(hyp.positions(), pose, CAMERA, None)
    np.testing.assert_array_equal(in_view, [True, False])
    hyp.apply_miss(in_view)
    # Bayes: w1 = 0.5 * 0.1 / (0.5 * 0.1 + 0.5) = 1/11, w2 = 10/11; P(miss) = 0.55
    south = hyp.a == 3  # rows are reordered by the merge
    np.testing.assert_allclose([hyp.w[south].sum(), hyp.w[~south].sum()], [1 / 11, 10 / 11])
    assert hyp.log_mass[0] == pytest.approx(math.log(0.55))


def test_a_building_hides_a_hypothesis_from_negative_information():
    config = rs.RoadSearchConfig(speed_factors=(1.0,))
    hyp = _one(_plus_network(), 3, 0, 50.0, 5.0, config)
    pose = ReportedPose.from_gimbal_angles(0.0, np.array([-50.0, 0.0, -100.0]), np.zeros(3), 0.0, 0.0, 0.0,
                        0.0, -math.pi / 2)
    blocked = sv.camera_view_mask(hyp.positions(), pose, CAMERA,
                                  lambda p_from, p_to: np.zeros(len(p_to), bool))
    assert not blocked.any()


def test_moment_matching_of_two_hypotheses():
    config = rs.RoadSearchConfig(speed_factors=(1.0,), sigma_position_m=2.0, sigma_velocity_mps=0.5)
    hyp = rs.RoadHypotheses(_plus_network(), 2, config)
    # target 0: 30 m north heading north (w 0.25) and 30 m east heading east (w 0.75), 4 m/s
    hyp._append([0, 0], [0, 0], [1, 2], [30.0, 30.0], [4.0, 4.0], [0, 0], [0.25, 0.75])
    hyp.active[0] = True
    mean, cov = hyp.moments()
    x = np.array([[30.0, 0.0, 4.0, 0.0], [0.0, 30.0, 0.0, 4.0]])
    w = np.array([0.25, 0.75])
    expected_mean = w @ x
    d = x - expected_mean
    expected_cov = (w[:, None, None] * d[:, :, None] * d[:, None, :]).sum(0) + np.diag([4.0, 4.0, 0.25, 0.25])
    np.testing.assert_allclose(mean[0], expected_mean)
    np.testing.assert_allclose(cov[0], expected_cov)
    assert np.all(np.isnan(mean[1]))  # target 1 is not searched


def test_merging_keeps_the_count_bounded_and_the_weight():
    config = rs.RoadSearchConfig(speed_factors=(1.0,), merge_length_m=5.0, max_hypotheses=2)
    hyp = rs.RoadHypotheses(_plus_network(), 1, config)
    # two in one 5 m cell merge; then only the 2 heaviest survive
    hyp._append([0] * 4, [0] * 4, [1] * 4, [11.0, 13.0, 40.0, 70.0], [5.0] * 4, [0] * 4,
                [0.3, 0.1, 0.4, 0.2])
    hyp.active[0] = True
    hyp.propagate(1e-9)
    order = np.argsort(hyp.s)
    np.testing.assert_allclose(hyp.s[order], [(11.0 * 0.3 + 13.0 * 0.1) / 0.4, 40.0], atol=1e-6)
    np.testing.assert_allclose(hyp.w[order], [0.5, 0.5])


def test_pruned_weight_moves_into_the_lost_mass():
    config = rs.RoadSearchConfig(speed_factors=(1.0,), merge_length_m=5.0, max_hypotheses=2)
    hyp = rs.RoadHypotheses(_plus_network(), 1, config)
    hyp._append([0] * 3, [0] * 3, [1] * 3, [10.0, 40.0, 70.0], [5.0] * 3, [0] * 3, [0.5, 0.3, 0.2])
    hyp.active[0] = True
    hyp.lost[0] = 0.1
    hyp.propagate(1e-9)  # the lightest (0.2) is dropped: lost = 0.1 + 0.9 * 0.2
    assert hyp.lost[0] == pytest.approx(0.28)
    np.testing.assert_allclose(np.sort(hyp.w), [0.375, 0.625])


def test_a_miss_moves_mass_into_the_lost_component_by_bayes():
    config = rs.RoadSearchConfig(speed_factors=(1.0,), detection_probability=0.9)
    hyp = _one(_plus_network(), 3, 0, 50.0, 5.0, config)
    hyp.lost[0] = 0.5
    hyp.apply_miss(np.array([True]))
    # the hypotheses explain a miss with probability 0.1, the diffuse component with 1
    assert hyp.lost[0] == pytest.approx(0.5 / (0.5 + 0.5 * 0.1))


def test_seeding_starts_the_diffuse_component_at_the_seed():
    city = City(load_scenario().city)
    net = rs.RoadNetwork.from_graph(city.roads)
    config = rs.RoadSearchConfig(seed_lost_mass=0.05, sigma_position_m=5.0)
    hyp = rs.RoadHypotheses(net, 1, config)
    hyp.seed(0, np.array([3.0, 60.0, 0.0, 5.0]), np.diag([100.0, 100.0, 1.0, 1.0]), 5.0)
    assert hyp.lost[0] == pytest.approx(0.05)
    mean, cov = hyp.diffuse()
    np.testing.assert_allclose(mean[0], [3.0, 60.0, 0.0, 0.0])
    # seed variance (with the intrinsic 5 m) and no growth yet; velocity: u^2 / 2 per axis
    np.testing.assert_allclose(np.diag(cov[0]), [125.0, 125.0, 12.5, 12.5])
    hyp.propagate(10.0)  # radius u_max t = 6.5 m/s x 10 s: r^2 / 4 more per axis
    np.testing.assert_allclose(np.diag(hyp.diffuse()[1][0])[:2], 125.0 + 65.0**2 / 4)
    hyp.age_s[0] = 1000.0  # capped at a uniform spread over the network's extent
    span = net.node_ne_m.max(axis=0) - net.node_ne_m.min(axis=0)
    np.testing.assert_allclose(np.diag(hyp.diffuse()[1][0])[:2], span**2 / 12)
    hyp.deactivate(0)
    assert hyp.lost[0] == 0.0


def test_moments_mix_the_hypotheses_with_the_diffuse_component():
    config = rs.RoadSearchConfig(speed_factors=(1.0,), sigma_position_m=2.0, sigma_velocity_mps=0.5)
    hyp = _one(_plus_network(), 0, 1, 30.0, 4.0, config)  # 30 m north heading north
    hyp.lost[0], hyp.anchor_ne_m[0], hyp.anchor_var_m2[0] = 0.2, [0.0, 10.0], 100.0
    hyp.nominal_speed_mps[0] = 4.0
    mean, cov = hyp.moments()
    # by hand: components N([30, 0, 4, 0], diag(4, 4, .25, .25)) w 0.8, N([0, 10, 0, 0], diag(100, 100, 8, 8)) w 0.2
    m1, c1 = np.array([30.0, 0.0, 4.0, 0.0]), np.diag([4.0, 4.0, 0.25, 0.25])
    m2, c2 = np.array([0.0, 10.0, 0.0, 0.0]), np.diag([100.0, 100.0, 8.0, 8.0])
    m = 0.8 * m1 + 0.2 * m2
    c = 0.8 * (c1 + np.outer(m1 - m, m1 - m)) + 0.2 * (c2 + np.outer(m2 - m, m2 - m))
    np.testing.assert_allclose(mean[0], m)
    np.testing.assert_allclose(cov[0], c)


# ------------------------------------------------------------------ fast paths = the general form
def _city_set(seed, steps=30):
    """A set of 5 targets' hypotheses seeded and propagated in the default city."""
    city = City(load_scenario().city)
    net = rs.RoadNetwork.from_graph(city.roads)
    hyp = rs.RoadHypotheses(net, 5, rs.RoadSearchConfig())
    rng = np.random.default_rng(seed)
    for k in range(5):
        mean = np.concatenate([rng.uniform(-300.0, 300.0, 2), rng.normal(0.0, 5.0, 2)])
        hyp.seed(k, mean, np.diag([60.0**2, 60.0**2, 9.0, 9.0]), 10.0)
    for _ in range(steps):
        hyp.propagate(0.1)
    return city, hyp


def _reference_prune(hyp):
    """The pruning rule written plainly: per-target floor and cap, weights renormalised."""
    cfg, keep_rows = hyp.config, []
    for k in range(hyp.target_count):
        rows = np.flatnonzero(hyp.target == k)
        rows = rows[np.argsort(-hyp.w[rows], kind="stable")]
        rows = rows[hyp.w[rows] >= cfg.min_relative_weight * hyp.w[rows].max()] if rows.size else rows
        keep_rows.append(rows[: cfg.max_hypotheses])
    rows = np.concatenate(keep_rows)
    w = hyp.w[rows]
    return rows, w / np.bincount(hyp.target[rows], w, minlength=hyp.target_count)[hyp.target[rows]]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pruning_and_carried_positions_equal_the_plain_computation(seed):
    _, hyp = _city_set(seed)
    rng = np.random.default_rng(seed)
    hyp.w = hyp.w * rng.uniform(1e-6, 1.0, hyp.w.size) ** 4  # some rows fall under the floor
    hyp.config = rs.RoadSearchConfig(max_hypotheses=20)
    positions, velocities = hyp.positions().copy(), hyp.velocities().copy()
    rows, w = _reference_prune(hyp)
    hyp._prune()
    np.testing.assert_array_equal(hyp.w, w)
    np.testing.assert_array_equal(hyp.positions(), positions[rows])
    np.testing.assert_array_equal(hyp.velocities(), velocities[rows])
    hyp._moved()  # recomputed from (a, b, s, u): the carried values were exact
    np.testing.assert_array_equal(hyp.positions(), positions[rows])
    np.testing.assert_array_equal(hyp.velocities(), velocities[rows])


def test_gimbal_view_of_all_targets_equals_each_target_alone():
    from gcs.target_search import TargetSearch
    from gcs.tracks import Knowledge

    city, hyp = _city_set(5)
    search = TargetSearch(range(1, 6), np.full(5, 10.0), hyp.network, hyp.config, CAMERA,
                          city.line_of_sight_many)
    search.hypotheses = hyp
    p_uav = np.array([0.0, 0.0, -100.0])
    knowledge = Knowledge(0.0, tuple(range(1, 6)), np.zeros((5, 2)), np.zeros((5, 2)),
                          np.tile(np.eye(4), (5, 1, 1)))
    seen, q = search.gimbal_view(knowledge, p_uav)
    for k in range(5):
        rows = hyp.rows(k)
        alone = sv.hypothesis_aim_point(hyp.positions(rows), hyp.w[rows], p_uav, CAMERA, city.line_of_sight_many)
        if alone is None:
            assert q[k] == 0.0
        else:
            np.testing.assert_array_equal(seen.p_ne_m[k], alone[0])
            assert q[k] == alone[1]
            np.testing.assert_array_equal(search.aim_point(k + 1, p_uav), alone[0])


def test_a_dropped_target_is_searched_no_more_and_the_gimbal_view_follows_the_knowledge_rows():
    """A deleted track (gcs.tracker): its hypotheses go, and the gimbal view of a knowledge
    without its row puts every other searched target where it put it before."""
    from gcs.target_search import TargetSearch
    from gcs.tracks import Knowledge

    city, hyp = _city_set(5)
    search = TargetSearch(range(1, 6), np.full(5, 10.0), hyp.network, hyp.config, CAMERA,
                          city.line_of_sight_many)
    search.hypotheses = hyp
    p_uav = np.array([0.0, 0.0, -100.0])
    full = Knowledge(0.0, tuple(range(1, 6)), np.zeros((5, 2)), np.zeros((5, 2)), np.tile(np.eye(4), (5, 1, 1)))
    before, q_before = search.gimbal_view(full, p_uav)
    search.drop_target(3)
    assert not search.is_searching(3) and hyp.rows(2).size == 0
    kept = [0, 1, 3, 4]
    rest = Knowledge(0.0, (1, 2, 4, 5), np.zeros((4, 2)), np.zeros((4, 2)), np.tile(np.eye(4), (4, 1, 1)))
    after, q_after = search.gimbal_view(rest, p_uav)
    np.testing.assert_array_equal(after.p_ne_m, before.p_ne_m[kept])
    np.testing.assert_array_equal(q_after, q_before[kept])
