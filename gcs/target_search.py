"""The tracker's search for unobserved targets: road hypotheses wired to the EKF bank.

An addition to the paper (see :mod:`gcs.road_search` for the model). Every plan period,
:meth:`TargetSearch.step`:

1. advances every target's hypotheses to now;
2. decides who owns each target's estimate. A target observed within ``coast_s`` - by this UAV
   (the filter's last accepted detection) or by a peer whose fresh estimate was adopted through
   Algorithm 1 - or detected at all since the last plan (even if gated out: the EKF's own
   re-initialisation then handles the jump) belongs to the EKF, and its hypotheses are dropped.
   Otherwise the hypotheses own it: they are seeded from the EKF's current Gaussian when the
   target goes unobserved (at the start, from the mission cue);
3. applies the negative information of the frame just taken (reported pose and gimbal) to the
   hypotheses of every target not detected since the last plan; a set that no longer explains
   its misses is re-seeded from its own moment-matched Gaussian, ``reseed_inflation`` wider, with
   the current view's misses applied;
4. writes each searched target's moment-matched mean and covariance into its filter
   (:meth:`gcs.estimation.TargetFilter.adopt`), so the planner, the sensor manager, the team and
   the metrics all see the same consistent Gaussian.

A detection of a searched target does not go through the EKF update: :meth:`TargetSearch.redetect`
updates its hypotheses with the detection's fix (:mod:`gcs.redetection`), ends the search and
gives the filter the posterior (or nothing, if no hypothesis explains the detection: the filter
then restarts from the fix). :meth:`TargetSearch.aim_point` gives the gimbal's search aim.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence

import numpy as np

from gcs.pose_history import ReportedPose
from gcs.redetection import detection_posterior
from gcs.road_search import RoadHypotheses, RoadNetwork, RoadSearchConfig
from gcs.search_view import (
    LineOfSightMany,
    camera_view_mask,
    heaviest_cluster,
    reachable,
    reachable_cluster,
)
from gcs.sensor_manager import CameraGeometry
from gcs.tracks import Knowledge, TrackBank
from gcs.fusion import det_2x2

COASTING_ADOPTION_RATIO = 0.1
"""A peer's coasting estimate (not observed by it within ``coast_s``) is fused only when its
position |P| is below this times ours (:meth:`TargetSearch.fresh_peers`)."""


class TargetSearch:
    """Road hypotheses of every target of one tracker (module docstring).

    Args:
        target_ids: the targets, in the track bank's order.
        nominal_speeds_mps: (K,) each target's briefed speed (the cue's), m/s.
        network, config: the road graph and the hypotheses' parameters.
        camera: the camera's geometry (view and range).
        line_of_sight_many: map occlusion test from one point to many.
    """

    def __init__(
        self,
        target_ids: Sequence[int],
        nominal_speeds_mps: np.ndarray,
        network: RoadNetwork,
        config: RoadSearchConfig,
        camera: CameraGeometry,
        line_of_sight_many: LineOfSightMany | None,
    ) -> None:
        self.target_ids = tuple(int(t) for t in target_ids)
        self.nominal_speeds_mps = np.maximum(np.asarray(nominal_speeds_mps, float), 0.5)
        self.config = config
        self.camera = camera
        self.los = line_of_sight_many
        self.hypotheses = RoadHypotheses(network, len(self.target_ids), config)
        self.t_s: float | None = None
        self.seeds = 0
        self.reseeds = 0
        # heaviest reachable cluster of each target, for the hypotheses as they are and the UAV
        # position `_clusters_uav` (the gimbal decision and the mount's aim ask within one plan)
        self._clusters: dict[int, tuple[np.ndarray, float] | None] = {}
        self._clusters_uav: np.ndarray | None = None
        self._dropped: set[int] = set()  # indices of deleted tracks: never searched again

    active = True
    """A real search (:class:`NullSearch` is the stand-in without a road map)."""

    def add_target(self, target_id: int, nominal_speed_mps: float) -> None:
        """A target the tracker started tracking after the cue (its first detection)."""
        self.target_ids = (*self.target_ids, int(target_id))
        self.nominal_speeds_mps = np.append(self.nominal_speeds_mps, max(nominal_speed_mps, 0.5))
        self.hypotheses.add_target()

    def drop_target(self, target_id: int) -> None:
        """A track the tracker deleted: its hypotheses go, and it is not searched for again."""
        if target_id in self.target_ids:
            k = self.target_ids.index(target_id)
            if self.hypotheses.active[k]:
                self.hypotheses.deactivate(k)
                self._clusters_uav = None
            self._dropped.add(k)

    def is_searching(self, target_id: int) -> bool:
        """Whether the hypotheses own this target's estimate; False for a target the search does
        not know (one whose track has not started yet)."""
        if target_id not in self.target_ids:
            return False
        return bool(self.hypotheses.active[self.target_ids.index(target_id)])

    def step(
        self,
        now_s: float,
        view_pose: ReportedPose,
        uav_now: ReportedPose,
        tracks: TrackBank,
        detected_ids: Collection[int],
        peer_observed_s: Mapping[int, float],
    ) -> None:
        """One plan period (module docstring, steps 1-4).

        ``view_pose``: the reported pose (with gimbal) of the latest frame; ``uav_now``: the UAV
        at ``now_s``; ``detected_ids``: targets detected since the last call;
        ``peer_observed_s``: per target, the latest peer observation adopted, s.
        """
        cfg, hyp = self.config, self.hypotheses
        self._clusters_uav = None  # the hypotheses change
        if self.t_s is not None:
            hyp.propagate(now_s - self.t_s)
        self.t_s = now_s
        for k, target_id in enumerate(self.target_ids):
            if k in self._dropped:
                continue
            filt = tracks.filters[target_id]
            own = -math.inf if filt.last_observed_s is None else filt.last_observed_s
            last_s = max(own, peer_observed_s.get(target_id, -math.inf))
            if target_id in detected_ids or now_s - last_s <= cfg.coast_s:
                if hyp.active[k]:
                    hyp.deactivate(k)
            elif not hyp.active[k]:
                cov = filt.cov_pos_vel
                cov[:2, :2] *= cfg.seed_inflation**2
                hyp.seed(k, filt.x[:4], cov, self.nominal_speeds_mps[k])
                self.seeds += 1
        if hyp.s.size:
            in_view = camera_view_mask(hyp.positions(), view_pose, self.camera, self.los,
                                       cfg.image_margin)
            detected = [k for k, t in enumerate(self.target_ids) if t in detected_ids]
            if detected and in_view.any():
                missed = np.ones(len(self.target_ids), bool)
                missed[detected] = False
                in_view &= missed[hyp.target]
            hyp.apply_miss(in_view)
        collapsed = hyp.collapsed()
        if collapsed.size:
            mean, cov = hyp.moments()
            log_miss = math.log(max(cfg.miss_factor, 1e-300))

            def misses(p_ne: np.ndarray) -> np.ndarray:
                seen = camera_view_mask(p_ne, view_pose, self.camera, self.los, cfg.image_margin)
                return np.where(seen, log_miss, 0.0)

            for k in collapsed:
                cov_k = cov[k].copy()
                cov_k[:2, :2] *= cfg.reseed_inflation**2
                hyp.seed(k, mean[k], cov_k, self.nominal_speeds_mps[k], misses)
                self.reseeds += 1
        if hyp.active.any():
            mean, cov = hyp.moments()  # cov exactly symmetric
            for k in np.flatnonzero(hyp.active):
                tracks.filters[self.target_ids[k]].adopt(
                    mean[k, :2], mean[k, 2:], cov[k], uav_now.p_ned_m,
                    t_s=now_s, v_uav_ned=uav_now.v_ned_mps,
                )

    def redetect(
        self, target_id: int, t_s: float, fix_ne_m: np.ndarray, fix_cov_m2: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """A detection of a searched target at ``t_s`` with flat-ground fix ``fix_ne_m``
        (covariance ``fix_cov_m2``): the posterior (mean (4,), cov (4, 4)) of [pn, pe, vn, ve]
        from its hypotheses, or None if none explains it (module docstring). Ends the search."""
        k = self.target_ids.index(target_id)
        hyp = self.hypotheses
        if not hyp.active[k]:
            return None
        rows = hyp.rows(k)
        v = hyp.velocities(rows)
        lead_s = 0.0 if self.t_s is None else t_s - self.t_s  # the hypotheses are at the last plan
        p = hyp.positions(rows) + lead_s * v
        d_mean, d_cov = hyp.diffuse()
        self._clusters_uav = None  # the hypotheses change
        posterior = detection_posterior(p, v, hyp.w[rows], fix_ne_m, fix_cov_m2,
                                        self.config.sigma_position_m, self.config.sigma_velocity_mps,
                                        diffuse=(float(hyp.lost[k]), d_mean[k], d_cov[k]))
        hyp.deactivate(k)
        return posterior

    def aim_point(self, target_id: int, p_uav_ned_m: np.ndarray) -> np.ndarray | None:
        """The heaviest reachable cluster of a searched target's hypotheses, or None."""
        k = self.target_ids.index(target_id)
        found = self._reachable_clusters([k], p_uav_ned_m)[k]
        return None if found is None else found[0]

    def gimbal_view(self, knowledge: Knowledge, p_uav_ned_m: np.ndarray) -> tuple[Knowledge, np.ndarray]:
        """The knowledge the gimbal decision (eqs. 11-12) rates poses with, and each target's
        probability of being where it is put: a searched target sits at its heaviest reachable
        cluster with that cluster's weight (1 for the others; a searched target with nothing
        reachable keeps its mean, with probability 0)."""
        p = knowledge.p_ne_m.copy()
        q = np.ones(len(knowledge.target_ids))
        row_of = {t: i for i, t in enumerate(knowledge.target_ids)}  # a deleted track has no row
        for k, found in self._reachable_clusters(np.flatnonzero(self.hypotheses.active), p_uav_ned_m).items():
            i = row_of[self.target_ids[k]]
            if found is None:
                q[i] = 0.0
            else:
                p[i], q[i] = found
        return Knowledge(knowledge.t_s, knowledge.target_ids, p, knowledge.v_ne_mps,
                         knowledge.cov_pos_vel), q

    def _reachable_clusters(
        self, targets: Sequence[int], p_uav_ned_m: np.ndarray
    ) -> dict[int, tuple[np.ndarray, float] | None]:
        """Per target index k: :func:`gcs.search_view.hypothesis_aim_point` of its hypotheses (None if
        it is not searched). The reach of all the targets still to compute is tested at once (one
        line-of-sight query), and the answers are kept until the hypotheses or the UAV move."""
        hyp = self.hypotheses
        p_uav = np.asarray(p_uav_ned_m, float)
        if self._clusters_uav is None or not np.array_equal(p_uav, self._clusters_uav):
            self._clusters, self._clusters_uav = {}, p_uav.copy()
        todo = [int(k) for k in targets if hyp.active[k] and k not in self._clusters]
        if todo:
            wanted = np.zeros(len(self.target_ids), bool)
            wanted[todo] = True
            rows = np.flatnonzero(wanted[hyp.target])
            p, w, target = hyp.positions(rows), hyp.w[rows], hyp.target[rows]
            reach, slant = reachable(p, p_uav, self.camera, self.los)
            for k in todo:
                mine = reach & (target == k)
                self._clusters[k] = reachable_cluster(p[mine], w[mine], slant[mine], self.camera)
        return {int(k): self._clusters.get(int(k)) for k in targets}

    def fresh_peers(self, peers: Sequence, now_s: float, own_filter,
                    peer_observed_s: Mapping[int, float | None]) -> tuple[list, float]:
        """The peers' estimates of a target that they observed themselves within ``coast_s``,
        and the latest such observation (s). With road search, a peer's coasting estimate is
        only a moment-matched image of hypotheses this tracker keeps as well; adopting it would
        replace the multi-modal set by one Gaussian. The exception is a coasting estimate far
        better than ours (position |P| ten times smaller than ``own_filter``'s), as a tracker
        restarted mid-mission has only its aged cue: the peers' coasting estimates then carry
        the team's knowledge. ``peer_observed_s``: per peer sysid, when it last observed the
        target (its estimate says).
        """
        own_det = None  # |P| of our position block, once a coasting peer asks for it
        fresh, latest = [], -math.inf
        for est in peers:
            seen = peer_observed_s[est.source_sysid]
            if seen is not None and now_s - seen <= self.config.coast_s:
                fresh.append(est)
                latest = max(latest, seen)
                continue
            if own_det is None:
                own_det = det_2x2(own_filter.cov_pos)  # only when a coasting peer asks for it
            if det_2x2(est.cov4[:2, :2]) < COASTING_ADOPTION_RATIO * own_det:
                fresh.append(est)
        return fresh, latest

    def believed_position(self, target_id: int, lead_s: float = 0.0) -> np.ndarray | None:
        """Where a searched target most probably is (:meth:`path_aim_point` with the search's
        cluster radius), ``lead_s`` ahead (at most ``max_lead_s``); None if it is not searched."""
        return self.path_aim_point(target_id, self.config.cluster_radius_m, min(lead_s, self.config.max_lead_s))

    def path_aim_point(self, target_id: int, radius_m: float, lead_s: float) -> np.ndarray | None:
        """Where to fly for a searched target: its heaviest cluster of hypotheses (any range),
        led by the cluster's mean velocity for ``lead_s``; None if it is not searched."""
        k = self.target_ids.index(target_id)
        hyp = self.hypotheses
        if not hyp.active[k]:
            return None
        rows = hyp.rows(k)
        p, w = hyp.positions(rows), hyp.w[rows]
        members = heaviest_cluster(p, w, radius_m)
        w_members = w[members]
        wm = w_members / w_members.sum()
        return wm @ p[members] + lead_s * (wm @ hyp.velocities(rows)[members])


class NullSearch:
    """No road search (``setup.road_search`` None): the paper's EKF alone. It has the interface of
    :class:`TargetSearch` and searches for nothing."""

    active = False
    seeds = reseeds = 0

    def __init__(self, camera: CameraGeometry) -> None:
        self.camera = camera

    def is_searching(self, target_id: int) -> bool:
        return False

    def add_target(self, target_id: int, nominal_speed_mps: float) -> None:
        return None

    def drop_target(self, target_id: int) -> None:
        return None

    def step(self, now_s, view_pose, uav_now, tracks, detected_ids, peer_observed_s) -> None:
        return None

    def fresh_peers(self, peers: Sequence, now_s, own_filter, peer_observed_s) -> tuple[list, float]:
        """Every peer: nothing here coasts on hypotheses."""
        return list(peers), -math.inf

    def gimbal_view(self, knowledge: Knowledge, p_uav_ned_m: np.ndarray) -> tuple[Knowledge, None]:
        """The knowledge as it is, every target where its estimate says (probability 1)."""
        return knowledge, None

    def believed_position(self, target_id: int, lead_s: float = 0.0) -> None:
        return None

    def aim_point(self, target_id: int, p_uav_ned_m: np.ndarray) -> None:
        return None
