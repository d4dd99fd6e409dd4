"""The tracker node through its message interface (sans-IO)."""

import math

import numpy as np
import pytest

from tools.simulated_mission import simulated_tracker_setup
from gcs.estimation import TargetFilter
from gcs.fusion import TrackEstimate
from gcs.tracker import Link, TrackerNode
from protocol import messages
from protocol.codec import Codec
from protocol.dialect import mavlink_module
from tools.lockstep import LockstepRun, run_once
from mission.scenario import load_scenario

MAV = mavlink_module()


@pytest.fixture(scope="module")
def scenario():
    return load_scenario()


def _node(scenario, mode=messages.CooptrackMode.COOPERATIVE, sysid=1):
    return TrackerNode(simulated_tracker_setup(scenario, 7, sysid, mode, MAV))


def _from(msg, sysid, compid):
    """A message as received: encoded by (sysid, compid) and decoded again."""
    return Codec(255, 190).feed(Codec(sysid, compid).encode(msg), end_of_packet=True)[0]


def _estimate(node, target_id=1, p=(10.0, 20.0), cov=None, time_s=0.0):
    cov = np.diag([25.0, 25.0, 1.0, 1.0]) if cov is None else cov
    est = messages.TargetEstimate(time_s, target_id, np.array(p), np.zeros(2), cov, time_s)
    return est.to_mavlink(node.setup.origin)


def test_peer_estimate_is_stored(scenario):
    node = _node(scenario)
    node.handle(_from(_estimate(node), 2, 191), Link.TEAM, 0.0)
    assert node.counters.rejected_implausible == 0
    assert len(node.team.peer_estimates(1, 0.0, 2.0)) == 1


def test_a_peer_estimate_of_a_target_we_do_not_track_is_counted_apart_and_dropped(scenario):
    node = _node(scenario)
    node.handle(_from(_estimate(node, target_id=999), 2, 191), Link.TEAM, 0.0)
    assert node.counters.untracked_entries == 1 and node.counters.rejected_implausible == 0
    assert node.team.peer_estimates(999, 0.0, 2.0) == []


def test_a_peer_claim_or_bid_keeps_the_targets_we_track():
    """A peer tracks a target (42) that this tracker has not detected: its gimbal option and its
    custody bids keep the others."""
    from gcs.team import Plausibility, TeamCounters, TeamState
    from protocol.units import GeoOrigin

    origin = GeoOrigin(47.0, 8.0, 400.0)
    team = TeamState(1, origin, (1, 2, 3), Plausibility(400.0), TeamCounters())
    claim = messages.GimbalClaim(5.0, 3, -2.5, 42, -40.0, 10.0, (2, 42, 3), (120.0, 80.0, 150.0))
    bid = messages.CustodyBid(5.0, (1, 42), (12.0, 3.0))
    for typed in (claim, bid):
        msg = typed.to_mavlink(origin) if typed is claim else typed.to_mavlink()
        msg._header.srcSystem, msg._header.srcComponent = 2, 191
        team.on_message(msg, 2, 5.0)
    (option,) = team.gimbal_claims()[2].options
    assert option.target_ids == (2, 3) and option.distances_m == (120.0, 150.0) and option.centre_target_id is None
    assert set(team.custody_bids(5.0, 3.0)[2]) == {1}
    assert team.counters.untracked_entries == 2 and team.counters.rejected_implausible == 0


@pytest.mark.parametrize("case", ["outside_map", "far_future", "own_sysid", "not_spd"])
def test_implausible_estimates_are_counted_and_dropped(scenario, case):
    node = _node(scenario)
    sender = 2
    if case == "outside_map":
        msg = _estimate(node, p=(50_000.0, 0.0))
    elif case == "far_future":
        msg = _estimate(node, time_s=3600.0)
    elif case == "own_sysid":
        msg, sender = _estimate(node), 1
    else:
        msg = _estimate(node)
        msg.covariance = [1.0, 5.0, 0, 0, 1.0, 0, 0, 1.0, 0, 1.0]  # |c01| > sqrt(c00 c11)
    node.handle(_from(msg, sender, 191), Link.TEAM, 0.0)
    assert node.counters.rejected_implausible == 1
    assert node.team.peer_estimates(1, 0.0, 2.0) == []


def test_nan_estimate_never_reaches_the_filters(scenario):
    node = _node(scenario)
    msg = _estimate(node)
    msg.vn = math.nan
    node.handle(_from(msg, 2, 191), Link.TEAM, 0.0)
    assert node.counters.rejected_implausible == 1


def test_independent_tracker_ignores_the_team(scenario):
    node = _node(scenario, messages.CooptrackMode.INDEPENDENT)
    node.handle(_from(_estimate(node), 2, 191), Link.TEAM, 0.0)
    assert node.counters.packets_received == 0
    out = node.tick(0.0)
    assert [o.link for o in out if o.message.get_type() == "TRACKER_STATUS"] == [Link.LOG]  # not TEAM
    assert all(o.link is not Link.TEAM for o in out)


def test_other_systems_on_the_vehicle_link_are_ignored(scenario):
    node = _node(scenario)
    heartbeat = MAV.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)
    node.handle(_from(heartbeat, 9, 1), Link.VEHICLE, 0.0)  # another vehicle
    assert not node.client.vehicle_alive(0.0)
    node.handle(_from(heartbeat, 1, 1), Link.VEHICLE, 0.0)  # ours
    assert node.client.vehicle_alive(0.0)


def test_lost_vehicle_is_reported_and_not_commanded(scenario):
    run = LockstepRun(scenario, 7, "cooperative")
    for i in range(50):
        run.step(i * 0.1)
    tracker = run.uavs[0].tracker
    assert tracker.client.vehicle_alive(4.9)
    # the vehicle goes silent: only the tracker ticks on
    commands = []
    for i in range(50, 120):
        commands += [(i * 0.1, o) for o in tracker.tick(i * 0.1) if o.link is Link.VEHICLE
                     and o.message.get_type() in ("COMMAND_LONG", "COMMAND_INT")]
    assert not tracker.client.vehicle_alive(11.9)
    status = [o.message for o in tracker.tick(12.0) if o.message.get_type() == "TRACKER_STATUS"]
    assert status and status[0].vehicle_ok == 0
    # its last heartbeat was at about 4.9 s: past the 3 s timeout nothing more is commanded
    assert commands and all(t <= 8.0 for t, _ in commands)
    run.close()


def test_every_cue_starts_a_filter_identical_for_both_methods(scenario):
    a = _node(scenario, messages.CooptrackMode.COOPERATIVE)
    b = _node(scenario, messages.CooptrackMode.INDEPENDENT, sysid=2)
    np.testing.assert_array_equal(a.setup.cue.p_ne_m, b.setup.cue.p_ne_m)
    assert a.setup.cue.p_ne_m.shape == (scenario.targets.count, 2)


def test_cooperation_reduces_error_on_a_short_run(scenario):
    own = {}
    for method in ("independent", "cooperative"):
        recs = [run_once(scenario, seed, method, 40.0) for seed in (1, 2, 3)]
        own[method] = np.mean([r.own_abs_error_m.mean() for r in recs])
    assert own["cooperative"] < own["independent"]


def test_road_search_is_behind_a_setup_switch(scenario):
    import dataclasses

    on = _node(scenario)
    assert on.search.active
    off = TrackerNode(dataclasses.replace(on.setup, road_search=None))
    assert not off.search.active and not off.search.is_searching(1)


def test_a_detection_of_a_target_not_in_the_cue_starts_its_track_while_searching(scenario):
    # found by the vehicle-link fuzz test: the search was asked about the unknown id and raised
    run = LockstepRun(scenario, 3, "independent")
    for i in range(51):
        run.step(i * 0.1)
    tracker = run.uavs[0].tracker
    assert any(tracker.search.is_searching(t) for t in tracker.setup.target_ids)
    assert not tracker.search.is_searching(999)
    t_s = tracker.poses.latest_time_s
    det = messages.TargetDetection(t_s, 1, 999, 3.0, -2.0).to_mavlink()
    (msg,) = Codec(1, 191).feed(Codec(1, 1).encode(det), end_of_packet=True)
    tracker.handle(msg, Link.VEHICLE, t_s)
    tracker.tick(t_s + 0.1)
    assert tracker.tracks.outcomes.get("STARTED") == 1 and tracker.tracks.target_ids[-1] == 999
    assert tracker.search.target_ids[-1] == 999 and not tracker.search.is_searching(999)
    tracker.tick(t_s + 0.2)  # the next plan takes the new target in its stages
    assert 999 in tracker.team.target_ids and tracker.tracks.knowledge().target_ids[-1] == 999
    run.close()


def test_unobserved_targets_are_searched_on_the_roads(scenario):
    from vehicle_sim.world import City

    run = LockstepRun(scenario, 3, "independent")
    for i in range(51):
        run.step(i * 0.1)
    tracker = run.uavs[0].tracker
    city = City(scenario.city)
    for k, target_id in enumerate(tracker.setup.target_ids):
        filt = tracker.tracks.filters[target_id]
        seen = filt.last_observed_s is not None and 5.0 - filt.last_observed_s <= 1.0
        assert tracker.search.is_searching(target_id) != seen
        if not seen:
            hyp = tracker.search.hypotheses
            rows = hyp.rows(k)
            assert np.all(city.is_on_road(hyp.positions()[rows]))
            # the filter holds the moment-matched mean of the hypotheses and the diffuse component
            lost = hyp.lost[k]
            assert 0.0 < lost < 1.0
            expected = (1 - lost) * (hyp.w[rows] @ hyp.positions()[rows]) + lost * hyp.anchor_ne_m[k]
            np.testing.assert_allclose(filt.position_ne, expected, atol=1e-6)
    run.close()


def test_a_searched_target_redetected_takes_its_streets_velocity(scenario, monkeypatch):
    """A detection of a searched target goes through its hypotheses (gcs.redetection), not
    through the EKF update: the filter restarts at the fix with the velocity of the street the
    target is on, which an unknown-velocity restart (5 m/s of error at 5 m/s) could not know."""
    from gcs.estimation import UpdateOutcome
    from gcs.tracks import TrackBank

    run = LockstepRun(scenario, 1, "independent")
    events = []
    observe = TrackBank.observe

    def recording_observe(self, target_id, x_px, y_px, pose, search_posterior=None, restart_unexplained=True):
        outcome = observe(self, target_id, x_px, y_px, pose, search_posterior, restart_unexplained)
        if outcome is UpdateOutcome.REDETECTED:
            true_p, true_v = run.truth.state_at(pose.time_s)
            filt = self.filters[target_id]
            events.append((filt.position_ne - true_p[target_id - 1], filt.cov_pos_vel[:2, :2],
                           np.linalg.norm(filt.velocity_ne - true_v[target_id - 1])))
        return outcome

    monkeypatch.setattr(TrackBank, "observe", recording_observe)
    for i in range(601):
        run.step(i * 0.1)
    run.close()
    assert len(events) >= 5
    speed_errors = np.array([e[2] for e in events])
    assert np.median(speed_errors) < 1.0
    nees = [float(e @ np.linalg.solve(P, e)) for e, P, _ in events]
    assert np.mean(nees) < 6.0  # chi-square 2 dof, mean 2 (9 samples: loose)
    outcomes = run.uavs[0].tracker.tracks.outcomes
    assert outcomes.get("REDETECTED", 0) >= 1


def test_plans_and_shares_every_plan_period(scenario, monkeypatch):
    """Paper: re-planned every 0.1 s; estimates shared at 10 Hz. Lockstep ticks at i * 0.1 s and
    a schedule summed in steps of 0.1 s differ by rounding, which once skipped every other plan."""
    from gcs.tracker import TrackerNode

    plan_times = []
    plan = TrackerNode._plan

    def recording_plan(self, pose, instant_s):
        if self.sysid == 1:
            plan_times.append(self.now_s)
        return plan(self, pose, instant_s)

    monkeypatch.setattr(TrackerNode, "_plan", recording_plan)
    run = LockstepRun(scenario, 1, "cooperative")
    for i in range(301):
        run.step(i * 0.1)
    run.close()
    np.testing.assert_allclose(np.diff(plan_times), 0.1, atol=1e-9)
    assert len(plan_times) >= 300


def _fresh_peers_reference(node, target_id, peers, now, own_cov):
    """TargetSearch.fresh_peers as it was (in the tracker node): every determinant by np.linalg.det in one call, and the
    peers' observation times asked of the team."""
    if not peers:
        return [], -math.inf
    coast_s = node.setup.road_search.coast_s
    own_det, *peer_dets = np.linalg.det(
        np.array([own_cov[:2, :2]] + [est.cov4[:2, :2] for est in peers])).tolist()
    fresh, latest = [], -math.inf
    for est, peer_det in zip(peers, peer_dets):
        seen = node.team.peer_last_observed_s(est.source_sysid, target_id)
        if seen is not None and now - seen <= coast_s:
            fresh.append(est)
            latest = max(latest, seen)
        elif peer_det < 0.1 * own_det:
            fresh.append(est)
    return fresh, latest


def test_fresh_peers_are_those_of_the_numpy_determinants(scenario):
    node = _node(scenario)
    rng = np.random.default_rng(3)
    coast_s = node.setup.road_search.coast_s
    for trial in range(300):
        now = 50.0
        factor = rng.normal(size=(5, 5))
        P = factor @ factor.T * np.exp(rng.uniform(-3, 6)) + 1e-3 * np.eye(5)
        own_filter = TargetFilter(1, np.array([0.0, 0.0, 0.0, 0.0, 100.0]), P, now,
                                  np.array([0.0, 0.0, -100.0]), np.zeros(3))
        peers = []
        for sysid in range(2, 2 + rng.integers(0, 4)):
            f = rng.normal(size=(4, 4))
            if trial % 3 == 0:  # peers ten times better than us or near it: the ratio's both sides
                cov = P[:4, :4] * rng.choice([0.0999, 0.1, 0.1001, 0.01, 1.0]) + 1e-9 * np.eye(4)
            else:
                cov = f @ f.T * np.exp(rng.uniform(-4, 6)) + 1e-3 * np.eye(4)
            peers.append(TrackEstimate(1, rng.normal(size=2), rng.normal(size=2), 0.5 * (cov + cov.T), now, sysid))
            seen = rng.choice([None, now - 0.5 * coast_s, now - coast_s, now - 2.0 * coast_s])
            node.team._last_observed_s[(sysid, 1)] = None if seen is None else float(seen)
        observed = {p.source_sysid: node.team.peer_last_observed_s(p.source_sysid, 1) for p in peers}
        fresh, latest = node.search.fresh_peers(peers, now, own_filter, observed)
        expected, expected_latest = _fresh_peers_reference(node, 1, peers, now, own_filter.cov_pos_vel)
        assert [id(p) for p in fresh] == [id(p) for p in expected] and latest == expected_latest


def test_estimate_messages_from_the_knowledge_rows_are_those_from_the_filters(scenario):
    run = LockstepRun(scenario, 4, "cooperative")
    for i in range(60):
        run.step(0.1 * i)
    for uav in run.uavs:
        node = uav.tracker
        k = node.tracks.knowledge()
        codec_a, codec_b = Codec(node.sysid, 191), Codec(node.sysid, 191)
        for row, target_id in enumerate(k.target_ids):
            rows = (k.p_ne_m[row], k.v_ne_mps[row], k.cov_pos_vel[row])
            assert (codec_a.encode(node._estimate_message(target_id, rows))
                    == codec_b.encode(node._estimate_message(target_id)))


def test_reported_velocity_is_the_wire_centimetres_per_second_scaled_as_numpy_does(scenario):
    node = _node(scenario)
    lat, lon = node.setup.origin.lat_deg, node.setup.origin.lon_deg
    velocities = [(1234, -567, 89), (-32768, 32767, 0), (7, -3, -1)]
    for i, (vx, vy, vz) in enumerate(velocities):
        msg = MAV.MAVLink_global_position_int_message(100 * (i + 1), round(lat * 1e7), round(lon * 1e7), 0,
                                                      100_000, vx, vy, vz, 0)
        node.handle(_from(msg, node.sysid, 1), Link.VEHICLE, 0.1 * (i + 1))
        stored = node.poses._position.values[-1][3:]
        assert stored == tuple((np.array([vx, vy, vz]) * 1e-2).tolist())  # the former conversion
    assert node.counters.rejected_implausible == 0


@pytest.mark.parametrize("method", ["cooperative", "independent"])
def test_fused_flag_goes_through_the_wire(scenario, tmp_path, method):
    """TARGET_ESTIMATE's FUSED flag (COOPTRACK_ESTIMATE_FLAGS = 2) is set exactly on the estimates
    of targets into which the tracker has fused a peer's estimate, read back from its tlog."""
    from protocol.tlog import read_tlog_messages

    run = LockstepRun(scenario, 5, method, tlog_dir=tmp_path)
    run.run(8.0)
    tracker = run.uavs[0].tracker
    first_fused_s: dict[int, float] = {}
    for _, msg in read_tlog_messages(tmp_path / "tracker1.tlog", Codec(255, 190)):
        if msg.get_type() == "TARGET_ESTIMATE" and msg.get_srcSystem() == 1 and msg.flags & 2:
            first_fused_s.setdefault(msg.target_id, msg.time_usec * 1e-6)
    assert set(first_fused_s) == tracker.tracks.fused_ids
    if method == "independent":
        assert first_fused_s == {} and tracker.counters.estimates_fused == 0
    else:
        assert tracker.counters.estimates_fused > 0 and len(first_fused_s) >= 1


def test_custody_trackers_bid_over_the_wire_and_agree_on_the_groups(scenario, tmp_path):
    """The custody method: CUSTODY_BID once a second on the team link, GIMBAL_CLAIMs (the paper's
    gimbal) and no path claims, TRACKER_STATUS in mode CUSTODY; at every plan each tracker holds
    exactly the bids the other allocates with, and the two groups are a partition of the targets
    but for the odd plan in which a new bid is on its way."""
    from protocol.tlog import read_tlog_messages

    run = LockstepRun(scenario, 2, "custody", tlog_dir=tmp_path)
    first, second = (u.tracker for u in run.uavs)
    plans = disagreements = behind = 0
    for i in range(201):
        run.step(0.1 * i)
        if i < 20:
            continue
        plans += 1
        # tracker 1 steps first: tracker 2 has its bids at once, it has tracker 2's a step later
        assert second.team.custody_bids(second.now_s, 3.0)[1] == first.custody.bids
        behind += first.team.custody_bids(first.now_s, 3.0)[2] != second.custody.bids
        a, b = first.custody.group, second.custody.group
        disagreements += bool(a & b) or a | b != set(first.tracks.target_ids)
        assert len(a) <= 3 and len(b) <= 3  # balanced: ceil(5 / 2)
    assert disagreements <= 0.01 * plans and 0 < behind <= 0.11 * plans  # one plan in ten: a new bid
    run.close()
    sent: dict[str, int] = {}
    modes = set()
    for _, msg in read_tlog_messages(tmp_path / "tracker1.tlog", Codec(255, 190)):
        if msg.get_srcSystem() == 1 and msg.get_srcComponent() == 191:
            sent[msg.get_type()] = sent.get(msg.get_type(), 0) + 1
            if msg.get_type() == "TRACKER_STATUS":
                modes.add(msg.mode)
    assert modes == {int(messages.CooptrackMode.CUSTODY)}
    assert 19 <= sent["CUSTODY_BID"] <= 21 and not {"PATH_CLAIM", "PATH_OPTIONS"} & set(sent)
    assert sent["GIMBAL_CLAIM"] >= 10


def test_the_custody_view_takes_no_last_observation_from_a_banned_or_future_claim(scenario):
    """How long a target has gone unseen, as the custody planner reads it: the latest of the own
    and the peers' observations, without a banned peer's and with a claim from the future taken
    as now."""
    from gcs.pose_history import ReportedPose

    node = _node(scenario, messages.CooptrackMode.CUSTODY)
    node.tracks.start(ReportedPose.from_gimbal_angles(0.0, np.array([0.0, 0.0, -100.0]), np.zeros(3), 0.0, 0.0, 0.0, 0.0, -0.5))
    for sysid, seen in ((2, 3.0), (3, 4.0)):
        est = messages.TargetEstimate(4.0, 1, np.array([10.0, 20.0]), np.zeros(2), np.eye(4), seen)
        node.handle(_from(est.to_mavlink(node.setup.origin), sysid, 191), Link.TEAM, 4.0)
    node.now_s = 5.0
    assert node._team_last_observed_s(1) == 4.0 and node._team_last_observed_s(2) == -math.inf
    node.guard.banned_until_s[3] = 100.0
    assert node._team_last_observed_s(1) == 3.0
    future = messages.TargetEstimate(5.0, 1, np.array([10.0, 20.0]), np.zeros(2), np.eye(4), 9.0)
    node.handle(_from(future.to_mavlink(node.setup.origin), 2, 191), Link.TEAM, 5.0)
    assert node._team_last_observed_s(1) == 5.0


def _ground_station_traffic(run, steps):
    """(time, message) of everything the first tracker sends on its GCS link during ``steps``
    lockstep steps (the lockstep runner itself drops that link)."""
    tracker, sent = run.uavs[0].tracker, []
    tick = tracker.tick

    def recording_tick(t_s):
        out = tick(t_s)
        sent.extend((t_s, o.message) for o in out if o.link is Link.GCS)
        return out

    tracker.tick = recording_tick
    for i in range(steps):
        run.step(i * 0.1)
    run.close()
    return sent


@pytest.mark.parametrize(("period_s", "batches"), [(1.0, [0.0, 1.0, 2.0, 3.0]),
                                                   (0.5, [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])])
def test_every_track_goes_to_the_ground_station_once_a_period(scenario, period_s, batches):
    from gcs.adsb_tracks import icao_address

    run = LockstepRun(scenario, 7, "cooperative", setup_overrides={"ground_station_period_s": period_s})
    sent = _ground_station_traffic(run, 31)
    times = sorted({t for t, _ in sent})
    np.testing.assert_allclose(times, batches, atol=1e-9)
    ids = run.uavs[0].tracker.setup.target_ids
    for t in times:
        batch = [m for when, m in sent if when == t]
        # per target, its ADSB_VEHICLE and then its TARGET_ESTIMATE at the same position
        assert [m.get_type() for m in batch] == ["ADSB_VEHICLE", "TARGET_ESTIMATE"] * len(ids)
        for target_id, adsb, estimate in zip(ids, batch[::2], batch[1::2]):
            assert adsb.ICAO_address == icao_address(target_id) and estimate.target_id == target_id
            assert (adsb.lat, adsb.lon) == (estimate.lat, estimate.lon)


def test_the_ground_station_sees_the_fused_tracks(scenario):
    from gcs.adsb_tracks import target_id_of_icao

    run = LockstepRun(scenario, 1, "cooperative")  # UAV 1 first sees a target at 1.6 s
    sent = _ground_station_traffic(run, 31)  # the last batch at 3.0 s, the last tick
    tracker = run.uavs[0].tracker
    last = [m for t, m in sent if t == 3.0 and m.get_type() == "ADSB_VEHICLE"]
    assert len(last) == len(tracker.setup.target_ids)
    for adsb in last:
        p_ne, v_ne, _ = tracker.tracks.filters[target_id_of_icao(adsb.ICAO_address)].shared_estimate()
        assert (adsb.lat, adsb.lon) == tracker.setup.origin.ne_to_e7(p_ne)
        assert adsb.hor_velocity == min(65535, round(float(np.hypot(*v_ne)) * 100.0))
    observed = [m for m in last if m.tslc < 255]
    assert observed and all(m.tslc <= 1 for m in observed)  # seen since 1.6 s


def test_a_track_the_messages_cannot_carry_is_counted_not_raised(scenario, monkeypatch):
    import gcs.tracker

    def refuse(mav, origin, report):
        raise ValueError("no position")

    monkeypatch.setattr(gcs.tracker, "adsb_vehicle", refuse)
    run = LockstepRun(scenario, 7, "cooperative")
    assert _ground_station_traffic(run, 11) == []
    assert run.uavs[0].tracker.ground_station_dropped == 2 * scenario.targets.count  # at 0 and 1 s
