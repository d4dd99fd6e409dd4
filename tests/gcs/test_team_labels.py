"""Team-consistent labels (gcs.team_labels): pairing peers' tracks with ours, the lower label
kept by both sides, splits, and the team state that resolves peers' labels through them."""

from __future__ import annotations

import numpy as np

from gcs.fusion import TrackEstimate
from gcs.team import Plausibility, TeamState
from gcs.team_labels import PeerTrack, TeamLabels
from protocol import messages as M
from protocol.units import GeoOrigin

SIGMA_ACCEL = 0.5
ORIGIN = GeoOrigin(47.0, 8.0, 400.0)


def _estimate(target_id, p, sysid=1, t_s=10.0, sigma_m=5.0, v=(0.0, 0.0)):
    cov = np.diag([sigma_m**2, sigma_m**2, 1.0, 1.0])
    return TrackEstimate(target_id, np.array(p, float), np.array(v, float), cov, t_s, sysid)


def _labels(held):
    tracks = list(held)
    return TeamLabels(cued=(1, 2), held=lambda: tuple(tracks)), tracks


def test_labels_are_own_ids_until_paired_and_numbers_are_given_in_the_order_first_sent():
    labels, _ = _labels((1, 2, 20105, 20100))
    assert [labels.label_of(t) for t in (1, 2, 20105)] == [1, 2, 20105]
    assert labels.track_of(20105) == 20105 and labels.track_of(20300) is None
    assert [labels.number_of(t) for t in (1, 2, 20105, 20100)] == [1, 2, 3, 4]
    assert labels.resolve(3, 2) == 2 and labels.resolve(3, 20300, 7) is None


def test_a_pair_forms_by_nearest_neighbour_within_the_gate_and_takes_the_lower_label():
    """Our tracks 20200 at (0, 0) and 20201 at (500, 0); peer 1 sends 20100 near 20201, 20101
    near 20200, and 20102 far from both. GNN pairs the near ones; both of ours take the peer's
    lower labels; the far one stays unresolved."""
    labels, _ = _labels((1, 2, 20200, 20201))
    ours = {20200: _estimate(20200, (0.0, 0.0), 2), 20201: _estimate(20201, (500.0, 0.0), 2)}
    peer = [PeerTrack(1, 3, 20100, _estimate(20100, (503.0, 4.0)), False),
            PeerTrack(1, 4, 20101, _estimate(20101, (-6.0, 2.0)), False),
            PeerTrack(1, 5, 20102, _estimate(20102, (250.0, 0.0)), False)]
    formed = labels.associate(1, peer, ours, 10.0, SIGMA_ACCEL)
    assert sorted((p.label, own) for p, own in formed) == [(20100, 20201), (20101, 20200)]
    assert labels.label_of(20201) == 20100 and labels.label_of(20200) == 20101
    assert labels.track_of(20100) == 20201 and labels.track_of(20201) is None  # its old label is free
    assert labels.resolve(1, 20102, 5) is None
    assert labels.counters.associated == 2 and labels.counters.relabelled == 2


def test_the_lower_label_stays_and_the_pair_resolves_by_the_peers_track_number():
    """Our 20100 pairs with peer 3's 20300: ours is lower and stays; until peer 3 moves its label
    down, its estimates and claims of 20300 resolve to our 20100 through its track number."""
    labels, _ = _labels((1, 2, 20100))
    formed = labels.associate(3, [PeerTrack(3, 9, 20300, _estimate(20300, (1.0, 1.0), 3), False)],
                              {20100: _estimate(20100, (0.0, 0.0), 1)}, 10.0, SIGMA_ACCEL)
    assert len(formed) == 1 and labels.label_of(20100) == 20100
    assert labels.resolve(3, 20300, 9) == 20100
    assert labels.resolve(3, 20300) == 20100  # a claim: the number its estimates gave the label
    assert labels.resolve(4, 20300) is None  # another peer's 20300 is not that pair
    assert labels.resolve(3, 20100, 9) == 20100  # once peer 3 took our label


def test_lost_tracks_and_far_ones_do_not_pair():
    labels, _ = _labels((1, 2, 20100))
    ours = {20100: _estimate(20100, (0.0, 0.0), 1)}
    lost = PeerTrack(3, 1, 20300, _estimate(20300, (1.0, 1.0), 3), True)
    far = PeerTrack(3, 2, 20301, _estimate(20301, (30.0, 0.0), 3), False)  # 30 m, sigma 5 m each
    assert labels.associate(3, [lost, far], ours, 10.0, SIGMA_ACCEL) == []


def test_a_split_forgets_the_pair_and_gives_back_the_own_label():
    labels, _ = _labels((1, 2, 20200))
    labels.associate(1, [PeerTrack(1, 4, 20101, _estimate(20101, (0.0, 1.0)), False)],
                     {20200: _estimate(20200, (0.0, 0.0), 2)}, 10.0, SIGMA_ACCEL)
    assert labels.label_of(20200) == 20101
    ours = _estimate(20200, (0.0, 0.0), 2)
    assert labels.agrees(ours, _estimate(20101, (10.0, 0.0)), 10.0, SIGMA_ACCEL)
    assert not labels.agrees(ours, _estimate(20101, (80.0, 0.0)), 10.0, SIGMA_ACCEL)
    labels.split(1, 20200)
    assert labels.label_of(20200) == 20200 and labels.resolve(1, 20101, 4) is None
    assert labels.counters.split == 1


def test_two_trackers_settle_on_one_label():
    """Tracker 1 holds 20100 and tracker 2 holds 20200, both of the same target: each pairs the
    other's track with its own; tracker 2 takes 20100, tracker 1 keeps it. Then each resolves the
    other's estimates by the shared label."""
    one, _ = _labels((1, 2, 20100))
    two, _ = _labels((1, 2, 20200))
    est1, est2 = _estimate(20100, (0.0, 0.0), 1), _estimate(20200, (3.0, -2.0), 2)
    one.associate(2, [PeerTrack(2, 3, two.label_of(20200), est2, False)], {20100: est1}, 10.0, SIGMA_ACCEL)
    two.associate(1, [PeerTrack(1, 3, one.label_of(20100), est1, False)], {20200: est2}, 10.0, SIGMA_ACCEL)
    assert one.label_of(20100) == two.label_of(20200) == 20100
    assert one.resolve(2, two.label_of(20200), 3) == 20100 and two.resolve(1, 20100, 3) == 20200


def test_the_team_state_keeps_an_unknown_peer_track_for_the_pairing_and_adopts_it():
    labels, _ = _labels((3, 20100))
    team = TeamState(1, ORIGIN, (3,), Plausibility(map_half_size_m=1000.0), labels=labels)
    est = M.TargetEstimate(5.0, 20200, [10.0, 20.0], [1.0, 0.0], np.eye(4), 4.5, M.EstimateFlags.LOST, 2)
    team.on_message(est.to_mavlink(ORIGIN), 2, 5.0)
    team.on_message(M.TargetEstimate(5.0, 20201, [10.0, 20.0], [1.0, 0.0], np.eye(4)).to_mavlink(ORIGIN), 2, 5.0)
    (held,) = team.unresolved_tracks(5.0, 2.0)[2]  # the estimate without a track number is not held
    assert (held.label, held.track_number, held.lost, held.last_observed_s) == (20200, 2, True, 4.5)
    assert team.counters.untracked_entries == 2 and team.peer_estimates(20100, 5.0, 2.0) == []
    assert team.unresolved_tracks(8.0, 2.0) == {}  # too old by then
    team.adopt_unresolved(held, 20100)
    (adopted,) = team.peer_estimates(20100, 5.0, 2.0)
    assert adopted.target_id == 20100 and adopted.source_sysid == 2 and team.peer_observations(20100) == {2: 4.5}
    assert team.unresolved_tracks(5.0, 2.0) == {}
    team.drop_estimate(2, 20100)
    assert team.peer_estimates(20100, 5.0, 2.0) == []


def test_claims_of_a_paired_track_resolve_to_ours():
    labels, _ = _labels((3, 20100))
    team = TeamState(1, ORIGIN, (3,), Plausibility(map_half_size_m=1000.0), labels=labels)
    labels.associate(2, [PeerTrack(2, 2, 20200, _estimate(20200, (0.0, 0.0), 2), False)],
                     {20100: _estimate(20100, (1.0, 0.0), 1)}, 5.0, SIGMA_ACCEL)
    team.on_message(M.CustodyBid(5.0, (20200, 3, 20999), (1.0, 2.0, 3.0)).to_mavlink(ORIGIN), 2, 5.0)
    assert team.custody_bids(5.0, 3.0) == {2: {20100: 1.0, 3: 2.0}} and team.counters.untracked_entries == 1
    team.on_message(M.PathClaim(5.0, 1, 20200, 4.0, 0, M.NO_TARGET, [0.0, 0.0]).to_mavlink(ORIGIN), 2, 5.0)
    assert team.path_claims()[2].bids[0].target_id == 20100


def test_a_deleted_track_loses_its_pairs_and_peers_estimates_and_its_number_is_not_reused():
    """Our 20100, paired with peer 2's track 2 (label 20200) and given 20200's estimates, is
    deleted: the pair, the label and the estimates go; the peer's next estimate of that track is
    unresolved (pairable with another of ours), and our next track takes a fresh number."""
    labels, held = _labels((3, 20100))
    team = TeamState(1, ORIGIN, (3, 20100), Plausibility(map_half_size_m=1000.0), labels=labels)
    assert [labels.number_of(t) for t in (3, 20100)] == [1, 2]
    labels.associate(2, [PeerTrack(2, 2, 20000, _estimate(20000, (0.0, 0.0), 2), False)],
                     {20100: _estimate(20100, (1.0, 0.0), 1)}, 5.0, SIGMA_ACCEL)
    assert labels.label_of(20100) == 20000
    sent = M.TargetEstimate(5.0, 20000, [0.0, 0.0], [0.0, 0.0], np.eye(4), 4.5, 0, 2)
    team.on_message(sent.to_mavlink(ORIGIN), 2, 5.0)
    assert len(team.peer_estimates(20100, 5.0, 2.0)) == 1
    held.remove(20100)
    team.forget_track(20100)
    assert 20100 not in team.target_ids and team.peer_estimates(20100, 5.0, 2.0) == []
    assert labels.label_of(20100) == 20100 and labels.resolve(2, 20000, 2) is None
    team.on_message(sent.to_mavlink(ORIGIN), 2, 5.0)
    assert [p.label for p in team.unresolved_tracks(5.0, 2.0)[2]] == [20000]
    held.append(20101)
    assert labels.number_of(20101) == 3


def test_a_peer_s_named_track_pairs_by_label_only_and_only_started_tracks_are_pairable():
    """A peer's track labelled 7 (a target its detector named, not in our cue) is never paired
    with our track started from unnamed detections: when we detect 7 ourselves, 7 is ours."""
    tracks = [1, 2, 20201]
    labels = TeamLabels(cued=(1, 2), held=lambda: tuple(tracks), started=lambda: (20201,))
    named = PeerTrack(1, 3, 7, _estimate(7, (0.0, 0.0)), False)
    assert labels.associate(1, [named], {20201: _estimate(20201, (1.0, 0.0), 2)}, 10.0, SIGMA_ACCEL) == []
    assert labels.label_of(20201) == 20201 and labels.pairable(20201) and not labels.pairable(1)
    tracks.append(7)
    assert labels.track_of(7) == 7 and labels.resolve(1, 7, 3) == 7


def test_a_label_that_is_one_of_our_ids_is_not_taken_and_a_split_gives_back_only_that_peer_s_label():
    """Our 20201 takes peer 1's label 20101. Our 20202 then pairs with peer 3's track labelled
    20201, our own 20201's id: 20202 keeps its own label (else a split of 20201 would give two
    tracks one label). A split of 20201 with peer 3 leaves the label it took from peer 1; one with
    peer 1 gives it back its own id."""
    labels, _ = _labels((1, 2, 20201, 20202))
    labels.associate(1, [PeerTrack(1, 4, 20101, _estimate(20101, (0.0, 0.0)), False)],
                     {20201: _estimate(20201, (1.0, 0.0), 2)}, 10.0, SIGMA_ACCEL)
    labels.associate(3, [PeerTrack(3, 5, 20201, _estimate(20201, (500.0, 0.0), 3), False)],
                     {20202: _estimate(20202, (501.0, 0.0), 2)}, 10.0, SIGMA_ACCEL)
    assert labels.label_of(20201) == 20101 and labels.label_of(20202) == 20202
    assert labels.resolve(3, 20201, 5) == 20202  # the pair holds by the peer's number
    labels.split(3, 20201)
    assert labels.label_of(20201) == 20101
    labels.split(1, 20201)
    assert labels.label_of(20201) == 20201 and labels.track_of(20201) == 20201


def test_unresolved_peer_tracks_are_forgotten_once_too_old():
    """A peer flooding estimates of 500 never-seen track numbers: they are held while young
    enough to pair, then forgotten, so the team state does not grow with them."""
    labels, _ = _labels((3,))
    team = TeamState(1, ORIGIN, (3,), Plausibility(map_half_size_m=1000.0), labels=labels)
    for number in range(1, 501):
        est = M.TargetEstimate(5.0, 20200 + number % 100, [10.0, 20.0], [1.0, 0.0], np.eye(4), 4.5, 0, number)
        team.on_message(est.to_mavlink(ORIGIN), 2, 5.0)
    assert len(team.unresolved_tracks(5.0, 2.0)[2]) == 500
    assert team.unresolved_tracks(8.0, 2.0) == {} and len(team._unresolved) == 0
