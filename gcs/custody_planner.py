"""One UAV's custody planner: the state between plans and the order of the steps of
:mod:`gcs.custody` (bid, allocate, choose a viewpoint).

The tracker node builds a :class:`CustodyView` of what it knows at each plan (its estimates, the
road search's clusters, the team's last observations) and asks :meth:`CustodyPlanner.decide`
where to fly; it sends :attr:`CustodyPlanner.bids` to the team as CUSTODY_BID and hands the peers'
bids back in. The gimbal is the paper's (the tracker's, as in Method 2). Pure apart from that
state: no clock, no messages.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from gcs.custody import CustodyConfig, allocate, choose_viewpoint, custody_bids
from gcs.road_search import RoadNetwork

LineOfSightMany = Callable[[np.ndarray, np.ndarray], np.ndarray]


def viewpoint_candidates(network: RoadNetwork | None) -> np.ndarray:
    """(C, 2) the fixed candidate loiter points of a road network (:class:`gcs.road_search.RoadNetwork`):
    its intersections and the midpoint of each street between two (none without a network)."""
    if network is None:
        return np.zeros((0, 2))
    a, b = network.directed_edges.T
    nodes = network.node_ne_m
    return np.concatenate([nodes, 0.5 * (nodes[a] + nodes[b])[a < b]])


@dataclass(frozen=True)
class ViewGeometry:
    """What bounds a UAV's view: its altitude (m), its loiter orbit's radius (m) and its camera's
    slant range (m); the ground range follows."""

    altitude_m: float
    orbit_radius_m: float
    slant_range_m: float

    @property
    def ground_range_m(self) -> float:
        return math.sqrt(max(self.slant_range_m**2 - self.altitude_m**2, 0.0))


@dataclass(frozen=True)
class CustodyView:
    """What the tracker knows at one plan, as the custody planner reads it. K targets.

    Fields:
        target_ids: the targets, in the track bank's order.
        where_ne_m: (K, 2) where each target most probably is now (its estimate, or a searched
            target's heaviest cluster of road hypotheses).
        ahead_ne_m: (K, 2) where it will be when the UAV could reach it (at most
            ``max_lead_s`` ahead).
        sigma_m: (K,) the standard deviation of its position along its worst axis, m.
        since_seen_s: (K,) the time since the team (this UAV or a peer) last observed it, s.
    """

    target_ids: tuple[int, ...]
    where_ne_m: np.ndarray
    ahead_ne_m: np.ndarray
    sigma_m: np.ndarray
    since_seen_s: np.ndarray


@dataclass(frozen=True)
class CustodyDecision:
    """Where to fly after one plan.

    Fields:
        group: the targets this UAV keeps (the team's allocation).
        viewpoint_ne_m: (2,) the loiter point to fly to.
        path_target_id: the group's target of the largest position uncertainty (of all targets
            when the group is empty): what the flight is mostly for (TRACKER_STATUS reports it as
            the path target), and where the camera looks when its pose holds no target.
    """

    group: frozenset[int]
    viewpoint_ne_m: np.ndarray
    path_target_id: int


class CustodyPlanner:
    """The custody planner of UAV ``sysid`` (module docstring).

    Args:
        sysid: this UAV's system id.
        config: the planner's parameters.
        geometry: the UAV's view limits.
        viewpoint_candidates_ne_m: (C, 2) the fixed candidate loiter points (the map's road
            intersections and street midpoints); the group's own positions are added at each
            choice.
        cruise_speed_mps: the UAV's speed, for the bids' times.
        line_of_sight_many: the map's occlusion test (None: nothing occludes).
    """

    def __init__(self, sysid: int, config: CustodyConfig, geometry: ViewGeometry,
                 viewpoint_candidates_ne_m: np.ndarray, cruise_speed_mps: float,
                 line_of_sight_many: LineOfSightMany | None) -> None:
        self.sysid = sysid
        self.config = config
        self.geometry = geometry
        self.candidates_ne_m = np.asarray(viewpoint_candidates_ne_m, float).reshape(-1, 2)
        self.cruise_speed_mps = float(cruise_speed_mps)
        self.line_of_sight_many = line_of_sight_many
        self.group: frozenset[int] = frozenset()
        self.bids: dict[int, float] = {}
        self.viewpoint_ne_m: np.ndarray | None = None

    def decide(self, p_uav_ne_m: np.ndarray, view: CustodyView,
               peer_bids: Mapping[int, Mapping[int, float]], rebid: bool, reconsider: bool) -> CustodyDecision:
        """One plan: bid anew when ``rebid`` (the tracker then sends :attr:`bids`), allocate with
        the bids the team holds (its own last sent, the peers' last received), and choose where
        to fly (anew when ``reconsider``, or when the group changed)."""
        ids = view.target_ids
        if rebid or not self.bids:
            self._bid(p_uav_ne_m, view)
        team_bids = {**peer_bids, self.sysid: self.bids}
        owners = allocate(ids, team_bids)
        group = [k for k, t in enumerate(ids) if owners.get(t) == self.sysid]
        changed = frozenset(ids[k] for k in group) != self.group
        self.group = frozenset(ids[k] for k in group)
        members = group if group else list(range(len(ids)))
        path_k = max(members, key=lambda k: view.sigma_m[k])
        if not group:
            self.viewpoint_ne_m = view.ahead_ne_m[path_k]
        elif reconsider or changed or self.viewpoint_ne_m is None:
            since = view.since_seen_s[group]
            weight = (1.0 + since / self.config.staleness_scale_s) ** self.config.staleness_power
            self.viewpoint_ne_m = self._viewpoint(p_uav_ne_m, view.ahead_ne_m[group], weight)
        return CustodyDecision(self.group, self.viewpoint_ne_m, ids[path_k])

    def _bid(self, p_uav_ne_m: np.ndarray, view: CustodyView) -> None:
        kept = [t in self.group for t in view.target_ids]
        bids = custody_bids(p_uav_ne_m, view.where_ne_m, kept, self.cruise_speed_mps, self.config)
        # as the peers receive them (float32), and kept until the next are sent: every tracker
        # allocates from the numbers the others hold
        self.bids = {t: float(np.float32(b)) for t, b in zip(view.target_ids, bids)}

    def _viewpoint(self, p_uav_ne_m: np.ndarray, group_p: np.ndarray, weight: np.ndarray) -> np.ndarray:
        """The loiter point for the group (:func:`gcs.custody.choose_viewpoint`) among the candidates
        within the camera's ground range of some target of the group."""
        g = self.geometry
        points = np.concatenate([self.candidates_ne_m, group_p])
        gaps = np.hypot(*(points[:, None, :] - group_p[None, :, :]).transpose(2, 0, 1))
        near = (gaps <= g.ground_range_m).any(axis=1)  # within reach of some target of the group
        return choose_viewpoint(p_uav_ne_m, points[near], group_p, weight, g.altitude_m, g.orbit_radius_m,
                                g.slant_range_m, self.line_of_sight_many, self.config, self.viewpoint_ne_m)
