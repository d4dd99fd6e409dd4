"""The plan's team stage alone (gcs.team_fusion), and the null search it works with."""

import numpy as np
import pytest

from gcs.fusion import TrackEstimate
from gcs.pose_history import ReportedPose
from gcs.target_search import NullSearch
from gcs.team_fusion import NoTeam, TeamFusion
from mission.scenario import load_scenario
from protocol import messages
from protocol.dialect import mavlink_module
from protocol.messages import CooptrackMode
from tools.simulated_mission import simulated_tracker_setup
from gcs.tracker import TrackerNode

MAV = mavlink_module()
POSE = ReportedPose.from_gimbal_angles(1.0, np.array([0.0, 0.0, -100.0]), np.array([13.0, 0.0, 0.0]), 0.0, 0.0, 0.0, 0.0, -0.8)


@pytest.fixture
def node():
    node = TrackerNode(simulated_tracker_setup(load_scenario(), 7, 1, CooptrackMode.COOPERATIVE, MAV))
    node.tracks.start(POSE)
    return node


def _peer_estimate(node, sysid, p_ne, sigma_m, observed_s):
    """A peer's TARGET_ESTIMATE of target 1 into the node's team state."""
    cov = np.diag([sigma_m**2] * 2 + [1.0, 1.0])
    est = messages.TargetEstimate(1.0, 1, np.asarray(p_ne, float), np.zeros(2), cov, observed_s)
    msg = est.to_mavlink(node.setup.origin)
    msg._header.srcSystem, msg._header.srcComponent = sysid, 191
    node.team.on_message(msg, sysid, 1.0)


def _stage(node, search=None):
    return TeamFusion(node.setup, node.team, node.guard, node.tracks, search or node.search, node.counters)


def test_a_fresh_better_peer_estimate_is_fused_and_adopted(node):
    own = node.tracks.own_estimate(1)
    _peer_estimate(node, 2, own.p_ne + [3.0, -2.0], 2.0, observed_s=1.0)
    stage = _stage(node)
    stage.step(1.0, POSE, POSE, detected_ids=set())
    assert node.counters.estimates_fused == 1 and 1 in node.tracks.fused_ids
    # the wire carries degE7 (about a centimetre)
    np.testing.assert_allclose(node.tracks.own_estimate(1).p_ne, own.p_ne + [3.0, -2.0], atol=0.02)
    assert stage.peer_observed_s[1] == pytest.approx(1.0)


def test_a_banned_peer_is_not_fused(node):
    own = node.tracks.own_estimate(1)
    _peer_estimate(node, 2, own.p_ne + [3.0, -2.0], 2.0, observed_s=1.0)
    node.guard.banned_until_s[2] = 100.0
    _stage(node).step(1.0, POSE, POSE, detected_ids=set())
    assert node.counters.estimates_fused == 0
    np.testing.assert_array_equal(node.tracks.own_estimate(1).p_ne, own.p_ne)


def test_with_road_search_a_coasting_peer_is_left_out_and_without_it_fused(node):
    """At 40 s the peer's estimate is a little better than ours, but it last observed the target
    at 10 s: a coasting estimate, which only a road search leaves out."""
    later = ReportedPose.from_gimbal_angles(40.0, POSE.p_ned_m, POSE.v_ned_mps, 0.0, 0.0, 0.0, 0.0, -0.8)
    node.tracks.predict(later)
    own = node.tracks.own_estimate(1)
    sigma = 0.8 * float(np.sqrt(own.cov4[0, 0]))
    cov = np.diag([sigma**2] * 2 + [1.0, 1.0])
    est = messages.TargetEstimate(40.0, 1, own.p_ne + 1.0, np.zeros(2), cov, 10.0)
    msg = est.to_mavlink(node.setup.origin)
    node.team.on_message(msg, 2, 40.0)
    assert node.search.active
    _stage(node).step(40.0, later, later, detected_ids=set())
    assert node.counters.estimates_fused == 0
    _stage(node, NullSearch(node.setup.camera)).step(40.0, later, later, detected_ids=set())
    assert node.counters.estimates_fused == 1


def test_the_null_search_searches_for_nothing(node):
    search = NullSearch(node.setup.camera)
    knowledge = node.tracks.knowledge()
    peers = [TrackEstimate(1, np.zeros(2), np.zeros(2), np.eye(4), 0.0, 2)]
    assert not search.active and not search.is_searching(1) and search.seeds == search.reseeds == 0
    assert search.fresh_peers(peers, 0.0, node.tracks.filters[1], {2: None}) == (peers, -np.inf)
    assert search.gimbal_view(knowledge, POSE.p_ned_m) == (knowledge, None)
    assert search.believed_position(1) is None and search.aim_point(1, POSE.p_ned_m) is None
    assert search.step(1.0, POSE, POSE, node.tracks, set(), {}) is None


def test_no_team_is_the_stage_of_method_1():
    independent = TrackerNode(simulated_tracker_setup(load_scenario(), 7, 1, CooptrackMode.INDEPENDENT, MAV))
    assert isinstance(independent.team_fusion, NoTeam) and independent.team_fusion.peer_observed_s == {}
    assert isinstance(TrackerNode(simulated_tracker_setup(load_scenario(), 7, 1, CooptrackMode.CUSTODY, MAV)).team_fusion,
                      TeamFusion)
