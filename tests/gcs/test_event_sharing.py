"""Event-triggered estimate sharing (gcs.event_sharing): the KL trigger, and what a team sends with it."""

import collections
import dataclasses

import numpy as np
import pytest

from gcs.config import PEER_ESTIMATE_MAX_AGE_S
from gcs.event_sharing import PEER_SILENCE_S, EventSharing, EventSharingConfig, kl_divergence
from gcs.fusion import constant_velocity_prediction
from mission.scenario import ScenarioError, load_scenario, parse_scenario
from protocol.codec import Codec
from protocol.dialect import mavlink_module
from protocol.messages import CooptrackMode, EstimateFlags
from tools.lockstep import LockstepRun
from tools.simulated_mission import simulated_tracker_setup

ESTIMATE = 61001
SIGMA_A = 1.0


def _reference_kl(x, P, y, Q):
    """D(N(x, P) || N(y, Q)) from the textbook formula, with explicit inverse and determinants."""
    Qi = np.linalg.inv(Q)
    d = y - x
    return 0.5 * (np.trace(Qi @ P) - len(x) + d @ Qi @ d + np.log(np.linalg.det(Q) / np.linalg.det(P)))


def _random_spd(rng, n=4):
    a = rng.normal(size=(n, n))
    return a @ a.T + 0.1 * np.eye(n)


def test_kl_divergence_is_the_textbook_formula_and_zero_only_for_equal_gaussians():
    rng = np.random.default_rng(5)
    for _ in range(50):
        x, y = rng.normal(size=4), rng.normal(size=4)
        P, Q = _random_spd(rng), _random_spd(rng)
        assert kl_divergence(x, P, y, Q) == pytest.approx(_reference_kl(x, P, y, Q), rel=1e-9, abs=1e-9)
        assert kl_divergence(x, P, x, P) == pytest.approx(0.0, abs=1e-12)
        assert kl_divergence(x, P, y, Q) > 0.0
    assert kl_divergence(np.zeros(4), np.eye(4), np.zeros(4), -np.eye(4)) == float("inf")


def _estimate(p=(0.0, 0.0), v=(5.0, 0.0), sigma_p=5.0, sigma_v=1.0):
    return np.array(p, float), np.array(v, float), np.diag([sigma_p**2] * 2 + [sigma_v**2] * 2)


def test_nothing_is_sent_without_an_own_observation_since_the_last_send():
    sharing = EventSharing(EventSharingConfig(threshold_nats=1.0, refresh_s=5.0), SIGMA_A)
    p, v, P = _estimate()
    assert not sharing.due(1, 0.0, p, v, P, last_observed_s=None, label=1)  # a cued track never observed
    assert sharing.due(1, 0.0, p, v, P, last_observed_s=0.0, label=1)  # the first own observation
    far = p + 500.0  # however far the estimate moves (a peer's fix fused in), no news of its own
    assert not sharing.due(1, 1.0, far, v, P, last_observed_s=0.0, label=1)
    assert not sharing.due(1, 9.0, far, v, P, last_observed_s=0.0, label=1)  # not even after the refresh
    assert (sharing.sends, sharing.skips) == (1, 3)


def test_an_estimate_the_peers_predict_is_not_sent_until_the_refresh():
    sharing = EventSharing(EventSharingConfig(threshold_nats=1.0, refresh_s=5.0), SIGMA_A)
    p, v, P = _estimate()
    assert sharing.due(1, 0.0, p, v, P, last_observed_s=0.0, label=1)
    for t in (1.0, 2.0, 4.9):  # observed, but exactly what the peers predict of the last send
        s, Q = constant_velocity_prediction(p, v, P, t, SIGMA_A)
        assert not sharing.due(1, t, s[:2], s[2:], Q, last_observed_s=t, label=1)
    s, Q = constant_velocity_prediction(p, v, P, 5.0, SIGMA_A)
    assert sharing.due(1, 5.0, s[:2], s[2:], Q, last_observed_s=5.0, label=1)  # refresh


def test_a_turn_or_a_sharper_fix_is_sent_at_once():
    sharing = EventSharing(EventSharingConfig(threshold_nats=1.0, refresh_s=5.0), SIGMA_A)
    p, v, P = _estimate()
    assert sharing.due(1, 0.0, p, v, P, last_observed_s=0.0, label=1)
    s, Q = constant_velocity_prediction(p, v, P, 1.0, SIGMA_A)
    # a small change of course: below the threshold
    assert kl_divergence(np.r_[s[:2], 4.9, 0.5], Q, s, Q) < 1.0
    assert not sharing.due(1, 1.0, s[:2], np.array([4.9, 0.5]), Q, last_observed_s=1.0, label=1)
    # the target turned a corner: its velocity is now north-east, not east
    assert sharing.due(1, 1.0, s[:2], np.array([0.0, 5.0]), Q, last_observed_s=1.0, label=1)
    # a fix ten times sharper than the peers' prediction, on the predicted mean
    s, Q = constant_velocity_prediction(p, np.array([0.0, 5.0]), P, 1.0, SIGMA_A)
    sharing_2 = EventSharing(EventSharingConfig(threshold_nats=1.0, refresh_s=5.0), SIGMA_A)
    assert sharing_2.due(2, 0.0, p, np.array([0.0, 5.0]), P, last_observed_s=0.0, label=1)
    assert sharing_2.due(2, 1.0, s[:2], s[2:], Q / 10.0, last_observed_s=1.0, label=1)


def test_a_forgotten_track_is_sent_afresh():
    sharing = EventSharing(EventSharingConfig(), SIGMA_A)
    p, v, P = _estimate()
    assert sharing.due(7, 0.0, p, v, P, last_observed_s=0.0, label=1)
    sharing.forget(7)
    assert sharing.due(7, 0.1, p, v, P, last_observed_s=0.0, label=1)


def _with_tracker(scenario, **fields):
    return dataclasses.replace(scenario, tracker=dataclasses.replace(scenario.tracker, **fields))


def _with_uavs(scenario, count):
    return dataclasses.replace(scenario, uavs=dataclasses.replace(scenario.uavs, count=count))


def test_auto_shares_by_events_only_in_teams_larger_than_four():
    s = load_scenario()
    assert s.tracker.estimate_sharing == "auto"
    assert not s.tracker.shares_by_events(2) and not s.tracker.shares_by_events(4)
    assert s.tracker.shares_by_events(5)
    assert _with_tracker(s, estimate_sharing="event").tracker.shares_by_events(2)
    assert not _with_tracker(s, estimate_sharing="periodic").tracker.shares_by_events(32)


def test_event_sharing_keeps_a_peer_estimate_four_refreshes_and_waits_two_for_its_news():
    s = _with_tracker(load_scenario(), estimate_sharing="event", event_share_refresh_s=3.0)
    setup = simulated_tracker_setup(s, 1, 1, CooptrackMode.COOPERATIVE, mavlink_module())
    assert setup.sharing.events == EventSharingConfig(1.0, 3.0, 0)
    assert setup.team_fusion.peer_estimate_max_age_s == 12.0
    assert setup.peer_observation_lag_s == 6.0  # a peer's news may come two refreshes late
    periodic = simulated_tracker_setup(load_scenario(), 1, 1, CooptrackMode.COOPERATIVE, mavlink_module())
    assert periodic.sharing.events is None
    assert periodic.team_fusion.peer_estimate_max_age_s == PEER_ESTIMATE_MAX_AGE_S
    assert periodic.peer_observation_lag_s == 0.0


def test_bad_event_sharing_values_are_refused():
    base = open(load_scenario().source).read()
    for old, new in (('estimate_sharing = "auto"', 'estimate_sharing = "sometimes"'),
                     ("event_share_threshold_nats = 1.0", "event_share_threshold_nats = 0.0"),
                     ("event_share_refresh_s = 5.0", "event_share_refresh_s = -1.0"),
                     ("event_share_repeats = 0", "event_share_repeats = -1"),
                     ("event_share_repeats = 0", "event_share_repeats = 0.5")):
        assert old in base
        with pytest.raises(ScenarioError):
            parse_scenario(base.replace(old, new))


def test_a_team_sharing_by_events_sends_only_estimates_with_news_of_its_own():
    """Two trackers, 20 s: every TARGET_ESTIMATE sent carries an own observation newer than the
    sender's previous send of that target, or tells that the track turned lost or was found, and
    the team link carries far fewer of them than at the paper's 10 Hz (5 targets x 2 UAVs x 10 Hz
    x 20 s = 2000)."""
    run = LockstepRun(_with_tracker(load_scenario(), estimate_sharing="event"), 1, "cooperative")
    sent = collections.defaultdict(list)  # (sender, target) -> (last_observed_s, lost) of each send
    send = run.team_bus.send
    decode = Codec(250, 191)  # a listener of its own

    def recording_send(src, dst, packet, t_s):
        if packet[7] | (packet[8] << 8) | (packet[9] << 16) == ESTIMATE:
            (msg,) = decode.feed(packet, end_of_packet=True)
            sent[(src, msg.target_id)].append((msg.last_observed_usec, bool(msg.flags & EstimateFlags.LOST)))
        return send(src, dst, packet, t_s)

    run.team_bus.send = recording_send
    for i in range(201):
        run.step(i * 0.1)
    run.close()
    total = sum(map(len, sent.values()))
    assert 0 < total < 2000 / 5
    for sends in sent.values():
        assert all(b[0] > a[0] or b[1] != a[1] for a, b in zip(sends, sends[1:]))
    for uav in run.uavs:  # the counts a run reports (RunRecord.extra["event_shares"])
        counted = sum(len(v) for (src, _), v in sent.items() if src == f"t{uav.tracker.sysid}")
        assert uav.tracker.event_sharing.sends == counted and uav.tracker.event_sharing.skips > 5 * counted


def test_a_new_team_label_is_sent_at_once():
    sharing = EventSharing(EventSharingConfig(threshold_nats=1.0, refresh_s=5.0), SIGMA_A)
    p, v, P = _estimate()
    assert sharing.due(20101, 0.0, p, v, P, last_observed_s=0.0, label=20101)
    assert not sharing.due(20101, 0.5, p + 2.5 * v / 5, v, P, last_observed_s=0.0, label=20101)
    assert sharing.due(20101, 0.5, p + 2.5 * v / 5, v, P, last_observed_s=0.0, label=20007)  # paired: new label
    assert not sharing.due(20101, 0.6, p + 3.0 * v / 5, v, P, last_observed_s=0.0, label=20007)


def test_a_track_turning_lost_is_sent_at_once_and_found_again_only_by_its_own_observation():
    """Turned lost, with no observation since the last send: sent, once. Found again by a peer's
    estimate (no own observation since): not sent, it would echo the peer; found by an own
    observation: sent, by the divergence of its shrunk covariance."""
    sharing = EventSharing(EventSharingConfig(threshold_nats=1.0, refresh_s=5.0), SIGMA_A)
    p, v, P = _estimate()
    assert sharing.due(4, 0.0, p, v, P, last_observed_s=0.0, label=4)
    assert not sharing.due(4, 1.0, p + v, v, P, last_observed_s=0.0, label=4, lost=False)
    assert sharing.due(4, 1.5, p + 1.5 * v, v, 4 * P, last_observed_s=0.0, label=4, lost=True)  # the search took it
    assert not sharing.due(4, 1.6, p + 1.6 * v, v, 4 * P, last_observed_s=0.0, label=4, lost=True)
    assert not sharing.due(4, 2.0, p + 2 * v, v, P, last_observed_s=0.0, label=4, lost=False)  # fused: an echo
    assert sharing.due(4, 2.1, p + 2.1 * v, v, P / 4, last_observed_s=2.1, label=4, lost=False)  # its own fix


def test_an_event_is_repeated_at_the_next_shares_news_or_not():
    """With repeats = 2, an event goes out at the two share instants after it too, each with the
    estimate of its instant, although nothing was observed since; then the trigger rules again."""
    sharing = EventSharing(EventSharingConfig(threshold_nats=1.0, refresh_s=5.0, repeats=2), SIGMA_A)
    p, v, P = _estimate()
    assert sharing.due(3, 0.0, p, v, P, last_observed_s=0.0, label=3)  # the event
    assert sharing.due(3, 0.1, p + 0.1 * v, v, P, last_observed_s=0.0, label=3)  # repeat 1
    assert sharing.due(3, 0.2, p + 0.2 * v, v, P, last_observed_s=0.0, label=3)  # repeat 2
    assert not sharing.due(3, 0.3, p + 0.3 * v, v, P, last_observed_s=0.0, label=3)  # no news: done
    assert sharing.due(3, 0.4, p, np.array([0.0, 5.0]), P, last_observed_s=0.4, label=3)  # a new event ...
    assert sharing.due(3, 0.5, p, np.array([0.0, 5.0]), P, last_observed_s=0.4, label=3)  # ... repeated
    assert (sharing.sends, sharing.skips) == (5, 1)
    # an event while repeats are pending starts its own repeats: a turn to lost at 0.6 s
    assert sharing.due(3, 0.6, p, np.array([0.0, 5.0]), 4 * P, last_observed_s=0.4, label=3, lost=True)
    assert sharing.due(3, 0.7, p, np.array([0.0, 5.0]), 4 * P, last_observed_s=0.4, label=3, lost=True)
    assert sharing.due(3, 0.8, p, np.array([0.0, 5.0]), 4 * P, last_observed_s=0.4, label=3, lost=True)
    assert not sharing.due(3, 0.9, p, np.array([0.0, 5.0]), 4 * P, last_observed_s=0.4, label=3, lost=True)
    once = EventSharing(EventSharingConfig(threshold_nats=1.0, refresh_s=5.0), SIGMA_A)  # the default: once
    assert once.due(3, 0.0, p, v, P, last_observed_s=0.0, label=3)
    assert not once.due(3, 0.1, p + 0.1 * v, v, P, last_observed_s=0.0, label=3)


def test_a_peer_heard_after_a_silence_gets_every_observed_track_again_once_per_refresh():
    sharing = EventSharing(EventSharingConfig(threshold_nats=1.0, refresh_s=5.0), SIGMA_A)
    p, v, P = _estimate()
    for t in (0.0, 0.1):  # the team's first messages, before anything was sent: no resend later
        sharing.peer_heard(t, None)
        sharing.begin_share(t)
    for target in (1, 2):
        assert sharing.due(target, 0.0, p, v, P, last_observed_s=0.0, label=target)
    assert not sharing.due(3, 0.0, p, v, P, last_observed_s=None, label=3)

    def shared(t):
        sharing.begin_share(t)
        return [k for k in (1, 2, 3) if sharing.due(k, t, p, v, P, last_observed_s=0.0 if k < 3 else None, label=k)]

    sharing.peer_heard(1.0, 0.5)  # heard half a second ago: nothing missed
    assert shared(1.0) == []
    sharing.peer_heard(2.0, 2.0 - PEER_SILENCE_S - 0.1)  # back after a silence
    assert shared(2.0) == [1, 2] and shared(2.1) == []
    sharing.peer_heard(3.0, None)  # a new peer a second later: at the next refresh, not before
    assert shared(6.9) == []
    assert shared(7.0) == [1, 2]
