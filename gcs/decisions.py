"""The tracker's two decisions, over its current knowledge: where to fly and where to look.

* Path (every plan period, 0.1 s): eqs. (13)-(17) rank the first targets (:mod:`gcs.path_planner`);
  with peers, Algorithm 2 (:func:`gcs.deconfliction.resolve_paths`) makes the team's choices
  differ.
* Gimbal (every hold period, 2 s): eqs. (11)-(12) rank candidate poses
  (:mod:`gcs.sensor_manager`); with peers, Algorithm 3 (:func:`gcs.deconfliction.resolve_gimbals`)
  keeps two cameras off the same target.

Both return the outcome and the conflicts met, for the paper's Figs. 6 and 7. Pure: the tracker
node wires time, messages and the vehicle.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from gcs import deconfliction as dc
from gcs.claims import GimbalClaim, GimbalOption, PathClaim
from gcs.path_planner import PathOption, PathPlannerConfig, plan_path, variance_rate_coefficients
from gcs.sensor_manager import (
    CameraGeometry,
    GimbalLimits,
    GimbalPose,
    SensorManagerConfig,
    decide_gimbal_pose,
)
from gcs.tracks import Knowledge
from protocol.messages import MAX_PATH_OPTIONS

MAX_SHARED_PATH_OPTIONS = MAX_PATH_OPTIONS
"""At most this many (8) ranked path targets are shared per decision (one PATH_OPTIONS): enough
for Algorithm 2 to find a next-best target for every UAV of a team of eight without flooding the
link with many targets. A smaller team needs fewer: see :func:`shared_path_options`."""


def shared_path_options(participants: int) -> int:
    """How many ranked path targets a UAV shares when Algorithm 2 runs over ``participants`` UAVs
    (itself included): ``min(participants, MAX_SHARED_PATH_OPTIONS)``, at least 1.

    No more are ever read. In :func:`gcs.deconfliction.resolve_paths` a target, once contested,
    stays the head of some UAV's list to the end, and the heads at the end are distinct; so every
    target a UAV lost is the final target of a different other UAV, a UAV loses at most
    ``participants - 1`` targets, and it never moves past its first ``participants`` options.
    Sharing those gives the same resolution, conflicts included, as sharing them all
    (``tests/gcs/test_deconfliction.py`` checks it); a team of two shares two options per decision,
    not one per target.
    """
    return max(1, min(int(participants), MAX_SHARED_PATH_OPTIONS))


@dataclass(frozen=True)
class PathDecision:
    """The path target after deconfliction, the options shared, and the conflicts met."""

    option: PathOption
    shared_options: tuple[PathOption, ...]
    contested_targets: frozenset[int]


@dataclass(frozen=True)
class GimbalDecisionResult:
    """The pose after deconfliction, the candidates shared, and the conflicts met."""

    pose: GimbalPose
    claimed_target_ids: frozenset[int]
    shared_options: tuple[GimbalPose, ...]
    overlap_targets: frozenset[int]


def decide_path(
    own_sysid: int,
    p_uav_ne_m: np.ndarray,
    knowledge: Knowledge,
    accel_psd_m2_per_s3: float,
    config: PathPlannerConfig,
    peer_claims: Mapping[int, PathClaim] | None,
    now_s: float,
    deconfliction: dc.PathDeconflictionConfig = dc.PathDeconflictionConfig(),
    current_target_id: int | None = None,
    commitment: float = 0.0,
    participants: int = MAX_SHARED_PATH_OPTIONS,
) -> PathDecision | None:
    """Plan (eqs. 13-17) and, with peers, deconflict (Algorithm 2).

    ``commitment`` (>= 0) raises the value of the current target by that fraction before ranking
    and bidding. Re-planned every 0.1 s, eq. (13) alone flips between targets of nearly equal
    value that lie in opposite directions, and the UAV reaches neither; a small commitment is the
    usual hysteresis. It is part of the bid, so peers see it (a UAV that is on its way to a target
    values it more).

    ``participants``: the UAVs that may take part in Algorithm 2 (itself included); the decision
    shares, and resolves with, the first :func:`shared_path_options` of its ranked options.
    """
    rates = variance_rate_coefficients(knowledge.cov_pos_vel, accel_psd_m2_per_s3)
    plan = plan_path(p_uav_ne_m, knowledge.target_ids, knowledge.p_ne_m, knowledge.v_ne_mps,
                     knowledge.cov_ne_m2, rates, config,
                     committed_target_id=current_target_id, commitment=commitment)
    if plan is None:
        return None
    ranked = plan.ranked
    # Resolve from exactly what goes on the wire: values as float32.
    wire_values = np.array([o.value for o in ranked], np.float32).tolist()
    shared = ranked
    count = shared_path_options(participants)
    if count < len(ranked):
        # the first ``count`` in the resolver's order of the wire values (float32 can tie values
        # that float64 ranks apart), kept in the planner's order
        by_wire = sorted(range(len(ranked)), key=lambda i: (-wire_values[i], ranked[i].target_id))
        keep = sorted(by_wire[:count])
        shared, wire_values = tuple(ranked[i] for i in keep), [wire_values[i] for i in keep]
    if not peer_claims:
        return PathDecision(ranked[0], shared, frozenset())
    wire_bids = [dc.PathBid(o.target_id, value) for o, value in zip(shared, wire_values)]
    assignment = dc.resolve_paths(own_sysid, wire_bids, peer_claims, now_s, deconfliction)
    target = assignment.own_target_id
    option = next((o for o in ranked if o.target_id == target), None)
    if option is None:  # nothing left for us: keep our best
        option = ranked[0]
    return PathDecision(option, shared, assignment.own_contested_targets)


def decide_gimbal(
    own_sysid: int,
    p_uav_ned_m: np.ndarray,
    attitude_rad: tuple[float, float, float],
    knowledge: Knowledge,
    camera: CameraGeometry,
    limits: GimbalLimits,
    line_of_sight: Callable[[np.ndarray, np.ndarray], bool],
    measurement_information: Callable[[np.ndarray, np.ndarray], np.ndarray],
    config: SensorManagerConfig,
    peer_claims: Mapping[int, GimbalClaim] | None,
    now_s: float,
    deconfliction: dc.GimbalDeconflictionConfig = dc.GimbalDeconflictionConfig(),
    detection_probability: np.ndarray | None = None,
) -> GimbalDecisionResult | None:
    """Choose a pose (eqs. 11-12) and, with peers, deconflict (Algorithm 3).

    ``detection_probability`` (K,): see :func:`gcs.sensor_manager.decide_gimbal_pose`.
    """
    decision = decide_gimbal_pose(
        knowledge.target_ids, knowledge.p_ne_m, knowledge.cov_ne_m2, p_uav_ned_m, attitude_rad,
        camera, limits, line_of_sight, measurement_information, config, detection_probability,
    )
    if decision is None:
        return None
    ranked = decision.ranked
    if not peer_claims:
        best = ranked[0]
        return GimbalDecisionResult(best, frozenset(best.target_ids), ranked, frozenset())
    wire_options = [wire_gimbal_option(p) for p in ranked]
    assignment = dc.resolve_gimbals(own_sysid, wire_options, peer_claims, now_s, deconfliction)
    choice = assignment.own_choice
    return GimbalDecisionResult(
        ranked[choice.option_index], frozenset(choice.claimed_target_ids), ranked,
        frozenset(assignment.initial_overlap_targets),
    )


def wire_gimbal_option(pose: GimbalPose) -> GimbalOption:
    """A candidate pose as a peer receives it in GIMBAL_CLAIM (float32 fields, no gains)."""
    return GimbalOption(
        tuple(int(t) for t in pose.target_ids[:16]),
        tuple(float(np.float32(d)) for d in pose.distances_m[:16]),
        float(np.float32(pose.log_cost)),
        (),
        pose.centre_target_id,
    )
