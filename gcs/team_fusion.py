"""A plan's team stage: the peers' estimates screened (the peer guard) and fused (Algorithm 1).

Every plan, for every target, :meth:`TeamFusion.step`:

1. takes the peers' estimates younger than ``setup.team_fusion.peer_estimate_max_age_s`` from the
   team state, and drops those of banned peers;
2. lets the peer guard (:mod:`gcs.peer_guard`) screen them against the own estimate where it
   compares with it, and notes the peers that claim a fresh observation of their own;
3. with road search, keeps only the peers' fresh observations (or a coasting estimate far better
   than ours, :meth:`gcs.target_search.TargetSearch.fresh_peers`);
4. fuses (``setup.team_fusion.fuser``, Algorithm 1) and adopts the result when it is not the own estimate.

Before that, each peer's claimed observations are checked against its reach (twice the camera
range), and after it their claimed views against the latest frame (the guard's view check,
:meth:`TeamFusion.check_peer_views`). :class:`NoTeam` is the stage of a tracker without a team
link (Method 1).
"""

from __future__ import annotations

import math
from collections.abc import Collection

import numpy as np

from gcs.config import TrackerSetup
from gcs.peer_guard import PeerGuard, RoadPoints
from gcs.pose_history import ReportedPose
from gcs.search_view import camera_view_mask
from gcs.team import TeamCounters, TeamState
from gcs.tracks import TrackBank

PEER_OBSERVATION_WINDOW_S = 1.0
"""A peer's claimed observations this recent are checked against its reach, s."""


class TeamFusion:
    """The team stage of a cooperating tracker (module docstring)."""

    def __init__(self, setup: TrackerSetup, team: TeamState, guard: PeerGuard, tracks: TrackBank,
                 search, counters: TeamCounters) -> None:
        self.setup, self.team, self.guard, self.tracks, self.search = setup, team, guard, tracks, search
        self.counters = counters
        self.peer_observed_s: dict[int, float] = {}
        """Per target, the latest peer observation adopted through a fusion, s (for the search)."""
        self._road_points: RoadPoints | None = None  # for the view check
        if setup.road_network is not None:
            a, b, s = setup.road_network.candidates(setup.peer_guard.view_road_spacing_m)
            self._road_points = RoadPoints(setup.road_network.point_ne(a, b, s))

    def step(self, now_s: float, view_pose: ReportedPose, pose_now: ReportedPose,
             detected_ids: Collection[int]) -> None:
        """Screen and fuse every target's peer estimates (module docstring); ``view_pose``: the
        pose of the latest frame, ``pose_now``: the UAV now; ``detected_ids``: the targets this
        UAV detected since the last plan."""
        if self.team.labels is not None:
            self._pair_peer_tracks(now_s)
        reach_m = 2.0 * self.setup.camera.max_range_m
        for sysid, observed in self.team.claimed_observations(now_s, PEER_OBSERVATION_WINDOW_S).items():
            self.guard.check_reach(sysid, observed, reach_m, now_s)
        view_claims: list[tuple[int, int, np.ndarray]] = []  # (sysid, target, position now)
        for target_id in self.tracks.target_ids:
            view_claims += self._fuse_target(target_id, now_s, pose_now)
        self.check_peer_views(view_pose, view_claims, detected_ids, now_s)

    def _pair_peer_tracks(self, now_s: float) -> None:
        """The team's labels (:mod:`gcs.team_labels`) for our tracks started from detections:
        pairs whose estimates no longer agree split, then each peer's tracks that resolve to
        none of ours are paired with our located ones that peer does not send."""
        labels, max_age_s = self.team.labels, self.setup.team_fusion.peer_estimate_max_age_s
        sigma = self.setup.filter_config.sigma_accel_mps2
        started = [t for t in self.tracks.target_ids if labels.pairable(t)]
        located = {t: self.tracks.own_estimate(t) for t in started if not track_is_lost(self.search, self.tracks, t)}
        sent: dict[int, set[int]] = {}  # peer -> our tracks it sends
        for own, est in located.items():
            for peer in self.team.peer_estimates(own, now_s, max_age_s):
                if self.guard.is_banned(peer.source_sysid, now_s):
                    continue
                if labels.agrees(est, peer, now_s, sigma):
                    sent.setdefault(peer.source_sysid, set()).add(own)
                else:
                    labels.split(peer.source_sysid, own)
                    self.team.drop_estimate(peer.source_sysid, own)
        for sysid, unresolved in self.team.unresolved_tracks(now_s, max_age_s).items():
            if self.guard.is_banned(sysid, now_s):
                continue
            candidates = {t: est for t, est in located.items() if t not in sent.get(sysid, ())}
            for peer_track, own in labels.associate(sysid, unresolved, candidates, now_s, sigma):
                self.team.adopt_unresolved(peer_track, own)

    def _fuse_target(self, target_id: int, now_s: float, pose_now: ReportedPose) -> list:
        """Steps 1-4 for one target; returns the peers' claims of a fresh view of it."""
        guard = self.guard
        own_filter = self.tracks.filters[target_id]
        peers = self.team.peer_estimates(target_id, now_s, self.setup.team_fusion.peer_estimate_max_age_s)
        peers = [p for p in peers if not guard.is_banned(p.source_sysid, now_s)]
        peer_observed_s = {p.source_sysid: self.team.peer_last_observed_s(p.source_sysid, target_id)
                           for p in peers}
        # the own estimate only where the guard compares with it; else fuse builds it if needed
        own = (self.tracks.own_estimate(target_id)
               if peers and guard.compares_with_own(own_filter.last_observed_s, now_s) else None)
        peers = guard.screen(own, own_filter.last_observed_s, peers, now_s, peer_observed_s)
        claims = [(p.source_sysid, target_id, p.p_ne + (now_s - p.t_s) * p.v_ne) for p in peers
                  if guard.claims_observation(peer_observed_s, p.source_sysid, now_s)]
        peers, seen_s = self.search.fresh_peers(peers, now_s, own_filter, peer_observed_s)
        fused = self.tracks.fuse(target_id, peers, self.setup.team_fusion.fuser, pose_now, own=own)
        if fused:
            self.peer_observed_s[target_id] = seen_s
        self.counters.estimates_fused += fused
        return claims

    def check_peer_views(self, view_pose: ReportedPose, claims: list[tuple[int, int, np.ndarray]],
                         detected_ids: Collection[int], now_s: float) -> None:
        """The peer guard's view check (:mod:`gcs.peer_guard`, layer 4) of the peers' claimed
        fresh observations against the latest frame (``view_pose``) and the detections since the
        last plan. Needs the map: without line of sight, an occluded target would look missed."""
        los, roads = self.setup.line_of_sight_many, self._road_points
        if not claims or los is None or roads is None:
            return
        config = self.guard.config
        # Only a claim of a target we did not detect, near enough for its disc to be within
        # camera range, can be contradicted: the others are answered without the view test.
        reach_m = self.setup.camera.max_range_m + config.view_claim_radius_m
        p_uav = view_pose.p_ned_m
        testable = [c for c in claims if c[1] not in detected_ids
                    and math.hypot(c[2][0] - p_uav[0], c[2][1] - p_uav[1]) <= reach_m]
        contradicted = set()
        if testable:
            points = roads.near(np.array([c[2] for c in testable]), config.view_claim_radius_m)
            sizes = [len(p) for p in points]
            in_view = camera_view_mask(np.concatenate(points), view_pose, self.setup.camera, los,
                                       config.view_margin)
            for (sysid, target_id, _), size, end in zip(testable, sizes, np.cumsum(sizes)):
                if size > 0 and in_view[end - size:end].all():  # every road point near the claim
                    contradicted.add((sysid, target_id))
        for sysid, target_id, _ in claims:
            self.guard.check_view(sysid, target_id, (sysid, target_id) in contradicted, now_s)


def track_is_lost(search, tracks: TrackBank, target_id: int) -> bool:
    """Whether a track is lost: its estimate the road search's, or its spread beyond the
    filter's limit (TARGET_ESTIMATE flag LOST; such a track is not one of the located ones)."""
    return search.is_searching(target_id) or tracks.filters[target_id].is_lost


class NoTeam:
    """The team stage of a tracker without a team link (Method 1): nothing to fuse."""

    def __init__(self) -> None:
        self.peer_observed_s: dict[int, float] = {}

    def step(self, now_s: float, view_pose: ReportedPose, pose_now: ReportedPose,
             detected_ids: Collection[int]) -> None:
        return None
