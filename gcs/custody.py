"""The custody planner: a method beyond the paper that bounds how long each target goes unseen.

The paper's planner (eqs. 11-17) re-decides the gimbal every 2 s over every target and flies to
one target at a time; the team then holds about a quarter of its targets and loses the rest for
tens of seconds (docs/results/error_budget.md: the targets unseen for 30 s or more carry 71 % of
Method 2's error). The custody planner instead gives every target to one UAV and has each UAV
fly to where it sees the targets of its group that have gone unseen longest:

1. **Team allocation** (:func:`allocate`). Every UAV bids, for each target, the time it needs to
   bring the target within its camera's reach (its distance beyond ``reach_m``, at cruise speed),
   lowered for the targets it already keeps so that groups do not flip on small changes. Every
   UAV solves the same balanced assignment over the team's bids (each UAV keeps at most
   ``ceil(K / N)`` targets; the minimum total bid, a linear assignment,
   :func:`scipy.optimize.linear_sum_assignment`), so the team agrees without a round of
   negotiation, as in market-based task allocation (Dias et al., "Market-based multirobot
   coordination: a survey and analysis", Proc. IEEE 94(7), 2006). A target whose keeper falls
   silent goes back to the team once its bids are ``bid_timeout_s`` old.
2. **Where to fly** (:func:`choose_viewpoint`). Among candidate loiter points (the map's road
   intersections and street midpoints, and the group's own predicted positions), the one whose
   orbit sees the most weight of the group: each target's view is the share of points of the
   orbit within camera range and in line of sight, its weight grows with the time since the team
   last observed it (``(1 + since / staleness_scale_s) ** staleness_power``), less a small cost
   for the distance to fly. A target unseen for long pulls the UAV to it; one just seen lets it
   go.
3. **Where to look**: the paper's sensor manager (eqs. 11-12, :mod:`gcs.sensor_manager`, with
   the road search's view of lost targets) and Algorithm 3, as in Method 2. It chooses, every 2 s,
   the pose that most reduces the uncertainty over all targets; the flight has put the stale ones
   within its reach. (A schedule that looked at the group's targets in turn, the stalest first,
   did worse: docs/results/custody.md.)

Everything here is pure: :mod:`gcs.custody_planner` keeps a UAV's state between plans, and the
tracker node (:mod:`gcs.tracker`) sends and receives the bids (CUSTODY_BID,
:mod:`protocol.messages`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment


@dataclass(frozen=True)
class CustodyConfig:
    """Parameters of the custody planner (chosen on seeds 101-130, apart from the experiment's
    seeds 1-100: docs/results/custody.md).

    Fields:
        reach_m: a UAV's bid for a target is the time to come within this ground distance of it,
            m (about the camera's ground range at the scenario's altitude, less the loiter orbit).
        keep_discount: a UAV's bid for a target it keeps is multiplied by this (< 1: hysteresis).
        keep_bonus_s: and lowered by this, s (so that a target already in reach stays put).
        bid_period_s: how often a UAV sends its bids, s.
        bid_timeout_s: a peer's bids older than this are ignored, s.
        staleness_scale_s, staleness_power: a target's weight in the viewpoint is
            ``(1 + since / staleness_scale_s) ** staleness_power``, ``since`` the time since the
            team last observed it, s: a target unseen for 30 s weighs 64 times a fresh one.
        distance_cost_per_m: the viewpoint's cost of the distance to fly, weight per metre.
        keep_margin: the viewpoint flown to now scores this much more (hysteresis).
        viewpoint_period_s: how often the viewpoint is chosen anew (and whenever the group
            changes), s.
        max_lead_s: a target is predicted at most this far ahead for the viewpoint, s.
    """

    reach_m: float = 170.0
    keep_discount: float = 0.8
    keep_bonus_s: float = 2.0
    bid_period_s: float = 1.0
    bid_timeout_s: float = 3.0
    staleness_scale_s: float = 10.0
    staleness_power: float = 3.0
    distance_cost_per_m: float = 0.02
    keep_margin: float = 0.1
    viewpoint_period_s: float = 1.0
    max_lead_s: float = 8.0

    def __post_init__(self) -> None:
        for name in ("reach_m", "bid_period_s", "bid_timeout_s", "staleness_scale_s", "viewpoint_period_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"CustodyConfig.{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 < self.keep_discount <= 1.0:
            raise ValueError(f"keep_discount must be in (0, 1], got {self.keep_discount}")
        for name in ("keep_bonus_s", "staleness_power", "distance_cost_per_m", "keep_margin", "max_lead_s"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"CustodyConfig.{name} must be >= 0, got {getattr(self, name)}")


def position_sigma_m(cov_ne_m2: np.ndarray) -> np.ndarray:
    """(K,) the standard deviation of each target's position along its worst axis, m: the square
    root of the larger eigenvalue of each (2, 2) north/east covariance of ``cov_ne_m2`` (K, 2, 2)."""
    a, b, d = cov_ne_m2[:, 0, 0], cov_ne_m2[:, 0, 1], cov_ne_m2[:, 1, 1]
    half_trace = 0.5 * (a + d)
    root = np.sqrt(np.maximum(0.25 * (a - d) ** 2 + b * b, 0.0))
    return np.sqrt(np.maximum(half_trace + root, 0.0))


def custody_bids(
    p_uav_ne_m: np.ndarray,
    target_p_ne_m: np.ndarray,
    kept: Sequence[bool],
    speed_mps: float,
    config: CustodyConfig,
) -> np.ndarray:
    """(K,) this UAV's bid for each target, s (smaller is better): the time to bring the target
    within ``reach_m``, ``max(0, d - reach) / speed``, for the targets it keeps multiplied by
    ``keep_discount`` and lowered by ``keep_bonus_s`` (may go below zero)."""
    d = np.hypot(*(np.asarray(target_p_ne_m, float) - np.asarray(p_uav_ne_m, float)[:2]).T)
    bids = np.maximum(d - config.reach_m, 0.0) / speed_mps
    kept = np.asarray(kept, bool)
    bids[kept] = bids[kept] * config.keep_discount - config.keep_bonus_s
    return bids


def allocate(target_ids: Sequence[int], bids: Mapping[int, Mapping[int, float]]) -> dict[int, int]:
    """The team's balanced assignment of targets to UAVs: ``{target_id: sysid}``.

    ``bids``: per UAV sysid (itself included), its bid per target id (s, smaller is better; a
    missing bid is a UAV that cannot take that target). Each UAV keeps at most ``ceil(K / N)``
    targets, and the total bid of the assignment is the least (a linear assignment over each UAV
    repeated ``ceil(K / N)`` times). The answer depends only on ``bids``, never on the order of
    the mappings, so every UAV that holds the same bids finds the same assignment. A target no
    UAV bids for is left out.
    """
    uavs = sorted(bids)
    targets = sorted(int(t) for t in target_ids)
    if not uavs or not targets:
        return {}
    capacity = math.ceil(len(targets) / len(uavs))
    big = 1e9  # "cannot": larger than any bid, finite so the assignment stays feasible
    cost = np.full((len(uavs) * capacity, len(targets)), big)
    for i, sysid in enumerate(uavs):
        row = [float(bids[sysid].get(t, big)) for t in targets]
        cost[i * capacity:(i + 1) * capacity] = row
    rows, cols = linear_sum_assignment(cost)
    return {targets[c]: uavs[r // capacity] for r, c in zip(rows, cols) if cost[r, c] < big}


ORBIT_SAMPLES = 4
"""Points of the loiter orbit, besides its centre, from which a viewpoint's view is tested."""


def choose_viewpoint(
    p_uav_ne_m: np.ndarray,
    candidates_ne_m: np.ndarray,
    group_p_ne_m: np.ndarray,
    group_weight: np.ndarray,
    altitude_m: float,
    orbit_radius_m: float,
    slant_range_m: float,
    line_of_sight_many: Callable[[np.ndarray, np.ndarray], np.ndarray] | None,
    config: CustodyConfig,
    current_ne_m: np.ndarray | None = None,
) -> np.ndarray | None:
    """The loiter point (2,) among ``candidates_ne_m`` (C, 2) for a group of targets believed at
    ``group_p_ne_m`` (G, 2) with weights ``group_weight`` (G,): module docstring, step 2.

    A candidate's view of a target is the fraction of its orbit (the centre and
    :data:`ORBIT_SAMPLES` points ``orbit_radius_m`` from it, at ``altitude_m``) from which the
    target is within ``slant_range_m`` and in line of sight (every point counts when
    ``line_of_sight_many`` is None); its score is the weighted sum of its views less
    ``distance_cost_per_m`` times the distance to fly, and ``current_ne_m`` (the point flown to
    now, when it is among the candidates: a fixed one, not a target's moving position) is raised
    by ``keep_margin`` times the magnitude of its score. None for an empty
    group or no candidate.
    """
    p = np.asarray(group_p_ne_m, float).reshape(-1, 2)
    c = np.asarray(candidates_ne_m, float).reshape(-1, 2)
    if p.shape[0] == 0 or c.shape[0] == 0:
        return None
    angles = 2.0 * np.pi * np.arange(ORBIT_SAMPLES) / ORBIT_SAMPLES
    ring = np.concatenate([[[0.0, 0.0]], orbit_radius_m * np.column_stack([np.cos(angles), np.sin(angles)])])
    eyes = (c[:, None, :] + ring[None, :, :]).reshape(-1, 2)  # (C * S, 2)
    n_eyes, g = eyes.shape[0], p.shape[0]
    eye3 = np.column_stack([eyes, np.full(n_eyes, -altitude_m)])
    tgt3 = np.column_stack([p, np.zeros(g)])
    frm, to = np.repeat(eye3, g, axis=0), np.tile(tgt3, (n_eyes, 1))
    seen = np.linalg.norm(to - frm, axis=1) <= slant_range_m
    if line_of_sight_many is not None and seen.any():
        seen[seen] = line_of_sight_many(frm[seen], to[seen])
    view = seen.reshape(c.shape[0], ring.shape[0], g).mean(axis=1)  # (C, G)
    score = view @ np.asarray(group_weight, float)
    score = score - config.distance_cost_per_m * np.hypot(*(c - np.asarray(p_uav_ne_m, float)[:2]).T)
    if current_ne_m is not None:
        same = np.hypot(*(c - np.asarray(current_ne_m, float)).T) < 1e-6
        score[same] += config.keep_margin * np.abs(score[same])
    return c[int(np.argmax(score))]
