"""The deletion of a track started from detections waits for a peer's news (gcs.config.peer_observation_lag_s)."""

import dataclasses

import numpy as np

from gcs.pose_history import ReportedPose
from gcs.tracker import TrackerNode
from mission.scenario import load_scenario
from protocol import messages as M
from protocol.dialect import mavlink_module
from protocol.messages import CooptrackMode
from tools.simulated_mission import simulated_tracker_setup


def _node(sharing):
    s = load_scenario()
    s = dataclasses.replace(s, tracker=dataclasses.replace(s.tracker, estimate_sharing=sharing))
    return TrackerNode(simulated_tracker_setup(s, 1, 1, CooptrackMode.COOPERATIVE, mavlink_module()))


def test_a_peers_observation_keeps_a_detection_started_track_two_refreshes_longer_with_event_sharing():
    """A track started from detections (here: track 3, taken as such; the bank's deletion is
    recorded, as a cue's track is never deleted), observed only by peer 2 at 20 s: with periodic
    sharing it is deleted once 10 s (DELETE_UNSEEN_S) have passed; with event sharing (refresh
    5 s) 10 s later, as the peer's news may come two refreshes late."""
    for sharing, kept_until_s in (("periodic", 30.0), ("event", 40.0)):
        node = _node(sharing)
        node.tracks.start(ReportedPose.from_gimbal_angles(0.0, np.array([0.0, 0.0, -100.0]), np.zeros(3),
                                                          0.0, 0.0, 0.0, 0.0, -0.5))
        node.namer.started.append(3)
        deleted = []
        node.tracks.delete = deleted.append
        estimate = M.TargetEstimate(20.0, 3, [10.0, 20.0], [1.0, 0.0], np.eye(4), 20.0)
        node.team.on_message(estimate.to_mavlink(node.setup.origin), 2, 20.0)
        for now_s, kept in ((kept_until_s - 0.5, True), (kept_until_s + 0.5, False)):
            node.now_s = now_s
            node._delete_unseen_tracks(now_s)
            assert (deleted == []) == kept, (sharing, now_s)
