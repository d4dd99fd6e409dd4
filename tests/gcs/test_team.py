"""TeamState's checks of received estimates: the speed limit against np.hypot."""

from __future__ import annotations

import math

import numpy as np

from gcs.team import Plausibility, TeamState, exceeds_speed
from protocol import messages as M
from protocol.units import GeoOrigin

F32_MAX = float(np.finfo(np.float32).max)


def test_exceeds_speed_is_hypots_comparison():
    """Random speeds, speeds a few ulps either side of the limit, huge, tiny and odd limits."""
    rng = np.random.default_rng(3)
    limits = [60.0, 1.0, 1e-300, 0.0, -5.0, 1e200, math.inf, 3.0 * (1 - 1e-7)]
    velocities = [*rng.normal(size=(3000, 2)) * 40.0, [F32_MAX, F32_MAX], [-F32_MAX, 0.0], [1e-200, 1e-200],
                  [0.0, -0.0], [3.0, 4.0]]
    for limit in limits:
        for scale in (0.999999, 1 - 1e-7, 1.0, 1 + 1e-15, 1.00001):
            angle = rng.uniform(0, 2 * math.pi)
            r = limit * scale if math.isfinite(limit) else 1.0
            velocities.append([r * math.cos(angle), r * math.sin(angle)])
            velocities.append([np.nextafter(r, 0.0), 0.0])
            velocities.append([0.0, np.nextafter(r, math.inf)])
    for limit in limits:
        for v in velocities:
            v = np.array(v, dtype=float)
            assert exceeds_speed(v, limit) == bool(np.hypot(*v) > limit), (v, limit)
    assert exceeds_speed(np.array([30.0, 40.0]), 50.0) is False  # exactly at the limit: not above
    assert exceeds_speed(np.array([30.0, 40.000001]), 50.0) is True


def test_too_fast_an_estimate_is_counted_and_dropped():
    origin = GeoOrigin(47.0, 8.0, 400.0)
    for speed, kept in ((59.9, True), (60.1, False)):
        team = TeamState(1, origin, (3,), Plausibility(map_half_size_m=1000.0, max_speed_mps=60.0))
        est = M.TargetEstimate(5.0, 3, [10.0, 20.0], [speed * 0.6, speed * 0.8], np.eye(4))
        team.on_message(est.to_mavlink(origin), 2, 5.0)
        assert team.counters.rejected_implausible == (0 if kept else 1)
        assert len(team.peer_estimates(3, 5.0, 10.0)) == (1 if kept else 0)


def test_custody_bids_are_kept_per_target_until_they_age():
    origin = GeoOrigin(47.0, 8.0, 400.0)
    team = TeamState(1, origin, (1, 2, 3), Plausibility(map_half_size_m=1000.0))
    team.on_message(M.CustodyBid(5.0, (1, 2), (3.5, -1.0)).to_mavlink(origin), 2, 5.0)
    team.on_message(M.CustodyBid(6.0, (3,), (7.0,)).to_mavlink(origin), 2, 6.0)  # a second message
    team.on_message(M.CustodyBid(4.0, (1,), (99.0,)).to_mavlink(origin), 2, 6.0)  # late: older than held
    assert team.custody_bids(6.0, 3.0) == {2: {1: 3.5, 2: -1.0, 3: 7.0}}
    assert team.custody_bids(8.5, 3.0) == {2: {3: 7.0}}  # the bids of 5 s are too old at 8.5 s
    assert team.custody_bids(9.5, 3.0) == {}
    team.on_message(M.CustodyBid(9.0, (4,), (1.0,)).to_mavlink(origin), 3, 9.0)  # an unknown target
    assert team.counters.untracked_entries == 1 and 3 not in team.custody_bids(9.0, 3.0)  # not held
    team.forget_peer(2)
    team.on_message(M.CustodyBid(9.0, (1,), (2.0,)).to_mavlink(origin), 2, 9.0)
    assert team.custody_bids(9.0, 3.0) == {2: {1: 2.0}}
    # a peer whose clock runs 5 s behind ours: its bids age by our clock, from when they came
    team.on_message(M.CustodyBid(5.0, (2,), (4.0,)).to_mavlink(origin), 4, 10.0)
    assert team.custody_bids(12.5, 3.0) == {4: {2: 4.0}} and team.custody_bids(13.5, 3.0) == {}


def test_peer_observations_are_each_peers_latest_claim():
    origin = GeoOrigin(47.0, 8.0, 400.0)
    team = TeamState(1, origin, (3, 4), Plausibility(map_half_size_m=1000.0))
    assert team.peer_observations(3) == {}
    for sysid, seen in ((2, 4.0), (3, 6.5), (4, None)):
        est = M.TargetEstimate(7.0, 3, [10.0, 20.0], [1.0, 0.0], np.eye(4), seen)
        team.on_message(est.to_mavlink(origin), sysid, 7.0)
    assert team.peer_observations(3) == {2: 4.0, 3: 6.5} and team.peer_observations(4) == {}


def test_path_options_are_held_as_the_path_claims_of_their_epoch():
    """One PATH_OPTIONS and one PATH_CLAIM per option leave the same bids, epoch by epoch: a newer
    epoch replaces the list, a stale one is ignored, an untracked target is counted and left out."""
    origin = GeoOrigin(47.0, 8.0, 400.0)
    epochs = [  # (time, epoch, ranked (target, value))
        (5.0, 10, ((3, 120.5), (1, 99.0), (7, 12.0))),  # 7: a target this tracker does not track
        (5.1, 11, ((1, 130.0), (3, 80.25))),
        (5.2, 9, ((2, 500.0),)),  # an older epoch arriving late
    ]
    by_options = TeamState(1, origin, (1, 2, 3), Plausibility(map_half_size_m=1000.0))
    by_claims = TeamState(1, origin, (1, 2, 3), Plausibility(map_half_size_m=1000.0))
    held = []
    for time_s, epoch, ranked in epochs:
        ids, values = zip(*ranked)
        by_options.on_message(M.PathOptions(time_s, epoch, ids, values, 2, [10.0, 20.0]).to_mavlink(origin), 2, time_s)
        for rank, (target_id, value) in enumerate(ranked):
            claim = M.PathClaim(time_s, epoch, target_id, value, rank, 2, [10.0, 20.0])
            by_claims.on_message(claim.to_mavlink(origin), 2, time_s)
        assert by_options.path_claims() == by_claims.path_claims()
        held.append([(b.target_id, b.value) for b in by_options.path_claims()[2].bids])
    assert held == [[(3, 120.5), (1, 99.0)], [(1, 130.0), (3, 80.25)], [(1, 130.0), (3, 80.25)]]
    assert by_options.counters.untracked_entries == by_claims.counters.untracked_entries == 1
