"""Algorithms 2 and 3: constructed cases, an independent greedy auction, a lossy team network."""

import itertools

import numpy as np
import pytest

from gcs import deconfliction as dc
from gcs import path_planner as pp

Bid = dc.PathBid


def _claim(sysid, bids, t=0.0):
    return dc.PathClaim(sysid, tuple(Bid(t_id, v) for t_id, v in bids), t)


# ---------------------------------------------------------------- Algorithm 2 (paths)


def test_higher_value_keeps_the_target_and_loser_takes_next():
    own = [Bid(3, 0.9), Bid(1, 0.5)]
    peer = _claim(2, [(3, 0.7), (4, 0.6)])
    result = dc.resolve_paths(1, own, {2: peer}, now_s=0.0)
    assert result.targets_by_sysid == {1: 3, 2: 4}
    assert result.conflicts == (dc.Conflict(3, winner_sysid=1, loser_sysid=2, round_index=0),)
    assert result.conflicts_by_target == {3: 1}
    assert result.had_conflict and result.own_contested_targets == {3}
    # The peer, running the same function on the same claims, agrees.
    mirrored = dc.resolve_paths(2, peer.bids, [_claim(1, [(3, 0.9), (1, 0.5)])], now_s=0.0)
    assert mirrored.targets_by_sysid == result.targets_by_sysid
    assert mirrored.own_target_id == 4


@pytest.mark.parametrize("own_sysid", [1, 2])
def test_equal_values_go_to_the_lower_sysid(own_sysid):
    bids = {1: [(5, 0.8), (6, 0.1)], 2: [(5, 0.8), (7, 0.2)]}
    peer_sysid = 3 - own_sysid
    result = dc.resolve_paths(own_sysid, [Bid(*b) for b in bids[own_sysid]],
                              [_claim(peer_sysid, bids[peer_sysid])], now_s=0.0)
    assert result.targets_by_sysid == {1: 5, 2: 7}


def test_three_uavs_chain_of_displacements():
    # C takes 2 from B; B then takes 1 from A; A falls back to 9.
    claims = [_claim(1, [(1, 5.0), (9, 1.0)]), _claim(2, [(2, 10.0), (1, 9.0)]),
              _claim(3, [(2, 11.0)])]
    result = dc.resolve_paths(1, claims[0].bids, claims[1:], now_s=0.0)
    assert result.targets_by_sysid == {1: 9, 2: 1, 3: 2}
    assert result.conflicts == (dc.Conflict(2, 3, 2, 0), dc.Conflict(1, 2, 1, 1))
    assert result.conflicts_by_target == {1: 1, 2: 1}


def test_stale_own_and_invalid_claims_are_ignored():
    own = [Bid(1, 0.5), Bid(2, 0.4)]
    stale = _claim(2, [(1, 0.9)], t=0.0)
    fake_self = _claim(1, [(2, 5.0)], t=9.9)
    broken = _claim(3, [(1, float("nan"))], t=9.9)
    result = dc.resolve_paths(1, own, [stale, fake_self, broken], now_s=10.0)
    assert result.targets_by_sysid == {1: 1}
    assert result.ignored_claims == 3 and not result.had_conflict
    with pytest.raises(ValueError):
        dc.resolve_paths(1, [Bid(1, float("inf"))], [], now_s=0.0)


def test_late_duplicate_keeps_the_newest_claim():
    newer, older = _claim(2, [(1, 0.1)], t=5.0), _claim(2, [(1, 0.9)], t=4.0)
    result = dc.resolve_paths(1, [Bid(1, 0.5), Bid(2, 0.3)], [newer, older], now_s=5.0)
    assert result.targets_by_sysid == {1: 1, 2: 1} and result.shared_sysids == {2}
    assert result.ignored_claims == 1


@pytest.mark.parametrize("policy, expected", [(dc.SurplusPolicy.SHARE_BEST, {1: 1, 2: 1}),
                                              (dc.SurplusPolicy.NONE, {1: 1, 2: None})])
def test_fewer_targets_than_uavs(policy, expected):
    result = dc.resolve_paths(1, [Bid(1, 0.9)], [_claim(2, [(1, 0.8)])], now_s=0.0,
                              config=dc.PathDeconflictionConfig(surplus=policy))
    assert result.targets_by_sysid == expected
    assert result.shared_sysids == ({2} if policy is dc.SurplusPolicy.SHARE_BEST else set())
    assert result.conflicts_by_target == {1: 1}


def test_single_target_claim_loser_has_no_next():
    result = dc.resolve_paths(1, [Bid(4, 0.9), Bid(5, 0.1)], [dc.PathClaim.single(2, 4, 0.3, 0.0)],
                              now_s=0.0,
                              config=dc.PathDeconflictionConfig(surplus=dc.SurplusPolicy.NONE))
    assert result.targets_by_sysid == {1: 4, 2: None}


def _greedy_auction(lists):
    """Independent answer: repeatedly give the largest remaining bid (ties: lower sysid)."""
    pairs = sorted(((v, s, t) for s, bids in lists.items() for t, v in bids),
                   key=lambda x: (-x[0], x[1], x[2]))
    assignment, taken = {}, set()
    for value, sysid, target in pairs:
        if sysid not in assignment and target not in taken:
            assignment[sysid] = target
            taken.add(target)
    return assignment


@pytest.mark.parametrize("seed", range(20))
def test_matches_an_independent_greedy_auction(seed):
    rng = np.random.default_rng(seed)
    uav_count, target_count = rng.integers(2, 6), rng.integers(2, 8)
    lists = {s: [(t, float(rng.integers(0, 20))) for t in range(target_count)]
             for s in range(1, uav_count + 1)}  # integer values: plenty of ties
    claims = [_claim(s, b) for s, b in lists.items() if s != 1]
    result = dc.resolve_paths(1, [Bid(*b) for b in lists[1]], claims, now_s=0.0,
                              config=dc.PathDeconflictionConfig(surplus=dc.SurplusPolicy.NONE))
    expected = _greedy_auction(lists)
    assert {s: t for s, t in result.targets_by_sysid.items() if t is not None} == expected


@pytest.mark.parametrize("surplus", list(dc.SurplusPolicy))
@pytest.mark.parametrize("seed", range(40))
def test_lists_cut_to_the_team_size_resolve_as_the_whole_lists(seed, surplus):
    """What gcs.decisions.shared_path_options relies on: no UAV reads past its first U options."""
    from gcs.decisions import shared_path_options

    rng = np.random.default_rng(seed)
    uav_count, target_count = int(rng.integers(2, 7)), int(rng.integers(1, 12))
    config = dc.PathDeconflictionConfig(surplus=surplus)
    lists = {s: sorted(((int(t), float(rng.integers(0, 6))) for t in range(target_count)),
                       key=lambda b: (-b[1], b[0]))  # ranked as the resolver ranks
             for s in range(1, uav_count + 1)}  # few distinct values: many ties and chains
    cut = shared_path_options(uav_count)
    assert cut == min(uav_count, 8)

    def resolve(keep):
        claims = [_claim(s, b[:keep]) for s, b in lists.items() if s != 1]
        return dc.resolve_paths(1, [Bid(*b) for b in lists[1][:keep]], claims, now_s=0.0, config=config)

    whole, shared = resolve(target_count), resolve(cut)
    assert shared.targets_by_sysid == whole.targets_by_sysid
    assert shared.conflicts == whole.conflicts
    assert shared.shared_sysids == whole.shared_sysids


def test_one_option_fewer_than_the_team_size_can_change_the_outcome():
    own, peer = [Bid(3, 0.9), Bid(1, 0.5)], [(3, 0.7), (4, 0.6)]
    both = dc.resolve_paths(1, own, [_claim(2, peer)], now_s=0.0)
    first_only = dc.resolve_paths(1, own[:1], [_claim(2, peer[:1])], now_s=0.0)
    assert both.targets_by_sysid == {1: 3, 2: 4}
    assert first_only.targets_by_sysid == {1: 3, 2: 3} and first_only.shared_sysids == {2}


# ---------------------------------------------------------------- a lossy, late team network


def _run_team(sysids, make_claim, resolve, rng, rounds=40, period_s=0.1, drop_p=0.4, max_delay=3,
              silent_after=None):
    """Every round each tracker broadcasts its claim; each copy is dropped with ``drop_p`` or
    delivered 0..max_delay rounds late. Receivers keep the newest claim per sender. Returns the
    final resolution of every tracker."""
    stores = {s: {} for s in sysids}
    in_flight = []
    for round_index in range(rounds):
        now = round_index * period_s
        for sender in sysids:
            if silent_after and sender in silent_after and round_index >= silent_after[sender]:
                continue
            claim = make_claim(sender, now)
            for receiver in sysids:
                if receiver != sender and rng.random() >= drop_p:
                    delay = int(rng.integers(0, max_delay + 1))
                    in_flight.append((round_index + delay, receiver, claim))
        arrived = [m for m in in_flight if m[0] <= round_index]
        in_flight = [m for m in in_flight if m[0] > round_index]
        for _, receiver, claim in arrived:
            held = stores[receiver].get(claim.sysid)
            if held is None or held.time_s < claim.time_s:
                stores[receiver][claim.sysid] = claim
    now = (rounds - 1) * period_s
    return {s: resolve(s, stores[s], now) for s in sysids}


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("uav_count, target_count", [(2, 5), (4, 6), (5, 3)])
def test_path_claims_over_a_lossy_network_end_conflict_free(seed, uav_count, target_count):
    rng = np.random.default_rng(seed)
    base = rng.uniform(0.0, 1.0, size=(uav_count + 1, target_count))

    def bids(sysid, now):  # values drift for the first half of the run, then settle
        drift = 0.3 * np.sin(7.0 * min(now, 2.0) + sysid + np.arange(target_count))
        return [Bid(t, float(v)) for t, v in enumerate(base[sysid] + drift)]

    sysids = list(range(1, uav_count + 1))
    results = _run_team(
        sysids, lambda s, now: dc.PathClaim(s, tuple(bids(s, now)), now),
        lambda s, store, now: dc.resolve_paths(s, bids(s, now), store, now), rng,
    )
    own_targets = [results[s].own_target_id for s in sysids]
    assert all(results[s].targets_by_sysid == results[sysids[0]].targets_by_sysid for s in sysids)
    if uav_count <= target_count:
        assert len(set(own_targets)) == uav_count
    else:  # surplus UAVs share by policy, and only the surplus ones
        assert len(set(own_targets)) == target_count
        assert len(results[1].shared_sysids) == uav_count - target_count


def test_a_silent_peer_times_out_and_its_target_is_taken():
    rng = np.random.default_rng(1)
    lists = {1: [Bid(1, 0.5), Bid(2, 0.1)], 2: [Bid(1, 0.9), Bid(3, 0.2)]}
    results = _run_team(
        [1, 2], lambda s, now: dc.PathClaim(s, tuple(lists[s]), now),
        lambda s, store, now: dc.resolve_paths(s, lists[s], store, now), rng, drop_p=0.0,
        max_delay=0, silent_after={2: 10},
    )
    assert results[1].own_target_id == 1 and results[1].participants == (1,)


# ---------------------------------------------------------------- Algorithm 3 (gimbals)


def _pose(targets, distances, cost, gains=()):
    return dc.GimbalOption(tuple(targets), tuple(float(d) for d in distances), float(cost),
                           tuple(gains))


def _gclaim(sysid, poses, t=0.0):
    return dc.GimbalClaim(sysid, tuple(poses), t)


def test_closer_uav_keeps_the_target_and_loser_takes_next_pose():
    own = [_pose([1, 2], [100, 120], -3.0), _pose([3], [150], -1.0)]
    peer = _gclaim(2, [_pose([2, 4], [80, 90], -2.0)])
    result = dc.resolve_gimbals(1, own, [peer], now_s=0.0)
    assert result.own_choice == dc.GimbalChoice(1, frozenset({3}), -1.0)
    assert result.choices_by_sysid[2].claimed_target_ids == {2, 4}
    assert result.conflicts == (dc.Conflict(2, winner_sysid=2, loser_sysid=1, round_index=0),)
    assert result.initial_overlap_targets == {2} and not result.is_multi_target_conflict


@pytest.mark.parametrize("own_cost, peer_cost, winner", [(-3.0, -2.0, 1), (-1.0, -2.0, 2),
                                                          (-2.0, -2.0, 1)])
def test_equal_distance_goes_to_lower_cost_then_lower_sysid(own_cost, peer_cost, winner):
    own = [_pose([7], [100.0], own_cost), _pose([8], [200.0], 0.0)]
    peer = _gclaim(2, [_pose([7], [100.4], peer_cost), _pose([9], [200.0], 0.0)])
    result = dc.resolve_gimbals(1, own, [peer], now_s=0.0,
                                config=dc.GimbalDeconflictionConfig(distance_tolerance_m=1.0))
    owner = next(s for s, c in result.choices_by_sysid.items() if 7 in c.claimed_target_ids)
    assert owner == winner
    assert result.conflicts_by_target == {7: 1}


def test_two_or_more_shared_targets_is_the_last_column_of_fig6():
    own = [_pose([1, 2, 3], [50, 60, 70], -5.0), _pose([4], [90], -1.0)]
    peer = _gclaim(2, [_pose([1, 2], [150, 160], -4.0), _pose([5], [100], -0.5)])
    result = dc.resolve_gimbals(1, own, [peer], now_s=0.0)
    assert result.initial_overlap_targets == {1, 2} and result.is_multi_target_conflict
    assert result.conflicts_by_target == {1: 1, 2: 1}
    assert result.own_choice.option_index == 0
    assert result.choices_by_sysid[2].claimed_target_ids == {5}


def test_when_every_pose_overlaps_the_loser_drops_lost_targets_from_its_gain():
    # The peer is closer to 1 and 2. Own poses all see 1 or 2: the fallback removes the lost
    # targets' gains (log_cost + gain) and claims only what is left.
    own = [_pose([1, 3], [200, 100], -5.0, gains=[4.0, 1.0]),
           _pose([2, 4], [200, 100], -4.0, gains=[1.0, 3.0])]
    peer = _gclaim(2, [_pose([1, 2], [50, 50], -6.0, gains=[3.0, 3.0])])
    result = dc.resolve_gimbals(1, own, [peer], now_s=0.0)
    # reduced costs: pose 0 -> -5 + 4 = -1, pose 1 -> -4 + 1 = -3: pose 1 wins, claims {4}
    assert result.own_choice == dc.GimbalChoice(1, frozenset({4}), -3.0)
    assert result.conflicts_by_target == {1: 1, 2: 1}


def test_reduced_gain_policy_can_prefer_an_overlapping_pose():
    own = [_pose([1, 3, 5], [200, 100, 100], -9.0, gains=[1.0, 4.0, 4.0]), _pose([6], [100], -2.0)]
    peer = _gclaim(2, [_pose([1], [50], -1.0, gains=[1.0])])
    literal = dc.resolve_gimbals(1, own, [peer], now_s=0.0)
    assert literal.own_choice.option_index == 1  # paper: next pose that sees no lost target
    reduced = dc.resolve_gimbals(1, own, [peer], now_s=0.0, config=dc.GimbalDeconflictionConfig(
        fallback=dc.GimbalFallback.REDUCED_GAIN))
    assert reduced.own_choice == dc.GimbalChoice(0, frozenset({3, 5}), -8.0)


def test_three_uavs_on_one_target():
    own = [_pose([1], [100], -1.0), _pose([2], [100], -0.5)]
    peers = [_gclaim(2, [_pose([1], [60], -1.0), _pose([3], [80], -0.5)]),
             _gclaim(3, [_pose([1], [90], -1.0), _pose([4], [80], -0.5)])]
    result = dc.resolve_gimbals(1, own, peers, now_s=0.0)
    claimed = {s: c.claimed_target_ids for s, c in result.choices_by_sysid.items()}
    assert claimed == {1: {2}, 2: {1}, 3: {4}}
    assert result.conflicts_by_target == {1: 2}


def test_stale_gimbal_claims_are_ignored_and_own_options_required():
    own = [_pose([1], [100], -1.0)]
    result = dc.resolve_gimbals(1, own, [_gclaim(2, [_pose([1], [10], -9.0)], t=0.0)], now_s=10.0)
    assert result.own_choice.claimed_target_ids == {1} and result.ignored_claims == 1
    with pytest.raises(ValueError):
        dc.resolve_gimbals(1, [], [], now_s=0.0)


def _random_candidates(rng, target_positions, uav_position, count=3):
    """Poses over random subsets of nearby targets, ranked by a cost that favours more targets."""
    distances = np.linalg.norm(target_positions - uav_position, axis=1)
    poses = []
    for _ in range(count):
        size = int(rng.integers(1, 4))
        chosen = sorted(rng.choice(len(target_positions), size=size, replace=False).tolist())
        gains = rng.uniform(0.2, 2.0, size=size)
        poses.append(_pose(chosen, distances[chosen], 10.0 - gains.sum(), gains))
    return sorted(poses, key=lambda p: p.log_cost)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("fallback", list(dc.GimbalFallback))
def test_gimbal_claims_over_a_lossy_network_end_conflict_free(seed, fallback):
    rng = np.random.default_rng(100 + seed)
    uav_count = int(rng.integers(2, 6))
    targets = rng.uniform(-300, 300, size=(6, 2))
    candidates = {s: _random_candidates(rng, targets, rng.uniform(-300, 300, size=2))
                  for s in range(1, uav_count + 1)}
    config = dc.GimbalDeconflictionConfig(fallback=fallback)
    sysids = list(candidates)
    results = _run_team(
        sysids, lambda s, now: dc.GimbalClaim(s, tuple(candidates[s]), now),
        lambda s, store, now: dc.resolve_gimbals(s, candidates[s], store, now, config), rng,
        rounds=25, drop_p=0.5,
    )
    for a, b in itertools.combinations(sysids, 2):
        claimed_a = results[a].own_choice.claimed_target_ids
        assert claimed_a.isdisjoint(results[b].own_choice.claimed_target_ids)
    first = results[sysids[0]].choices_by_sysid
    assert all(results[s].choices_by_sysid == first for s in sysids)
    # Every target some chosen pose sees is claimed by exactly one UAV.
    seen = set().union(*(candidates[s][c.option_index].target_ids for s, c in first.items()))
    claimed = [t for c in first.values() for t in c.claimed_target_ids]
    assert sorted(claimed) == sorted(seen)


def test_a_target_abandoned_by_its_winner_is_reclaimed_by_a_uav_that_still_sees_it():
    # B beats A on 1, then loses 3 to C and moves to {4}; A's pose still sees 1, so A claims it.
    own = [_pose([1, 2], [100, 100], -4.0, gains=[2.0, 2.0])]
    peers = [_gclaim(2, [_pose([1, 3], [50, 100], -5.0, gains=[2.0, 3.0]),
                         _pose([4], [100], -2.5, gains=[2.5])]),
             _gclaim(3, [_pose([3], [20], -3.0, gains=[3.0])])]
    result = dc.resolve_gimbals(1, own, peers, now_s=0.0)
    claimed = {s: c.claimed_target_ids for s, c in result.choices_by_sysid.items()}
    assert claimed == {1: {1, 2}, 2: {4}, 3: {3}}
    assert result.own_choice.log_cost == pytest.approx(-4.0)
    assert result.conflicts_by_target == {1: 1, 3: 1}


def test_planner_and_sensor_manager_outputs_feed_the_resolvers_directly():
    import math

    from gcs import sensor_manager as sm

    p = np.array([[150.0, 0.0], [160.0, 15.0], [-300.0, 50.0]])
    cov = np.array([np.eye(2) * 50.0] * 3)
    camera = sm.CameraGeometry(math.radians(40), 640, 480, 250.0)
    info = lambda p_t, p_u: np.eye(2)  # noqa: E731
    uavs = {1: np.array([0.0, 0.0, -100.0]), 2: np.array([60.0, 0.0, -100.0])}
    poses = {s: sm.decide_gimbal_pose([0, 1, 2], p, cov, u, (0.0, 0.0, 0.0), camera,
                                      sm.GimbalLimits(), lambda a, b: True, info).ranked
             for s, u in uavs.items()}
    result = dc.resolve_gimbals(1, poses[1], [dc.GimbalClaim(2, tuple(
        dc.GimbalOption.from_pose(x) for x in poses[2]), 0.0)], now_s=0.0)
    assert result.choices_by_sysid[2].claimed_target_ids == {0, 1}  # UAV 2 is closer
    assert not result.own_choice.claimed_target_ids & {0, 1}

    plans = {s: pp.plan_path(u[:2], [0, 1, 2], p, np.zeros((3, 2)), cov, np.ones((3, 2)))
             for s, u in uavs.items()}
    paths = dc.resolve_paths(1, plans[1].ranked, [dc.PathClaim(2, tuple(
        dc.PathBid(o.target_id, o.value) for o in plans[2].ranked), 0.0)], now_s=0.0)
    assert len(set(paths.targets_by_sysid.values())) == 2


def _reference_ranked_bids(bids):
    """The ranking that _ranked_bids replaced: every bid converted to a new PathBid."""
    ordered = sorted((dc.PathBid(int(b.target_id), float(b.value)) for b in bids),
                     key=lambda b: (-b.value, b.target_id))
    seen = set()
    return tuple(b for b in ordered if not (b.target_id in seen or seen.add(b.target_id)))


@pytest.mark.parametrize("seed", range(20))
def test_ranked_bids_match_the_reference(seed):
    rng = np.random.default_rng(seed)
    bids = []
    for _ in range(int(rng.integers(0, 9))):
        target, value = int(rng.integers(0, 5)), float(rng.choice([rng.normal(), 0.5, np.nan, -0.0]))
        kind = rng.integers(0, 4)
        bids.append(dc.PathBid(target, value) if kind == 0 else
                    dc.PathBid(np.int64(target), np.float64(value)) if kind == 1 else
                    dc.PathBid(target, np.float32(value)) if kind == 2 else
                    pp.PathOption(target, None, value, value, 0.0, 1.0, (0.0, 0.0)))
    got, expected = dc._ranked_bids(bids), _reference_ranked_bids(bids)
    assert [(type(b), type(b.target_id), b.target_id, type(b.value), np.float64(b.value).tobytes())
            for b in got] == \
           [(type(b), type(b.target_id), b.target_id, type(b.value), np.float64(b.value).tobytes())
            for b in expected]
