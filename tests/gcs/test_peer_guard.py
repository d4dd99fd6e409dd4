"""The defence against an overconfident peer."""

import numpy as np
import pytest
from scipy.stats import chi2

from gcs.fusion import MinDetFuser, TrackEstimate, predict_cv
from gcs.peer_guard import GuardConfig, PeerGuard


def _est(p, sigma_m, source, t=10.0):
    cov = np.diag([sigma_m**2, sigma_m**2, 0.5, 0.5])
    return TrackEstimate(1, np.array(p, float), np.zeros(2), cov, t, source)


def test_floor_is_added_to_every_peer():
    guard = PeerGuard(GuardConfig(floor_m=2.0, floor_mps=0.2))
    (peer,) = guard.screen(_est([0, 0], 5.0, 1), None, [_est([1, 1], 0.01, 2)], 10.0)
    assert peer.cov4[0, 0] == pytest.approx(0.01**2 + 4.0)
    assert peer.cov4[2, 2] == pytest.approx(0.5 + 0.04)


def test_liar_is_gated_when_we_watch_the_target():
    guard = PeerGuard()
    own = _est([100, 100], 3.0, 1)
    liar = _est([300, 100], 0.01, 9)
    assert guard.screen(own, 9.8, [liar], 10.0) == []
    assert guard.rejected == 1 and guard.strikes[9] == 1


def test_nothing_to_compare_when_we_do_not_watch():
    guard = PeerGuard()
    own = _est([100, 100], 3.0, 1)
    liar = _est([300, 100], 0.01, 9)
    assert len(guard.screen(own, 2.0, [liar], 10.0)) == 1  # last saw it 8 s ago
    assert guard.rejected == 0


@pytest.mark.parametrize("last_observed_s, enabled, compares", [
    (9.8, True, True), (9.0, True, True), (8.9, True, False), (None, True, False), (9.8, False, False),
])
def test_the_guard_compares_with_the_own_estimate_only_when_watching(last_observed_s, enabled, compares):
    guard = PeerGuard(GuardConfig(enabled=enabled, recent_observation_s=1.0))
    assert guard.compares_with_own(last_observed_s, 10.0) is compares


def test_screen_needs_no_own_estimate_when_it_does_not_compare():
    liar = _est([300, 100], 0.01, 9)
    with_own, without_own = PeerGuard(), PeerGuard()
    (screened,) = with_own.screen(_est([100, 100], 3.0, 1), 2.0, [liar], 10.0)
    (same,) = without_own.screen(None, 2.0, [liar], 10.0)
    assert same.cov4.tobytes() == screened.cov4.tobytes() and vars(with_own) == vars(without_own)
    with pytest.raises(ValueError, match="own estimate"):
        PeerGuard().screen(None, 9.8, [liar], 10.0)


def test_repeated_lies_ban_the_peer_everywhere():
    guard = PeerGuard(GuardConfig(max_strikes=3, ban_s=30.0))
    own = _est([100, 100], 3.0, 1)
    for i in range(3):
        guard.screen(own, 10.0 + i, [_est([300, 100], 0.01, 9, 10.0 + i)], 10.0 + i)
    assert guard.is_banned(9, 13.0)
    # banned: even a target we do not watch is no longer taken from it
    assert guard.screen(own, None, [_est([300, 100], 0.01, 9, 13.0)], 13.0) == []
    assert not guard.is_banned(9, 45.0)


def test_honest_peer_is_almost_never_rejected():
    rng = np.random.default_rng(0)
    guard = PeerGuard()
    sigma = 4.0
    rejected = 0
    for i in range(2000):
        truth = np.array([50.0, -20.0])
        own = _est(truth + rng.normal(0, sigma, 2), sigma, 1)
        peer = _est(truth + rng.normal(0, sigma, 2), sigma, 2)
        rejected += not guard.screen(own, 10.0, [peer], 10.0)
    # independent consistent estimates fail a 99.9 % gate 0.1 % of the time
    assert rejected <= 10
    assert not guard.is_banned(2, 10.0)
    assert chi2.ppf(0.999, 2) == pytest.approx(13.8, abs=0.05)


def test_min_det_without_the_guard_takes_the_liar():
    own = _est([100, 100], 3.0, 1)
    liar = _est([300, 100], 0.01, 9)
    fused = MinDetFuser(1.0).fuse([own, liar], t_s=10.0)
    assert fused.sources == (9,)
    guard = PeerGuard()
    fused = MinDetFuser(1.0).fuse([own, *guard.screen(own, 10.0, [liar], 10.0)], t_s=10.0)
    assert fused.sources == (1,)


def test_disabled_guard_passes_everything():
    guard = PeerGuard(GuardConfig(enabled=False))
    liar = _est([300, 100], 0.01, 9)
    assert guard.screen(_est([100, 100], 3.0, 1), 10.0, [liar], 10.0) == [liar]


def test_lying_peer_in_a_lockstep_team():
    from tools.lockstep import run_once
    from mission.scenario import load_scenario

    scenario = load_scenario()
    errors = {}
    for name, kwargs in {
        "honest": {},
        "guarded": {"liars": 1},
        "unguarded": {"liars": 1, "setup_overrides": {"peer_guard": GuardConfig(enabled=False)}},
    }.items():
        record = run_once(scenario, 3, "cooperative", 40.0, **kwargs)
        errors[name] = float(record.own_abs_error_m.mean())
    # the liar's estimates sit 150 m from the truth: without the guard they are adopted
    assert errors["unguarded"] > errors["honest"] + 8.0
    assert errors["guarded"] < errors["honest"] + 3.0


def test_a_peer_that_sees_too_far_apart_at_once_is_banned():
    guard = PeerGuard()
    near = [np.array([0.0, 0.0]), np.array([100.0, 50.0])]
    assert not guard.check_reach(2, near, 500.0, 5.0) and not guard.is_banned(2, 5.0)
    far = [np.array([0.0, 0.0]), np.array([450.0, 400.0])]
    assert guard.check_reach(9, far, 500.0, 5.0) and guard.is_banned(9, 5.0)
    assert guard.rejected == 1


def test_a_disagreeing_relay_is_dropped_without_a_strike():
    guard = PeerGuard(GuardConfig(max_strikes=2))
    own = _est([100, 100], 3.0, 1)
    relay = _est([300, 100], 1.0, 2)  # peer 2 took this from someone; it last saw the target at 4 s
    for t in (10.0, 10.1, 10.2):
        assert guard.screen(own, t, [relay], t, {2: 4.0}) == []
    assert guard.rejected == 3 and guard.strikes.get(2, 0) == 0 and not guard.is_banned(2, 10.3)
    # the same estimate claimed as a fresh observation of the peer's own is a lie: strikes, then a ban
    for t in (10.3, 10.4):
        guard.screen(own, t, [relay], t, {2: t - 0.1})
    assert guard.is_banned(2, 10.5)


def test_claims_our_camera_contradicts_earn_strikes():
    guard = PeerGuard(GuardConfig(view_miss_frames=3, max_strikes=2))
    for t in (1.0, 1.1):
        guard.check_view(9, 4, True, t)
    guard.check_view(9, 4, False, 1.2)  # seen (or out of view): the run of misses starts again
    for t in (1.3, 1.4):
        guard.check_view(9, 4, True, t)
    assert guard.strikes.get(9, 0) == 0
    guard.check_view(9, 4, True, 1.5)
    assert guard.strikes[9] == 1 and not guard.is_banned(9, 1.5)
    for t in (1.6, 1.7, 1.8):
        guard.check_view(9, 4, True, t)
    assert guard.is_banned(9, 1.9)
    disabled = PeerGuard(GuardConfig(enabled=False, view_miss_frames=1))
    disabled.check_view(9, 4, True, 1.0)
    assert disabled.strikes == {} and disabled.rejected == 0


def test_a_liar_among_close_targets_is_banned_by_what_the_cameras_do_not_see():
    # Seed 10: the targets stay within twice the camera range of each other, so the reach check
    # passes, and with the liar's estimates adopted the UAVs never see a target to compare with.
    from tools.lockstep import LockstepRun
    from mission.scenario import load_scenario

    banned = {}
    for name, config in {"view check": GuardConfig(), "no view check": GuardConfig(view_miss_frames=10**9)}.items():
        run = LockstepRun(load_scenario(), 10, "cooperative", liars=1, setup_overrides={"peer_guard": config})
        run.run(25.0)
        banned[name] = [u.tracker.guard.is_banned(3, 25.0) for u in run.uavs]
    assert banned == {"view check": [True, True], "no view check": [False, False]}


def test_view_check_tests_the_road_points_near_a_claim():
    from gcs.peer_guard import RoadPoints

    street = np.array([[0.0, float(e)] for e in range(-100, 101, 5)])  # one east-west street
    roads = RoadPoints(street)
    near, none = roads.near(np.array([[3.0, 10.0], [60.0, 0.0]]), 25.0)  # the second: in a block
    expected = street[np.hypot(street[:, 0] - 3.0, street[:, 1] - 10.0) <= 25.0]
    np.testing.assert_array_equal(near, expected)  # every one, in the roads' order
    assert len(expected) > 0 and len(none) == 0


def test_an_honest_peer_a_little_off_near_a_wall_is_not_struck():
    # Seed 15: at 14-16 s peer 2's estimate of target 2 is 15 m off and the target itself is out
    # of UAV 1's view; the claimed point alone was in view, and UAV 1 banned its honest peer.
    from tools.lockstep import LockstepRun
    from mission.scenario import load_scenario

    run = LockstepRun(load_scenario(), 15, "cooperative")
    run.run(20.0)
    assert all(not u.tracker.guard.strikes.get(2, 0) and not u.tracker.guard.banned_until_s for u in run.uavs)


def _reference_screen(guard, own, own_last_observed_s, peers, t_s, peer_observed_s=None):
    """The screen that PeerGuard.screen replaced: both predictions and the solve for every peer."""
    cfg = guard.config
    floor = np.diag([cfg.floor_m**2] * 2 + [cfg.floor_mps**2] * 2)
    watching = guard.compares_with_own(own_last_observed_s, t_s)
    gate = chi2.ppf(cfg.gate_probability, 2)
    accepted = []
    for peer in peers:
        sysid = peer.source_sysid
        if guard.banned_until_s.get(sysid, -np.inf) > t_s:
            guard.rejected += 1
            continue
        peer = peer.plus_diagonal_floor(floor)
        if watching:
            s_own, p_own = predict_cv(own, t_s, cfg.sigma_accel_mps2)
            s_peer, p_peer = predict_cv(peer, t_s, cfg.sigma_accel_mps2)
            d = s_peer[:2] - s_own[:2]
            m = float(d @ np.linalg.solve(p_own[:2, :2] + p_peer[:2, :2], d))
            if m > gate and float(np.hypot(*d)) > cfg.min_disagreement_m:
                guard.rejected += 1
                if guard.claims_observation(peer_observed_s, sysid, t_s):
                    guard._strike(sysid, t_s)
                continue
            guard.strikes[sysid] = max(0, guard.strikes.get(sysid, 0) - 1)
        accepted.append(peer)
    return accepted


def _random_estimate(rng, source, t_s, centre):
    a = rng.normal(0.0, 1.0, (4, 4)) * 10.0 ** rng.uniform(-3, 2)
    p = centre + rng.normal(0.0, 1.0, 2) * rng.choice([1.0, 30.0, 60.0, 500.0])
    return TrackEstimate(1, p, rng.normal(0.0, 3.0, 2), a @ a.T + 1e-6 * np.eye(4), t_s, source)


@pytest.mark.parametrize("seed", range(10))
def test_screen_matches_the_reference(seed):
    rng = np.random.default_rng(seed)
    config = GuardConfig(max_strikes=3, min_disagreement_m=float(rng.choice([0.0, 40.0])))
    guard, reference = PeerGuard(config), PeerGuard(config)
    for step in range(60):
        t_s = 10.0 + 0.1 * step
        own = _random_estimate(rng, 1, t_s - rng.uniform(0.0, 2.0), np.zeros(2))
        peers = [_random_estimate(rng, s, t_s - rng.uniform(0.0, 2.0), own.p_ne)
                 for s in range(2, 2 + int(rng.integers(0, 4)))]
        last_seen = float(rng.choice([t_s, t_s - 0.5, t_s - 5.0]))
        observed = {p.source_sysid: float(rng.choice([t_s, t_s - 3.0])) for p in peers}
        got = guard.screen(own, last_seen, peers, t_s, observed)
        expected = _reference_screen(reference, own, last_seen, peers, t_s, observed)
        assert [(e.source_sysid, e.cov4.tobytes(), e.p_ne.tobytes()) for e in got] == \
               [(e.source_sysid, e.cov4.tobytes(), e.p_ne.tobytes()) for e in expected]
        assert (guard.rejected, guard.strikes, guard.banned_until_s) == \
               (reference.rejected, reference.strikes, reference.banned_until_s)
    assert guard.rejected > 0


@pytest.mark.parametrize(("offset_m", "fails"), [(1.0, False), (100.0, True)])
def test_a_singular_position_sum_fails_the_gate_beyond_the_minimum_disagreement(offset_m, fails):
    singular = np.zeros((4, 4))
    singular[:2, :2] = 1.0  # [[1, 1], [1, 1]]
    own = (np.zeros(4), singular)
    peer = (np.array([offset_m, 0.0, 0.0, 0.0]), np.zeros((4, 4)))
    with pytest.raises(np.linalg.LinAlgError, match="Singular matrix"):
        np.linalg.solve(singular[:2, :2], peer[0][:2])
    assert PeerGuard()._fails_gate(own, peer, 13.8) is fails
