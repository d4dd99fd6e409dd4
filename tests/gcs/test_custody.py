"""The custody planner's parts (gcs/custody.py) against independent answers: eigenvalues, a
brute-force assignment and hand-made views."""

from __future__ import annotations

import itertools
import math
import random

import numpy as np
import pytest

from gcs.custody import (
    CustodyConfig,
    allocate,
    choose_viewpoint,
    custody_bids,
    position_sigma_m,
)

CONFIG = CustodyConfig()


def test_position_sigma_is_the_root_of_the_largest_eigenvalue():
    a = np.random.default_rng(3).normal(size=(50, 2, 2))
    cov = a @ a.transpose(0, 2, 1) + 0.01 * np.eye(2)
    expected = np.sqrt(np.linalg.eigvalsh(cov)[:, -1])
    np.testing.assert_allclose(position_sigma_m(cov), expected, rtol=1e-12)


def test_bids_are_the_time_to_reach_less_the_keeping_bonus():
    targets = np.array([[0.0, 100.0], [0.0, 430.0], [300.0, 400.0]])
    bids = custody_bids(np.zeros(2), targets, [False, False, True], 13.0, CONFIG)
    assert bids[0] == 0.0  # already within reach
    assert bids[1] == pytest.approx((430.0 - CONFIG.reach_m) / 13.0)
    assert bids[2] == pytest.approx((500.0 - CONFIG.reach_m) / 13.0 * CONFIG.keep_discount - CONFIG.keep_bonus_s)


def _brute_force(target_ids, bids):
    """The least total bid over every assignment that gives each UAV at most ceil(K/N) targets."""
    uavs = sorted(bids)
    capacity = math.ceil(len(target_ids) / len(uavs))
    best = math.inf
    for owners in itertools.product(uavs, repeat=len(target_ids)):
        if max(owners.count(u) for u in uavs) <= capacity:
            best = min(best, sum(bids[u][t] for u, t in zip(owners, target_ids)))
    return best


@pytest.mark.parametrize("trial", range(30))
def test_allocation_is_the_least_total_bid_within_capacity(trial):
    rng = np.random.default_rng(trial)
    uavs = list(range(1, 2 + trial % 3))  # 1 to 3 UAVs
    target_ids = list(range(1, 2 + trial % 6))  # 1 to 6 targets
    bids = {u: {t: float(rng.uniform(-3.0, 40.0)) for t in target_ids} for u in uavs}
    owners = allocate(target_ids, bids)
    assert sorted(owners) == target_ids
    capacity = math.ceil(len(target_ids) / len(uavs))
    assert max(list(owners.values()).count(u) for u in uavs) <= capacity
    total = sum(bids[owners[t]][t] for t in target_ids)
    assert total == pytest.approx(_brute_force(target_ids, bids))


def test_allocation_does_not_depend_on_the_order_bids_arrive_in():
    rng = np.random.default_rng(5)
    targets = list(range(1, 8))
    bids = {u: {t: float(rng.uniform(0, 30)) for t in targets} for u in (1, 2, 3)}
    bids[2][4] = bids[1][4]  # a tie
    first = allocate(targets, bids)
    shuffle = random.Random(1)
    for _ in range(10):
        order = list(bids)
        shuffle.shuffle(order)
        again = {u: dict(sorted(bids[u].items(), key=lambda _: shuffle.random())) for u in order}
        assert allocate(list(reversed(targets)), again) == first


def test_a_target_no_one_bids_for_is_left_out_and_a_lone_uav_keeps_all():
    assert allocate([1, 2], {1: {1: 0.0}}) == {1: 1}
    assert allocate([1, 2, 3], {4: {1: 5.0, 2: 1.0, 3: 0.0}}) == {1: 4, 2: 4, 3: 4}
    assert allocate([], {1: {}}) == {} and allocate([1], {}) == {}


def test_viewpoint_covers_the_most_weight_within_range():
    group = np.array([[0.0, 0.0], [0.0, 150.0], [600.0, 0.0]])
    weight = np.array([1.0, 1.0, 1.5])
    candidates = np.array([[0.0, 75.0], [600.0, 0.0]])
    free = CustodyConfig(distance_cost_per_m=0.0)
    # the midpoint sees two targets of weight 1 (2.0), the far point one of 1.5
    point = choose_viewpoint(np.zeros(2), candidates, group, weight, 100.0, 40.0, 250.0, None, free)
    np.testing.assert_array_equal(point, [0.0, 75.0])
    weight[2] = 3.0
    point = choose_viewpoint(np.zeros(2), candidates, group, weight, 100.0, 40.0, 250.0, None, free)
    np.testing.assert_array_equal(point, [600.0, 0.0])
    # flying costs: 600 m at 0.02 per metre outweighs the 1.0 of extra weight
    point = choose_viewpoint(np.zeros(2), candidates, group, weight, 100.0, 40.0, 250.0, None, CONFIG)
    np.testing.assert_array_equal(point, [0.0, 75.0])
    point = choose_viewpoint(np.array([600.0, 0.0]), candidates, group, weight, 100.0, 40.0, 250.0, None, CONFIG)
    np.testing.assert_array_equal(point, [600.0, 0.0])


def test_viewpoint_counts_the_orbit_points_in_line_of_sight():
    group = np.array([[0.0, 0.0]])
    candidates = np.array([[50.0, 0.0], [-50.0, 0.0]])

    def blocked_from_the_north(p_from, p_to):
        return np.asarray(p_from)[:, 0] < 60.0  # a wall: nothing north of 60 m sees

    point = choose_viewpoint(np.zeros(2), candidates, group, np.ones(1), 100.0, 40.0, 250.0,
                             blocked_from_the_north, CONFIG)
    np.testing.assert_array_equal(point, [-50.0, 0.0])  # every orbit point of the south one sees


def test_viewpoint_prefers_the_current_one_by_its_margin_and_the_near_one():
    group = np.array([[0.0, 0.0]])
    candidates = np.array([[0.0, 10.0], [0.0, -10.0]])
    args = (group, np.ones(1), 100.0, 40.0, 250.0, None)
    near = choose_viewpoint(np.array([0.0, 300.0]), candidates, *args, CONFIG)
    np.testing.assert_array_equal(near, [0.0, 10.0])
    kept = choose_viewpoint(np.array([0.0, 300.0]), candidates, *args, CONFIG, current_ne_m=[0.0, -10.0])
    np.testing.assert_array_equal(kept, [0.0, -10.0])
    assert choose_viewpoint(np.zeros(2), candidates, np.zeros((0, 2)), np.zeros(0), 100.0, 40.0, 250.0,
                            None, CONFIG) is None
